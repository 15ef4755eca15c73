"""``lavp-bench report``: the CSV, Parquet, markdown, HTML and figure files of a results db, in one call."""

from __future__ import annotations

from pathlib import Path

from lavp_bench.harness.record import Rows
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.outputs import write_text
from lavp_bench.reports.markdown import markdown_report
from lavp_bench.reports.tables import write_csv


def build_reports(db: str | Path, *, csv_path: str | Path | None = None, markdown_path: str | Path | None = None,
                  plots_dir: str | Path | None = None, parquet_path: str | Path | None = None,
                  html_path: str | Path | None = None, fmt: str = "png", dpi: int | None = None) -> dict[str, Path]:
    """Write the requested reports from a results db; returns what was written, by kind.

    ``plots_dir`` gets Fig. 7 (``fig7``), the performance profiles on distance and time
    (``profile_distance``, ``profile_time``), gap vs time (``gap_vs_time``) and, where runs recorded
    traces, anytime curves (``anytime``), in ``fmt`` (png, svg or pdf) at ``dpi``; every figure
    gives a solver the same colour. ``html_path``: one self-contained page (:mod:`.html`).
    """
    with ResultStore(db, create=False) as store:
        rows = store.rows()
    written: dict[str, Path] = {}
    if csv_path:
        written["csv"] = write_csv(rows, csv_path)
    if parquet_path:
        from lavp_bench.reports.frame import write_parquet

        written["parquet"] = write_parquet(rows, parquet_path)
    if markdown_path:
        written["markdown"] = write_text(markdown_path, markdown_report(rows), what="markdown report")
    if html_path:
        from lavp_bench.reports.html import write_html

        written["html"] = write_html(rows, html_path, source=Path(db).name)
    if plots_dir:
        written.update(write_figures(rows, plots_dir, fmt=fmt, dpi=dpi))
    return written


def write_figures(rows: Rows, out_dir: str | Path, *, fmt: str = "png", dpi: int | None = None) -> dict[str, Path]:
    """Every report figure of ``rows`` into ``out_dir`` (see :func:`build_reports`)."""
    from lavp_bench.reports.figures import anytime_figure, gap_time_figure, performance_profile_figure
    from lavp_bench.reports.frame import runs_frame
    from lavp_bench.reports.plots import distance_vs_users_figure
    from lavp_bench.reports.style import save, solver_styles

    out = Path(out_dir)
    written: dict[str, Path] = {}
    if not rows:
        return written
    df = runs_frame(rows)
    styles = solver_styles(df["label"].unique())
    for kind in sorted(df["distance_kind"].fillna("grid").unique()):
        sfx = "" if kind == "grid" else f"_{kind}"
        figs = {"fig7": distance_vs_users_figure(rows, kind=kind, styles=styles),
                "profile_distance": performance_profile_figure(df, "distance", kind=kind, styles=styles),
                "profile_time": performance_profile_figure(df, "time_s", kind=kind, styles=styles),
                "gap_vs_time": gap_time_figure(df, kind=kind, styles=styles)}
        for name, fig in figs.items():
            if fig is not None:
                written[f"{name}_{kind}"] = save(fig, out / f"{name}{sfx}.{fmt}", fmt=fmt, dpi=dpi)
    fig = anytime_figure(df, styles=styles)
    if fig is not None:
        written["anytime"] = save(fig, out / f"anytime.{fmt}", fmt=fmt, dpi=dpi)
    return written
