"""The figures benchmark suites use, from run rows: performance profiles (Dolan & Moré 2002) on
distance and on time, gap versus time, and anytime curves from ``stats["trace"]``.

Each ``*_figure`` function returns a matplotlib figure (None when the rows hold nothing to draw);
:func:`lavp_bench.reports.style.save` writes it as PNG, SVG or PDF and
:func:`lavp_bench.reports.style.svg_text` inlines it. Colours, markers and line styles come from
:func:`lavp_bench.reports.style.solver_styles`, one per solver label in every figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from lavp_bench.reports.frame import runs_frame
from lavp_bench.reports.style import label_order, legend_outside, pyplot, style_for
from lavp_bench.reports.tables import DISTANCE_KIND_NOTE

#: Solver times below this count as this (a ratio of two 0.0 s runs is 1, not undefined).
TIME_FLOOR_S = 1e-3

PROFILE_METRICS = {"distance": "checked distance", "time_s": "solver time (prep + solve)"}


def _frame(rows):
    import pandas as pd

    return rows if isinstance(rows, pd.DataFrame) else runs_frame(rows)


def profile_ratios(rows, metric: str = "distance", *, kind: str = "grid"):
    """Performance ratios ``r[instance, label] = v / min_label v`` (Dolan & Moré 2002) as a DataFrame.

    ``v`` is a label's mean ``metric`` over its ok runs (seeds) on the instance; a label whose runs on
    the instance all failed gets ``inf``. Only instances every label attempted count (``skipped``
    runs are not attempts). Times are floored at :data:`TIME_FLOOR_S`.
    """
    df = _frame(rows)
    df = df[(df["distance_kind"].fillna("grid") == kind) & (df["status"] != "skipped")]
    if df.empty:
        return df.iloc[:0]
    df = df.assign(inst=df["instance"] + "/" + df["instance_hash"].str[:12],
                   v=df[metric].where(df["status"] == "ok"))
    if metric == "time_s":
        df["v"] = df["v"].clip(lower=TIME_FLOOR_S)
    attempted = df.pivot_table(index="inst", columns="label", values="seed", aggfunc="count")
    v = df.pivot_table(index="inst", columns="label", values="v", aggfunc="mean")
    v = v.reindex(index=attempted.index, columns=attempted.columns)
    v = v[attempted.notna().all(axis=1)]  # instances every label was run on
    v = v.fillna(np.inf)
    best = v.min(axis=1)
    ratios = v.div(best, axis=0)
    ratios[~np.isfinite(best)] = np.inf  # nobody solved it: nobody is within any factor
    return ratios


def performance_profile_figure(rows, metric: str = "distance", *, kind: str = "grid",
                               styles: dict | None = None, title: str | None = None):
    """Share of instances on which each solver is within a factor tau of the best solver (log tau)."""
    ratios = profile_ratios(rows, metric, kind=kind)
    if ratios.empty or ratios.shape[1] < 1:
        return None
    plt = pyplot()
    finite = ratios.to_numpy()[np.isfinite(ratios.to_numpy())]
    tau_max = max(float(finite.max()) if finite.size else 1.0, 1.0) * 1.15
    tau_max = max(tau_max, 1.05)
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    n = len(ratios)
    labels = label_order(ratios.columns)
    for label in labels:
        r = np.sort(ratios[label].to_numpy())
        xs = np.concatenate([[1.0], r[np.isfinite(r)], [tau_max]])
        ys = np.concatenate([[np.mean(r <= 1.0)], np.arange(1, np.isfinite(r).sum() + 1) / n, [np.isfinite(r).mean()]])
        st = style_for(styles, label)
        # curves that coincide (several solvers at the optimum everywhere) stay told apart by their
        # line styles and markers, never by moving them: y is a share and must read true
        ax.step(xs, ys, where="post", color=st["color"], linestyle=st["linestyle"], lw=1.6, alpha=0.9,
                label=f"{label} ({np.isfinite(r).sum()}/{n} solved)")
        ax.plot(xs[1:-1], ys[1:-1], st["marker"], color=st["color"], ms=4, alpha=0.8, mfc="none")
    ax.set_xscale("log")
    ax.set_xlim(1.0, tau_max)
    _plain_log_ticks(ax, tau_max)
    ax.set_ylim(-0.03, 1.05)
    what = PROFILE_METRICS.get(metric, metric)
    ax.set_xlabel(f"tau: {what} / best {what} on the instance (log scale, dimensionless)")
    ax.set_ylabel("share of instances within tau of the best")
    note = f", times floored at {TIME_FLOOR_S * 1e3:g} ms" if metric == "time_s" else ""
    ax.set_title(title or f"Performance profile on {what} ({n} instances, {DISTANCE_KIND_NOTE.get(kind, kind)}{note})",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, len(labels))
    return fig


def _plain_log_ticks(ax, tau_max: float) -> None:
    """Ticks at round ratios (1, 1.01, 1.02, 1.05, 1.1, 1.2, 1.5, 2, 5, 10, ...) written as plain numbers."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    steps = [1.0, 1.01, 1.02, 1.05, 1.1, 1.2, 1.5, 2.0, 5.0, 10.0, 100.0, 1000.0]
    span = math.log10(tau_max)
    ticks = [1.0]
    for s in steps[1:]:  # at least an eighth of the axis apart, so the labels never collide
        if s <= tau_max and math.log10(s / ticks[-1]) >= span / 8:
            ticks.append(s)
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def _run_scatter(rows, kind: str, y: str, x, styles: dict | None):
    """The ok runs of ``kind`` with a ``y`` value, one hollow marker per run per solver label at
    ``(x(runs), runs[y])``: ``(fig, ax, runs, labels)``, or None when there is none."""
    df = _frame(rows)
    df = df[(df["status"] == "ok") & (df["distance_kind"].fillna("grid") == kind) & df[y].notna()]
    if df.empty:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    labels = label_order(df["label"].unique())
    for label in labels:
        d = df[df["label"] == label]
        st = style_for(styles, label)
        ax.scatter(x(d), d[y], s=22, marker=st["marker"], facecolors="none",
                   edgecolors=st["color"], linewidths=1.1, alpha=0.85, label=f"{label} ({len(d)} runs)")
    return fig, ax, df, labels


def gap_time_figure(rows, *, kind: str = "grid", styles: dict | None = None, title: str | None = None):
    """One point per ok run with a gap: solver time (log) against the gap to the reference (%)."""
    drawn = _run_scatter(rows, kind, "gap_pct", lambda d: d["time_s"].clip(lower=TIME_FLOOR_S), styles)
    if drawn is None:
        return None
    fig, ax, df, labels = drawn
    ax.set_xscale("log")
    gaps = df["gap_pct"].to_numpy()
    if gaps.max() > 50 * max(np.median(np.abs(gaps)), 0.1):
        ax.set_yscale("symlog", linthresh=1.0)
        lo = min(0.0, float(gaps.min()))
        ax.set_ylim(lo * 1.5 - 0.3, float(gaps.max()) * 2.0 + 1.0)  # no empty negative decades
    ax.set_xlabel(f"solver time s (prep + solve, log scale; below {TIME_FLOOR_S * 1e3:g} ms drawn at {TIME_FLOOR_S * 1e3:g} ms)")
    ax.set_ylabel("gap to reference %" + (" (symlog)" if ax.get_yscale() == "symlog" else ""))
    kinds = "/".join(sorted(df["optimum_kind"].dropna().unique()))
    ax.set_title(title or f"Gap vs time, one marker per run (reference: {kinds}; {DISTANCE_KIND_NOTE.get(kind, kind)})",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, len(labels))
    return fig


def detour_figure(rows, *, kind: str = "grid", styles: dict | None = None, title: str | None = None):
    """One point per ok run: its distance against its worst user detour (ride / own shortest path)."""
    drawn = _run_scatter(rows, kind, "detour_max", lambda d: d["distance"], styles)
    if drawn is None:
        return None
    fig, ax, df, labels = drawn
    ax.axhline(1.0, color="#999999", lw=0.8, ls=":")
    ax.set_xlabel("checked distance of the route")
    ax.set_ylabel("worst user detour (ride / own shortest path)")
    ax.set_title(title or f"Distance vs worst detour, one marker per run ({DISTANCE_KIND_NOTE.get(kind, kind)})",
                 fontsize=9)
    ax.grid(alpha=0.3)
    legend_outside(ax, len(labels))
    return fig


def trace_points(trace: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """``(t, incumbent, bound or None)`` of a ``stats["trace"]`` list of ``[t, value]`` or
    ``[t, incumbent, bound]`` (None entries allowed); None when it has no usable point."""
    if not isinstance(trace, Sequence) or not trace:
        return None
    pts = [p for p in trace if isinstance(p, Sequence) and len(p) >= 2 and p[0] is not None]
    if not pts:
        return None
    t = np.array([float(p[0]) for p in pts])
    inc = np.array([np.nan if p[1] is None else float(p[1]) for p in pts])
    bound = np.array([np.nan if len(p) < 3 or p[2] is None else float(p[2]) for p in pts])
    order = np.argsort(t, kind="stable")
    t, inc, bound = t[order], inc[order], bound[order]
    return t, inc, (bound if np.isfinite(bound).any() else None)


def anytime_figure(rows, *, kind: str | None = None, styles: dict | None = None, title: str | None = None,
                   max_runs: int = 200):
    """Anytime curves: each traced run's best value so far over time, as a gap to the instance's
    reference (%), with its lower bound dashed where the solver reports one. None without traces."""
    df = _frame(rows)
    df = df[df["trace"].notna()]
    if kind is not None:
        df = df[df["distance_kind"].fillna("grid") == kind]
    if df.empty:
        return None
    df = df.head(max_runs)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    seen: set[str] = set()
    ys: list[float] = []
    drew = relative = False
    for _, r in df.iterrows():
        pts = trace_points(r["trace"])
        if pts is None:
            continue
        t, inc, bound = pts
        inc = np.fmin.accumulate(np.where(np.isfinite(inc), inc, np.inf))
        ref = r["optimum"] if r["optimum"] == r["optimum"] and r["optimum"] else None
        if ref is None:
            finite = inc[np.isfinite(inc)]
            if not finite.size:
                continue
            ref, relative = float(finite[-1]), True
        st = style_for(styles, r["label"])
        first = r["label"] not in seen
        seen.add(r["label"])
        y = 100.0 * (inc - ref) / ref
        end = r["solve_s"] if r["solve_s"] == r["solve_s"] and r["solve_s"] else None
        if end is not None and end > t[-1]:  # the plateau after the last improvement, to the run's end
            t, y = np.append(t, end), np.append(y, y[-1])
            final = r["bound"] if r["bound"] == r["bound"] and r["bound"] is not None else bound[-1] \
                if bound is not None else None
            bound = None if bound is None else np.append(bound, final)  # the run's final (proven) bound
        t = np.maximum(t, TIME_FLOOR_S)
        ys.extend(v for v in y if np.isfinite(v))
        ax.step(t, y, where="post", color=st["color"], lw=1.2, alpha=0.7, marker=st["marker"], ms=3, mfc="none",
                label=r["label"] if first else None)
        if bound is not None:
            b = np.fmax.accumulate(np.where(np.isfinite(bound), bound, -np.inf))
            ok = np.isfinite(b)
            yb = 100.0 * (b[ok] - ref) / ref
            ys.extend(yb)
            ax.step(t[ok], yb, where="post", color=st["color"], lw=0.9, alpha=0.6,
                    linestyle="--", label=f"{r['label']} bound" if f"{r['label']} bound" not in seen else None)
            seen.add(f"{r['label']} bound")
        drew = True
    if not drew:
        pyplot().close(fig)
        return None
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1.0)
    if ys:
        ax.set_ylim(min(0.0, min(ys)) * 1.6 - 0.3, max(0.0, max(ys)) * 1.6 + 0.3)
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set_xlabel("time since the solve began s (log scale)")
    ax.set_ylabel("best value so far: gap to " + ("the final value" if relative else "the reference") + " % (symlog)")
    ax.set_title(title or f"Anytime curves: incumbent (solid) and bound (dashed), {len(df)} traced runs", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, len(ax.get_legend_handles_labels()[1]))
    return fig
