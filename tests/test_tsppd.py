"""Tests of lavp_bench.sets.tsppd: reading Grubhub TSPPD files, errors on malformed files, the converted
set in instances/tsppd-grubhub, and solvers on the resulting cost-matrix instances."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import TOY_TSPPD

from lavp_bench.model.errors import InstanceError
from lavp_bench.model.instance import load_instance, load_instances
from lavp_bench.model.route import check_route
from lavp_bench.model.solver import get_solver_class, solver_names
from lavp_bench.sets.tsppd import ATTRIBUTION, import_tsppd, read_tsppd

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "tsppdlib-grubhub"
CONVERTED = REPO / "instances" / "tsppd-grubhub"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"reference data {SHARED} not present")

GOOD = TOY_TSPPD.format(name="toy")


def write(tmp_path: Path, text: str, name: str = "toy.tsp") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def brute_force(costs: np.ndarray, start: int, end: int, users) -> float:
    """Best Hamiltonian path start -> ... -> end with every pick-up before its drop-off."""
    nodes = [n for u in users for n in (u.pickup, u.dropoff)]
    best = np.inf
    for perm in itertools.permutations(nodes):
        pos = {n: k for k, n in enumerate(perm)}
        if all(pos[u.pickup] < pos[u.dropoff] for u in users):
            route = [start, *perm, end]
            best = min(best, sum(costs[a, b] for a, b in zip(route[:-1], route[1:])))
    return float(best)


def test_read_toy(tmp_path):
    inst = read_tsppd(write(tmp_path, GOOD))
    assert inst.name == "toy" and not inst.is_grid and inst.n_users == 2 and inst.classic
    assert inst.start == 0 and inst.car_park == 1
    assert [(u.pickup, u.dropoff) for u in inst.users] == [(2, 3), (4, 5)]
    c = inst.costs
    assert c[2, 3] == c[3, 2] == 3 and c[5, 0] == c[0, 5] == 5
    assert np.all(c[:, 1] == 0) and np.all(c[1, :] == 0)  # classic keeps the file's matrix as it is
    assert inst.meta["end"] == "open" and "end_out_cost" not in inst.meta
    assert inst.meta["attribution"] == ATTRIBUTION and inst.meta["source"] == "toy.tsp"
    assert inst.meta["node_labels"] == ["+0", "-0", "+1", "-1", "+2", "-2"]
    assert inst.meta["edge_weights"] == "EXPLICIT LOWER_DIAG_ROW"


def test_read_toy_closure(tmp_path):
    inst = read_tsppd(write(tmp_path, GOOD), semantics="closure")
    c, m = inst.costs, inst.meta["end_out_cost"]
    assert not inst.classic and m == 5 * 9 + 1 and np.all(c[1, [0, 2, 3, 4, 5]] == m) and c[1, 1] == 0
    assert np.all(c[:, 1] == 0)  # open end: arriving is free


@pytest.mark.parametrize("edit, where, what", [
    (lambda t: t.replace("DIMENSION: 6\n", ""), "DIMENSION", "missing"),
    (lambda t: t.replace("DIMENSION: 6", "DIMENSION: six"), "DIMENSION", "integer"),
    (lambda t: t.replace("EXPLICIT", "EUC_3D"), "EDGE_WEIGHT_TYPE", "must be one of"),
    (lambda t: t.replace("EXPLICIT", "EUC_2D"), "EDGE_WEIGHT_SECTION", "computes the weights"),
    (lambda t: t.replace("LOWER_DIAG_ROW", "LOWER_DIAGONAL"), "EDGE_WEIGHT_FORMAT", "must be one of"),
    (lambda t: t.replace("DIMENSION: 6", "DIMENSION: 5"), "NODE_COORD_SECTION", "DIMENSION is 5 but 6"),
    (lambda t: t.replace("TYPE: TSP\n", "TYPE TSP\n"), "header", "line 2"),
    (lambda t: t.replace("5 0 8 6 1 0\n", "5 0 8 6 1\n"), "EDGE_WEIGHT_SECTION", "needs 21 weights, found 20"),
    (lambda t: t.replace("9 0 6 2 0", "9 0 x 2 0"), "EDGE_WEIGHT_SECTION", "line 12"),
    (lambda t: t.replace("+2 3 0\n", ""), "NODE_COORD_SECTION", "6 but 5 nodes"),
    (lambda t: t.replace("+2 3 0", "+1 3 0"), "NODE_COORD_SECTION", "listed twice"),
    (lambda t: t.replace("+2 -2\n", ""), "PRECEDENCE_SECTION", "+2 has no drop-off partner"),
    (lambda t: t.replace("+2 -2\n", "+2\n"), "PRECEDENCE_SECTION", "line 24: expected a pair"),
    (lambda t: t.replace("+2 -2\n", "+1 -1\n"), "PRECEDENCE_SECTION", "duplicate pair for +1"),
    (lambda t: t.replace("+2 -2\n", "+7 -7\n"), "PRECEDENCE_SECTION", "unknown node '+7'"),
    (lambda t: t.replace("+2 -2\n", "-2 +2\n"), "PRECEDENCE_SECTION", "expected '+i -i'"),
    (lambda t: t.replace("+2 -2\n", "+2 -1\n"), "PRECEDENCE_SECTION", "its own drop-off"),
    (lambda t: t.split("PRECEDENCE_SECTION")[0], "PRECEDENCE_SECTION", "section missing"),
])
def test_malformed(tmp_path, edit, where, what):
    path = write(tmp_path, edit(GOOD))
    with pytest.raises(InstanceError) as e:
        read_tsppd(path)
    msg = str(e.value)
    assert str(path) in msg and where in msg and what in msg, msg


def test_missing_file(tmp_path):
    with pytest.raises(InstanceError, match="cannot read"):
        read_tsppd(tmp_path / "nope.tsp")


def test_import_writes_loadable_files(tmp_path):
    src = write(tmp_path, GOOD)
    out = import_tsppd([src], tmp_path / "out").written
    assert out == [tmp_path / "out" / "toy.json"]
    a, b = load_instance(out[0]), read_tsppd(src)
    assert a.content_hash == b.content_hash and np.array_equal(a.costs, b.costs)
    assert json.loads(out[0].read_text())["costs"][2] == [4, 0, 0, 3, 6, 8]  # integers stay integers


@needs_shared
def test_shared_file():
    inst = read_tsppd(SHARED / "grubhub-02-0.tsp")
    assert inst.name == "grubhub-02-0" and inst.n_users == 2 and inst.costs.shape == (6, 6)
    assert inst.costs[2, 0] == 389 and inst.costs[5, 4] == 741
    big = read_tsppd(SHARED / "grubhub-15-3.tsp")
    assert big.n_users == 15 and big.costs.shape == (32, 32)


@needs_shared
def test_converted_set_matches_shared():
    files = sorted(SHARED.glob("*.tsp"))
    assert len(files) == 140
    for f in files[::13]:
        assert load_instance(CONVERTED / f"{f.stem}.json").content_hash == read_tsppd(f).content_hash


def test_converted_set_loads():
    insts = load_instances([CONVERTED])
    assert len(insts) == 140
    assert sorted({i.n_users for i in insts}) == list(range(2, 16))
    assert all(i.meta["attribution"] == ATTRIBUTION for i in insts)
    assert (CONVERTED / "README.md").is_file()


def test_grid_solvers_skip_matrix_instances():
    inst = load_instance(CONVERTED / "grubhub-03-0.json")
    for name in ("ompl", "visibility", "random"):
        if name in solver_names():
            cls = get_solver_class(name)
            assert cls.needs_grid and cls().skip(inst), name


def test_exact_on_matrix_instance():
    if "exact" not in solver_names():
        pytest.skip("solver 'exact' not registered")
    try:
        cls = get_solver_class("exact")
    except Exception as e:  # the module may not be written yet
        pytest.skip(f"solver 'exact' not loadable: {e}")
    inst = load_instance(CONVERTED / "grubhub-03-0.json")
    solver = cls()
    assert solver.skip(inst) is None
    out = solver.solve(inst, seed=0)
    chk = check_route(inst, out.walk)
    assert out.status == "ok" and chk.valid, chk.violation
    assert chk.distance == pytest.approx(brute_force(inst.costs, inst.start, inst.car_park, inst.users))



# tsppdlib's random-uniform random-002-00232.tsp (EUC_2D, -0 on +0: a closed tour)
RANDOM = """NAME: random-2-232
TYPE: TSP
COMMENT: size=2 seed=232
DIMENSION: 6
EDGE_WEIGHT_TYPE: EUC_2D
NODE_COORD_SECTION
+0 224 358
-0 224 358
+1 179 754
-1 738 117
+2 557 736
-2 144 640
PRECEDENCE_SECTION
+0 -0
+1 -1
+2 -2
EOF
"""


def test_euc_2d_closed_tour(tmp_path):
    inst = read_tsppd(write(tmp_path, RANDOM, "random.tsp"))
    c = inst.costs
    assert inst.meta["end"] == "closed" and inst.meta["edge_weights"] == "EUC_2D"
    # nint of the Euclidean distance, by hand: (224,358)-(179,754): sqrt(45^2 + 396^2) = 398.55 -> 399;
    # (224,358)-(144,640): sqrt(80^2 + 282^2) = 293.13 -> 293; (179,754)-(738,117): sqrt(718250) = 847.50 -> 847
    assert c[0, 2] == c[1, 2] == 399 and c[0, 5] == 293 and c[2, 3] == 847
    assert c[2, 1] == c[2, 0] and c[0, 1] == 0  # a real cost back into -0: the tour closes at the start
    best = brute_force(c, inst.start, inst.car_park, inst.users)
    out = get_solver_class("exact")().solve(inst, seed=0)
    assert check_route(inst, out.walk).distance == pytest.approx(best)


GRUBHUB_JSON = {"name": "grubhub-02-0", "comment": "size=2 instance=0", "nodes": ["+0", "-0", "+1", "-1", "+2", "-2"],
                "precedence": {"+0": "-0", "+1": "-1", "+2": "-2"},
                "edges": [[0, 0, 389, 792, 1357, 961], [0, 0, 0, 0, 0, 0], [389, 0, 0, 641, 1226, 1168],
                          [792, 0, 641, 0, 1443, 1490], [1357, 0, 1226, 1443, 0, 741], [961, 0, 1168, 1490, 741, 0]]}


def test_json_matches_tsp(tmp_path):
    """tsppdlib's README example in JSON form gives the shipped instance converted from the .tsp."""
    j = tmp_path / "g.json"
    j.write_text(json.dumps(GRUBHUB_JSON))
    a, b = read_tsppd(j), load_instance(CONVERTED / "grubhub-02-0.json")
    assert a.content_hash == b.content_hash and a.meta["end"] == "open" and a.meta["edge_weights"] == "json"


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d.pop("edges"), "edges", "missing"),
    (lambda d: d.update(extra=1), "extra", "unknown key"),
    (lambda d: d["edges"][2].__setitem__(3, -1), "edges[2][3]", "must be a number"),
    (lambda d: d["edges"][2].__setitem__(3, 10 ** 400), "edges[2][3]", "must be a number"),
    (lambda d: d["edges"][2].__setitem__(3, "7"), "edges[2][3]", "must be a number"),
    (lambda d: d["edges"].pop(), "edges", "6 x 6 matrix"),
    (lambda d: d["precedence"].pop("+2"), "precedence", "+2 has no drop-off partner"),
    (lambda d: d["precedence"].update({"+2": "-1"}), "precedence", "its own drop-off"),
    (lambda d: d["nodes"].__setitem__(5, "x"), "nodes", "+i or -i"),
    (lambda d: d.update(name=7), "name", "must be a string"),
])
def test_json_malformed(tmp_path, edit, field, words):
    doc = json.loads(json.dumps(GRUBHUB_JSON))
    edit(doc)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InstanceError) as e:
        read_tsppd(p)
    msg = str(e.value)
    assert str(p) in msg and f"'{field}'" in msg and words in msg, msg


@pytest.mark.parametrize("content", [b"NAME: caf\xe9\n", b'{"edges": ' + b"1" * 5000 + b"}", b"{nope"])
def test_unreadable_files_are_one_error(tmp_path, content):
    for suffix in (".tsp", ".json"):
        p = tmp_path / f"bad{suffix}"
        p.write_bytes(content)
        with pytest.raises(InstanceError) as e:
            read_tsppd(p)
        assert str(e.value).startswith(str(p))


@needs_shared
@pytest.mark.parametrize("name, classic, closure", [("grubhub-05-0", 4259, 4209), ("grubhub-07-2", 6966, 6924)])
def test_classic_optima_match_published_tours(name, classic, closure):
    """tsppdlib's instances/grubhub/png/NAME-optimal.png titles read 'optimal tour cost = 4259'
    (05-0) and '= 6966' (07-2). The shipped (classic) instance reaches them; closure goes below."""
    from lavp_bench.algorithms.paths import shortest_paths
    from lavp_bench.algorithms.sequencing import solve_sequence_dp

    inst = load_instance(CONVERTED / f"{name}.json")
    alt = read_tsppd(SHARED / f"{name}.tsp", semantics="closure")
    assert inst.classic and not alt.classic
    assert solve_sequence_dp(shortest_paths(inst).dist, inst.n_users)[0] == classic
    assert solve_sequence_dp(shortest_paths(alt).dist, alt.n_users)[0] == closure
