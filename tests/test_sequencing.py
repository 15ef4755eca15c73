"""Tests of lavp_bench.algorithms.sequencing: the DP against brute-force enumeration on random, asymmetric,
zero-cost (coinciding spots), unreachable (inf) and grid-derived matrices; sequence helpers;
N=0; the max_users refusal; the memory estimate against tracemalloc."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.algorithms.sequencing import (
    brute_force_sequence,
    dp_memory_bytes,
    dp_rounding_slack,
    dp_value_dtype,
    is_valid_sequence,
    sequence_cost,
    sequence_events,
    sequence_from_events,
    solve_sequence_dp,
)
from lavp_bench.model.instance import Instance, User

SETTINGS = settings(max_examples=60, deadline=None)


# ------------------------------------------------------------------------------- strategies


@st.composite
def matrices(draw, max_users: int = 4):
    """``(dist, N)``: random square matrices of several kinds, none assuming the triangle inequality."""
    n = draw(st.integers(0, max_users))
    size = 2 * n + 2
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["uniform", "small-int", "euclid-coinciding", "sparse-zero", "with-inf"]))
    if kind == "uniform":  # asymmetric, no structure
        d = rng.random((size, size)) * 10
    elif kind == "small-int":  # many exact ties and zero-cost arcs
        d = rng.integers(0, 3, (size, size)).astype(float)
    elif kind == "euclid-coinciding":  # metric, several spots on one point (zero-cost arcs both ways)
        pts = rng.integers(0, 3, (size, 2))
        d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    elif kind == "sparse-zero":  # asymmetric with many zero-cost arcs in one direction
        d = rng.random((size, size)) * (rng.random((size, size)) < 0.5)
    else:  # unreachable pairs
        d = rng.random((size, size))
        d[rng.random((size, size)) < 0.3] = np.inf
    np.fill_diagonal(d, 0.0)
    return d, n


@st.composite
def grid_matrices(draw, max_users: int = 3):
    """``(dist, N)`` from the exact path layer of a random small grid (spots may coincide or be
    mutually unreachable: raw Instance, not validated)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    X, Y = draw(st.integers(2, 7)), draw(st.integers(2, 7))
    blocked = rng.random((X, Y)) < draw(st.sampled_from([0.0, 0.2, 0.4]))
    free = [tuple(map(int, c)) for c in np.argwhere(~blocked)]
    assume(len(free) >= 2)
    n = draw(st.integers(0, max_users))
    idx = rng.integers(0, len(free), 2 * n + 2)
    spots = [free[i] for i in idx]
    users = tuple(User(spots[1 + k], spots[1 + n + k]) for k in range(n))
    inst = Instance("h", spots[0], spots[-1], users, blocked, draw(st.booleans()))
    return shortest_paths(inst).dist, n


def assert_dp_matches_brute_force(d: np.ndarray, n: int, dtype: str = "auto") -> None:
    try:
        want, _ = brute_force_sequence(d, n)
    except ValueError:  # nothing finite: the DP must say so too
        with pytest.raises(ValueError, match="finite"):
            solve_sequence_dp(d, n, dtype=dtype)
        return
    cost, seq = solve_sequence_dp(d, n, dtype=dtype)
    assert is_valid_sequence(seq, n)
    assert cost == sequence_cost(d, seq)  # the reported cost is the float64 cost of seq
    assert cost <= want + 1e-9 + dp_rounding_slack(want, n, dtype)
    assert cost >= want - 1e-9  # brute force is optimal


# ------------------------------------------------------------------------------------ the DP


@SETTINGS
@given(matrices())
def test_dp_equals_brute_force(case):
    assert_dp_matches_brute_force(*case)


@SETTINGS
@given(grid_matrices())
def test_dp_equals_brute_force_on_grid_distances(case):
    assert_dp_matches_brute_force(*case)


@settings(max_examples=25, deadline=None)
@given(matrices())
def test_dp_float32_within_rounding_slack(case):
    assert_dp_matches_brute_force(*case, dtype="float32")


def test_dp_five_users_against_brute_force():
    rng = np.random.default_rng(5)
    d = rng.random((12, 12)) * 100
    want, _ = brute_force_sequence(d, 5)
    cost, seq = solve_sequence_dp(d, 5)
    assert is_valid_sequence(seq, 5) and math.isclose(cost, want, rel_tol=0, abs_tol=1e-9)


def test_dp_is_deterministic_on_ties():
    d = np.zeros((8, 8))  # every order costs 0
    assert solve_sequence_dp(d, 3) == solve_sequence_dp(d, 3)
    assert solve_sequence_dp(d, 3)[0] == 0.0


def test_zero_cost_wrong_way_arcs_do_not_break_precedence():
    # Dropping off before picking up would be free; the DP must still pick up first.
    n = 3
    d = np.ones((2 * n + 2, 2 * n + 2))
    for u in range(1, n + 1):
        d[0, n + u] = d[n + u, u] = 0.0
    cost, seq = solve_sequence_dp(d, n)
    assert is_valid_sequence(seq, n)
    assert cost == brute_force_sequence(d, n)[0]


def test_n0():
    d = np.array([[0.0, 3.5], [1.0, 0.0]])
    assert solve_sequence_dp(d, 0) == (3.5, [0, 1])
    assert brute_force_sequence(d, 0) == (3.5, [0, 1])
    with pytest.raises(ValueError, match="finite"):
        solve_sequence_dp(np.array([[0.0, np.inf], [1.0, 0.0]]), 0)


def test_one_user():
    d = np.arange(16, dtype=float).reshape(4, 4)
    assert solve_sequence_dp(d, 1) == (d[0, 1] + d[1, 2] + d[2, 3], [0, 1, 2, 3])


def test_refuses_above_max_users():
    with pytest.raises(ValueError, match=r"N=4 exceeds max_users=3 .*3\^4 = 81 states"):
        solve_sequence_dp(np.zeros((10, 10)), 4, max_users=3)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((5, 5)), r"\(6, 6\) matrix"),
    (np.full((6, 6), np.nan), "NaN"),
])
def test_bad_matrix(bad, match):
    with pytest.raises(ValueError, match=match):
        solve_sequence_dp(bad, 2)


def test_bad_n_users_and_dtype():
    with pytest.raises(ValueError, match="non-negative"):
        solve_sequence_dp(np.zeros((2, 2)), -1)
    with pytest.raises(ValueError, match="dtype"):
        solve_sequence_dp(np.zeros((4, 4)), 1, dtype="float16")


def test_brute_force_refuses_large_n():
    with pytest.raises(ValueError, match="tests only"):
        brute_force_sequence(np.zeros((16, 16)), 7)


# ------------------------------------------------------------------------------- sequences


def test_is_valid_sequence():
    assert is_valid_sequence([0, 1], 0)
    assert is_valid_sequence([0, 1, 3, 2, 4, 5], 2)
    assert is_valid_sequence([0, 2, 1, 3, 4, 5], 2)
    assert not is_valid_sequence([0, 3, 1, 2, 4, 5], 2)  # D1 before P1
    assert not is_valid_sequence([0, 1, 3, 4, 5], 2)  # P2 missing
    assert not is_valid_sequence([0, 1, 1, 3, 4, 5], 2)  # P1 twice
    assert not is_valid_sequence([1, 0, 3, 2, 4, 5], 2)  # not starting at IS
    assert not is_valid_sequence([0, 1, 3, 2, 5, 4], 2)  # not ending at CP
    assert not is_valid_sequence(["a"], 0)


def test_events_round_trip():
    seq = [0, 2, 1, 4, 3, 5]
    assert sequence_events(seq, 2) == ["P2", "P1", "D2", "D1"]
    assert sequence_from_events(sequence_events(seq, 2), 2) == seq
    with pytest.raises(ValueError, match="bad event"):
        sequence_from_events(["P3"], 2)


def test_sequence_cost():
    d = np.arange(16, dtype=float).reshape(4, 4)
    assert sequence_cost(d, [0, 1, 2, 3]) == 1 + 6 + 11
    assert sequence_cost(d, [0]) == 0.0


# ---------------------------------------------------------------------------------- memory


def test_dtype_choice():
    assert dp_value_dtype(15) == "float64"  # fits the float64 budget: proven optima up to 15
    assert dp_value_dtype(16) == "float32"
    assert dp_value_dtype(15, "float32") == "float32"


def test_memory_estimate_matches_tracemalloc():
    rng = np.random.default_rng(0)
    n = 9
    d = rng.random((2 * n + 2, 2 * n + 2))
    tracemalloc.start()
    solve_sequence_dp(d, n)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    est = dp_memory_bytes(n)
    assert 0.5 * peak <= est <= 2.0 * peak
    assert dp_memory_bytes(0) == 0
    assert dp_memory_bytes(12) < dp_memory_bytes(13) < dp_memory_bytes(14)
