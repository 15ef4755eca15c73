"""Everything made from stored rows: DataFrames and Parquet (:mod:`.frame`), the HTML report (:mod:`.html`),
benchmark figures (:mod:`.figures`), CSV and markdown primitives (:mod:`.tables`), the markdown summary (:mod:`.markdown`), plots (:mod:`.plots`),
route pictures (:mod:`.draw`), the regression check (:mod:`.regression`), statistics and report
headers shared by every experiment (:mod:`.stats`, :mod:`.headers`), and :func:`build_reports`."""

from lavp_bench.reports.build import build_reports, write_figures
from lavp_bench.reports.frame import read_runs, runs_frame, write_parquet
from lavp_bench.reports.html import html_report, write_html
from lavp_bench.reports.markdown import markdown_report, per_instance_table, summary_by_solver
from lavp_bench.reports.plots import distance_by_users, plot_distance_vs_users, plot_training_curve
from lavp_bench.reports.tables import DISTANCE_KIND_NOTE, markdown_table, read_csv, solver_label, write_csv

__all__ = [
    "DISTANCE_KIND_NOTE", "build_reports", "html_report", "read_runs", "runs_frame", "write_figures", "write_html",
    "write_parquet", "distance_by_users", "markdown_report", "markdown_table", "per_instance_table",
    "plot_distance_vs_users", "plot_training_curve", "read_csv", "solver_label", "summary_by_solver", "write_csv",
]
