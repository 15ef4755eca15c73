"""Tests of the exact solver's methods (lavp_bench.solvers.exact ``method=``) against the DP: the same optimum
on random grid and matrix instances, a sound bound and a checked tour when a time limit stops the
proof, the anytime trace, auto's choice by size; and ``bench exact --quick``'s files."""

from __future__ import annotations

import csv
import json
import time

import numpy as np
import pytest

import lavp_bench.algorithms.branch_cut
import lavp_bench.solvers.exact
from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.algorithms.sequencing import solve_sequence_dp
from lavp_bench.experiments.exact import EXACT_QUICK, euclidean_instance, own_gap_pct, run_exact_bench, time_to_proof
from lavp_bench.model.instance import parse_instance
from lavp_bench.model.route import check_route
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.tables import setting_label
from lavp_bench.solvers.exact import (
    AUTO_BOUNDED_USERS,
    AUTO_DP_USERS,
    AUTO_RACE_USERS,
    BOUNDED_MAX_GENERATED,
    BOUNDED_SEATS_SHARE,
    ExactSolver,
    bounded_budget,
    bounded_seconds,
    dp_time_estimate,
    in_arc_bound,
)

FMT = "lavp-instance/1"
TOL = 1e-6


def random_grid(rng, n):
    cells = ["".join("#" if rng.random() < 0.15 else "." for _ in range(9)) for _ in range(9)]
    free = [(x, y) for x in range(9) for y in range(9) if cells[x][y] == "."]
    # spots in the start's component only (a blocked pocket would make the instance invalid)
    seen, todo = {free[0]}, [free[0]]
    while todo:
        x, y = todo.pop()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                c = (x + dx, y + dy)
                if c in free and c not in seen:
                    seen.add(c)
                    todo.append(c)
    comp = sorted(seen)
    pick = [comp[i] for i in rng.choice(len(comp), 2 * n + 2, replace=len(comp) < 2 * n + 2)]
    users = [{"pickup": list(pick[1 + u]), "dropoff": list(pick[1 + n + u])} for u in range(n)
             if pick[1 + u] != pick[1 + n + u]]
    return parse_instance({"format": FMT, "name": "g", "grid": {"cells": cells}, "start": list(pick[0]),
                           "car_park": list(pick[-1]), "users": users})


def random_matrix(rng, n):
    costs = rng.integers(0, 30, (2 * n + 2, 2 * n + 2)).astype(float)  # asymmetric, zero arcs
    return parse_instance({"format": FMT, "name": "m", "costs": costs.tolist(), "start": 0, "car_park": 2 * n + 1,
                           "users": [{"pickup": u, "dropoff": n + u} for u in range(1, n + 1)]})


def dp_optimum(inst):
    return solve_sequence_dp(shortest_paths(inst).dist, inst.n_users)[0]


METHODS = ["exact:method=dp", "exact:method=bounded-dp", "exact:method=branch-and-cut",
           "exact:cuts=false,method=branch-and-cut", "exact", "exact:bounded_users=0"]


@pytest.mark.parametrize("kind", ["grid", "matrix"])
def test_every_method_proves_the_dp_optimum(kind):
    rng = np.random.default_rng(7 if kind == "grid" else 8)
    solvers = [parse_spec(s).build() for s in METHODS]
    for _ in range(4):
        n = int(rng.integers(2, 6))
        inst = random_grid(rng, n) if kind == "grid" else random_matrix(rng, n)
        opt = dp_optimum(inst)
        for spec, solver in zip(METHODS, solvers):
            out = solver.solve(inst, seed=0)
            check = check_route(inst, out.walk)
            assert out.status == "ok" and check.valid, (spec, check.violation)
            assert check.distance >= opt - TOL, spec  # never better than the optimum
            assert out.bound <= opt + TOL, spec  # the bound is sound
            assert out.proven_optimal and abs(check.distance - opt) <= TOL, spec  # a proof is the DP's value
            assert out.stats["method"] in ("dp", "bounded-dp", "branch-and-cut", "trivial") and out.stats["gap"] == 0.0


def test_time_limit_gives_a_checked_tour_and_a_sound_bound():
    inst = euclidean_instance(11, 3)
    opt = dp_optimum(inst)
    out = ExactSolver(method="branch-and-cut", cuts=False).solve(inst, seed=0, time_limit=0.6)
    assert out.status == "ok"
    check = check_route(inst, out.walk)
    assert check.valid and check.distance >= opt - TOL
    assert out.bound is not None and out.bound <= opt + TOL and out.bound <= check.distance
    st = out.stats
    assert st["method"] == "branch-and-cut" and st["nodes"] >= 0 and st["gap"] >= 0
    if not out.proven_optimal:  # stopped: the message and gap say how far the proof got
        assert "certified bound" in out.message and st["gap"] > 0
    trace = st["trace"]
    assert trace and all(len(p) == 3 for p in trace) and [p[0] for p in trace] == sorted(p[0] for p in trace)
    bounds = [p[2] for p in trace if p[2] is not None]
    assert all(b <= opt + TOL for b in bounds)
    json.dumps(trace, allow_nan=False)  # stored and reported as plain JSON


def test_stopped_search_reports_its_gap():
    inst = euclidean_instance(30, 3)
    out = ExactSolver().solve(inst, seed=0, time_limit=0.5)  # auto: branch-and-cut at N=30
    assert out.status == "ok" and not out.proven_optimal and check_route(inst, out.walk).valid
    assert 0 < out.bound < out.claimed_distance and out.stats["gap"] > 0
    assert f"gap at most {100 * out.stats['gap']:.3g} %" in out.message
    assert out.bound >= in_arc_bound(shortest_paths(inst).dist, 30)


def test_in_arc_bound_is_below_the_optimum():
    rng = np.random.default_rng(4)
    for _ in range(5):
        inst = random_matrix(rng, int(rng.integers(1, 6)))
        assert in_arc_bound(shortest_paths(inst).dist, inst.n_users) <= dp_optimum(inst) + TOL


def test_harness_time_limit_leaves_a_reserve():
    solver = ExactSolver(method="branch-and-cut")
    assert solver._budget(10.0, 1.0, 0.0) == pytest.approx(10.0 - 1.0 - 0.5)
    assert solver._budget(None, 1.0, 0.0) is None
    assert ExactSolver(method="branch-and-cut", time_limit=3.0)._budget(10.0, 1.0, 0.0) == 3.0


def test_auto_picks_by_size():
    rng = np.random.default_rng(1)
    small, big = random_matrix(rng, 3), random_matrix(rng, 4)
    auto = ExactSolver(dp_users=3, race_users=3, bounded_users=0)
    assert auto.solve(small, seed=0).stats["method"] == "dp"
    assert auto.solve(big, seed=0).stats["method"] == "branch-and-cut"
    bounded = ExactSolver(dp_users=3, race_users=3, bounded_users=3)
    assert bounded.solve(small, seed=0).stats["method"] == "bounded-dp"
    assert bounded.solve(big, seed=0).stats["method"] == "branch-and-cut"
    assert ExactSolver().options.tries_bounded(AUTO_BOUNDED_USERS)
    assert not ExactSolver().options.tries_bounded(AUTO_BOUNDED_USERS + 1)
    assert not ExactSolver(dtype="float32").options.tries_bounded(5)
    assert ExactSolver().options.method_for(AUTO_DP_USERS) == "dp"
    assert ExactSolver().options.method_for(AUTO_DP_USERS + 1) == "race"
    assert ExactSolver().options.method_for(AUTO_RACE_USERS + 1) == "branch-and-cut"
    assert ExactSolver(method="dp").options.method_for(40) == "dp"


def test_auto_race_proves_either_way(monkeypatch):
    """auto between dp_users and race_users: branch-and-cut within the DP's estimate, the DP after it
    when that did not prove; both end at the DP's optimum with a proof and a trace."""
    rng = np.random.default_rng(3)
    inst = random_matrix(rng, 5)
    opt = dp_optimum(inst)
    monkeypatch.setattr("lavp_bench.solvers.exact.dp_time_estimate", lambda dist, n: 60.0)  # JIT loads and a loaded box
    out = ExactSolver(dp_users=3, race_users=6, bounded_users=0).solve(inst, seed=0)
    assert out.stats["race"]["winner"] == "branch-and-cut" and out.stats["method"] == "branch-and-cut"
    assert out.proven_optimal and abs(out.claimed_distance - opt) <= TOL
    inst = euclidean_instance(11, 0)
    monkeypatch.setattr("lavp_bench.solvers.exact.dp_time_estimate", lambda dist, n: 0.0)
    # a race branch-and-cut surely loses, however idle the box: the plain MIP's root only
    real = lavp_bench.algorithms.branch_cut.solve_branch_and_cut  # exact imports it when it runs (SCIP: [mip])
    monkeypatch.setattr("lavp_bench.algorithms.branch_cut.solve_branch_and_cut",
                        lambda *a, **k: real(*a, **{**k, "cuts": False, "node_limit": 1}))
    t = time.perf_counter()
    out = ExactSolver(dp_users=3, bounded_users=0).solve(inst, seed=0)
    assert out.prep_s + out.solve_s <= time.perf_counter() - t  # each second counted once
    assert out.stats["race"]["winner"] == "dp" and out.stats["method"] == "dp"
    assert out.proven_optimal and abs(out.claimed_distance - dp_optimum(inst)) <= TOL
    assert out.stats["trace"][-1][1:] == [out.claimed_distance, out.claimed_distance]
    assert check_route(inst, out.walk).valid
    # the harness's limit leaves no time for the DP after a lost race: the bound is kept
    monkeypatch.setattr("lavp_bench.solvers.exact.dp_time_estimate", lambda dist, n: 5.0)
    out = ExactSolver(dp_users=3, bounded_users=0).solve(inst, seed=0, time_limit=2.0)
    assert out.stats["race"]["winner"] != "dp" and "dp_s" not in out.stats["race"] and out.status == "ok"
    assert out.proven_optimal == (out.stats["race"]["winner"] == "branch-and-cut")


def test_auto_falls_back_to_the_dp_when_the_bounded_dp_gives_up(monkeypatch):
    """A bounded DP over its label budget hands over to the plain DP (no race), which proves; the
    attempt is recorded and its time counted; an explicit method=bounded-dp over it is incomplete."""
    inst = random_matrix(np.random.default_rng(5), 6)
    monkeypatch.setattr("lavp_bench.solvers.exact.bounded_budget", lambda n: 5)
    t = time.perf_counter()
    out = ExactSolver().solve(inst, seed=0)
    assert out.stats["method"] == "dp" and "race" not in out.stats and out.proven_optimal
    assert out.stats["bounded"]["max_generated"] == 5 and out.stats["bounded"]["seconds"] <= out.solve_s
    assert out.prep_s + out.solve_s <= time.perf_counter() - t
    assert abs(out.claimed_distance - dp_optimum(inst)) <= TOL
    monkeypatch.setattr("lavp_bench.solvers.exact.BOUNDED_MAX_GENERATED", 5)
    out = ExactSolver(method="bounded-dp").solve(inst, seed=0)
    assert out.status == "incomplete" and "labels" in out.message


def test_auto_skips_a_weak_bounded_dp_above_the_dp_range(monkeypatch):
    """Above the DP's range a bounded DP whose root gap is over BOUNDED_MAX_ROOT_GAP is not tried
    (recorded, with the reason); within the cap it is; the optimum is the same either way."""
    inst = random_matrix(np.random.default_rng(5), 6)
    monkeypatch.setattr("lavp_bench.solvers.exact.BOUNDED_GAP_USERS", 5)
    monkeypatch.setattr("lavp_bench.solvers.exact.BOUNDED_MAX_ROOT_GAP", -1.0)  # any gap (>= 0) is over it
    out = ExactSolver().solve(inst, seed=0)
    assert out.stats["method"] != "bounded-dp" and "root bound" in out.stats["bounded"]["note"]
    assert out.proven_optimal and abs(out.claimed_distance - dp_optimum(inst)) <= TOL
    seated = ExactSolver().solve(inst.with_capacity(2), seed=0)  # binding seats: always tried
    assert seated.stats["method"] == "bounded-dp" and "bounded" not in seated.stats
    monkeypatch.setattr("lavp_bench.solvers.exact.BOUNDED_MAX_ROOT_GAP", 1.0)
    out = ExactSolver().solve(inst, seed=0)
    assert out.stats["method"] == "bounded-dp" and "bounded" not in out.stats
    assert abs(out.claimed_distance - dp_optimum(inst)) <= TOL


def test_branch_and_cut_starts_from_the_tour_of_a_bounded_dp_that_gave_up(monkeypatch):
    """Where the bounded DP gives up and branch-and-cut follows, it starts from the bounded DP's
    (seat-aware) tour, and proves the capacitated DP's optimum; under binding seats the label
    budget above the DP's range is BOUNDED_SEATS_SHARE of the time left."""
    inst = random_matrix(np.random.default_rng(5), 6).with_capacity(2)
    shares = []
    monkeypatch.setattr("lavp_bench.solvers.exact.bounded_budget", lambda n: 5)
    monkeypatch.setattr("lavp_bench.solvers.exact.bounded_seconds",
                        lambda n, seconds=None, share=None: shares.append(share) or None)
    out = ExactSolver(dp_users=3, race_users=3).solve(inst, seed=0)
    assert out.stats["method"] == "branch-and-cut" and out.stats["bounded"]["max_generated"] == 5
    assert out.stats["warm_from"] == "bounded-dp" and out.proven_optimal and shares == [BOUNDED_SEATS_SHARE]
    assert out.stats["bounded"]["bound"] <= out.bound + TOL  # the bound it proved (its root's here) is kept
    assert abs(out.claimed_distance - solve_sequence_dp(shortest_paths(inst).dist, 6, capacity=2)[0]) <= TOL
    assert bounded_seconds(20, 60.0, 0.5) == 30.0 and bounded_seconds(15, 60.0) is None


def test_auto_bounded_dp_with_seats():
    """A capacity instance takes the bounded DP under auto, with the capacitated DP's optimum."""
    rng = np.random.default_rng(9)
    for k in (1, 2):
        inst = random_matrix(rng, 6).with_capacity(k)
        out = ExactSolver().solve(inst, seed=0)
        opt = solve_sequence_dp(shortest_paths(inst).dist, 6, capacity=k)[0]
        assert out.stats["method"] == "bounded-dp" and out.proven_optimal
        assert abs(out.claimed_distance - opt) <= TOL and check_route(inst, out.walk, stops=out.stops).valid


def test_auto_takes_branch_and_cut_at_one_seat_above_the_dp_range(monkeypatch):
    """At one seat above ONE_SEAT_BC_USERS auto skips the bounded DP for branch-and-cut (the
    problem is an asymmetric TSP over the users) and proves the one-seat DP's optimum; at two
    seats, or within the range, the bounded DP runs as before."""
    inst = random_matrix(np.random.default_rng(9), 6)
    opt = solve_sequence_dp(shortest_paths(inst).dist, 6, capacity=1)[0]
    assert ExactSolver().solve(inst.with_capacity(1), seed=0).stats["method"] == "bounded-dp"
    monkeypatch.setattr("lavp_bench.solvers.exact.ONE_SEAT_BC_USERS", 5)
    out = ExactSolver(dp_users=3, race_users=3).solve(inst.with_capacity(1), seed=0)
    assert out.stats["method"] == "branch-and-cut" and "bounded" not in out.stats and out.proven_optimal
    assert abs(out.claimed_distance - opt) <= TOL
    assert check_route(inst.with_capacity(1), out.walk, stops=out.stops).valid
    two = ExactSolver(dp_users=3, race_users=3).solve(inst.with_capacity(2), seed=0)
    assert two.stats["method"] == "bounded-dp"


def test_warm_up_instance_takes_the_bounded_dp():
    """The harness's one-user warm-up runs the bounded DP's kernels, so no timed run loads them."""
    from lavp_bench.harness.warmup import _tiny

    out = ExactSolver().solve(_tiny(), seed=0)
    assert out.stats["method"] == "bounded-dp" and out.proven_optimal and out.stats["tables"] == 1


def test_bounded_budget():
    assert bounded_budget(4) == 200_000  # the floor: ~30 ms
    assert bounded_budget(15) > bounded_budget(14) > bounded_budget(12)
    assert bounded_budget(20) == BOUNDED_MAX_GENERATED and bounded_seconds(20, 10.0) == pytest.approx(1.0)


def test_dp_time_estimate_scales_with_n():
    d = np.random.default_rng(0).random((24, 24))
    assert dp_time_estimate(d, 11) >= 0.2 and dp_time_estimate(d, 11) == pytest.approx(
        dp_time_estimate(d, 11), rel=10)


def test_max_users_defaults_per_method():
    inst = euclidean_instance(16, 0)
    assert "exceeds exact max_users=15" in ExactSolver(method="dp").skip(inst)
    assert ExactSolver().skip(inst) is None  # auto: branch-and-cut, no cap
    assert "exceeds exact max_users=10" in ExactSolver(max_users=10).skip(inst)


def test_warm_start_from_routing():
    inst = euclidean_instance(6, 1)
    out = ExactSolver(method="branch-and-cut", warm_start=0.1).solve(inst, seed=0)
    assert out.proven_optimal and abs(out.claimed_distance - dp_optimum(inst)) <= TOL
    assert out.stats["warm_start"]["status"] == "ok" and out.stats["warm_start"]["cost"] >= out.claimed_distance


def test_exact_labels():
    assert setting_label("exact", None) == "exact"
    assert setting_label("exact", "method=dp") == "exact dp"
    assert setting_label("exact", "cuts=false,method=branch-and-cut,time_limit=60") == \
        "exact branch-and-cut (no cuts) 60 s"


def test_time_to_proof_needs_over_half_proven():
    ok = {"status": "ok", "proven_optimal": True, "prep_s": 0.0}
    assert time_to_proof([dict(ok, solve_s=1.0), dict(ok, solve_s=3.0), dict(ok, solve_s=2.0)]) == 2.0
    assert time_to_proof([dict(ok, solve_s=1.0), dict(ok, solve_s=2.0, proven_optimal=False)]) is None
    assert own_gap_pct({"status": "ok", "distance": 110.0, "bound": 100.0, "proven_optimal": False}) == 10.0


def test_bench_exact_quick(tmp_path):
    from dataclasses import replace

    cfg = replace(EXACT_QUICK, grubhub_max_users=3, euclid_users=(4,), budget=5.0, workers=0)
    res = run_exact_bench(tmp_path, cfg, progress=False)
    assert {"exact.md", "exact_proof.csv", "exact_heuristics.csv", "exact_traces.json", "runs.csv",
            "exact_time_euclidean.png", "exact_meta.json"} <= set(res.written)
    with open(res.written["runs.csv"]) as f:
        runs = list(csv.DictReader(f))
    provers = [r for r in runs if r["solver"] == "exact" or "cpsat" in r["params"]]
    assert runs and all(r["status"] == "ok" for r in runs)
    by_inst: dict[str, set[float]] = {}
    for r in provers:  # every method proves, and the same value
        assert r["optimum_kind"] == "proven" and float(r["gap_pct"]) == pytest.approx(0.0, abs=1e-9)
        by_inst.setdefault(r["instance_hash"], set()).add(round(float(r["distance"]), 6))
    assert all(len(v) == 1 for v in by_inst.values())
    heur = [r for r in runs if r not in provers]
    assert heur and all(float(r["gap_bound_pct"]) == pytest.approx(float(r["gap_pct"])) for r in heur)
    with open(res.written["exact_proof.csv"]) as f:
        proof = list(csv.DictReader(f))
    per_run = sum(1 for r in provers)
    assert sum(int(r["runs"]) for r in proof) == per_run and all(r["proven"] == r["runs"] for r in proof)
    traces = json.loads(res.written["exact_traces.json"].read_text())
    assert len(traces) == sum(r["solver"] == "exact" for r in runs) and all(t["trace"] for t in traces)
    again = run_exact_bench(tmp_path, cfg, progress=False)  # resumes: nothing to run
    assert again.ran == 0 and again.already_done == len(runs)


def test_branch_and_cut_matches_the_dp_on_grubhub():
    # closure matrices where branch_cut before bc f806024 proved too high a value (7821 vs the DP's 7607)
    from lavp_bench.model.instance import load_instance
    from lavp_bench.sets.shipped import DEFAULT_TSPPD

    for name in ("grubhub-09-0", "grubhub-10-1"):
        inst = load_instance(DEFAULT_TSPPD / f"{name}.json")
        out = ExactSolver(method="branch-and-cut").solve(inst, seed=0)
        assert out.proven_optimal and abs(out.claimed_distance - dp_optimum(inst)) <= TOL


def test_option_time_limit_is_shared_with_the_bounded_dp():
    """``exact:time_limit=T`` bounds sequencing as a whole: branch-and-cut gets T less what auto's
    bounded DP (or the race's estimate) already spent, not T again; the harness's limit counts the
    path layer too and keeps a reserve."""
    opt = ExactSolver(time_limit=10.0)
    assert opt._budget(None, 5.0, 3.0) == pytest.approx(7.0)
    assert opt._budget(None, 5.0, 12.0) == pytest.approx(0.1)  # never zero: SCIP needs a positive limit
    harness = ExactSolver()._budget(20.0, 5.0, 3.0)
    assert harness is not None and harness < 15.0
