"""Tests of ``bench literature`` (lavp_bench/experiments/literature.py): instance choice, the plan,
time to target from traces, suite errors, and a small end-to-end run with its tables."""

from __future__ import annotations

import csv
from dataclasses import replace

import pytest
from helpers import run_cli

from lavp_bench.experiments.literature import (
    LITERATURE_QUICK,
    LiteratureConfig,
    literature_instances,
    literature_plan,
    run_literature,
    size_class,
    suite_errors,
    time_to_target,
)
from lavp_bench.model.errors import LavpError


def test_quick_instances_and_size_classes():
    insts = literature_instances(LITERATURE_QUICK)
    assert [i.name for i in insts] == ["prob5a", "prob10a", "prob20a", "EIL51A", "X-n101-k25A"]
    assert all(i.best_known is not None for i in insts)
    assert {size_class(i) for i in insts} == {"<=101"}
    big = literature_instances(replace(LITERATURE_QUICK, names=("KROA149A",)))
    assert size_class(big[0]) == "102-200"
    dum = literature_instances(replace(LITERATURE_QUICK, names=("prob*",), per_class=4))
    assert [i.name for i in dum] == ["prob5a", "prob5b", "prob5c", "prob5d"]  # by size, then name
    with pytest.raises(LavpError, match="no PDTSP instances with a best-known solution"):
        literature_instances(replace(LITERATURE_QUICK, names=("nothing*",)))


def test_plan_and_config_checks():
    plan = literature_plan(LITERATURE_QUICK, [])
    specs = [s for s, _ in plan]
    assert specs[0] == "exact:max_users=100,time_limit=5" and "pyvrp:time_limit=2" in specs
    assert "vroom:scale=1,time_limit=2" in specs and "insertion" in specs and "spotnet" in specs
    for bad in ({"sets": ("TSPLIB",)}, {"solvers": ("gurobi",)}, {"time_limit": 0}):
        with pytest.raises(LavpError):
            replace(LiteratureConfig(), **bad)


def row(**kw):
    base = {"status": "ok", "bks": 100.0, "distance": 100.5, "prep_s": 0.5, "solve_s": 3.0, "stats": None}
    return {**base, **kw}


def test_time_to_target_from_traces_and_final_tours():
    traced = row(stats={"trace": [[0.1, 120.0], [1.0, 100.9], [2.0, 100.05]]})
    assert time_to_target(traced, 1.0) == pytest.approx(1.5) and time_to_target(traced, 0.1) == pytest.approx(2.5)
    bounded = row(stats={"trace": [[0.2, None, 50.0], [0.4, 100.0, 60.0]]}, distance=100.0)  # exact's [t, inc, bound]
    assert time_to_target(bounded, 0.1) == pytest.approx(0.9)
    plain = row()  # no trace: the solver time if the final tour is within the target
    assert time_to_target(plain, 1.0) == pytest.approx(3.5) and time_to_target(plain, 0.1) is None
    assert time_to_target(row(status="timeout", distance=None), 1.0) is None


def test_suite_errors_are_named():
    ok = row(optimum_kind="proven", optimum=100.0, gap_pct=0.0, solver="exact", params="", instance="a")
    assert suite_errors([ok]) == []
    below = dict(ok, distance=99.0, gap_pct=-1.0, solver="pyvrp", params="time_limit=1")
    bks_below = dict(ok, bks=98.0)
    flagged = dict(ok, status="error", message="SUITE ERROR: 'proven optimal' 101 is above ...")
    errs = suite_errors([below, bks_below, bks_below, flagged])
    assert len(errs) == 3 and "below the proven optimum 100" in errs[0] and "best-known 98" in errs[1]


def test_small_run_writes_its_tables(tmp_path):
    cfg = replace(LITERATURE_QUICK, names=("prob5a", "prob10a"), solvers=("exact", "pyvrp", "insertion"),
                  time_limit=1.0, exact_time_limit=5.0, workers=0)
    res = run_literature(tmp_path / "out", cfg, progress=False)
    assert {"literature.md", "literature_gaps.csv", "literature_times.csv", "literature_bounds.csv",
            "runs.csv"} <= set(res.written)
    gaps = list(csv.DictReader((tmp_path / "out" / "literature_gaps.csv").open()))
    by = {r["solver"]: r for r in gaps}
    assert by["exact:max_users=100,time_limit=5.0"]["mean gap %"] == "0.00"  # proven optima equal the BKS
    assert by["pyvrp:time_limit=1.0"]["at BKS"] == "2" and by["insertion"]["runs"] == "2"
    bounds = list(csv.DictReader((tmp_path / "out" / "literature_bounds.csv").open()))
    assert [b["proven optimal"] for b in bounds] == ["True", "True"]
    assert all(b["BKS gap at most %"] == "0.000" for b in bounds)
    md = (tmp_path / "out" / "literature.md").read_text()
    assert "Suite errors: none" in md and "New best-known solutions: 0." in md


def test_cli_refuses_an_unknown_set(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "bench", "literature", "--out", str(tmp_path), "--sets", "TSPLIB")
    assert rc == 2 and "unknown set 'TSPLIB'" in err and "Traceback" not in err
