"""Plots made from run rows: Fig. 7 (distance vs users), Fig. 4 (training reward) and the
benchmarks' log-log line plots."""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from lavp_bench.harness.record import Rows
from lavp_bench.reports.style import label_order, legend_outside, marks_optimum, pyplot, save, solver_styles, style_for
from lavp_bench.reports.tables import DISTANCE_KIND_NOTE, solver_label

__all__ = ["distance_by_users", "distance_vs_users_figure", "line_plot", "plot_distance_vs_users",
           "plot_training_curve", "pyplot", "save"]


def line_plot(series: dict[str, dict[float, float]], path: Path, *, xlabel: str, ylabel: str, title: str,
          logx: bool = True, logy: bool = True, order: dict[str, int] | None = None,
          extra: Callable[[Any], None] | None = None, styles: dict | None = None, fmt: str | None = None,
          dpi: int | None = None) -> Path | None:
    """One line per label (x sorted); log-log unless told otherwise. None if nothing to draw.

    Each label has its own colour, marker and line style (:func:`solver_styles`), and the legend sits
    beside the axes, never on the data."""
    series = {k: v for k, v in series.items() if v}
    if not series:
        return None
    styles = styles or solver_styles(series)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 4.8))
    for label in sorted(series, key=lambda s: ((order or {}).get(s, 99), s)):
        pts = sorted((x, y) for x, y in series[label].items() if y > 0 or not logy)
        if pts:
            st = style_for(styles, label)
            ax.plot([x for x, _ in pts], [y for _, y in pts], marker=st["marker"], color=st["color"],
                    linestyle=st["linestyle"], ms=4, mfc="none", label=label)
    if extra:
        extra(ax)
    if logx:
        from matplotlib.ticker import NullFormatter, ScalarFormatter

        ax.set_xscale("log")
        xs = sorted(x for x in {x for v in series.values() for x in v} if x > 0)
        if len(xs) <= 16:  # label the measured points (those not crowding the last label), not powers of ten
            ticks = [xs[0]] if xs else []
            for x in xs[1:]:
                if math.log10(x / ticks[-1]) >= 0.07:
                    ticks.append(x)
            ax.set_xticks(ticks)
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, len(ax.get_legend_handles_labels()[1]))
    return save(fig, path, fmt=fmt, dpi=dpi)


def distance_by_users(rows: Rows, kind: str = "grid") -> dict[str, dict[int, list[float]]]:
    """``label -> N -> checked distances`` of ok runs (per instance, mean over seeds)."""
    per: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if r["status"] == "ok" and (r.get("distance_kind") or "grid") == kind:
            per[(solver_label(r), r["n_users"], r["instance_hash"], r["instance"])].append(r["distance"])
    out: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (label, n, _, _), ds in per.items():
        out[label][n].append(statistics.fmean(ds))
    return out


#: What Fig. 7's error bars are (axis label and HTML caption say it).
FIG7_ERROR_BARS = "error bars: ±1 std over instances (each instance: mean over seeds)"


def distance_vs_users_figure(rows: Rows, *, kind: str = "grid", styles: dict | None = None,
                             title: str = "Distance vs number of users (Fig. 7)"):
    """Fig. 7 as a figure (None if nothing to plot): mean checked distance vs N, one series per
    solver; error bars = ±1 population std over the instances of that N (each instance: the mean
    over its seeds; no bar where there is one instance). Series are offset sideways so coinciding
    ones (several solvers at the optimum) stay visible, with distinct open markers."""
    data = distance_by_users(rows, kind)
    if not data:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.8, 4.5))
    labels = label_order(data)
    styles = styles or solver_styles(labels)
    width = 0.32  # total sideways spread in units of N
    for k, label in enumerate(labels):
        ns = sorted(data[label])
        means = [statistics.fmean(data[label][n]) for n in ns]
        sds = [statistics.pstdev(data[label][n]) if len(data[label][n]) > 1 else 0.0 for n in ns]
        off = (k - (len(labels) - 1) / 2) * (width / max(1, len(labels) - 1)) if len(labels) > 1 else 0.0
        st = style_for(styles, label)
        ax.errorbar([n + off for n in ns], means, yerr=sds, capsize=3, color=st["color"], marker=st["marker"],
                    linestyle="--" if marks_optimum(label) else st["linestyle"], mfc="none", ms=6, lw=1.3,
                    label=label + (" (optimum)" if marks_optimum(label) else ""))
    ax.set_xlabel("number of users N (series offset sideways for legibility)")
    ax.set_ylabel(DISTANCE_KIND_NOTE.get(kind, "distance") + " (cells)" * (kind == "grid"))
    everything = [d for per_n in data.values() for ds in per_n.values() for d in ds if d > 0]
    if everything and max(everything) > 8 * min(everything):  # e.g. the random baseline: keep the rest readable
        ax.set_yscale("log")
    ax.set_title(f"{title}\n{FIG7_ERROR_BARS}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, len(labels))
    ax.xaxis.get_major_locator().set_params(integer=True)
    return fig


def plot_distance_vs_users(rows: Rows, path: str | Path, *, kind: str = "grid",
                           title: str = "Distance vs number of users (Fig. 7)", styles: dict | None = None,
                           fmt: str | None = None, dpi: int | None = None) -> Path | None:
    """Fig. 7 written to ``path`` (see :func:`distance_vs_users_figure`); None if nothing to plot."""
    fig = distance_vs_users_figure(rows, kind=kind, styles=styles, title=title)
    return None if fig is None else save(fig, path, fmt=fmt, dpi=dpi)


def plot_training_curve(rewards: Sequence[float], path: str | Path, *, title: str = "Accumulated reward (Fig. 4)",
                        legend: str = "training", window: int = 50, fmt: str | None = None,
                        dpi: int | None = None) -> Path:
    """Fig. 4: accumulated reward per training episode, with a moving average (``legend``: its title)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(1, len(rewards) + 1), rewards, lw=0.6, alpha=0.5, color="#009E73", label="reward of each episode")
    if len(rewards) >= window:
        import numpy as np

        ma = np.convolve(rewards, np.ones(window) / window, mode="valid")
        ax.plot(range(window, len(rewards) + 1), ma, lw=1.6, color="#D55E00",
                label=f"moving mean over {window} episodes")
    ax.set_xlabel("episode")
    ax.set_ylabel("accumulated reward per episode (eq. 20, dimensionless)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right", title=legend, title_fontsize=8)
    return save(fig, path, fmt=fmt, dpi=dpi)

