"""Tests of the city set (instances/city): it loads, its maps are the Moving AI city maps, the
shortest-path layer agrees with an independent Dijkstra under the maps' own convention (no corner
cutting) and under the paper's, malformed ``.map`` files are clean errors, OMPL and the
visibility graph behave on a city crop, and grid-only solvers record ``skipped`` on a TSPPD
cost-matrix instance through the harness."""

from __future__ import annotations

import heapq
import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import write_map
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.cli import main
from lavp_bench.harness import run_sweep
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.instance import load_instance, load_instances, read_movingai
from lavp_bench.reports.markdown import markdown_report
from lavp_bench.sets.generate import crop_center, draw_instance

REPO = Path(__file__).resolve().parents[1]
CITY = REPO / "instances" / "city"
MAPS = ("Berlin_1_256", "Boston_0_256", "Paris_1_256")
SHARED = REPO.parent / "shared" / "data" / "movingai"
ROOT2 = math.sqrt(2.0)


# ------------------------------------------------------------------------------ the shipped set


def test_city_set_loads():
    insts = load_instances([CITY])
    assert len(insts) == 48  # 3 maps x 2 conventions x N in {5, 10, 20, 50} x 2
    got = {(i.meta["map"], i.corner_cutting, i.n_users) for i in insts}
    assert got == {(f"{m}.map", cc, n) for m in MAPS for cc in (True, False) for n in (5, 10, 20, 50)}
    assert all(i.shape == (256, 256) for i in insts)
    assert len({(i.name, i.content_hash) for i in insts}) == 48
    for i in insts:
        assert np.array_equal(i.blocked, read_movingai(CITY / "maps" / i.meta["map"]))


def test_city_files_reference_the_shipped_maps():
    for f in sorted(CITY.rglob("*.json")):
        doc = json.loads(f.read_text())
        rel = doc["grid"]["movingai"]
        assert rel == f"../maps/{doc['meta']['map']}" and (f.parent / rel).is_file(), f
    assert sum(f.stat().st_size for f in CITY.rglob("*.json")) < 400_000  # maps are referenced, not inlined
    readme = (CITY / "README.md").read_text()
    assert "Moving AI" in readme and "OpenStreetMap" in readme and "Sturtevant" in readme


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"reference data {SHARED} not present")
@pytest.mark.parametrize("name", MAPS)
def test_shipped_maps_are_the_shared_ones(name):
    assert (CITY / "maps" / f"{name}.map").read_bytes() == (SHARED / f"{name}.map").read_bytes()


# -------------------------------------------------------------------- shortest paths vs Dijkstra


def legal_steps(blocked: np.ndarray, corner_cutting: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every legal move of the 8-connected grid as flat (from, to, cost) arrays, written out
    independently of lavp_bench.model.grid: a diagonal without corner cutting needs both cells it
    squeezes between free."""
    X, Y = blocked.shape
    free = np.pad(~blocked, 1, constant_values=False)  # a ring of obstacles: no bounds checks
    xs, ys = np.mgrid[1:X + 1, 1:Y + 1]
    src, dst, cost = [], [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            if dx == dy == 0:
                continue
            ok = free[xs, ys] & free[xs + dx, ys + dy]
            if dx and dy and not corner_cutting:
                ok &= free[xs + dx, ys] & free[xs, ys + dy]
            a = ((xs - 1) * Y + (ys - 1))[ok]
            src.append(a)
            dst.append(a + dx * Y + dy)
            cost.append(np.full(a.size, ROOT2 if dx and dy else 1.0))
    return np.concatenate(src), np.concatenate(dst), np.concatenate(cost)


def heap_dijkstra(blocked: np.ndarray, source, corner_cutting: bool) -> dict:
    """Plain-Python Dijkstra over the grid cells (lazy-deletion heap)."""
    X, Y = blocked.shape
    dist = {source: 0.0}
    heap = [(0.0, source)]
    done = set()
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) in done:
            continue
        done.add((x, y))
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nx, ny = x + dx, y + dy
                if (dx == dy == 0) or not (0 <= nx < X and 0 <= ny < Y) or blocked[nx, ny]:
                    continue
                if dx and dy and not corner_cutting and (blocked[nx, y] or blocked[x, ny]):
                    continue
                nd = d + (ROOT2 if dx and dy else 1.0)
                if nd < dist.get((nx, ny), math.inf):
                    dist[(nx, ny)] = nd
                    heapq.heappush(heap, (nd, (nx, ny)))
    return dist


def sparse_dijkstra(blocked: np.ndarray, sources, corner_cutting: bool) -> np.ndarray:
    """scipy's Dijkstra on an explicit sparse graph (no dense matrix: zeros would mean 'no edge')."""
    Y = blocked.shape[1]
    rows, cols, w = legal_steps(blocked, corner_cutting)
    n = blocked.size
    graph = coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    return csgraph_dijkstra(graph, directed=True, indices=[x * Y + y for x, y in sources])


@pytest.mark.parametrize("folder, corner_cutting", [("Berlin_1_256-nocc", False), ("Paris_1_256-nocc", False),
                                                    ("Boston_0_256", True)])
def test_shortest_paths_match_independent_dijkstra(folder, corner_cutting):
    inst = load_instance(CITY / folder / f"{folder}-n05-00.json")
    assert inst.corner_cutting is corner_cutting
    layer = shortest_paths(inst)
    spots = [tuple(s) for s in inst.spots]
    Y = inst.shape[1]
    ref = sparse_dijkstra(inst.blocked, spots, corner_cutting)
    flat = [x * Y + y for x, y in spots]
    np.testing.assert_allclose(layer.dist, ref[:, flat], rtol=1e-12, atol=0)
    # the graph built above is itself checked against a plain-Python search from one spot
    for i in (0,):
        d = heap_dijkstra(inst.blocked, spots[i], corner_cutting)
        assert [d[s] for s in spots] == pytest.approx(list(layer.dist[i]), rel=1e-12)
    # the walks behind the distances are legal under the instance's own convention and as long
    src, dst, _ = legal_steps(inst.blocked, corner_cutting)
    steps = set(zip(src.tolist(), dst.tolist()))
    for i, j in ((0, 1), (3, 8), (len(spots) - 2, len(spots) - 1)):
        walk = layer.walk(i, j)
        assert walk[0] == spots[i] and walk[-1] == spots[j]
        length = 0.0
        for a, b in zip(walk[:-1], walk[1:]):
            assert max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 and not inst.blocked[b]
            assert (a[0] * Y + a[1], b[0] * Y + b[1]) in steps, (a, b)
            length += ROOT2 if a[0] != b[0] and a[1] != b[1] else 1.0
        assert length == pytest.approx(layer.dist[i, j], rel=1e-12)


def test_no_corner_cutting_is_never_shorter():
    """The same spots under both conventions: forbidding the squeeze can only lengthen paths."""
    inst = load_instance(CITY / "Berlin_1_256-nocc" / "Berlin_1_256-nocc-n05-01.json")
    strict = shortest_paths(inst).dist
    loose = shortest_paths(inst.__class__(inst.name, inst.start, inst.car_park, inst.users, inst.blocked, True)).dist
    assert np.all(loose <= strict + 1e-9) and np.all(np.isfinite(strict))


# ---------------------------------------------------------------------------- map importer errors


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    return (rc, *capsys.readouterr())


@pytest.mark.parametrize("text, words", [
    ("type octile\nheight 3\nwidth 4\nmap\n....\n....\n", "expected 3 map rows"),
    ("type octile\nheight 2\nwidth 4\nmap\n....\n..?.\n", "unknown terrain '?'"),
    ("type octile\nwidth 4\nmap\n....\n", "height"),
    ("type octile\nheight 2\nwidth 4\nmap\n....\n.....\n", "map row 1 has 5 characters"),
    ("type octile height 2\n", "bad header line"),
])
def test_generate_on_malformed_map_is_a_clean_error(tmp_path, capsys, text, words):
    bad = tmp_path / "bad.map"
    bad.write_text(text)
    rc, out, err = cli(capsys, "generate", "--map", bad, "--users", "1", "--count", "1", "--out", tmp_path / "out")
    assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert str(bad) in err and words in err, err
    assert not (tmp_path / "out").exists()


def test_generate_on_a_map_writes_a_reference(tmp_path, capsys):
    path = write_map(tmp_path / "maps" / "ring.map", ["@@@@@@", "@....@", "@.@@.@", "@....@", "@@@@@@"])
    rc, out, _ = cli(capsys, "generate", "--map", path, "--users", "2", "--count", "3", "--seed", "1",
                     "--no-corner-cutting", "--out", tmp_path / "set")
    assert rc == 0 and out.startswith("wrote 3 instances")
    files = sorted((tmp_path / "set").glob("*.json"))
    assert all('"movingai": "../maps/ring.map"' in f.read_text() for f in files)
    insts = load_instances(files)
    assert all(not i.corner_cutting and i.n_users == 2 for i in insts)
    assert all(not i.blocked[s] for i in insts for s in i.spots)


# ----------------------------------------------------------------------- continuous layer on a city


def test_ompl_and_visibility_on_a_city_crop(tmp_path):
    pytest.importorskip("ompl")
    crop, _ = crop_center(read_movingai(CITY / "maps" / "Boston_0_256.map"), 24)
    inst = draw_instance(crop, 2, np.random.default_rng(3), name="boston-crop24", corner_cutting=False)
    db = tmp_path / "runs.db"
    summary = run_sweep([inst], ["exact", "visibility", "ompl:planner=bitstar,time=0.2"], db, workers=0, progress=False)
    assert summary.by_status == {"ok": 3}, summary
    with ResultStore(db) as store:
        rows = {r["solver"]: r for r in store.rows()}
    exact, vis, ompl = rows["exact"], rows["visibility"], rows["ompl"]
    # "ok" means the harness replayed OMPL's polyline through the continuous route check
    assert ompl["distance_kind"] == vis["distance_kind"] == "continuous" and exact["distance_kind"] == "grid"
    assert vis["distance"] <= exact["distance"] + 1e-9  # any-angle optimum never longer than the grid's
    assert ompl["distance"] >= vis["distance"] - 1e-6  # nor is a sampled path shorter than it
    assert ompl["optimum_kind"] == "proven" and ompl["gap_pct"] >= -1e-7


@pytest.mark.parametrize("folder", ["Berlin_1_256", "Berlin_1_256-nocc"])
def test_visibility_never_longer_than_grid_on_city_maps(folder):
    from lavp_bench.harness import solve

    inst = load_instance(CITY / folder / f"{folder}-n05-00.json")
    grid, cont = solve(inst, "exact"), solve(inst, "visibility")
    assert grid.status == cont.status == "ok"
    assert cont.distance <= grid.distance + 1e-9
    assert cont.row["proven_optimal"] and grid.row["proven_optimal"]


# ------------------------------------------------------------------------ skipped rows on a matrix


def test_grid_only_solvers_record_skipped_on_a_tsppd_instance(tmp_path):
    inst = load_instance(REPO / "instances" / "tsppd-grubhub" / "grubhub-03-0.json")
    specs = ["random", "visibility", "ompl", "dlaco", "exact", "ortools:time_limit=0.1", "dlaco:paths=exact"]
    db = tmp_path / "runs.db"
    summary = run_sweep([inst], specs, db, workers=1, progress=False)
    assert summary.by_status == {"skipped": 4, "ok": 3}, summary
    with ResultStore(db) as store:
        rows = {(r["solver"], r["params"] or ""): r for r in store.rows()}
    for name in ("random", "visibility", "ompl"):
        r = rows[(name, "")]
        assert r["status"] == "skipped" and "needs a grid" in r["message"] and inst.name in r["message"], r
        assert r["distance"] is None and r["gap_pct"] is None and r["grid"] == "matrix-8"
    assert rows[("dlaco", "")]["status"] == "skipped" and "paths=exact" in rows[("dlaco", "")]["message"]
    ex = rows[("exact", "")]
    assert ex["status"] == "ok" and ex["proven_optimal"] and ex["distance_kind"] == "matrix"
    for key in (("ortools", "time_limit=0.1"), ("dlaco", "paths=exact")):
        assert rows[key]["status"] == "ok" and rows[key]["optimum_kind"] == "proven" and rows[key]["gap_pct"] >= -1e-9
    report = markdown_report(list(rows.values()))
    assert "Runs that did not finish" not in report  # skipped is a decision, not a failure
