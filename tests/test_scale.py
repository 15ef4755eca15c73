"""Tests of lavp_bench.experiments.scale and ``lavp-bench bench``: instance generation for the growth sweeps,
the plans, the DP memory probe, and small end-to-end runs of ``bench scale``, ``bench tsppd`` and
``bench city`` (files written, gaps sane, a rerun resumes without running anything)."""

from __future__ import annotations

import csv
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import write_map

from lavp_bench.algorithms.sequencing import dp_memory_bytes, solve_sequence_dp
from lavp_bench.cli import main
from lavp_bench.experiments import (
    SCALE_QUICK,
    TSPPD_QUICK,
    dp_probe,
    run_city_gap,
    run_tsppd,
    scale_plan,
    size_instances,
    tsppd_plan,
    users_instances,
)
from lavp_bench.experiments.presets import DLACO_BIG_MAP
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import read_movingai
from lavp_bench.reports.stats import growth_exponent
from lavp_bench.reports.tables import setting_label
from lavp_bench.sets.generate import crop_center, generate_set, write_set

REPO = Path(__file__).resolve().parents[1]
GRUBHUB = REPO / "instances" / "tsppd-grubhub"
PNG = b"\x89PNG\r\n\x1a\n"


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    return (rc, *capsys.readouterr())


def read_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# -------------------------------------------------------------------------------- instances


def test_users_instances_do_not_depend_on_the_other_points():
    a = users_instances(replace(SCALE_QUICK, users=(2,), dp_users=(), count=1))
    b = users_instances(replace(SCALE_QUICK, users=(1, 2, 5), dp_users=(7,), count=2))
    assert [i.name for i in a] == ["users-Berlin_1_256-n02-00"]
    same = [i for i in b if i.name == a[0].name]
    assert len(same) == 1 and same[0].content_hash == a[0].content_hash
    assert sorted({i.n_users for i in b}) == [1, 2, 5, 7] and len(b) == 8
    assert all(i.shape == (256, 256) and not i.corner_cutting for i in b)


def test_size_instances_are_centred_nested_crops():
    cfg = replace(SCALE_QUICK, sizes=(20, 64), count=2)
    insts = size_instances(cfg)
    full = read_movingai(cfg.size_map_path)
    assert [(i.shape, i.n_users) for i in insts] == [((20, 20), 5)] * 2 + [((64, 64), 5)] * 2
    for inst in insts:
        side = inst.shape[0]
        c = inst.meta["crop"]
        assert (c["x0"], c["y0"], c["side"]) == ((256 - side) // 2, (256 - side) // 2, side)
        assert np.array_equal(inst.blocked, full[c["x0"]:c["x0"] + side, c["y0"]:c["y0"] + side])
    assert len({i.content_hash for i in insts}) == 4
    with pytest.raises(LavpError, match="larger than"):
        crop_center(full, 300)


def test_plan_restricts_solvers_to_their_points():
    cfg = replace(SCALE_QUICK, users=(1, 20), dp_users=(), sizes=(20, 64), dp_max_users=15, reference_limit=2.0)
    plan = dict((spec, insts) for spec, insts in scale_plan(cfg, users_instances(cfg), []))
    assert {i.n_users for i in plan["exact:method=dp"]} == {1, 20}  # above max_users the run is recorded skipped
    assert {i.n_users for i in plan["ortools:time_limit=2"]} == {20}  # the reference where the DP stops
    assert {i.n_users for i in plan["dlaco"]} == {1}  # paper defaults: small N only
    assert DLACO_BIG_MAP in plan and "dlaco:paths=exact" in plan
    sizes = scale_plan(cfg, [], size_instances(cfg))
    by = {}
    for spec, insts in sizes:
        by.setdefault(spec, set()).update(i.shape[0] for i in insts)
    assert by[cfg.ompl_spec] == {20} and by["random"] == {20} and by["visibility"] == {20, 64}
    only = replace(cfg, solvers=("exact",))
    assert {s for s, _ in scale_plan(only, users_instances(only), [])} == {"exact:method=dp"}
    with pytest.raises(LavpError, match="unknown solver family 'dqn'"):
        replace(cfg, solvers=("dqn",))


def test_tsppd_plan_runs_the_dp_only_where_asked():
    from lavp_bench.model.instance import load_instances

    insts = [i for i in load_instances([GRUBHUB]) if i.name.endswith("-0")]
    plan = dict(tsppd_plan(replace(TSPPD_QUICK, dp_max_users=4), insts))
    assert {i.n_users for i in plan["exact"]} == {2, 3, 4}
    assert len(plan["dlaco:paths=exact"]) == len(insts) == 14


def test_setting_labels():
    assert setting_label("ortools", "") == "ortools routing 5 s"
    assert setting_label("ortools", "time_limit=0.1") == "ortools routing 0.1 s"
    assert setting_label("ortools", "engine=cpsat,time_limit=10.0") == "ortools cpsat 10 s"
    assert setting_label("dlaco", "") == "dlaco (paper defaults)"
    assert setting_label("dlaco", "paths=exact") == "dlaco paths=exact"
    assert setting_label("exact", None) == "exact"


def test_growth_exponent():
    assert growth_exponent({1: 3.0, 2: 12.0, 4: 48.0, 8: 192.0}) == pytest.approx(2.0)
    assert growth_exponent({1: 1.0, 2: 2.0}) is None  # too few points to call it a growth
    assert growth_exponent({1: 0.0, 2: 1.0, 3: 0.0}) is None


def test_dp_probe_measures_numpy_buffers():
    rng = np.random.default_rng(0)
    n = 8
    dist = rng.uniform(1, 10, size=(2 * n + 2, 2 * n + 2))
    rec = dp_probe(dist, n)
    assert rec["cost"] == pytest.approx(solve_sequence_dp(dist, n)[0])
    assert rec["states"] == 3 ** 8 and rec["dtype"] == "float64" and rec["estimate_bytes"] == dp_memory_bytes(8)
    # tracemalloc sees numpy's buffers: at least the uint8 back-pointers (N * 3^N bytes)
    assert n * 3 ** n <= rec["tracemalloc_peak_bytes"] <= 3 * dp_memory_bytes(n)


# ------------------------------------------------------------------------------- end to end


def test_bench_scale_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "scale"
    argv = ["bench", "scale", "--quick", "--users", "1,2,7", "--dp-users", "6", "--dp-max-users", "6", "--sizes", "20",
            "--solvers", "exact,ortools,dlaco,visibility", "--ortools-limits", "0.1", "--out", out,
            "--no-progress", "--workers", "2"]
    rc, stdout, err = cli(capsys, *argv)
    assert rc == 0, err
    for name in ("scale.md", "users.csv", "sizes.csv", "dp.csv", "ortools.csv", "runs.csv", "dp_memory.json",
                 "time_vs_users.png", "time_vs_size.png", "dp.png", "scale_meta.json"):
        assert (out / name).is_file(), name
    assert (out / "time_vs_users.png").read_bytes()[:8] == PNG
    md = (out / "scale.md").read_text()
    assert "## Where the DP ends" in md and "## OR-Tools gap vs time limit" in md and "--quick" in md
    runs = read_rows(out / "runs.csv")
    assert {r["status"] for r in runs} <= {"ok", "skipped", "incomplete"}
    exact = {int(r["n_users"]): r for r in runs if r["solver"] == "exact" and r["grid"] == "256x256"}
    assert exact[7]["status"] == "skipped" and "exceeds exact max_users=6" in exact[7]["message"]
    assert exact[6]["status"] == "ok" and exact[6]["optimum_kind"] == "proven"
    # where the DP stops, OR-Tools is the reference: best-known, and every reference run has gap >= 0
    big = [r for r in runs if r["n_users"] == "7" and r["grid"] == "256x256" and r["status"] == "ok"]
    assert big and all(r["optimum_kind"] == "best-known" for r in big)
    proven = [r for r in runs if r["optimum_kind"] == "proven" and r["status"] == "ok"]
    assert all(float(r["gap_pct"]) >= -1e-7 for r in proven)
    assert any(r["solver"] == "visibility" and r["distance_kind"] == "continuous" for r in runs)
    dp = {int(r["N"]): r for r in read_rows(out / "dp.csv")}
    assert set(dp) == {1, 2, 6, 7} and dp[7]["status"].startswith("skipped")
    assert float(dp[6]["tracemalloc peak MiB"]) > 0 and dp[2]["tracemalloc peak MiB"] == ""  # probed from N=6 on
    rc, stdout, _ = cli(capsys, *argv)  # the rerun resumes: nothing left to run
    assert rc == 0 and stdout.startswith("0 runs made")


def test_bench_tsppd_cli_on_a_small_set(tmp_path, capsys):
    src = tmp_path / "set"
    src.mkdir()
    for name in ("grubhub-02-0", "grubhub-03-1", "grubhub-06-0"):
        shutil.copy(GRUBHUB / f"{name}.json", src)
    rc, stdout, err = cli(capsys, "bench", "tsppd", "--quick", "--instances", src, "--out", tmp_path / "out",
                          "--workers", "1", "--no-progress")
    assert rc == 0, err
    md = (tmp_path / "out" / "tsppd.md").read_text()
    assert "Gap by size" in md and "dlaco paths=exact" in md
    gaps = {r["N"]: r for r in read_rows(tmp_path / "out" / "tsppd_gaps.csv")}
    assert set(gaps) == {"2", "3"}  # --quick keeps N <= 5
    assert gaps["2"]["exact proven"] == "1/1" and gaps["3"]["reference"] == "proven 1"
    runs = read_rows(tmp_path / "out" / "runs.csv")
    assert len(runs) == 2 * 4 and all(r["status"] == "ok" and float(r["gap_pct"]) >= -1e-9 for r in runs)


def test_bench_tsppd_without_instances_is_a_clean_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    rc, _, err = cli(capsys, "bench", "tsppd", "--instances", tmp_path / "empty", "--out", tmp_path / "out")
    assert rc == 2 and str(tmp_path / "empty") in err and "no *.json instance files" in err


def test_run_tsppd_dp_limit(tmp_path):
    cfg = replace(TSPPD_QUICK, instances=str(GRUBHUB), max_users=3, per_size=1, dp_max_users=2, workers=0)
    res = run_tsppd(tmp_path, cfg, progress=False)
    gaps = {r["N"]: r for r in read_rows(res.written["tsppd_gaps.csv"])}
    assert gaps["2"]["exact proven"] == "1/1" and gaps["3"]["exact proven"] == "not run"
    assert gaps["3"]["reference"] in ("proven 1", "best-known 1")  # CP-SAT proves integral costs


def test_city_gap_on_a_small_set(tmp_path):
    path = write_map(tmp_path / "maps" / "blocks.map",
                     ["..........", "..@@..@@..", "..@@..@@..", "..........", "..@@..@@..", "..@@..@@..",
                      "..........", "...@@@....", "..........", ".........."])
    for cc in (True, False):
        insts = generate_set(users=[1, 2], count=1, seed=2, map_path=path, corner_cutting=cc,
                             prefix="blocks" + ("" if cc else "-nocc"))
        write_set(insts, tmp_path / "set" / ("cc" if cc else "nocc"), map_path=path)
    res = run_city_gap(tmp_path / "out", [tmp_path / "set"], dp_max_users=1, ortools_time=0.2, workers=0,
                       progress=False)
    rows = read_rows(res.written["city.csv"])
    assert len(rows) == 4
    for r in rows:
        assert float(r["gap_pct"]) >= -1e-9  # the grid is never shorter than the continuous optimum
        assert r["kind"] == ("proven" if r["n_users"] == "1" else "best-known")  # N=2 > dp_max_users: OR-Tools
    md = (tmp_path / "out" / "city.md").read_text()
    assert "corner_cutting true" in md and "corner_cutting false" in md
    with ResultStore(tmp_path / "out" / "city.db") as store:
        solvers = {(r["solver"], r["n_users"]) for r in store.rows()}
    assert solvers == {("exact", 1), ("ortools", 2), ("visibility", 1), ("visibility", 2)}


@pytest.mark.parametrize("args, words", [
    (["--solvers", "exact,dqn"], "unknown solver family 'dqn'"),
    (["--users", "5-1"], "bad range '5-1'"),
    (["--sizes", "300"], "map size 300 is larger than the 256x256 map"),
    (["--map", "nope.map"], "cannot read map file"),
])
def test_bench_scale_bad_arguments_exit_2(tmp_path, capsys, args, words):
    rc, out, err = cli(capsys, "bench", "scale", "--quick", "--out", tmp_path, *args)
    assert rc == 2 and err.count("\n") == 1 and words in err, err
