"""Tests of lavp_bench.algorithms.paths: both search methods against scipy's Dijkstra and a plain-Python
Dijkstra, walk legality and length, route walks through the route check, cost-matrix instances,
and a real Moving AI street map."""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as sp_dijkstra

from lavp_bench.algorithms.paths import PathLayer, distance_field, shortest_paths
from lavp_bench.model.errors import InstanceError
from lavp_bench.model.grid import SQRT2, is_legal_move
from lavp_bench.model.instance import Instance, User, parse_instance, reachable_component, read_movingai
from lavp_bench.model.route import check_route

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BERLIN = DATA / "movingai" / "Berlin_1_256.map"
SETTINGS = settings(max_examples=40, deadline=None)

# ------------------------------------------------------------------------- independent references

_OFFSETS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


def grid_csr(blocked: np.ndarray, corner_cutting: bool) -> csr_matrix:
    """The 8-connected grid as a scipy CSR graph over cells x * Y + y (vectorised, per offset)."""
    X, Y = blocked.shape
    free = ~blocked
    idx = np.arange(X * Y).reshape(X, Y)
    rows, cols, wts = [], [], []

    def src(d: int, n: int) -> slice:
        return slice(max(0, -d), n - max(0, d))

    def dst(d: int, n: int) -> slice:
        return slice(max(0, d), n + min(0, d))

    for dx, dy in _OFFSETS:
        ok = free[src(dx, X), src(dy, Y)] & free[dst(dx, X), dst(dy, Y)]
        if dx and dy and not corner_cutting:
            ok &= free[dst(dx, X), src(dy, Y)] & free[src(dx, X), dst(dy, Y)]
        rows.append(idx[src(dx, X), src(dy, Y)][ok])
        cols.append(idx[dst(dx, X), dst(dy, Y)][ok])
        wts.append(np.full(int(ok.sum()), SQRT2 if dx and dy else 1.0))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    return csr_matrix((w, (r, c)), shape=(X * Y, X * Y))


def plain_dijkstra_no_corner_cutting(blocked: np.ndarray, source: tuple[int, int]) -> dict:
    """Textbook Dijkstra over an explicitly built neighbour list, Moving AI rules: a diagonal needs
    its target and both orthogonal cells it squeezes between free."""
    X, Y = blocked.shape

    def free(x: int, y: int) -> bool:
        return 0 <= x < X and 0 <= y < Y and not blocked[x, y]

    nbrs: dict[tuple[int, int], list[tuple[tuple[int, int], float]]] = {}
    for x in range(X):
        for y in range(Y):
            if not free(x, y):
                continue
            lst = []
            for dx, dy in _OFFSETS:
                if not free(x + dx, y + dy):
                    continue
                if dx != 0 and dy != 0:
                    if not (free(x + dx, y) and free(x, y + dy)):
                        continue
                    lst.append(((x + dx, y + dy), math.sqrt(2.0)))
                else:
                    lst.append(((x + dx, y + dy), 1.0))
            nbrs[(x, y)] = lst
    dist = {source: 0.0}
    heap = [(0.0, source)]
    done = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        for v, w in nbrs[u]:
            if d + w < dist.get(v, math.inf):
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return dist


def walk_length(walk: list) -> float:
    """Length as the route check computes it: n_straight + n_diag * sqrt(2)."""
    n_diag = sum(1 for a, b in zip(walk, walk[1:]) if a[0] != b[0] and a[1] != b[1])
    return (len(walk) - 1 - n_diag) + n_diag * SQRT2


def assert_walks_ok(layer: PathLayer, blocked: np.ndarray, corner_cutting: bool) -> None:
    S = len(layer.spots)
    for i in range(S):
        for j in range(S):
            if not np.isfinite(layer.dist[i, j]):
                with pytest.raises(ValueError, match="unreachable"):
                    layer.walk(i, j)
                continue
            w = layer.walk(i, j)
            assert w[0] == tuple(layer.spots[i]) and w[-1] == tuple(layer.spots[j])
            assert all(is_legal_move(blocked, a, b, corner_cutting) for a, b in zip(w, w[1:]))
            # exact: distances are stored as n_straight + n_diag * sqrt(2), like the route check
            assert walk_length(w) == layer.dist[i, j]


# ------------------------------------------------------------------------------- strategies


@st.composite
def grids(draw, max_side: int = 10):
    X = draw(st.integers(1, max_side))
    Y = draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.2, 0.35, 0.5]))
    seed = draw(st.integers(0, 2**32 - 1))
    blocked = np.random.default_rng(seed).random((X, Y)) < density
    assume(not blocked.all())
    return blocked


@st.composite
def grid_instances(draw, max_users: int = 3):
    """Arbitrary spots on free cells (may coincide, may be mutually unreachable): a raw Instance."""
    blocked = draw(grids())
    cc = draw(st.booleans())
    free = [tuple(map(int, c)) for c in np.argwhere(~blocked)]
    n = draw(st.integers(0, max_users))
    spots = draw(st.lists(st.sampled_from(free), min_size=2 * n + 2, max_size=2 * n + 2))
    users = tuple(User(spots[1 + k], spots[1 + n + k]) for k in range(n))
    return Instance("h", spots[0], spots[-1], users, blocked, cc)


def random_sequence(n: int, rng: np.random.Generator) -> list[int]:
    """A random valid spot sequence: 0, pick-ups and drop-offs (each P before its D), 2n+1."""
    seq, waiting, on_board = [0], list(range(n)), []
    while waiting or on_board:
        opts = [("P", u) for u in waiting] + [("D", u) for u in on_board]
        kind, u = opts[rng.integers(len(opts))]
        if kind == "P":
            waiting.remove(u)
            on_board.append(u)
            seq.append(1 + u)
        else:
            on_board.remove(u)
            seq.append(1 + n + u)
    return seq + [2 * n + 1]


def instance_doc(blocked: np.ndarray, cc: bool, spots: list, n: int) -> dict:
    return {
        "format": "lavp-instance/1", "name": "t",
        "grid": {"cells": ["".join("#" if b else "." for b in row) for row in blocked]},
        "corner_cutting": cc, "start": list(spots[0]), "car_park": list(spots[-1]),
        "users": [{"pickup": list(spots[1 + k]), "dropoff": list(spots[1 + n + k])} for k in range(n)],
    }


# ------------------------------------------------------------------------------------ grid tests


@SETTINGS
@given(grid_instances())
def test_methods_agree_with_each_other_and_scipy(inst):
    dij = shortest_paths(inst, method="dijkstra")
    ast = shortest_paths(inst, method="astar")
    assert dij.dist.dtype == np.float64 and dij.dist.shape == (len(inst.spots),) * 2
    assert np.array_equal(dij.dist, ast.dist)  # bit for bit, inf included
    assert np.array_equal(dij.dist, dij.dist.T)
    Y = inst.blocked.shape[1]
    idx = [x * Y + y for x, y in inst.spots]
    ref = sp_dijkstra(grid_csr(inst.blocked, inst.corner_cutting), indices=idx)[:, idx]
    assert np.array_equal(np.isinf(ref), np.isinf(dij.dist))
    fin = np.isfinite(ref)
    assert np.allclose(dij.dist[fin], ref[fin], rtol=0, atol=1e-9)
    assert_walks_ok(dij, inst.blocked, inst.corner_cutting)
    assert_walks_ok(ast, inst.blocked, inst.corner_cutting)


@SETTINGS
@given(grids(max_side=12), st.booleans(), st.data())
def test_distance_field_matches_scipy(blocked, cc, data):
    free = [tuple(map(int, c)) for c in np.argwhere(~blocked)]
    src = data.draw(st.sampled_from(free))
    f = distance_field(blocked, src, cc)
    ref = sp_dijkstra(grid_csr(blocked, cc), indices=src[0] * blocked.shape[1] + src[1]).reshape(blocked.shape)
    assert f.shape == blocked.shape and f.dtype == np.float64
    assert np.array_equal(np.isinf(f), np.isinf(ref))
    assert np.all(np.isinf(f[blocked]))
    assert np.allclose(f[np.isfinite(f)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


@SETTINGS
@given(grid_instances())
def test_no_corner_cutting_matches_plain_python_dijkstra(inst):
    inst = Instance("h", inst.start, inst.car_park, inst.users, inst.blocked, False)
    ref = plain_dijkstra_no_corner_cutting(inst.blocked, inst.start)
    f = distance_field(inst.blocked, inst.start, False)
    for x, y in np.ndindex(*inst.blocked.shape):
        r = ref.get((x, y), math.inf)
        assert (math.isinf(r) and math.isinf(f[x, y])) or abs(f[x, y] - r) < 1e-9
    for method in ("dijkstra", "astar"):
        layer = shortest_paths(inst, method=method)
        for j, s in enumerate(inst.spots):
            r = ref.get(tuple(s), math.inf)
            d = layer.dist[0, j]
            assert (math.isinf(r) and math.isinf(d)) or abs(d - r) < 1e-9


def test_corner_cutting_modes_on_a_squeeze():
    blocked = np.array([[False, True], [True, False]])
    inst = Instance("sq", (0, 0), (1, 1), (), blocked, True)
    for method in ("dijkstra", "astar"):
        layer = shortest_paths(inst, method)
        assert layer.dist[0, 1] == SQRT2 and layer.walk(0, 1) == [(0, 0), (1, 1)]
    inst = Instance("sq", (0, 0), (1, 1), (), blocked, False)
    for method in ("dijkstra", "astar"):
        assert shortest_paths(inst, method).dist[0, 1] == math.inf
    assert distance_field(blocked, (0, 0), False)[1, 1] == math.inf
    assert distance_field(blocked, (0, 0), True)[1, 1] == SQRT2


def test_unreachable_spots_give_inf():
    blocked = np.zeros((5, 7), bool)
    blocked[:, 3] = True  # a full wall
    inst = Instance("wall", (0, 0), (4, 6), (User((2, 1), (2, 5)),), blocked, True)  # unvalidated on purpose
    for method in ("dijkstra", "astar", "auto"):
        layer = shortest_paths(inst, method)
        assert layer.dist[0, 1] == 1 + SQRT2 and layer.dist[1, 0] == 1 + SQRT2
        assert np.isinf(layer.dist[0, 2]) and np.isinf(layer.dist[0, 3]) and np.isinf(layer.dist[1, 3])
        assert layer.dist[2, 3] == 1 + SQRT2
        with pytest.raises(ValueError, match="unreachable"):
            layer.walk(0, 3)


def test_coinciding_spots_and_determinism():
    blocked = np.zeros((6, 6), bool)
    blocked[2, 1:5] = True
    # D_1 == P_2, and CP == IS
    inst = parse_instance(instance_doc(blocked, True, [(0, 0), (5, 5), (3, 0), (3, 0), (0, 5), (0, 0)], 2))
    for method in ("dijkstra", "astar"):
        layer = shortest_paths(inst, method)
        assert layer.dist[3, 2] == 0.0 and layer.walk(3, 2) == [(3, 0)]
        assert layer.dist[0, 5] == 0.0 and layer.walk(5, 0) == [(0, 0)]
        seq = [0, 1, 3, 2, 4, 5]
        walk = layer.route_walk(seq)
        assert all(a != b for a, b in zip(walk, walk[1:]))  # no repeated joints
        assert len(walk) - 1 == sum(len(layer.walk(a, b)) - 1 for a, b in zip(seq, seq[1:]))
        again = shortest_paths(inst, method)
        assert all(layer.walk(i, j) == again.walk(i, j) for i in range(6) for j in range(6))
    # dijkstra searches once per distinct cell: 6 spots on 4 cells
    assert shortest_paths(inst, "dijkstra").n_searches == 4
    assert shortest_paths(inst, "auto").method == "dijkstra"


def test_route_walk_passes_route_check():
    blocked = np.zeros((12, 12), bool)
    blocked[3, 0:9] = True
    blocked[7, 3:12] = True
    blocked[5:7, 5] = True
    spots = [(0, 0), (2, 8), (5, 1), (9, 2), (6, 10), (11, 11)]  # IS, P1, P2, D1, D2, CP
    for cc in (True, False):
        inst = parse_instance(instance_doc(blocked, cc, spots, 2))
        for method in ("dijkstra", "astar"):
            layer = shortest_paths(inst, method)
            for seq, order in (([0, 1, 2, 3, 4, 5], "P1 P2 D1 D2"), ([0, 1, 3, 2, 4, 5], "P1 D1 P2 D2")):
                chk = check_route(inst, layer.route_walk(seq))
                assert chk.valid, chk.violation
                assert chk.order == order
                cost = sum(layer.dist[a, b] for a, b in zip(seq, seq[1:]))
                assert abs(chk.distance - cost) < 1e-9


def test_route_walk_trim_stops_where_the_route_ends():
    # corridor: passing P2 -> D1 serves user 2 on the way; D1 -> D2 then passes CP with all served
    blocked = np.zeros((1, 10), bool)
    spots = [(0, 0), (0, 1), (0, 2), (0, 6), (0, 3), (0, 5)]  # IS, P1, P2, D1, D2, CP
    inst = parse_instance(instance_doc(blocked, True, spots, 2))
    layer = shortest_paths(inst)
    seq = [0, 1, 2, 3, 4, 5]
    full = layer.route_walk(seq, trim=False)
    assert not check_route(inst, full).valid
    trimmed = layer.route_walk(seq, trim=True)
    assert trimmed == full[: len(trimmed)] and trimmed[-1] == (0, 5)
    chk = check_route(inst, trimmed)
    assert chk.valid and chk.distance == 7.0


@SETTINGS
@given(grids(), st.booleans(), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_random_sequences_pass_route_check(blocked, cc, n, seed):
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    start = tuple(map(int, free[rng.integers(len(free))]))
    comp = [tuple(map(int, c)) for c in np.argwhere(reachable_component(blocked, start, cc))]
    assume(len(comp) >= 2 or n == 0)
    spots = [start] + [comp[k] for k in rng.integers(len(comp), size=2 * n + 1)]
    assume(all(spots[1 + k] != spots[1 + n + k] for k in range(n)))
    inst = parse_instance(instance_doc(blocked, cc, spots, n))
    layer = shortest_paths(inst)
    seq = random_sequence(n, rng)
    full = layer.route_walk(seq, trim=False)
    trimmed = layer.route_walk(seq, trim=True)
    chk = check_route(inst, trimmed)
    assert chk.valid, chk.violation
    cost = sum(layer.dist[a, b] for a, b in zip(seq, seq[1:]))
    assert chk.distance <= cost + 1e-9
    if len(trimmed) == len(full):
        assert abs(chk.distance - cost) < 1e-9


def test_bad_arguments():
    blocked = np.zeros((3, 3), bool)
    blocked[1, 1] = True
    inst = Instance("x", (0, 0), (2, 2), (), blocked, True)
    with pytest.raises(ValueError, match="method"):
        shortest_paths(inst, method="bfs")
    with pytest.raises(InstanceError, match="obstacle"):
        shortest_paths(Instance("x", (1, 1), (2, 2), (), blocked, True))
    with pytest.raises(InstanceError, match="off the"):
        distance_field(blocked, (3, 0), True)


# ---------------------------------------------------------------------------- cost-matrix tests


def _closure(costs):
    """Plain triple-loop Floyd-Warshall (independent of paths._matrix_layer); diagonal 0."""
    m = len(costs)
    d = [[0.0 if i == j else float(costs[i][j]) for j in range(m)] for i in range(m)]
    for k in range(m):
        for i in range(m):
            for j in range(m):
                d[i][j] = min(d[i][j], d[i][k] + d[k][j])
    return np.array(d)


def test_cost_matrix_instance_uses_shortest_walks_through_nodes():
    costs = [[0, 1, 10, 4], [1, 0, 1, 7], [10, 1, 0, 2], [4, 7, 2, 5]]  # 0 -> 2 direct 10 > 0 -> 1 -> 2
    doc = {"format": "lavp-instance/1", "name": "m", "costs": costs, "start": 0, "car_park": 3,
           "users": [{"pickup": 2, "dropoff": 1}, {"pickup": 1, "dropoff": 3}]}
    inst = parse_instance(doc)
    nodes = [0, 2, 1, 1, 3, 3]  # IS, P1, P2, D1, D2, CP
    for method in ("auto", "dijkstra", "astar"):
        layer = shortest_paths(inst, method)
        assert layer.method == "matrix" and not layer.is_grid
        assert np.array_equal(layer.dist, _closure(costs)[np.ix_(nodes, nodes)])
        assert layer.dist[0, 1] == 2.0  # 0 -> 1 -> 2 beats the direct arc of 10
        assert layer.walk(0, 1) == [0, 1, 2] and layer.walk(2, 3) == [1] and layer.walk(4, 5) == [3]
        seq = [0, 2, 1, 3, 4, 5]
        walk = layer.route_walk(seq)
        chk = check_route(inst, walk)
        assert chk.valid, chk.violation
        assert chk.distance == sum(layer.dist[a, b] for a, b in zip(seq, seq[1:]))


# ------------------------------------------------------------------------------ real street map


@pytest.mark.skipif(not BERLIN.exists(), reason=f"Moving AI map not found at {BERLIN} (../shared/data absent)")
@pytest.mark.parametrize("cc", [False, True])
def test_berlin_street_map(cc):
    blocked = read_movingai(BERLIN)
    assert blocked.shape == (256, 256)
    rng = np.random.default_rng(7)
    free = np.argwhere(~blocked)
    start = tuple(map(int, free[rng.integers(len(free))]))
    comp = np.argwhere(reachable_component(blocked, start, cc))
    cells = [start] + [tuple(map(int, c)) for c in comp[rng.choice(len(comp), 7, replace=False)]]
    inst = Instance("berlin", cells[0], cells[-1], tuple(User(cells[1 + k], cells[4 + k]) for k in range(3)), blocked, cc)
    dij = shortest_paths(inst, "dijkstra")
    ast = shortest_paths(inst, "astar")
    assert np.array_equal(dij.dist, ast.dist) and np.all(np.isfinite(dij.dist))
    idx = [x * 256 + y for x, y in cells]
    full = sp_dijkstra(grid_csr(blocked, cc), indices=idx)
    assert np.allclose(dij.dist, full[:, idx], rtol=0, atol=1e-9)
    f = distance_field(blocked, start, cc).ravel()
    assert np.array_equal(np.isinf(f), np.isinf(full[0])) and np.allclose(f[np.isfinite(f)], full[0][np.isfinite(f)], atol=1e-9)
    assert_walks_ok(dij, blocked, cc)
    assert_walks_ok(ast, blocked, cc)
