"""Tests of lavp_bench.reports.frame (read_runs, Parquet, pandas summaries), .figures (performance
profiles worked out by hand, gap vs time, anytime curves from traces), .style (stable solver styles,
png/svg/pdf at a dpi) and the report command's new outputs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import lavp_bench as lb
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.solver import get_solver_class
from lavp_bench.reports.build import build_reports
from lavp_bench.reports.figures import anytime_figure, performance_profile_figure, profile_ratios, trace_points
from lavp_bench.reports.frame import per_instance_frame, read_runs, summary_frame, table2_frame, write_parquet
from lavp_bench.reports.plots import line_plot
from lavp_bench.reports.style import label_order, save, solver_styles

PNG = b"\x89PNG\r\n\x1a\n"
_n = iter(range(10**6))


def row(inst, solver, status="ok", distance=None, *, seed=0, ref=False, proven=False, params="", prep=0.5,
        solve=1.5, stats=None, n=2):
    return {"instance": inst, "instance_hash": f"hash-{inst}", "n_users": n, "grid": "20x20", "solver": solver,
            "params": params, "seed": seed, "status": status, "distance": distance, "distance_kind": "grid",
            "is_reference": ref, "proven_optimal": proven, "prep_s": prep, "solve_s": solve, "wall_s": prep + solve + 0.1,
            "order": "P1 D1" if status == "ok" else None, "message": None if status == "ok" else "boom",
            "stats": stats or {"engine": "x", "count": 3}, "versions": {"numpy": "2"}, "run_key": f"k{next(_n)}",
            "created_at": "2026-01-01T00:00:00+00:00"}


def profile_rows():
    """a: X 10 (two seeds 9, 11), Y 11; b: X 22, Y 20; c: X 5, Y error. Y has a CP-SAT-like trace on a."""
    return [row("a", "X", distance=9.0, seed=0), row("a", "X", distance=11.0, seed=1, prep=0.0, solve=0.0),
            row("a", "Y", distance=11.0, ref=True, stats={"trace": [[0.01, 14.0, 5.0], [0.2, 11.0, 9.0]]}),
            row("b", "X", distance=22.0), row("b", "Y", distance=20.0, ref=True, n=3),
            row("c", "X", distance=5.0), row("c", "Y", "error")]


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "runs.db"
    with ResultStore(path) as s:
        for r in profile_rows():
            s.add_run(r)
    return path


def test_read_runs_types_and_stats(db):
    df = lb.read_runs(db)
    assert len(df) == 7 and df is not None and isinstance(df, pd.DataFrame)
    assert str(df["n_users"].dtype) == "Int64" and str(df["seed"].dtype) == "Int64"
    assert df["distance"].dtype == np.float64 and df["status"].dtype == "category"
    assert str(df["is_reference"].dtype) == "boolean" and str(df["created_at"].dtype).startswith("datetime64")
    assert df.loc[0, "label"] == "X" and df.loc[0, "time_s"] == pytest.approx(2.0)
    assert str(df["stats.count"].dtype) == "Int64" and df["stats.engine"].dropna().eq("x").all()
    assert df["trace"].notna().sum() == 1 and df.loc[2, "trace"][1] == [0.2, 11.0, 9.0]
    assert df.loc[2, "stats"]["trace"][0][0] == 0.01 and df.loc[0, "versions"] == {"numpy": "2"}
    # derived reference columns: a's best-known reference is Y's 11, so X's seeds have gaps -18.2% and 0%
    a = df[(df.instance == "a") & (df.label == "X")]
    assert a["gap_pct"].tolist() == pytest.approx([100 * (9 - 11) / 11, 0.0])


def test_parquet_round_trip(db, tmp_path):
    path = write_parquet(read_runs(db), tmp_path / "p" / "runs.parquet")
    back = pd.read_parquet(path)
    assert len(back) == 7 and back["distance"].dtype == np.float64 and str(back["n_users"].dtype) == "Int64"
    assert back.loc[2, "trace"] == "[[0.01,14.0,5.0],[0.2,11.0,9.0]]"


def test_pandas_summaries(db):
    df = read_runs(db)
    s = summary_frame(df).set_index(["solver", "N"])
    assert s.loc[("Y", 2), "runs"] == 2 and s.loc[("Y", 2), "ok"] == 1 and s.loc[("Y", 2), "not ok"] == "error 1"
    assert s.loc[("X", 2), "mean distance"] == pytest.approx((9 + 11 + 22 + 5) / 4)
    p = per_instance_frame(df).set_index(["instance", "solver"])
    assert p.loc[("a", "X"), "std distance"] == pytest.approx(1.0) and p.loc[("a", "X"), "hash"] == "hash-a"
    t2 = table2_frame(df).set_index("instance")
    assert t2.loc["a", "X distance"] == pytest.approx(10.0) and t2.loc["c", "Y distance"] == "error"


def test_performance_profile_ratios(db):
    r = profile_ratios(read_runs(db), "distance")
    assert r.loc["a/hash-a", "X"] == pytest.approx(1.0) and r.loc["a/hash-a", "Y"] == pytest.approx(1.1)
    assert r.loc["b/hash-b", "X"] == pytest.approx(1.1) and r.loc["c/hash-c", "Y"] == math.inf
    t = profile_ratios(read_runs(db), "time_s")  # X on a: mean of 2.0 s and 0 s; times floored at 1 ms
    assert t.loc["a/hash-a", "X"] == pytest.approx(1.0) and t.loc["a/hash-a", "Y"] == pytest.approx(2.0 / 1.0005)
    fig = performance_profile_figure(read_runs(db), "distance")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "tau" in ax.get_xlabel() and "share of instances" in ax.get_ylabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["X (3/3 solved)", "Y (2/3 solved)"]


def test_anytime_and_traces(db):
    assert trace_points([[0.5, 3.0], [0.1, None]])[0].tolist() == [0.1, 0.5]
    assert trace_points([]) is None and trace_points("x") is None
    t, inc, bound = trace_points([[0.01, 14.0, 5.0], [0.2, 11.0, 9.0]])
    assert inc.tolist() == [14.0, 11.0] and bound.tolist() == [5.0, 9.0]
    fig = anytime_figure(read_runs(db))
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert labels == ["Y", "Y bound"] and "time" in fig.axes[0].get_xlabel()
    assert anytime_figure(read_runs(db).assign(trace=None)) is None


def test_styles_stable_and_distinct():
    labels = ["exact", "dlaco", "dlaco:paths=exact", "ortools:time_limit=1.0"] + [f"s{k}" for k in range(9)]
    st = solver_styles(labels)
    assert st == solver_styles(list(reversed(labels)))  # the same label set: the same styles
    colour = {f: get_solver_class(f).colour for f in ("exact", "dlaco", "ortools")}  # what each class declares
    assert st["exact"]["color"] == colour["exact"] and st["dlaco"]["color"] == colour["dlaco"]
    assert st["ortools:time_limit=1.0"]["color"] == colour["ortools"]
    assert label_order(["dlaco", "exact:method=dp", "exact"])[0] == "exact"  # the optimum's plain label first
    assert len({s["color"] for s in st.values()}) == len(labels)  # 13 series, 13 colours
    assert len({(s["marker"], s["linestyle"]) for s in st.values()}) == len(labels)


def test_formats_and_dpi(tmp_path, db):
    rows = [dict(r, seed=r["seed"]) for r in ResultStore(db, create=False).rows()]
    for fmt, magic in (("png", PNG), ("svg", b"<?xml"), ("pdf", b"%PDF")):
        p = save(performance_profile_figure(rows, "distance"), tmp_path / "f.png", fmt=fmt, dpi=72)
        assert p.suffix == "." + fmt and p.read_bytes().startswith(magic)
    small = save(performance_profile_figure(rows), tmp_path / "s.png", dpi=50).stat().st_size
    big = save(performance_profile_figure(rows), tmp_path / "b.png", dpi=200).stat().st_size
    assert big > 2 * small
    # line_plot: 9 series, 9 colours, legend beside the axes (not over the data)
    series = {f"ortools routing {k} s": {1: 1.0 + k, 2: 2.0 + k, 4: 3.0 + k} for k in range(9)}
    p = line_plot(series, tmp_path / "l.svg", xlabel="x", ylabel="y", title="t", fmt="svg")
    assert p.suffix == ".svg" and p.read_text().count("ortools routing") >= 9


def test_build_reports_all_outputs(tmp_path, db):
    written = build_reports(db, plots_dir=tmp_path / "pl", parquet_path=tmp_path / "r.parquet",
                            html_path=tmp_path / "r.html", fmt="svg", dpi=80)
    assert {"parquet", "html", "fig7_grid", "profile_distance_grid", "profile_time_grid", "gap_vs_time_grid",
            "anytime"} <= set(written)
    assert all(p.exists() for p in written.values())
    assert written["profile_distance_grid"] == tmp_path / "pl" / "profile_distance.svg"
    page = written["html"].read_text()
    assert "<svg" in page and 'class="sortable"' in page
    for external in ("<link", 'src="http', "src='http", 'href="http', "@import", "<img"):  # nothing to fetch
        assert external not in page


def test_report_cli_parquet_html(tmp_path, db, capsys):
    from lavp_bench.cli import main

    rc = main(["report", str(db), "--parquet", str(tmp_path / "r.parquet"), "--html", str(tmp_path / "r.html"),
               "--plots", str(tmp_path / "pl"), "--format", "pdf", "--dpi", "90"])
    out = capsys.readouterr().out
    assert rc == 0 and "wrote parquet" in out and "wrote html" in out and (tmp_path / "pl" / "fig7.pdf").exists()
    assert len(pd.read_parquet(tmp_path / "r.parquet")) == 7
