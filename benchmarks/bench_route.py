"""Benchmarks of the route check (lavp_bench.model.route.check_route) on long walks.

Every run of every solver goes through the route check once, so its cost is part of each run's
overhead. These cases show how it scales with walk length: exact-path routes of 20 users on a
256x256 grid (with and without corner cutting: the corner test is the extra work), a 65,536-cell
boustrophedon walk over a whole empty 256x256 grid, and a 400-stop walk on a cost-matrix instance.
"""

from __future__ import annotations

import numpy as np
import pytest

from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.model.instance import parse_instance
from lavp_bench.model.route import check_route
from lavp_bench.sets.generate import draw_instance

pytestmark = pytest.mark.benchmark(group="route check")


def _city_route(corner_cutting: bool):
    """A 20-user instance on a seeded 256x256 grid (20% obstacles) and the walk that serves the
    users one after another along exact shortest paths (about 7,000 cells)."""
    rng = np.random.default_rng(7)
    blocked = rng.random((256, 256)) < 0.2
    inst = draw_instance(blocked, 20, rng, name="bench-256", corner_cutting=corner_cutting)
    n = inst.n_users
    seq = [0, *(s for u in range(n) for s in (1 + u, 1 + n + u)), 2 * n + 1]
    return inst, shortest_paths(inst).route_walk(seq)


def _snake_route():
    """An empty 256x256 grid walked row by row (65,536 cells); users are served along the way."""
    X = Y = 256
    walk = [(x, y if x % 2 == 0 else Y - 1 - y) for x in range(X) for y in range(Y)]
    rng = np.random.default_rng(3)
    picks = sorted(rng.choice(len(walk) - 1, size=40, replace=False).tolist())
    users = [{"pickup": list(walk[picks[2 * u]]), "dropoff": list(walk[picks[2 * u + 1]])} for u in range(20)]
    inst = parse_instance({"format": "lavp-instance/1", "name": "snake-256", "grid": {"cells": ["." * Y] * X},
                           "start": list(walk[0]), "car_park": list(walk[-1]), "users": users})
    return inst, walk


def _matrix_route():
    """A 200-user cost-matrix instance (402 nodes) and its pick-up/drop-off walk in user order."""
    rng = np.random.default_rng(5)
    n = 200
    costs = rng.uniform(1.0, 10.0, size=(2 * n + 2, 2 * n + 2)).round(3).tolist()
    inst = parse_instance({"format": "lavp-instance/1", "name": "matrix-402", "costs": costs, "start": 0,
                           "car_park": 2 * n + 1,
                           "users": [{"pickup": 1 + u, "dropoff": 1 + n + u} for u in range(n)]})
    return inst, [0, *(s for u in range(n) for s in (1 + u, 1 + n + u)), 2 * n + 1]


@pytest.mark.parametrize("corner_cutting", [True, False], ids=["corner-cutting", "no-corner-cutting"])
def test_route_check_city_256_n20(benchmark, corner_cutting):
    inst, walk = _city_route(corner_cutting)
    check = benchmark(check_route, inst, walk)
    assert check.valid and len(walk) > 3000
    benchmark.extra_info["walk_cells"] = len(walk)


def test_route_check_snake_65k(benchmark):
    inst, walk = _snake_route()
    check = benchmark(check_route, inst, walk)
    assert check.valid and check.steps == len(walk) - 1
    benchmark.extra_info["walk_cells"] = len(walk)


def test_route_check_matrix_n200(benchmark):
    inst, walk = _matrix_route()
    check = benchmark(check_route, inst, walk)
    assert check.valid and check.events[:2] == ["P1", "D1"]
    benchmark.extra_info["walk_cells"] = len(walk)
