"""Tests of lavp_bench.reports.regression and ``lavp-bench check``: an identical db passes; each kind of
regression, built by editing a copy of a db with SQL, fails; a changed instance file or missing runs
cannot be compared (exit 2); ``--update-baseline`` round-trips; tolerance syntax and defaults.

The dbs come from real sweeps (the harness, in this process) of three fake solvers on tiny grids: a
"reference" one that claims its pick-all-then-drop-all route proven optimal, and a stochastic one
whose route order depends on the seed (plus a copy declaring its own default tolerance). Their
routes are real walks through the real route check.
"""

from __future__ import annotations

import math
import shutil
import signal
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.cli import main as cli_main
from lavp_bench.harness import run_sweep
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.instance import parse_instance
from lavp_bench.model.solver import Solver, SolverOutput, register
from lavp_bench.reports.regression import (
    EXACT,
    Tolerance,
    compare,
    parse_tolerance,
    parse_tolerances,
    run_identity,
    tolerance_for,
)
from lavp_bench.reports.tables import read_csv, write_csv

# ------------------------------------------------------------------------------------- fake solvers


class FakeReference(Solver):
    """Deterministic 'reference': all pick-ups in order, then all drop-offs; claims a proof."""

    name = "reg-ref"
    deterministic = True
    reference = True

    def solve(self, instance, *, seed, time_limit=None):
        n = instance.n_users
        layer = shortest_paths(instance)
        seq = [0, *range(1, n + 1), *range(n + 1, 2 * n + 1), 2 * n + 1]
        walk = layer.route_walk(seq)
        return SolverOutput(walk, claimed_distance=float(sum(layer.dist[a, b] for a, b in zip(seq, seq[1:]))),
                            proven_optimal=True, prep_s=0.001, solve_s=0.002)


class FakeHeuristic(Solver):
    """Stochastic: serves users one by one in a seed-dependent order."""

    name = "reg-heur"

    def solve(self, instance, *, seed, time_limit=None):
        n = instance.n_users
        order = np.random.default_rng(seed).permutation(n)
        seq = [0, *(s for u in order for s in (1 + int(u), 1 + n + int(u))), 2 * n + 1]
        return SolverOutput(shortest_paths(instance).route_walk(seq), prep_s=0.01, solve_s=0.02)


class FakeNoisy(FakeHeuristic):
    """Like reg-heur, with its own default regression tolerance (as a DQN solver might declare)."""

    name = "reg-noisy"
    regression_tolerance = "10%"


for _cls in (FakeReference, FakeHeuristic, FakeNoisy):
    register(_cls)

GRID = ["......",
        "..##..",
        "......",
        ".#..#.",
        "......"]


def _instance(name: str, users: list, cells=GRID):
    return parse_instance({"format": "lavp-instance/1", "name": name, "grid": {"cells": cells},
                           "start": [0, 0], "car_park": [4, 5],
                           "users": [{"pickup": p, "dropoff": d} for p, d in users]})


INSTANCES = [_instance("tiny-a", [([0, 5], [4, 0]), ([2, 2], [3, 3])]),
             _instance("tiny-b", [([2, 0], [0, 4]), ([4, 2], [1, 1]), ([3, 5], [2, 3])])]
SPECS = ["reg-ref", "reg-heur", "reg-noisy"]
SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> tuple[Path, Path]:
    """A db of the sweep and its baseline CSV (made by ``check --update-baseline``)."""
    d = tmp_path_factory.mktemp("sweep")
    db = d / "runs.db"
    summary = run_sweep(INSTANCES, SPECS, db, seeds=SEEDS, workers=0, progress=False)
    assert summary.by_status == {"ok": 2 * (1 + 3 + 3)}
    baseline = d / "baseline.csv"
    old = signal.getsignal(signal.SIGTERM)
    try:
        assert cli_main(["check", str(db), "--baseline", str(baseline), "--update-baseline"]) == 0
    finally:
        signal.signal(signal.SIGTERM, old)
    return db, baseline


@pytest.fixture
def edited(sweep, tmp_path):
    """A copy of the sweep's db plus a function running SQL on it."""
    db = tmp_path / "edited.db"
    shutil.copy(sweep[0], db)

    def sql(statement: str, *args) -> int:
        with sqlite3.connect(db) as conn:
            n = conn.execute(statement, args).rowcount
        assert n > 0, f"edit touched no row: {statement}"
        return n

    return db, sql


def check(db: Path, baseline: Path, *extra: str) -> int:
    return cli_main(["check", str(db), "--baseline", str(baseline), *extra])


def rows_of(db: Path) -> list[dict]:
    with ResultStore(db, create=False) as store:
        return store.rows()


# ---------------------------------------------------------------------------------------- passing


def test_identical_db_passes(sweep, capsys):
    db, baseline = sweep
    assert check(db, baseline) == 0
    out = capsys.readouterr().out
    assert "no regression (exit 0)" in out and "No run differs" in out
    assert "14 of 14 baseline runs compared" in out
    result = compare(rows_of(db), read_csv(baseline))
    assert result.exit_code == 0 and result.findings == [] and result.compared == 14
    assert check(db, baseline, "--strict", "--max-slowdown", "100") == 0


def test_db_against_itself_and_csv_round_trip(sweep):
    rows = rows_of(sweep[0])
    assert compare(rows, rows, strict=True).exit_code == 0
    base = read_csv(sweep[1])
    assert sorted(map(run_identity, base)) == sorted(map(run_identity, rows))
    by_id = {run_identity(r): r for r in rows}
    for b in base:  # floats survive the CSV exactly (the 1e-9 checks depend on it)
        assert b["distance"] == by_id[run_identity(b)]["distance"]


# ------------------------------------------------------------------------------------ regressions


@pytest.mark.parametrize("status", ["invalid", "incomplete", "error", "timeout", "skipped"])
def test_ok_run_that_fails_is_a_regression(edited, sweep, status, capsys):
    db, sql = edited
    sql("UPDATE runs SET status = ?, distance = NULL, message = 'broken' WHERE solver = 'reg-heur' "
        "AND seed = 1 AND instance = 'tiny-b'", status)
    assert check(db, sweep[1]) == 1
    out = capsys.readouterr().out
    assert f"ok → {status}" in out and "REGRESSION (exit 1)" in out
    assert "inf" not in out.split("What changed")[0]


def test_heuristic_distance_rise_beyond_tolerance(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET distance = distance * 1.03 WHERE solver = 'reg-heur' AND seed = 2 AND instance = 'tiny-a'")
    assert check(db, sweep[1]) == 1  # default: exact
    out = capsys.readouterr().out
    assert "+3.00%" in out and "tolerance exact" in out
    assert check(db, sweep[1], "--tolerance", "reg-heur=2%") == 1
    assert check(db, sweep[1], "--tolerance", "reg-heur=5%") == 0
    assert "tolerated" in capsys.readouterr().out
    assert check(db, sweep[1], "--tolerance", "*=inf") == 0
    assert check(db, sweep[1], "--tolerance", "reg-ref=inf,reg-heur=exact") == 1
    absolute = 0.03 * [r for r in rows_of(db) if r["solver"] == "reg-heur" and r["seed"] == 2
                       and r["instance"] == "tiny-a"][0]["distance"] / 1.03
    assert check(db, sweep[1], "--tolerance", f"reg-heur={absolute * 1.01}") == 0
    assert check(db, sweep[1], "--tolerance", f"reg-heur={absolute * 0.99}") == 1


def test_gap_change_is_reported(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET distance = distance + 1 WHERE solver = 'reg-heur' AND seed = 0 AND instance = 'tiny-a'")
    assert check(db, sweep[1]) == 1
    assert "gap " in capsys.readouterr().out


def test_solver_class_default_tolerance(edited, sweep):
    db, sql = edited
    assert tolerance_for("reg-noisy") == (Tolerance(rel=0.10), "solver default")
    assert tolerance_for("reg-noisy", {"*": EXACT}) == (EXACT, "--tolerance *")
    sql("UPDATE runs SET distance = distance * 1.05 WHERE solver = 'reg-noisy' AND seed = 0")
    assert check(db, sweep[1]) == 0
    assert check(db, sweep[1], "--tolerance", "reg-noisy=1%") == 1
    sql("UPDATE runs SET distance = distance * 1.10 WHERE solver = 'reg-noisy' AND seed = 0")
    assert check(db, sweep[1]) == 1


def test_exact_reference_must_match_to_1e9(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET distance = distance + 1e-12 WHERE solver = 'reg-ref'")
    assert check(db, sweep[1], "--strict") == 0
    sql("UPDATE runs SET distance = distance - 1e-6 WHERE solver = 'reg-ref' AND instance = 'tiny-b'")
    # a better "optimum" is as wrong as a worse one, and no tolerance loosens it
    assert check(db, sweep[1], "--tolerance", "*=inf,reg-ref=inf") == 1
    out = capsys.readouterr().out
    assert "reference run at the proven optimum changed" in out and "proven optimum moved" in out
    result = compare(rows_of(db), read_csv(sweep[1]))
    kinds = {(f.what, f.kind) for f in result.findings}
    assert kinds == {("distance", "regression"), ("optimum", "regression")}
    # the heuristics' gaps moved with the optimum, but their distances did not: no finding for them
    assert all(f.solver == "reg-ref" or f.what == "optimum" for f in result.findings)


def test_runtime_ratios_fail_only_past_max_slowdown(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET prep_s = prep_s * 10 + 1, solve_s = solve_s * 10, wall_s = wall_s * 10 WHERE solver = 'reg-heur'")
    assert check(db, sweep[1]) == 0
    out = capsys.readouterr().out
    assert "Runtime now / baseline" in out and "informational" in out
    result = compare(rows_of(db), read_csv(sweep[1]))
    ratios = {r.solver: r for r in result.runtime}
    assert ratios["reg-heur"].runs == 6 and ratios["reg-heur"].ratios["prep_s"] > 10
    assert math.isclose(ratios["reg-ref"].ratios["wall_s"], 1.0)
    assert check(db, sweep[1], "--max-slowdown", "1000") == 0
    assert check(db, sweep[1], "--max-slowdown", "3") == 1
    assert "too slow" in capsys.readouterr().out


def test_runtime_floor_ignores_millisecond_noise(sweep):
    rows = rows_of(sweep[0])
    faster = [{**r, "wall_s": r["wall_s"] / 3, "solve_s": 0.0005, "prep_s": 0.0001} for r in rows]
    slower = [{**r, "solve_s": 0.003, "prep_s": 0.003} for r in faster]
    result = compare(slower, faster, max_slowdown=2.0)
    assert result.exit_code == 0, result.markdown()


def test_improvement_fails_only_when_strict(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET distance = distance - 0.5 WHERE solver = 'reg-heur' AND seed = 0 AND instance = 'tiny-b'")
    assert check(db, sweep[1]) == 0
    assert "improved" in capsys.readouterr().out
    assert check(db, sweep[1], "--strict") == 1


def test_status_change_among_failures_and_recovery(sweep):
    base = [dict(r) for r in rows_of(sweep[0])]
    base[3]["status"], base[3]["distance"] = "timeout", None
    now = [dict(r) for r in base]
    now[3]["status"] = "error"
    assert compare(now, base).exit_code == 0
    assert compare(now, base, strict=True).exit_code == 1
    recovered = rows_of(sweep[0])
    res = compare(recovered, base)
    assert res.exit_code == 0 and [f.kind for f in res.findings] == ["improved"]


def test_order_change_with_same_distance(sweep):
    base = rows_of(sweep[0])
    now = [dict(r) for r in base]
    ref = next(i for i, r in enumerate(now) if r["solver"] == "reg-ref")
    now[ref]["order"] = "P2 P1 D1 D2"
    res = compare(now, base)
    assert res.exit_code == 0 and [(f.kind, f.what) for f in res.findings] == [("changed", "order")]
    assert compare(now, base, strict=True).exit_code == 1


# ---------------------------------------------------------------------------------- cannot compare


def test_mismatched_instance_hash_cannot_compare(edited, sweep, capsys):
    db, sql = edited
    sql("UPDATE runs SET instance_hash = 'f00d' || substr(instance_hash, 5) WHERE instance = 'tiny-a'")
    assert check(db, sweep[1]) == 2
    out = capsys.readouterr().out
    assert "CANNOT COMPARE (exit 2)" in out and "instance file changed" in out
    result = compare(rows_of(db), read_csv(sweep[1]))
    assert [f.kind for f in result.findings] == ["instance"]  # not one 'missing' line per run
    assert result.compared == 7


def test_missing_runs_cannot_compare(edited, sweep, capsys):
    db, sql = edited
    sql("DELETE FROM runs WHERE solver = 'reg-noisy' AND seed = 2")
    assert check(db, sweep[1]) == 2
    assert "baseline run not in the db" in capsys.readouterr().out
    # a regression elsewhere is still listed, but the verdict is 2
    sql("UPDATE runs SET status = 'error' WHERE solver = 'reg-heur' AND seed = 0")
    result = compare(rows_of(db), read_csv(sweep[1]))
    assert result.exit_code == 2 and result.count("regression") == 2 and result.count("missing") == 2


def test_new_runs_only_fail_strict(sweep, tmp_path):
    baseline = tmp_path / "partial.csv"
    write_csv([r for r in rows_of(sweep[0]) if r["solver"] != "reg-noisy"], baseline)
    assert check(sweep[0], baseline) == 0
    assert check(sweep[0], baseline, "--strict") == 2


def test_bad_inputs_exit_2(sweep, tmp_path, capsys):
    db, baseline = sweep
    assert check(db, tmp_path / "nope.csv") == 2
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    assert check(db, tmp_path / "other.csv") == 2
    assert "missing columns" in capsys.readouterr().err
    assert check(tmp_path / "none.db", baseline) == 2
    assert check(db, baseline, "--tolerance", "reg-heur") == 2
    assert check(db, baseline, "--tolerance", "reg-heur=lots") == 2
    for bad in ("0", "nan"):  # argparse refuses the flag itself (exit 2)
        with pytest.raises(SystemExit) as e:
            check(db, baseline, "--max-slowdown", bad)
        assert e.value.code == 2 and "--max-slowdown" in capsys.readouterr().err


# --------------------------------------------------------------------------------- update baseline


def test_update_baseline_round_trips(edited, sweep, tmp_path, capsys):
    db, sql = edited
    baseline = tmp_path / "baseline.csv"
    shutil.copy(sweep[1], baseline)
    sql("UPDATE runs SET distance = distance + 2, status = 'ok' WHERE solver = 'reg-heur' AND seed = 1")
    sql("DELETE FROM runs WHERE solver = 'reg-noisy' AND seed = 0")
    assert check(db, baseline) == 2
    capsys.readouterr()
    assert check(db, baseline, "--update-baseline") == 0
    out = capsys.readouterr().out
    assert "replacing" in out and "wrote 12 runs" in out
    assert check(db, baseline, "--strict") == 0
    first = baseline.read_text()
    assert check(db, baseline, "--update-baseline") == 0
    assert baseline.read_text() == first  # stable: sorted by run identity, floats written exactly
    ids = [run_identity(r) for r in read_csv(baseline)]
    assert ids == sorted(ids)


def test_markdown_file(edited, sweep, tmp_path, capsys):
    db, sql = edited
    sql("UPDATE runs SET status = 'invalid', distance = NULL WHERE solver = 'reg-ref' AND instance = 'tiny-a'")
    md = tmp_path / "out" / "check.md"
    assert check(db, sweep[1], "--markdown", str(md), "--quiet") == 1
    printed = capsys.readouterr().out
    assert printed.startswith("lavp-bench check: REGRESSION") and printed.count("\n") == 1
    text = md.read_text()
    assert "| kind | instance | solver | seed | what | baseline | now | change | note |" in text
    assert "| **regression** | tiny-a | reg-ref | 0 | status | ok | invalid | ok → invalid |" in text
    # the reference run is gone, so tiny-a has no proven optimum any more
    assert "proven optimum moved" in text


# --------------------------------------------------------------------------------- tolerance syntax


@pytest.mark.parametrize("text, expected", [
    ("2%", Tolerance(rel=0.02)), ("0.5", Tolerance(abs=0.5)), ("2%+0.5", Tolerance(rel=0.02, abs=0.5)),
    ("exact", EXACT), ("0", EXACT), ("inf", Tolerance(rel=math.inf)), (" 10% ", Tolerance(rel=0.1)),
])
def test_parse_tolerance(text, expected):
    assert parse_tolerance(text) == expected


def test_tolerance_allowed_and_str():
    assert Tolerance(rel=0.02, abs=0.5).allowed(10.0) == 0.5
    assert Tolerance(rel=0.02, abs=0.5).allowed(100.0) == 2.0
    assert EXACT.allowed(100.0) == 1e-9
    assert [str(t) for t in (EXACT, Tolerance(rel=0.02), Tolerance(abs=0.5), Tolerance(rel=math.inf),
                             Tolerance(rel=0.02, abs=0.5))] == ["exact", "2%", "0.5", "inf", "2%+0.5"]


def test_parse_tolerances():
    assert parse_tolerances(["dlaco=2%", "dqn=5%,random=inf", "dlaco=3%"]) == {
        "dlaco": Tolerance(rel=0.03), "dqn": Tolerance(rel=0.05), "random": Tolerance(rel=math.inf)}
    assert parse_tolerances(["*=1%"]) == {"*": Tolerance(rel=0.01)}
    for bad in ("dlaco", "=2%", "dlaco=-1%", "dlaco=x"):
        with pytest.raises(Exception, match="tolerance"):
            parse_tolerances([bad])


def test_real_solver_sweep_via_cli(tmp_path, capsys):
    """The whole CLI path with a real solver: run, report --csv, check, edit, check."""
    inst_dir = tmp_path / "inst"
    INSTANCES[0].save(inst_dir / "tiny-a.json")
    db = tmp_path / "r.db"
    assert cli_main(["run", str(inst_dir), "-s", "random:walks=20", "--seeds", "2", "--workers", "0",
                     "--db", str(db), "--no-progress"]) == 0
    csv_path = tmp_path / "r.csv"
    assert cli_main(["report", str(db), "--csv", str(csv_path)]) == 0
    assert check(db, csv_path, "--strict") == 0
    with sqlite3.connect(db) as conn:
        conn.execute("UPDATE runs SET distance = distance * 2 WHERE seed = 1")
    assert check(db, csv_path) == 1
    assert check(db, csv_path, "--tolerance", "random=inf") == 0
    capsys.readouterr()


def test_tolerance_for_unknown_solver_warns(sweep, capsys):
    assert check(*sweep, "--tolerance", "reg-huer=5%") == 0
    assert "no baseline run: reg-huer" in capsys.readouterr().err
