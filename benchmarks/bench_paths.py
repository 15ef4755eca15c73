"""Benchmark of the exact path layer (lavp_bench.algorithms.paths) on a 256x256 map with 20 users (42 spots).

Compares, in one run so the ratios can be read off: ``shortest_paths(method="dijkstra")`` (one
search per spot), ``method="astar"`` (one search per ordered pair) and scipy's
``scipy.sparse.csgraph.dijkstra`` with predecessors on a CSR graph of the same grid (solve only,
and graph build + solve). The map is Moving AI's Berlin_1_256 street map from ``../shared/data``
when present, else a seeded random map with 20% obstacles. Both corner-cutting modes are run.

Run: ``.venv/bin/python -m pytest benchmarks/bench_paths.py --benchmark-enable -q``. The last
test prints median times (``time.perf_counter``) and the ratios, plus the numba compile cost
measured in a subprocess with an empty cache.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as sp_dijkstra

from lavp_bench.algorithms.paths import AUTO_METHOD, shortest_paths
from lavp_bench.model.grid import MOVES, SQRT2
from lavp_bench.model.instance import Instance, User, read_movingai

MAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai" / "Berlin_1_256.map"
N_USERS = 20
SEED = 20240


def load_map() -> tuple[np.ndarray, str]:
    if MAP.exists():
        return read_movingai(MAP), MAP.stem
    return np.random.default_rng(SEED).random((256, 256)) < 0.2, "random-256x256-20pct(seed 20240)"


def grid_csr(blocked: np.ndarray, corner_cutting: bool) -> csr_matrix:
    """The 8-connected grid as a CSR graph over cells x * Y + y (same moves as lavp_bench.model.grid)."""
    X, Y = blocked.shape
    free = ~blocked
    idx = np.arange(X * Y).reshape(X, Y)

    def src(d: int, n: int) -> slice:
        return slice(max(0, -d), n - max(0, d))

    def dst(d: int, n: int) -> slice:
        return slice(max(0, d), n + min(0, d))

    rows, cols, wts = [], [], []
    for dx, dy in MOVES:
        ok = free[src(dx, X), src(dy, Y)] & free[dst(dx, X), dst(dy, Y)]
        if dx and dy and not corner_cutting:
            ok &= free[dst(dx, X), src(dy, Y)] & free[src(dx, X), dst(dy, Y)]
        rows.append(idx[src(dx, X), src(dy, Y)][ok])
        cols.append(idx[dst(dx, X), dst(dy, Y)][ok])
        wts.append(np.full(int(ok.sum()), SQRT2 if dx and dy else 1.0))
    return csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(X * Y, X * Y))


class Case:
    def __init__(self, corner_cutting: bool):
        self.blocked, self.map_name = load_map()
        self.corner_cutting = corner_cutting
        # the largest 4-connected component is reachable in both corner modes
        labels, _ = ndimage.label(~self.blocked)
        big = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        comp = np.argwhere(labels == big)
        rng = np.random.default_rng(SEED)
        cells = [tuple(map(int, c)) for c in comp[rng.choice(len(comp), 2 * N_USERS + 2, replace=False)]]
        users = tuple(User(cells[1 + k], cells[1 + N_USERS + k]) for k in range(N_USERS))
        self.instance = Instance(f"bench-{self.map_name}", cells[0], cells[-1], users, self.blocked, corner_cutting)
        self.indices = np.array([x * self.blocked.shape[1] + y for x, y in cells])
        self.graph = grid_csr(self.blocked, corner_cutting)

    def dijkstra(self):
        return shortest_paths(self.instance, method="dijkstra")

    def astar(self):
        return shortest_paths(self.instance, method="astar")

    def scipy_solve(self):
        return sp_dijkstra(self.graph, indices=self.indices, return_predecessors=True)

    def scipy_build_solve(self):
        g = grid_csr(self.blocked, self.corner_cutting)
        return sp_dijkstra(g, indices=self.indices, return_predecessors=True)

    def all_walks(self, layer):
        S = len(self.instance.spots)
        return [layer.walk(i, j) for i in range(S) for j in range(S)]


@pytest.fixture(scope="module", params=[False, True], ids=["no-corner-cutting", "corner-cutting"])
def case(request) -> Case:
    c = Case(request.param)
    # JIT warm-up (and a correctness guard: the three must agree before anything is timed)
    d, a = c.dijkstra(), c.astar()
    ref = c.scipy_solve()[0][:, c.indices]
    assert np.array_equal(d.dist, a.dist) and np.allclose(d.dist, ref, rtol=0, atol=1e-9)
    return c


def _group(benchmark, case: Case) -> None:
    benchmark.group = f"{case.map_name} 42 spots, corner_cutting={case.corner_cutting}"


def test_paths_dijkstra(benchmark, case):
    _group(benchmark, case)
    benchmark.pedantic(case.dijkstra, rounds=7, iterations=1, warmup_rounds=1)


def test_paths_astar(benchmark, case):
    _group(benchmark, case)
    benchmark.pedantic(case.astar, rounds=3, iterations=1)


def test_scipy_dijkstra_solve(benchmark, case):
    _group(benchmark, case)
    benchmark.pedantic(case.scipy_solve, rounds=5, iterations=1, warmup_rounds=1)


def test_scipy_dijkstra_build_and_solve(benchmark, case):
    _group(benchmark, case)
    benchmark.pedantic(case.scipy_build_solve, rounds=5, iterations=1)


def _median(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


_COMPILE_PROBE = """
import time, numpy as np
t0 = time.perf_counter()
from lavp_bench.model.instance import Instance, User
from lavp_bench.algorithms.paths import shortest_paths, distance_field
t1 = time.perf_counter()
b = np.zeros((6, 6), bool)
inst = Instance("p", (0, 0), (5, 5), (User((1, 1), (4, 2)),), b, False)
for m in ("dijkstra", "astar"):
    t = time.perf_counter(); shortest_paths(inst, m).walk(0, 3); print(m, time.perf_counter() - t)
t = time.perf_counter(); distance_field(b, (0, 0), True); print("distance_field", time.perf_counter() - t)
print("import", t1 - t0)
"""


def _probe(cache_dir: str) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True, check=True)
    return {k: float(v) for k, v in (line.split() for line in out.stdout.splitlines())}


def test_print_ratios(case, capsys):
    """Median wall times of a few repeats, the ratios, and the first-call compile cost."""
    t_dij = _median(case.dijkstra, 7)
    t_ast = _median(case.astar, 3)
    t_sp = _median(case.scipy_solve, 5)
    t_spb = _median(case.scipy_build_solve, 5)
    layer = case.dijkstra()
    t_walks = _median(lambda: case.all_walks(layer), 3)
    lines = [
        f"\n== path layer, {case.map_name} {case.blocked.shape[0]}x{case.blocked.shape[1]}, "
        f"{len(case.instance.spots)} spots, corner_cutting={case.corner_cutting} (medians) ==",
        f"  dijkstra (42 searches)        {t_dij * 1e3:9.1f} ms",
        f"  astar (42*41 searches)        {t_ast * 1e3:9.1f} ms   astar/dijkstra = {t_ast / t_dij:5.1f}x",
        f"  scipy dijkstra, solve only    {t_sp * 1e3:9.1f} ms   scipy/dijkstra = {t_sp / t_dij:5.1f}x",
        f"  scipy dijkstra, build + solve {t_spb * 1e3:9.1f} ms   (build+solve)/dijkstra = {t_spb / t_dij:5.1f}x",
        f"  all 42*42 walks from dijkstra {t_walks * 1e3:9.1f} ms (lazy reconstruction)",
        f"  auto = {AUTO_METHOD}",
    ]
    if not case.corner_cutting:  # once per run is enough
        with tempfile.TemporaryDirectory() as d:
            cold = _probe(d)
            warm = _probe(d)
        lines.append("  first call in a fresh process: cold numba cache / cached: "
                     + ", ".join(f"{k} {cold[k]:.2f} s / {warm[k]:.2f} s" for k in ("dijkstra", "astar", "distance_field")))
    with capsys.disabled():
        print("\n".join(lines))
    assert t_dij < 1.0, f"dijkstra path layer took {t_dij:.2f} s (> 1 s budget)"
    assert AUTO_METHOD == ("dijkstra" if t_dij <= t_ast else "astar")
