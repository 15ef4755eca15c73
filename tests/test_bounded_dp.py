"""The bounded DP against the plain DP: the same optimum on random matrices (Euclidean, asymmetric
with zero and ``inf`` arcs, raw matrices that break the triangle inequality), with and without
seats, for every way of getting its upper bound; its bounds never above an optimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lavp_bench.algorithms.bounded_dp import (
    BoundsTooWeak,
    LabelBudgetExceeded,
    _arc_bounds,
    _down32,
    _group_by_state,
    _root_bound,
    _tables,
    capacity_ok,
    closure,
    default_table_users,
    heuristic_tour,
    seat_states,
    solve_sequence_bounded,
    table_row,
)
from lavp_bench.algorithms.sequencing import is_valid_sequence, sequence_cost, solve_sequence_dp


def _matrix(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    s = 2 * n + 2
    if kind == "euclid":
        p = rng.random((s, 2)) * 100
        return np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
    d = rng.integers(0, 20, (s, s)).astype(float)  # asymmetric, zero arcs, no triangle inequality
    if kind == "classic":  # as the Grubhub files: arcs into and out of CP cost 0
        d[:, -1] = 0.0
        d[-1, :] = 0.0
    if kind == "holes":
        d[rng.random((s, s)) < 0.1] = np.inf
    return d


CASES = [(kind, n, seed) for kind in ("euclid", "asym", "classic", "holes") for n in (1, 2, 4, 6, 8) for seed in (0, 1)]


def _assert_same_optimum_as_the_dp(d: np.ndarray, n: int, capacity: int | None, settings) -> None:
    """The bounded DP with each ``(upper_bound, table_users)`` of ``settings(optimum)`` returns a
    valid sequence within the seats at the DP's optimum, its root bound at most that; where the DP
    finds no finite sequence, the bounded DP raises ValueError too."""
    try:
        opt, _ = solve_sequence_dp(d, n, capacity=capacity)
    except ValueError:
        with pytest.raises(ValueError):
            solve_sequence_bounded(d, n, capacity=capacity)
        return
    for ub, tu in settings(opt):
        cost, seq, stats = solve_sequence_bounded(d, n, upper_bound=ub, capacity=capacity, table_users=tu)
        assert cost == pytest.approx(opt, rel=1e-12, abs=1e-9), (capacity, ub, tu)
        assert is_valid_sequence(seq, n) and capacity_ok(seq, n, capacity)
        assert sequence_cost(d, seq) == cost and stats["root_bound"] <= opt + 1e-9


@pytest.mark.parametrize("kind,n,seed", CASES)
def test_same_optimum_as_the_dp(kind: str, n: int, seed: int) -> None:
    rng = np.random.default_rng(1000 * n + seed + "euclid asym classic holes".split().index(kind))
    d = _matrix(kind, n, rng)
    for capacity in (None, 1, 2):
        _assert_same_optimum_as_the_dp(d, n, capacity,
                                       lambda opt: itertools.product((None, opt, 1.2 * opt + 1), (0, 3, 10)))


def test_bounds_are_admissible_on_a_raw_matrix() -> None:
    """The bound at IS stays at or below the exact optimum, also where the raw matrix breaks the
    triangle inequality and CP's arcs cost 0, and the optimum survives an upper bound equal to it
    (a label of an optimal sequence pruned by an inadmissible bound would lose it)."""
    rng = np.random.default_rng(7)
    for i in range(40):
        n = 5 + i % 3
        d = _matrix(("classic", "euclid", "asym")[i % 3], n, rng)
        opt, _ = solve_sequence_dp(d, n)
        a_in, _, in_cp, _ = _arc_bounds(d, n)
        assert in_cp + a_in[:, 0].sum() <= opt + 1e-9
        for tu in (2, 3, 4):
            tables, tpos, _, tadd, rank, tcol = _tables(d, n, tu)
            assert tables.shape[0] >= 2 and (tpos >= 0).sum(axis=1).tolist() == [tu] * tables.shape[0]
            # a column per spot of a user left out, one per table user (its pick-up and drop-off share
            # it: a route stands on at most one of them), none at IS and CP
            assert tables.shape[2] == 2 * n - tu and (tcol[:, [0, 2 * n + 1]] == -1).all()
            for t in range(tables.shape[0]):
                inside = tpos[t] >= 0
                assert (tcol[t, 1:n + 1][inside] == tcol[t, n + 1:2 * n + 1][inside]).all()
                assert sorted(np.unique(tcol[t, 1:2 * n + 1])) == list(range(2 * n - tu))
            assert _root_bound(d, n, a_in, in_cp, tables, tpos, tadd, rank, tcol) <= opt + 1e-9
            assert solve_sequence_bounded(d, n, upper_bound=opt, table_users=tu)[0] == pytest.approx(opt)


def test_closure_only_passes_through_pickups_and_dropoffs() -> None:
    n = 1
    d = np.array([[0, 5, 9, 0], [5, 0, 5, 0], [9, 5, 0, 0], [0, 0, 0, 0]], dtype=float)
    c = closure(d, n)
    assert c[0, 2] == 9  # not via CP (0 + 0)
    assert c[0, 1] == 5 and c[1, 2] == 5


def test_a_bound_below_the_optimum_is_an_error() -> None:
    d = _matrix("euclid", 5, np.random.default_rng(3))
    opt, _ = solve_sequence_dp(d, 5)
    with pytest.raises(ValueError, match="below the optimum"):
        solve_sequence_bounded(d, 5, upper_bound=0.9 * opt)


def test_time_limit() -> None:
    """Past its time limit (the clock is read every 2^20 labels) the bounded DP gives up with its
    tour; without one the same search finishes with the DP's optimum."""
    n = 12
    d = _matrix("asym", n, np.random.default_rng(6))
    with pytest.raises(LabelBudgetExceeded, match="ran past its 0 s") as e:
        solve_sequence_bounded(d, n, table_users=0, time_limit=0.0)
    assert is_valid_sequence(e.value.tour, n)
    cost, _, stats = solve_sequence_bounded(d, n, table_users=0)
    assert stats["generated"] > 1 << 20 and cost == pytest.approx(solve_sequence_dp(d, n)[0])


def test_label_budget() -> None:
    d = _matrix("asym", 7, np.random.default_rng(4))
    with pytest.raises(LabelBudgetExceeded) as e:
        solve_sequence_bounded(d, 7, table_users=0, max_generated=10)
    # the caller may start from its heuristic tour, which it costed as its upper bound
    assert is_valid_sequence(e.value.tour, 7) and sequence_cost(d, e.value.tour) == pytest.approx(e.value.upper_bound)
    assert e.value.root_bound <= e.value.upper_bound


def test_max_root_gap_gives_up_before_the_search_only_on_its_own_tour() -> None:
    """A root gap over ``max_root_gap`` raises BoundsTooWeak (a LabelBudgetExceeded) before any
    label; a gap within it, or a given upper bound, searches and finds the DP's optimum."""
    d = _matrix("euclid", 6, np.random.default_rng(6))
    opt, _ = solve_sequence_dp(d, 6)
    with pytest.raises(BoundsTooWeak, match="root bound"):
        solve_sequence_bounded(d, 6, max_root_gap=0.0, table_users=2)
    with pytest.raises(LabelBudgetExceeded):
        solve_sequence_bounded(d, 6, max_root_gap=0.0, table_users=2)
    for kwargs in ({"max_root_gap": 1.0}, {"max_root_gap": 0.0, "upper_bound": opt * 1.5}):
        cost, _, stats = solve_sequence_bounded(d, 6, table_users=2, **kwargs)
        assert abs(cost - opt) <= 1e-9 * opt and stats["generated"] > 0


def test_heuristic_tour_respects_capacity_and_is_reproducible() -> None:
    d = _matrix("euclid", 7, np.random.default_rng(5))
    cost, seq = heuristic_tour(d, 7, capacity=1, seed=3)
    assert is_valid_sequence(seq, 7) and capacity_ok(seq, 7, 1) and cost == sequence_cost(d, seq)
    assert heuristic_tour(d, 7, seed=3) == heuristic_tour(d, 7, seed=3)


def test_no_finite_sequence() -> None:
    d = _matrix("euclid", 3, np.random.default_rng(6))
    d[:, 4] = np.inf  # D_1 cannot be entered
    with pytest.raises(ValueError, match="finite"):
        solve_sequence_bounded(d, 3)


# --- seats: the capacitated bounded DP against the capacitated DP, and every bound admissible ---

def _clustered(n: int, rng: np.random.Generator) -> np.ndarray:
    """Pick-ups by IS, drop-offs by CP: the unlimited optimum carries everyone at once, so every
    capacity below N binds hard (the tight case)."""
    p = np.vstack([[0, 0], rng.random((n, 2)) * 10, 100 + rng.random((n, 2)) * 10, [110, 110]])
    return np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))


SEAT_CASES = [(kind, n, seed) for kind in ("euclid", "asym", "classic", "holes", "clustered")
              for n, seed in ((5, 0), (7, 1), (9, 2))]


@pytest.mark.parametrize("kind,n,seed", SEAT_CASES)
def test_same_optimum_as_the_dp_under_seats(kind: str, n: int, seed: int) -> None:
    rng = np.random.default_rng(77 + 100 * n + seed)
    d = _clustered(n, rng) if kind == "clustered" else _matrix(kind, n, rng)
    for capacity in (1, 2, 3, 4, n - 1):
        _assert_same_optimum_as_the_dp(d, n, capacity,
                                       lambda opt: ((None, None), (None, 3), (opt, 4), (1.1 * opt + 1, 0)))


def _completions(d: np.ndarray, n: int, capacity: int) -> dict[tuple[tuple[int, ...], int], float]:
    """Every label reachable from IS within ``capacity`` seats, ``(statuses, spot)``, with its exact
    cheapest completion to CP on ``d`` (memoised search; an independent reference)."""
    cp = 2 * n + 1
    memo: dict[tuple[tuple[int, ...], int], float] = {}

    def rest(s: tuple[int, ...], j: int) -> float:
        if (s, j) not in memo:
            on = s.count(1)
            best = float(d[j, cp]) if all(v == 2 for v in s) else np.inf
            for m, v in enumerate(s):
                if v == 2 or (v == 0 and on >= capacity):
                    continue
                t = 1 + m if v == 0 else 1 + n + m
                best = min(best, float(d[j, t]) + rest(s[:m] + (v + 1,) + s[m + 1:], t))
            memo[(s, j)] = best
        return memo[(s, j)]

    for m in range(n):
        rest(tuple(1 if u == m else 0 for u in range(n)), 1 + m)
    return memo


@pytest.mark.parametrize("kind", ["euclid", "asym", "classic", "holes", "clustered"])
@pytest.mark.parametrize("capacity", [1, 2, 3])
def test_seat_bounds_are_admissible_at_every_reachable_label(kind: str, capacity: int) -> None:
    """The arc bounds and each capacitated completion table (plus its left-out users' detours) at
    every label a route within the seats reaches, against that label's exact completion: a bound
    above it would prune an optimal sequence. The one-seat arcs and whole-user detours are only
    admissible at one seat: a route with more seats breaks them, so they stay there."""
    rng = np.random.default_rng(["euclid", "asym", "classic", "holes", "clustered"].index(kind) + 10 * capacity)
    tight = 0
    for _ in range(6):
        n = 5
        d = _clustered(n, rng) if kind == "clustered" else _matrix(kind, n, rng)
        try:
            a_in, b_out, in_cp, out_min = _arc_bounds(d, n, capacity)
        except ValueError:  # no finite sequence within the seats: the DP says so too
            with pytest.raises(ValueError):
                solve_sequence_dp(d, n, capacity=capacity)
            continue
        order = list(rng.permutation(n))
        for tu in (2, 3, 4):
            tables, tpos, tpw, tadd, rank, tcol = _tables(d, n, tu, order, capacity)
            assert tables.shape[0] >= 2
            for (s, j), exact in _completions(d, n, capacity).items():
                st = np.array(s)
                arc = max(in_cp + a_in[np.arange(n), st].sum(), b_out[np.arange(n), st].sum() + out_min[j])
                assert arc <= exact + 1e-9, (s, j)
                for t in range(tables.shape[0]):
                    kept = tpos[t] >= 0
                    idx = table_row(int((st[kept] * tpw[t, tpos[t, kept]]).sum()), rank)
                    v = tables[t, idx, tcol[t, j]] + tadd[t, ~kept, st[~kept]].sum()
                    assert v <= exact + 1e-9, (s, j, t, v, exact)
                    tight += bool(np.isfinite(exact) and v >= exact * (1 - 2.0 ** -22) - 1e-9)  # float32 tables
    assert tight > 0  # some bound is exact somewhere: the test can tell a bound that is too high


def test_one_seat_bounds_are_tighter_and_not_valid_with_more_seats() -> None:
    """The one-seat arc bounds are at least the general ones (the same arcs, fewer of them), and
    strictly above on the tight case, where carrying two at once would beat them."""
    d = _clustered(4, np.random.default_rng(3))
    gen, one = _arc_bounds(d, 4), _arc_bounds(d, 4, 1)
    assert (one[0] >= gen[0] - 1e-12).all() and (one[1] >= gen[1] - 1e-12).all()
    assert one[2] + one[0][:, 0].sum() > gen[2] + gen[0][:, 0].sum() + 1
    assert one[2] + one[0][:, 0].sum() > solve_sequence_dp(d, 4, capacity=2)[0]  # inadmissible at two seats


def test_capacitated_tables_bind() -> None:
    """Within the seats the tables are at least the unlimited ones, and above them where the seats
    bind (the clustered case: the unlimited completion carries everyone). The first table leaves out
    the same user either way."""
    d = _clustered(5, np.random.default_rng(4))
    free, fpos, _, _, _, _ = _tables(d, 5, 4, None, None)
    for k in (1, 2):
        tab, tpos, _, _, rank, _ = _tables(d, 5, 4, None, k)
        assert (tpos[0] == fpos[0]).all()
        within = free[0][rank >= 0]  # the compact rows: the states within the seats, in order
        assert tab.shape[1] == len(within) == seat_states(4, k) < 3 ** 4
        both = np.isfinite(tab[0])
        assert (tab[0][both] >= within[both] - 1e-9).all()
        assert tab[0, 0, 0] > free[0, 0, 0] + 1


def test_heuristic_tour_uses_the_seats() -> None:
    """The start tour is the seat-aware search's, not one user at a time: at two seats on the tight
    case it carries two at once and is within 2 % of the capacitated optimum."""
    d = _clustered(6, np.random.default_rng(5))
    opt, _ = solve_sequence_dp(d, 6, capacity=2)
    cost, seq = heuristic_tour(d, 6, capacity=2, seed=1)
    assert capacity_ok(seq, 6, 2) and not capacity_ok(seq, 6, 1) and cost == sequence_cost(d, seq)
    assert cost <= 1.02 * opt
    assert heuristic_tour(d, 6, capacity=2, seed=1) == (cost, seq)


def test_tables_under_seats_above_15_users_spread_over_both_orders() -> None:
    """Above N=15 under binding seats the tables leave out users spread over the tour's order and
    over the index order: distinct sets, each table with its ``table_users`` users."""
    n = 16
    d = _matrix("euclid", n, np.random.default_rng(8))
    order = list(np.random.default_rng(9).permutation(n))
    _, tpos, _, _, _, _ = _tables(d, n, 3, order, 2)
    _, free, _, _, _, _ = _tables(d, n, 3, order, None)
    kept = [tuple(np.flatnonzero(row >= 0)) for row in tpos]
    assert len(kept) == 10 == len(set(kept)) and all(len(k) == 3 for k in kept)
    assert free.shape[0] == 3


def test_seat_rank_numbers_the_states_within_the_seats():
    """The compact tables' rank: the states with at most K on board numbered 0.. in order, -1 for
    the others, as many as :func:`seat_states` counts; none where the seats do not bind."""
    from lavp_bench.algorithms.bounded_dp import _seat_rank

    for r in range(1, 7):
        states = np.array(list(itertools.product(range(3), repeat=r)))[:, ::-1]  # digit i = user i
        ones = (states == 1).sum(1)
        for cap in range(1, r):
            rank = _seat_rank(r, cap)
            assert (rank[ones > cap] == -1).all() and (rank[ones <= cap] == np.arange(seat_states(r, cap))).all()
        assert _seat_rank(r, r).shape == (0,) and seat_states(r, r) == 3 ** r
    with pytest.raises(ValueError, match="on board"):
        table_row(4, _seat_rank(2, 1))  # state 4 = both users on board


def test_tables_round_down_to_float32():
    """The tables are stored as the largest float32 at most each float64 value (admissible), and
    no larger float32 is: integral costs stay exact, inf stays inf."""
    x = np.array([[0.1, 1 / 3, 7.0, 16777217.0], [np.inf, 1e-40, -0.1, 123456.789]])
    out = np.array([[_down32(v) for v in r] for r in x], np.float32)
    assert (out.astype(np.float64) <= x).all() and out[0, 2] == 7.0 and out[1, 0] == np.inf
    up = np.nextafter(out[np.isfinite(x)], np.float32(np.inf)).astype(np.float64)
    assert (up > x[np.isfinite(x)]).all()


def test_default_table_users_grow_with_n_and_seats():
    assert [default_table_users(n) for n in (5, 15, 16, 21, 22, 30)] == [10, 10, 11, 11, 12, 12]
    # under binding seats, as many users as fit in 3^12 states within the seats (compact tables)
    assert default_table_users(16, 2) == default_table_users(22, 2) == 14 and default_table_users(20, 3) == 13
    assert default_table_users(20, 4) == 12 and seat_states(14, 2) <= 3 ** 12 < seat_states(15, 2)
    assert default_table_users(20, 1) == 14 == default_table_users(25, 2, reduced=True) - 1  # at most 2 more
    assert [default_table_users(12, k) for k in (1, 2, 3)] == [12, 11, 10]  # the DP's range too
    assert default_table_users(20, 20) == 11  # seats that cannot bind change nothing
    # with the root LP's reduced costs: 12 above the DP's range, 13 from REDUCED_WIDE_TABLE_USERS
    assert [default_table_users(n, reduced=True) for n in (15, 16, 23, 24, 25)] == [10, 12, 12, 13, 13]


def test_group_by_state_puts_equal_states_together_in_order():
    """A layer's order: a permutation, each state's labels contiguous and in their own order, the
    states in the order first met (the kernel expands a layer one state at a time)."""
    rng = np.random.default_rng(3)
    for k in (0, 1, 7, 200, 5000):
        keys = rng.integers(0, max(1, k // 3), size=k).astype(np.int64) * 3 ** 9
        perm = _group_by_state(keys, k)
        assert sorted(perm.tolist()) == list(range(k))
        runs = [list(g) for _, g in itertools.groupby(perm.tolist(), key=lambda q: keys[q])]
        assert len(runs) == len(set(keys.tolist()))  # one run per state
        assert all(run == sorted(run) for run in runs)
        assert [keys[run[0]] for run in runs] == list(dict.fromkeys(keys.tolist()))


@pytest.mark.parametrize("n,capacity", [(4, None), (5, None), (5, 2), (6, 1), (6, 3)])
def test_without_pruning_every_reachable_label_is_kept_once(n: int, capacity: int | None) -> None:
    """With no upper bound nothing is pruned, so the labels are exactly the reachable ``(statuses,
    last user)`` pairs within the seats, each once (grouped expansion neither loses nor repeats
    one), and the optimum is the DP's."""
    d = _matrix("euclid", n, np.random.default_rng(n))
    cap = n if capacity is None else capacity
    expected = 0
    for st in itertools.product(range(3), repeat=n):
        if sum(st) == 0 or st.count(1) > cap:
            continue
        # the last event was user m's: the state before it must be within the seats too
        expected += sum(1 for m in range(n) if st[m] == 1 or (st[m] == 2 and st.count(1) + 1 <= cap))
    cost, _, stats = solve_sequence_bounded(d, n, upper_bound=np.inf, capacity=capacity, table_users=3)
    assert stats["labels"] == expected
    assert cost == pytest.approx(solve_sequence_dp(d, n, capacity=capacity)[0])
