"""Tests of lavp_bench.reports.tables and lavp_bench.reports.draw: the per-run CSV round trip, the markdown tables'
counts and gaps (worked out by hand from the rows), the plots and the map pictures."""

from __future__ import annotations

import math
import re

import pytest
from helpers import EMPTY5, make_grid, make_matrix

from lavp_bench.harness.store import REPORT_COLUMNS, ResultStore, gap_pct
from lavp_bench.reports.build import build_reports
from lavp_bench.reports.draw import draw_instance
from lavp_bench.reports.frame import SUMMARY_COLUMNS
from lavp_bench.reports.markdown import markdown_report, per_instance_table, summary_by_solver
from lavp_bench.reports.plots import distance_by_users, plot_distance_vs_users, plot_training_curve
from lavp_bench.reports.tables import read_csv, write_csv

PNG = b"\x89PNG\r\n\x1a\n"
_n = iter(range(10**6))


def row(inst, n, solver, status="ok", distance=None, *, seed=0, ref=False, proven=False, kind="grid", params="",
        prep=0.5, solve=1.5, wall=2.5, message=None):
    return {"instance": inst, "instance_hash": f"hash-{inst}", "n_users": n, "grid": "20x20", "solver": solver,
            "params": params, "seed": seed, "status": status, "distance": distance, "distance_kind": kind,
            "is_reference": ref, "proven_optimal": proven, "prep_s": prep, "solve_s": solve, "wall_s": wall,
            "order": "P1 D1" if status == "ok" else None, "message": message, "stats": {"k": 1},
            "versions": {"numpy": "2"}, "run_key": f"k{next(_n)}", "created_at": "2026-01-01T00:00:00+00:00"}


def sample_rows():
    """Instance a (N=2): exact 10 (proven), dlaco 12 and 11 (two seeds), dqn error.
    Instance b (N=3): exact 20 (proven), dlaco 25 and a timeout, random:walks=9 30."""
    return [
        row("a", 2, "exact", distance=10.0, ref=True, proven=True, prep=1.0, solve=0.0),
        row("a", 2, "dlaco", distance=12.0, seed=0),
        row("a", 2, "dlaco", distance=11.0, seed=1),
        row("a", 2, "dqn", "error", seed=0, message="RuntimeError: x | y"),
        row("b", 3, "exact", distance=20.0, ref=True, proven=True, prep=1.0, solve=0.0),
        row("b", 3, "dlaco", distance=25.0, seed=0),
        row("b", 3, "dlaco", "timeout", seed=1, message="killed after 3.0 s"),
        row("b", 3, "random", distance=30.0, params="walks=9"),
    ]


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "runs.db"
    with ResultStore(path) as s:
        for r in sample_rows():
            s.add_run(r)
    return path


@pytest.fixture
def rows(db):
    with ResultStore(db, create=False) as s:
        return s.rows()


def table(md: str, heading: str) -> list[list[str]]:
    """The body cells of the markdown table under the heading that starts with ``heading``."""
    lines = md.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("### " + heading))
    body = []
    for line in lines[i + 4:]:  # heading, blank, header, alignment
        if not line.startswith("|"):
            break
        body.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])])  # cells may hold \|
    return body


def test_csv_round_trip(tmp_path, rows):
    path = write_csv(rows, tmp_path / "out" / "runs.csv")
    back = read_csv(path)
    assert len(back) == len(rows)
    assert list(back[0]) == list(REPORT_COLUMNS)
    for a, b in zip(rows, back):
        for col in REPORT_COLUMNS:
            want = None if a[col] in ("", None) else a[col]
            assert b[col] == want and type(b[col]) is type(want), col  # floats in full precision, exactly
    assert back[1]["gap_pct"] == pytest.approx(20.0) and back[1]["optimum_kind"] == "proven"


def test_gaps_recomputed_from_the_csv_match(tmp_path, rows):
    back = read_csv(write_csv(rows, tmp_path / "runs.csv"))
    for r in back:
        if r["status"] == "ok":
            assert r["gap_pct"] == pytest.approx(gap_pct(r["distance"], r["optimum"]))
        else:
            assert r["gap_pct"] is None
    # the markdown report rebuilt from the CSV is the one built from the db
    assert markdown_report(back) == markdown_report(rows)


def test_per_solver_table_counts_and_gaps(rows):
    md = summary_by_solver(rows)
    assert "8-connected grid distance" in md
    body = {(r[0], r[1]): r for r in table(md, "Per solver and number of users")}
    assert set(body) == {("dlaco", "2"), ("dlaco", "3"), ("dqn", "2"), ("exact", "2"), ("exact", "3"),
                         ("random:walks=9", "3")}
    # SUMMARY_COLUMNS, the HTML report's too: solver, N, runs, ok, not ok, mean distance, mean gap %, max gap %,
    # gap vs, prep, solve, time (prep + solve), wall
    header = [c.strip() for c in md.split("\n\n")[1].splitlines()[0].strip("|").split("|")]
    assert tuple(header) == SUMMARY_COLUMNS and "ok" in header and "valid" not in header
    assert body[("dlaco", "2")][2:9] == ["2", "2", "", "11.500", "15.00", "20.00", "proven"]  # gaps 20 and 10
    assert body[("dlaco", "3")][2:9] == ["2", "1", "timeout 1", "25.000", "25.00", "25.00", "proven"]
    assert body[("dqn", "2")][2:9] == ["1", "0", "error 1", "", "", "", ""]
    assert body[("exact", "2")][2:9] == ["1", "1", "", "10.000", "0.00", "0.00", "proven"]
    assert body[("random:walks=9", "3")][5:7] == ["30.000", "50.00"]
    assert body[("dlaco", "2")][9:] == ["0.500", "1.500", "2.000", "2.500"]
    assert body[("exact", "3")][9:11] == ["1.000", "0.000"]


def test_per_instance_table(rows):
    md = per_instance_table(rows)
    lines = md.splitlines()
    header = [c.strip() for c in lines[2].strip("|").split("|")]
    # the optimum's solver first, as in the HTML report's Table II (label_order)
    assert header == ["instance", "N", "optimum", "kind", "exact", "dlaco", "dqn", "random:walks=9"]
    body = {r[0]: r for r in table(md, "Per instance")}
    # mean distance (mean prep + solve): dlaco 0.5 + 1.5 = 2.00 s; exact 1.0 + 0.0
    assert body["a"] == ["a", "2", "10.000", "proven", "10.000 (1.00 s)", "11.500 (2.00 s)", "error", ""]
    assert body["b"] == ["b", "3", "20.000", "proven", "20.000 (1.00 s)", "25.000 (2.00 s)", "", "30.000 (2.00 s)"]


def test_markdown_report_parts(rows):
    md = markdown_report(rows)
    assert md.startswith("# lavp-bench report\n") and "8 runs on 2 instances" in md
    fails = table(md, "Runs that did not finish")
    assert [(r[0], r[1], r[3]) for r in fails] == [("a", "dqn", "error"), ("b", "dlaco", "timeout")]
    assert fails[0][4] == "RuntimeError: x \\| y"  # escaped: a bare '|' would break the table


def test_per_instance_table_does_not_depend_on_row_order():
    rows = [row("a", 2, "visibility", distance=9.0, ref=True, proven=True, kind="continuous"),
            row("a", 2, "exact", distance=10.0, ref=True, proven=True)]
    from lavp_bench.harness.store import add_reference_columns

    rows = add_reference_columns(rows)
    assert per_instance_table(rows) == per_instance_table(rows[::-1])


def test_continuous_rows_get_their_own_table(rows):
    more = rows + [dict(r, solver="ompl", distance_kind="continuous", gap_pct=None, optimum=None, optimum_kind=None)
                   for r in rows if r["solver"] == "exact"]
    md = summary_by_solver(more)
    assert md.count("### Per solver and number of users") == 2 and "continuous (any-angle) length" in md


def test_distance_by_users_means_over_seeds(rows):
    data = distance_by_users(rows)
    assert data["dlaco"] == {2: [11.5], 3: [25.0]} and data["exact"] == {2: [10.0], 3: [20.0]}
    assert "dqn" not in data and distance_by_users(rows, "continuous") == {}


def test_plots(tmp_path, rows):
    p = plot_distance_vs_users(rows, tmp_path / "plots" / "fig7.png")
    assert p == tmp_path / "plots" / "fig7.png" and p.read_bytes().startswith(PNG) and p.stat().st_size > 5000
    assert plot_distance_vs_users(rows, tmp_path / "none.png", kind="continuous") is None
    assert plot_distance_vs_users([r for r in rows if r["status"] != "ok"], tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    rewards = [math.sin(k / 9) * 50 - 100 + k for k in range(120)]  # long enough for the moving mean
    for n in (120, 10):
        q = plot_training_curve(rewards[:n], tmp_path / f"fig4-{n}.png")
        assert q.read_bytes().startswith(PNG)


def test_build_reports(tmp_path, db):
    written = build_reports(db, csv_path=tmp_path / "r.csv", markdown_path=tmp_path / "md" / "r.md",
                            plots_dir=tmp_path / "plots")
    # no performance profile: no instance was run by every solver (dqn only on a, random only on b)
    assert set(written) == {"csv", "markdown", "fig7_grid", "gap_vs_time_grid"}
    assert len(read_csv(written["csv"])) == 8
    assert "8 runs on 2 instances" in written["markdown"].read_text()
    assert written["fig7_grid"] == tmp_path / "plots" / "fig7.png" and written["fig7_grid"].exists()
    assert build_reports(db) == {}


def test_draw_instance(tmp_path):
    inst = make_grid(["......", ".##...", ".##.#.", "....#.", "......"], (0, 0), (4, 5),
                     [((0, 4), (3, 2)), ((4, 0), (2, 5))], name="drawn")
    walk = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 3), (2, 3), (3, 2), (4, 1), (4, 0), (3, 0)]
    p = draw_instance(inst, tmp_path / "map.png", routes={"by hand": walk, "empty": []}, title="t")
    assert p.read_bytes().startswith(PNG) and p.stat().st_size > 5000
    plain = draw_instance(make_grid(EMPTY5, (0, 0), (4, 4)), tmp_path / "plain.png")
    assert plain.read_bytes().startswith(PNG)
    with pytest.raises(ValueError, match="cost-matrix"):
        draw_instance(make_matrix([[0, 1], [1, 0]], 0, 1), tmp_path / "m.png")
