"""The root LP's reduced costs as a second bound set of the bounded DP: the Lagrangian inequality
they stand for holds on every order (with and without seats), the bounded DP keeps the DP's
optimum with them and never generates more labels, bad input is refused, and ``auto`` uses them
above the DP's range only without binding seats."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lavp_bench.algorithms.bounded_dp import (
    LabelBudgetExceeded,
    ReducedCosts,
    _next_fraction,
    capacity_ok,
    solve_sequence_bounded,
)
from lavp_bench.algorithms.branch_cut import root_reduced_costs
from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.algorithms.sequencing import is_valid_sequence, sequence_cost, solve_sequence_dp
from lavp_bench.model.instance import parse_instance
from lavp_bench.sets.euclidean import draw_euclidean
from lavp_bench.solvers.exact import ExactSolver

pytest.importorskip("highspy")
pytest.importorskip("pyscipopt")


def _matrix(kind: str, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = 2 * n + 2
    if kind == "euclid":
        return draw_euclidean(n, seed, size=100)
    d = rng.integers(0, 20, (s, s)).astype(float)  # asymmetric, zero arcs, no triangle inequality
    if kind == "classic":  # arcs into and out of CP cost 0 (the Grubhub files)
        d[:, -1] = 0.0
        d[-1, :] = 0.0
    if kind == "holes":
        d[rng.random((s, s)) < 0.15] = np.inf
    return d


def _orders(n: int):
    for perm in itertools.permutations(range(1, 2 * n + 1)):
        seq = [0, *perm, 2 * n + 1]
        if is_valid_sequence(seq, n):
            yield seq


@pytest.mark.parametrize("kind,n,seed,capacity", [
    (kind, n, seed, cap) for kind in ("euclid", "asym", "classic", "holes") for n, seed in ((3, 0), (4, 1))
    for cap in (None, 2)])
def test_every_order_costs_at_least_the_bound_plus_its_reduced_costs(kind, n, seed, capacity):
    """``cost(seq) >= bound + sum of reduced costs over seq's arcs`` for every order within the
    seats (the LP's cuts are valid for each), the reduced costs are >= 0, and the bound is at most
    the optimum."""
    d = _matrix(kind, n, seed)
    try:
        opt, _ = solve_sequence_dp(d, n, capacity=capacity)
    except ValueError:
        pytest.skip("no finite sequence on this draw")
    red, tour, info = root_reduced_costs(d, n, time_limit=30.0, capacity=capacity)
    r = red.reduced
    assert (r[np.isfinite(r)] >= 0).all() and red.bound <= opt + 1e-9 and info["converged"]
    assert is_valid_sequence(tour, n) and capacity_ok(tour, n, capacity)
    for seq in _orders(n):
        cost = sequence_cost(d, seq)
        if np.isfinite(cost) and capacity_ok(seq, n, capacity):
            assert cost >= red.bound + r[seq[:-1], seq[1:]].sum() - 1e-9, seq


@pytest.mark.parametrize("kind,n,seed", [(k, n, s) for k in ("euclid", "asym", "classic", "holes")
                                         for n in (5, 7) for s in (0, 1)])
def test_bounded_dp_with_reduced_costs_keeps_the_optimum_and_prunes_more(kind, n, seed):
    """With the reduced costs the bounded DP returns the DP's optimum (with and without seats,
    from its own tour and from a bound equal to the optimum), generates no more labels than
    without them from the same bound (from its own tour it first runs below it, and its tour
    comes from a longer search) and its root bound is at least as high."""
    d = _matrix(kind, n, seed)
    for capacity in (None, 2):
        try:
            opt, _ = solve_sequence_dp(d, n, capacity=capacity)
        except ValueError:
            continue
        red, _, _ = root_reduced_costs(d, n, time_limit=30.0, capacity=capacity)
        for ub in (None, opt):
            plain = solve_sequence_bounded(d, n, capacity=capacity, upper_bound=ub, table_users=3)
            cost, seq, stats = solve_sequence_bounded(d, n, capacity=capacity, upper_bound=ub, table_users=3,
                                                      reduced=red)
            assert cost == pytest.approx(opt, rel=1e-12, abs=1e-9) and sequence_cost(d, seq) == cost
            assert is_valid_sequence(seq, n) and capacity_ok(seq, n, capacity)
            assert ub is None or stats["generated"] <= plain[2]["generated"]
            assert plain[2]["root_bound"] - 1e-9 <= stats["root_bound"] <= opt + 1e-9
            assert stats["reduced_bound"] == red.bound and stats["root_bound_reduced"] >= red.bound - 1e-9
            # the reduced costs' set has no tables; the matrix's gets more of them (not under binding seats)
            more = stats["tables"] > plain[2]["tables"]
            assert more if capacity is None else stats["tables"] == plain[2]["tables"]


def test_reduced_costs_cut_the_labels():
    """On a Euclidean draw of 12 users with small tables the reduced costs cut the labels more than
    tenfold (786,202 to 9,907 when written; 141,149 with the bound set of 0.5 d + 0.5 rc before)."""
    d = draw_euclidean(12, 2, size=100)
    red, _, _ = root_reduced_costs(d, 12, time_limit=30.0)
    plain = solve_sequence_bounded(d, 12, table_users=4)[2]["generated"]
    with_lp = solve_sequence_bounded(d, 12, table_users=4, reduced=red)[2]["generated"]
    assert with_lp < 0.1 * plain, (with_lp, plain)


@pytest.mark.parametrize("capacity", [None, 2])
def test_the_order_of_the_bound_sets_changes_no_label(capacity):
    """The kernel reads the sets' tables in an order (the higher root bound first) that only saves
    reads: either order keeps the same labels, generates as many and finds the same optimum."""
    from lavp_bench.algorithms import bounded_dp as bd

    n = 9
    d = draw_euclidean(n, 3, size=100)
    red, _, _ = root_reduced_costs(d, n, time_limit=30.0, capacity=capacity)
    ub, _ = bd.heuristic_tour(d, n, capacity=capacity)
    costs = np.stack([d, np.asarray(red.reduced, np.float64)])
    base = np.array([0.0, red.bound])
    bsets = tuple(bd._bound_set(c, n, 4, None, capacity) for c in costs)  # both with tables: two orders to read
    cap = n if capacity is None else capacity
    runs = [bd._kernel(n, cap, ub, costs, base, bsets, np.array(order, np.int64), np.inf, np.inf)
            for order in ((0, 1), (1, 0))]
    (done0, best0, _, kept0, gen0, *_), (done1, best1, _, kept1, gen1, *_) = runs
    assert done0 and done1 and best0 == best1 and (kept0, gen0) == (kept1, gen1) and gen0 > 0


def test_bad_reduced_costs_are_refused():
    d = _matrix("euclid", 3, 0)
    for bad in (ReducedCosts(0.0, np.zeros((4, 4))), ReducedCosts(0.0, -np.ones(d.shape)),
                ReducedCosts(float("nan"), np.zeros(d.shape)), ReducedCosts(0.0, np.full(d.shape, np.nan))):
        with pytest.raises(ValueError, match="reduced costs"):
            solve_sequence_bounded(d, 3, reduced=bad)


def _instance(n: int, seed: int):
    costs = np.random.default_rng(seed).integers(1, 30, (2 * n + 2, 2 * n + 2)).astype(float)
    return parse_instance({"format": "lavp-instance/1", "name": f"rc-{n}-{seed}", "costs": costs.tolist(),
                           "start": 0, "car_park": 2 * n + 1,
                           "users": [{"pickup": u, "dropoff": n + u} for u in range(1, n + 1)]})


def test_auto_gives_the_bounded_dp_reduced_costs_above_reduced_users(monkeypatch):
    """Above ``reduced_users`` auto solves the root LP first and hands its reduced costs to the
    bounded DP (recorded as ``root_lp``), with the DP's optimum; under binding seats it does not
    (the LP has no seat cuts: its bound is far below a seated optimum), nor at or below
    ``reduced_users`` (default: the DP's range)."""
    inst = _instance(6, 3)
    opt = solve_sequence_dp(shortest_paths(inst).dist, 6)[0]
    out = ExactSolver(reduced_users=5).solve(inst, seed=0)
    assert out.stats["method"] == "bounded-dp" and out.proven_optimal and "bounded" not in out.stats
    assert out.stats["root_lp"]["converged"] and out.stats["reduced_bound"] <= opt + 1e-9
    assert abs(out.claimed_distance - opt) <= 1e-6
    seated = ExactSolver(reduced_users=5).solve(inst.with_capacity(2), seed=0)
    assert seated.stats["method"] == "bounded-dp" and "root_lp" not in seated.stats
    assert "root_lp" not in ExactSolver().solve(inst, seed=0).stats


def test_auto_above_the_dp_range_tries_quick_then_reduced(monkeypatch):
    """Above the DP's range auto first tries the plain bounded DP within QUICK_BOUNDED_LABELS, then
    the LP's reduced costs (its attempt recorded under ``bounded``), then branch-and-cut."""
    monkeypatch.setattr("lavp_bench.solvers.exact.DEFAULT_MAX_USERS", 5)
    monkeypatch.setattr("lavp_bench.solvers.exact.QUICK_BOUNDED_LABELS", 1)
    inst = _instance(6, 3)
    opt = solve_sequence_dp(shortest_paths(inst).dist, 6)[0]
    out = ExactSolver(reduced_users=5, dp_users=3, race_users=3).solve(inst, seed=0)
    assert out.stats["method"] == "bounded-dp" and "root_lp" in out.stats and out.proven_optimal
    assert out.stats["bounded"]["max_generated"] == 1 and "labels" in out.stats["bounded"]["note"]
    monkeypatch.setattr("lavp_bench.solvers.exact.bounded_budget", lambda n: 1)
    out = ExactSolver(reduced_users=5, dp_users=3, race_users=3).solve(inst, seed=0)
    assert out.stats["method"] == "branch-and-cut" and out.proven_optimal
    assert "root_lp" in out.stats["bounded"] and out.stats["bounded"]["quick"]["max_generated"] == 1
    assert abs(out.claimed_distance - opt) <= 1e-6


def test_warm_up_loads_the_reduced_cost_kernels():
    """The harness's one-user warm-up of exact runs the root LP and the two-set kernel."""
    from lavp_bench.harness.warmup import _tiny
    from lavp_bench.model.solver import parse_spec

    out = parse_spec(f"exact:{ExactSolver.warmup[-1]}").build().solve(_tiny(), seed=0)
    assert out.proven_optimal and "root_lp" in out.stats and "root_bound_reduced" in out.stats


def test_rounds_below_the_tour_certify_bounds_the_dp_confirms():
    """With reduced costs the bounded DP first runs below its tour: each threshold it records lies
    below the DP's optimum (no sequence costs less), and when its budget stops a later round, the
    bound it reports is the last completed threshold, not the optimum."""
    n = 12
    d = _matrix("euclid", n, 4)
    opt, _ = solve_sequence_dp(d, n)
    red, _, _ = root_reduced_costs(d, n, time_limit=30.0)
    cost, _, stats = solve_sequence_bounded(d, n, reduced=red, table_users=4)
    assert cost == pytest.approx(opt, rel=1e-12)
    rounds = stats["thresholds"]
    assert rounds and all(stats["root_bound"] < t < opt for t, _, _ in rounds) and stats["bound"] == rounds[-1][0]
    below = sum(g for _, g, _ in rounds)  # the rounds below the tour, then the tour's cannot start
    with pytest.raises(LabelBudgetExceeded) as e:
        solve_sequence_bounded(d, n, reduced=red, table_users=4, max_generated=below + 1)
    assert e.value.bound == pytest.approx(rounds[-1][0]) and e.value.root_bound < e.value.bound < opt


def test_next_threshold_jumps_to_the_tour_when_it_fits():
    """The rounds' schedule: the tour's round where its predicted labels fit what is left, else a
    tenth more after one round, then growth measured from the last two (never past the tour)."""
    assert _next_fraction([(0.3, 1000, 0.01)], float("inf"), float("inf")) == 1.0
    assert _next_fraction([(0.3, 1000, 0.01)], 10_000, float("inf")) == pytest.approx(0.4)
    two = [(0.3, 1000, 0.01), (0.4, 3000, 0.03)]  # 3x per tenth: a = 10 ln 3
    a = 10 * np.log(3)
    # 1e5 labels a second: in 1 s the tour's 2.2 M do not fit, 8x the last round's 3000 do
    assert _next_fraction(two, 1e12, 1.0) == pytest.approx(0.4 + np.log(8) / a)
    assert _next_fraction(two, 1e12, 0.05) == pytest.approx(0.4 + np.log(1.5) / a)  # little time: 1.5x
    assert _next_fraction(two, 1e12, 1e6) == 1.0  # time enough for the tour's round (2.2 M labels in 22 s)
