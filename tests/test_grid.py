"""Tests of lavp_bench.model.grid: the paper's action order and costs (eqs. 2-3), move legality
(eqs. 4-6, with and without corner cutting), action masks and the octile distance."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lavp_bench.model.grid import (
    ACTION_NAMES,
    MOVE_COSTS,
    MOVES,
    SQRT2,
    action_mask,
    in_grid,
    is_free,
    is_legal_move,
    legal_move_table,
    neighbour_ids,
    octile,
    step_cost,
)


def test_actions_follow_the_paper_eq2():
    # eq. 2: UP [x-1,y], DOWN [x+1,y], LEFT [x,y-1], RIGHT [x,y+1], TOP-LEFT [x-1,y-1],
    # TOP-RIGHT [x-1,y+1], BOTTOM-LEFT [x+1,y-1], BOTTOM-RIGHT [x+1,y+1]
    expected = {"UP": (-1, 0), "DOWN": (1, 0), "LEFT": (0, -1), "RIGHT": (0, 1), "TOP-LEFT": (-1, -1),
                "TOP-RIGHT": (-1, 1), "BOTTOM-LEFT": (1, -1), "BOTTOM-RIGHT": (1, 1)}
    assert dict(zip(ACTION_NAMES, MOVES)) == expected and len(MOVES) == 8


def test_move_costs_are_euclidean_eq3():
    for (dx, dy), c in zip(MOVES, MOVE_COSTS):
        assert c == pytest.approx(math.hypot(dx, dy))
    assert SQRT2 == math.sqrt(2)
    assert step_cost((3, 3), (2, 3)) == 1.0 and step_cost((3, 3), (3, 4)) == 1.0
    assert step_cost((3, 3), (4, 4)) == SQRT2 and step_cost((3, 3), (2, 4)) == SQRT2


# 4 x 4, obstacles at [1,1] and [2,2]: the diagonal [1,2] <-> [2,1] squeezes between them
BLOCKED = np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]], dtype=bool)


def test_in_grid_and_is_free():
    assert in_grid(BLOCKED, (0, 0)) and in_grid(BLOCKED, (3, 3))
    assert not any(in_grid(BLOCKED, c) for c in [(-1, 0), (0, -1), (4, 0), (0, 4)])
    assert is_free(BLOCKED, (0, 1)) and not is_free(BLOCKED, (1, 1)) and not is_free(BLOCKED, (4, 4))


@pytest.mark.parametrize("a,b,cc,legal", [
    ((0, 0), (0, 1), True, True),
    ((0, 0), (0, 0), True, False),  # standing still is not an action
    ((0, 0), (0, 2), True, False),  # a jump
    ((0, 0), (2, 2), True, False),
    ((0, 0), (-1, 0), True, False),  # off the grid
    ((3, 3), (4, 4), True, False),
    ((0, 0), (1, 1), True, False),  # onto an obstacle
    ((1, 2), (2, 1), True, True),  # corner cut between [1,1] and [2,2]: allowed by the paper
    ((1, 2), (2, 1), False, False),  # ... not under the Moving AI convention
    ((2, 1), (1, 2), False, False),
    ((0, 1), (1, 2), False, False),  # one blocked orthogonal neighbour ([1,1]) is enough to forbid it
    ((0, 2), (1, 3), False, True),  # both [0,3] and [1,2] free
    ((3, 0), (2, 1), False, True),  # [2,0] and [3,1] free
])
def test_is_legal_move(a, b, cc, legal):
    assert is_legal_move(BLOCKED, a, b, cc) is legal


def test_action_mask():
    # from [1,2]: UP [0,2], DOWN [2,2]#, LEFT [1,1]#, RIGHT [1,3], TL [0,1], TR [0,3], BL [2,1], BR [2,3]
    assert action_mask(BLOCKED, (1, 2), True).tolist() == [True, False, False, True, True, True, True, True]
    # without corner cutting TL needs [1,1] (blocked), BL needs [2,2] and [1,1], BR needs [2,2]
    assert action_mask(BLOCKED, (1, 2), False).tolist() == [True, False, False, True, False, True, False, False]
    # a corner cell of the grid: only DOWN, RIGHT and BOTTOM-RIGHT stay on it
    assert action_mask(np.zeros((3, 3), bool), (0, 0), True).tolist() == [False, True, False, True,
                                                                         False, False, False, True]


def test_octile_by_hand():
    assert octile((0, 0), (0, 0)) == 0
    assert octile((0, 0), (3, 0)) == 3
    assert octile((0, 0), (2, 2)) == pytest.approx(2 * SQRT2)
    assert octile((1, 5), (4, 0)) == pytest.approx(2 + 3 * SQRT2)  # dx 3, dy 5: 3 diagonals + 2 straight
    assert octile((4, 0), (1, 5)) == octile((1, 5), (4, 0))


def _dijkstra_empty(X: int, Y: int, src) -> dict:
    dist = {src: 0.0}
    heap = [(0.0, src)]
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if d > dist[(x, y)]:
            continue
        for dx, dy in MOVES:
            n = (x + dx, y + dy)
            if 0 <= n[0] < X and 0 <= n[1] < Y:
                nd = d + math.hypot(dx, dy)
                if nd < dist.get(n, math.inf) - 1e-12:
                    dist[n] = nd
                    heapq.heappush(heap, (nd, n))
    return dist


@settings(max_examples=15, deadline=None)
@given(st.integers(1, 7), st.integers(1, 7), st.data())
def test_octile_is_the_empty_grid_shortest_distance(X, Y, data):
    src = (data.draw(st.integers(0, X - 1)), data.draw(st.integers(0, Y - 1)))
    for cell, d in _dijkstra_empty(X, Y, src).items():
        assert octile(src, cell) == pytest.approx(d)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 6), st.integers(1, 6), st.floats(0.0, 0.6), st.booleans(), st.integers(0, 2**31))
def test_move_tables_are_is_legal_move_for_every_cell(X, Y, density, cc, seed):
    """The array forms (one table for the env, the random walk and DL-ACO's kernels) say what the
    scalar definition says, cell by cell and action by action."""
    blocked = np.random.default_rng(seed).random((X, Y)) < density
    legal, ids = legal_move_table(blocked, cc), neighbour_ids(blocked, cc)
    for x in range(X):
        for y in range(Y):
            for a, (dx, dy) in enumerate(MOVES):
                want = not blocked[x, y] and is_legal_move(blocked, (x, y), (x + dx, y + dy), cc)
                assert legal[x, y, a] == want
                assert ids[x, y, a] == ((x + dx) * Y + y + dy if want else -1)
            if not blocked[x, y]:
                assert np.array_equal(action_mask(blocked, (x, y), cc), legal[x, y])
