"""Tests of lavp_bench.model.route.check_route against DESIGN section 1: hand-made walks with distances
worked out by hand (a + b*sqrt(2)), every kind of violation with its step index, the first-visit
serving rules, cost-matrix walks, and a hypothesis property against an independent oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import make_grid, make_matrix
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lavp_bench.model.grid import SQRT2
from lavp_bench.model.route import check_route, trim_to_route_end

# 5x5 empty, IS [0,0], CP [4,4]; P1 [0,2], D1 [2,2], P2 [4,0], D2 [4,2]
WALK = [(0, 0), (0, 1), (0, 2),  # P1 after 2
        (1, 2), (2, 2),  # D1 after 4
        (3, 1), (4, 0),  # P2 after 4 + 2 sqrt2 (two diagonals)
        (4, 1), (4, 2),  # D2 after 6 + 2 sqrt2
        (4, 3), (4, 4)]  # CP: 8 straight steps + 2 diagonals


@pytest.fixture
def inst(empty5):
    return empty5


def test_accepts_a_hand_made_walk(inst):
    r = check_route(inst, WALK)
    assert r.valid and r.violation is None and r.step is None
    assert r.distance == pytest.approx(8 + 2 * SQRT2)
    assert r.events == ["P1", "D1", "P2", "D2"] and r.order == "P1 D1 P2 D2"
    assert r.wait == pytest.approx([2.0, 4 + 2 * SQRT2])
    assert r.ride == pytest.approx([2.0, 2.0])
    assert r.steps == 10


def test_accepts_numpy_walks(inst):
    r = check_route(inst, np.array(WALK, dtype=np.int64))
    assert r.valid and r.distance == pytest.approx(8 + 2 * SQRT2)


def test_shortest_walk_is_not_required(inst):
    # a detour is legal, only longer: up-and-back adds 2
    detour = WALK[:3] + [(0, 3), (0, 2)] + WALK[3:]
    r = check_route(inst, detour)
    assert r.valid and r.distance == pytest.approx(10 + 2 * SQRT2)
    assert r.wait[0] == pytest.approx(2.0) and r.ride[0] == pytest.approx(4.0)


@pytest.mark.parametrize("walk,step,words", [
    ([(0, 1)] + WALK[1:], 0, "not at IS [0, 0]"),
    (WALK[:1] + WALK[2:], 1, "not a neighbouring cell"),  # [0,0] -> [0,2]: a jump of 2 cells
    (WALK[:2] + [(0, 1)] + WALK[2:], 2, "standing still"),
    (WALK[:10] + [(5, 4), (4, 4)], 10, "off the grid"),  # [4,3] -> [5,4]: row 5 does not exist
    (WALK + [(4, 3)], 11, "goes on after the route ended"),
    (WALK[:-1], 9, "not at CP [4, 4]"),  # everyone served, stops next to CP
    ([], 0, "empty walk"),
    (None, 0, "empty walk"),
])
def test_rejects_with_the_step_index(inst, walk, step, words):
    r = check_route(inst, walk)
    assert not r.valid and r.distance is None
    assert r.step == step and words in r.violation, r.violation


def test_rejects_missed_users(inst):
    # straight along the bottom row and up: P2 and D2 on the way, user 1 never picked up
    walk = [(1, 0), (2, 0), (3, 0), (4, 0), (4, 1), (4, 2), (4, 3), (4, 4)]
    r = check_route(inst, [(0, 0)] + walk)
    assert not r.valid and r.step == 8
    assert r.violation == "unserved: user 1 (not picked up)"
    assert r.events == ["P2", "D2"]  # the events that did happen


def test_rejects_entries_that_are_not_cells(inst):
    r = check_route(inst, [(0, 0), "ab"])
    assert not r.valid and r.step == 1 and "not a cell" in r.violation


@pytest.mark.parametrize("bad", [(0, 1.7), (0, 1, 5)], ids=["float", "triple"])
def test_rejects_entries_that_are_not_integer_pairs(bad):
    line = make_grid(["..."], (0, 0), (0, 2))
    r = check_route(line, [(0, 0), bad, (0, 2)])
    assert not r.valid and r.step == 1


def test_rejects_a_move_onto_an_obstacle():
    box = make_grid(["...", ".#.", "..."], (0, 0), (2, 2))
    r = check_route(box, [(0, 0), (1, 1), (2, 2)])
    assert not r.valid and r.step == 1 and "onto an obstacle" in r.violation
    ok = check_route(box, [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)])
    assert ok.valid and ok.distance == pytest.approx(4.0)


def test_corner_cutting_rule_is_per_instance():
    rows = ["..", "#."]  # [0,0] -> [1,1] squeezes past the obstacle [1,0]
    cut = [(0, 0), (1, 1)]
    paper = make_grid(rows, (0, 0), (1, 1), corner_cutting=True)
    r = check_route(paper, cut)
    assert r.valid and r.distance == pytest.approx(SQRT2)
    movingai = make_grid(rows, (0, 0), (1, 1), corner_cutting=False)
    r = check_route(movingai, cut)
    assert not r.valid and r.step == 1 and "cuts a blocked corner" in r.violation
    r = check_route(movingai, [(0, 0), (0, 1), (1, 1)])
    assert r.valid and r.distance == pytest.approx(2.0)


# ----------------------------------------------------------------------- first-visit rules
LINE5 = ["....."]


def test_passing_over_spots_counts():
    inst = make_grid(LINE5, (0, 0), (0, 4), [((0, 1), (0, 3))])
    r = check_route(inst, [(0, y) for y in range(5)])
    assert r.valid and r.distance == pytest.approx(4.0)
    assert r.wait == [1.0] and r.ride == [2.0]


def test_dropoff_before_pickup_does_not_serve():
    # D1 [0,1] lies between IS and P1 [0,3]
    inst = make_grid(LINE5, (0, 0), (0, 4), [((0, 3), (0, 1))])
    straight = [(0, y) for y in range(5)]
    r = check_route(inst, straight)
    assert not r.valid and r.step == 4 and r.violation == "unserved: user 1 (not dropped off)"
    assert r.events == ["P1"]
    back_and_forth = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 2), (0, 1), (0, 2), (0, 3), (0, 4)]
    r = check_route(inst, back_and_forth)
    assert r.valid and r.distance == pytest.approx(8.0)
    assert r.events == ["P1", "D1"] and r.wait == [3.0] and r.ride == [2.0]


def test_coinciding_dropoff_and_pickup_happen_on_one_visit():
    # D1 == P2 == [0,2]
    inst = make_grid(LINE5, (0, 0), (0, 4), [((0, 1), (0, 2)), ((0, 2), (0, 3))])
    r = check_route(inst, [(0, y) for y in range(5)])
    assert r.valid and r.distance == pytest.approx(4.0)
    assert r.events == ["P1", "D1", "P2", "D2"]
    assert r.wait == [1.0, 2.0] and r.ride == [1.0, 1.0]


def test_pickup_that_is_the_dropoff_of_a_user_not_yet_on_board():
    # P1 == D2 == [0,1]; P2 [0,3]: the first visit to [0,1] only picks user 1 up, so user 2 needs a
    # second visit there after [0,3]
    inst = make_grid(LINE5, (0, 0), (0, 4), [((0, 1), (0, 2)), ((0, 3), (0, 1))])
    straight = [(0, y) for y in range(5)]
    assert not check_route(inst, straight).valid
    walk = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 2), (0, 1), (0, 2), (0, 3), (0, 4)]
    r = check_route(inst, walk)
    assert r.valid and r.events == ["P1", "D1", "P2", "D2"] and r.distance == pytest.approx(8.0)
    assert r.wait == [1.0, 3.0] and r.ride == [1.0, 2.0]


def test_start_cell_counts_at_time_zero():
    inst = make_grid(["...."], (0, 0), (0, 3), [((0, 0), (0, 2))])  # P1 == IS
    r = check_route(inst, [(0, 0), (0, 1), (0, 2), (0, 3)])
    assert r.valid and r.events == ["P1", "D1"] and r.wait == [0.0] and r.ride == [2.0]


def test_dropoff_at_start_is_not_served_at_time_zero():
    inst = make_grid(["...."], (0, 1), (0, 3), [((0, 2), (0, 1))])  # D1 == IS
    assert not check_route(inst, [(0, 1), (0, 2), (0, 3)]).valid
    r = check_route(inst, [(0, 1), (0, 2), (0, 1), (0, 2), (0, 3)])
    assert r.valid and r.distance == pytest.approx(4.0) and r.ride == [1.0]


def test_car_park_visited_before_everyone_is_served_does_not_end_the_route():
    # CP [0,1] lies between IS and the only user
    inst = make_grid(["...."], (0, 0), (0, 1), [((0, 2), (0, 3))])
    r = check_route(inst, [(0, 0), (0, 1), (0, 2), (0, 3), (0, 2), (0, 1)])
    assert r.valid and r.distance == pytest.approx(5.0)


def test_zero_users_walk_from_is_to_cp():
    inst = make_grid(["...", "...", "..."], (0, 0), (2, 2))
    r = check_route(inst, [(0, 0), (1, 1), (2, 2)])
    assert r.valid and r.distance == pytest.approx(2 * SQRT2) and r.events == [] and r.wait == []
    r = check_route(inst, [(0, 0), (1, 0), (2, 1), (2, 2)])
    assert r.valid and r.distance == pytest.approx(2 + SQRT2)
    same = make_grid(["..."], (0, 1), (0, 1))  # IS == CP: the route is over before it starts
    r = check_route(same, [(0, 1)])
    assert r.valid and r.distance == 0.0
    r = check_route(same, [(0, 1), (0, 2), (0, 1)])
    assert not r.valid and r.step == 1 and "goes on after the route ended" in r.violation


def test_trim_to_route_end():
    # everyone served at [0,2], CP [0,1] passed again on the way back: the route ends there
    inst = make_grid(LINE5, (0, 0), (0, 1), [((0, 3), (0, 2))])
    walk = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 2), (0, 1), (0, 0), (0, 1)]
    assert not check_route(inst, walk).valid
    trimmed = trim_to_route_end(inst, walk)
    assert trimmed == walk[:6] and check_route(inst, trimmed).distance == pytest.approx(5.0)
    assert trim_to_route_end(inst, walk[:4]) == walk[:4]  # never ends: kept whole
    assert len(trim_to_route_end(inst, np.array(walk))) == 6  # numpy cells too
    m = make_matrix([[0, 1, 1], [1, 0, 1], [1, 1, 0]], 0, 2, [(1, 0)])
    assert trim_to_route_end(m, [0, 1, 0, 2, 0, 2]) == [0, 1, 0, 2]


# --------------------------------------------------------------------------- cost matrices
# node 0 = IS, 1 = P1, 2 = D1, 3 = CP, 4 = a non-spot node; asymmetric (row = from)
COSTS = [[0, 5, 9, 9, 1],
         [2, 0, 3, 9, 9],
         [9, 7, 0, 4, 9],
         [9, 9, 1, 0, 9],
         [9, 1, 9, 9, 0]]


@pytest.fixture
def matrix():
    return make_matrix(COSTS, 0, 3, [(1, 2)])


def test_cost_matrix_walks(matrix):
    r = check_route(matrix, [0, 1, 2, 3])
    assert r.valid and r.distance == 5 + 3 + 4 and r.events == ["P1", "D1"]
    r = check_route(matrix, [0, 4, 1, 2, 3])  # through node 4: 1 + 1 + 3 + 4
    assert r.valid and r.distance == 9 and r.wait == [2.0] and r.ride == [3.0]
    r = check_route(matrix, np.array([0, 4, 1, 2, 1, 2, 3]))  # 2 -> 1 costs 7, 1 -> 2 costs 3
    assert r.valid and r.distance == 1 + 1 + 3 + 7 + 3 + 4


@pytest.mark.parametrize("walk,step,words", [
    ([1, 2, 3], 0, "not at IS 0"),
    ([0, 1, 5, 2, 3], 2, "node 5 is not in the cost matrix"),
    ([0, 2, 3], 2, "user 1 (not picked up)"),
    ([0, 1, 2], 2, "not at CP 3"),
    ([0, 1, 2, 3, 2], 4, "goes on after the route ended"),
    ([0, "x"], 1, "not a node index"),
])
def test_cost_matrix_violations(matrix, walk, step, words):
    r = check_route(matrix, walk)
    assert not r.valid and r.step == step and words in r.violation, r.violation


# ------------------------------------------------------------------ property: oracle agreement
_STEPS = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)]


def _legal(blocked: np.ndarray, a, b, cc: bool) -> bool:
    """An independent statement of eqs. 4-6: one king step onto a free cell; without corner
    cutting, a diagonal needs its two orthogonal cells free too."""
    X, Y = blocked.shape

    def free(c):
        return 0 <= c[0] < X and 0 <= c[1] < Y and not blocked[c]

    if max(abs(b[0] - a[0]), abs(b[1] - a[1])) != 1 or not free(b):
        return False
    return cc or a[0] == b[0] or a[1] == b[1] or (free((b[0], a[1])) and free((a[0], b[1])))


def first_visits(car_park, users, walk):
    """t_P and t_D per user, and the index where the route ends (None if it never does)."""
    t_p = [next((t for t, c in enumerate(walk) if c == p), None) for p, _ in users]
    t_d = [None if tp is None else next((t for t in range(tp + 1, len(walk)) if walk[t] == d), None)
           for tp, (_, d) in zip(t_p, users)]
    served_by = max((t for t in t_d), default=0) if all(t is not None for t in t_d) else None
    end = None if served_by is None else next((t for t in range(served_by, len(walk)) if walk[t] == car_park), None)
    return t_p, t_d, end


def oracle(blocked, cc, start, car_park, users, walk):
    """The serving rules stated as first-visit indices, not as a replay:
    t_P = first index on P; t_D = first index after t_P on D; the route ends at the first index on
    CP at or after every t_D. Returns (valid, step, distance, events, wait, ride)."""
    if walk[0] != start:
        return False, 0, None, None, None, None
    prefix = [0.0]
    for a, b in zip(walk, walk[1:]):
        prefix.append(prefix[-1] + math.hypot(b[0] - a[0], b[1] - a[1]))
    bad = next((i for i in range(1, len(walk)) if not _legal(blocked, walk[i - 1], walk[i], cc)), math.inf)
    t_p, t_d, end = first_visits(car_park, users, walk)
    stop = math.inf if end is None else end + 1
    if min(bad, stop) < len(walk):
        return False, min(bad, stop), None, None, None, None
    if end != len(walk) - 1:
        return False, len(walk) - 1, None, None, None, None
    events = sorted([(t, 1, f"P{u + 1}") for u, t in enumerate(t_p)] + [(t, 0, f"D{u + 1}") for u, t in enumerate(t_d)])
    return (True, None, prefix[-1], [e for _, _, e in events], [prefix[t] for t in t_p],
            [prefix[d] - prefix[p] for p, d in zip(t_p, t_d)])


@st.composite
def walk_cases(draw):
    X, Y = draw(st.integers(2, 5)), draw(st.integers(2, 5))
    blocked = np.array(draw(st.lists(st.lists(st.booleans().map(lambda b: b and draw(st.integers(0, 2)) == 0),
                                              min_size=Y, max_size=Y), min_size=X, max_size=X)), dtype=bool)
    free = [tuple(c) for c in np.argwhere(~blocked)]
    assume(free)
    cc = draw(st.booleans())
    walk = [tuple(int(v) for v in draw(st.sampled_from(free)))]
    for _ in range(draw(st.integers(0, 14))):
        a = walk[-1]
        moves = [(a[0] + dx, a[1] + dy) for dx, dy in _STEPS if _legal(blocked, a, (a[0] + dx, a[1] + dy), cc)]
        if not moves:
            break
        walk.append(draw(st.sampled_from(moves)))
    users = []
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(walk) - 1))
        later = [j for j in range(i, len(walk)) if walk[j] != walk[i]]
        j = draw(st.sampled_from(later)) if later else None
        d = walk[j] if j is not None else next((c for c in walk if c != walk[i]), None)
        if d is not None:
            users.append((walk[i], d))
    car_park = walk[-1] if draw(st.booleans()) else draw(st.sampled_from(walk))
    return blocked, cc, walk, users, car_park


def _instance(blocked, cc, walk, users, car_park):
    rows = ["".join("#" if b else "." for b in row) for row in blocked]
    return make_grid(rows, walk[0], car_park, users, corner_cutting=cc)


def _agrees(inst, blocked, cc, walk, users, car_park):
    r = check_route(inst, walk)
    valid, step, dist, events, wait, ride = oracle(blocked, cc, inst.start, car_park, users, walk)
    assert r.valid == valid, (r.violation, walk)
    if valid:
        assert r.distance == pytest.approx(dist) and r.events == events
        assert r.wait == pytest.approx(wait) and r.ride == pytest.approx(ride)
        straight = sum(1 for a, b in zip(walk, walk[1:]) if a[0] == b[0] or a[1] == b[1])
        assert r.distance == pytest.approx(straight + (len(walk) - 1 - straight) * SQRT2)
    else:
        assert r.violation and r.step == step, (r.violation, r.step, step, walk)
    return r


@settings(max_examples=150, deadline=None)
@given(walk_cases(), st.data())
def test_random_walks_agree_with_the_oracle_and_mutations_are_caught(case, data):
    blocked, cc, walk, users, car_park = case
    inst = _instance(*case)
    _agrees(inst, blocked, cc, walk, users, car_park)
    # trim_to_route_end cuts the walk where the route ends, if it does
    end = first_visits(car_park, users, walk)[2]
    trimmed = trim_to_route_end(inst, walk)
    assert trimmed == (walk if end is None else walk[:end + 1])
    if end is not None:
        assert check_route(inst, trimmed).valid
    if len(walk) < 2:
        return
    # mutate one cell (possibly off the grid or onto an obstacle) and compare again
    k = data.draw(st.integers(0, len(walk) - 1))
    X, Y = blocked.shape
    cell = (data.draw(st.integers(-1, X)), data.draw(st.integers(-1, Y)))
    assume(cell != walk[k])
    mutated = walk[:k] + [cell] + walk[k + 1:]
    m = _agrees(inst, blocked, cc, mutated, users, car_park)
    cheb = [max(abs(cell[0] - n[0]), abs(cell[1] - n[1])) for n in walk[max(k - 1, 0):k + 2:2] if k]
    if k == 0:
        assert not m.valid and m.step == 0
    elif any(d > 1 for d in cheb) or not (0 <= cell[0] < X and 0 <= cell[1] < Y) or blocked[cell]:
        assert not m.valid and m.step <= k + 1  # a jump, off the grid or an obstacle never passes
