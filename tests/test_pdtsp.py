"""Tests of lavp_bench.sets.pdtsp (the literature's PDTSP text format and its .sol best-known
solutions), the instance's ``best_known`` field, its replay, and ``bks_gap_pct`` in rows."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lavp_bench as lb
from lavp_bench.harness.rows import _compare_best_known
from lavp_bench.harness.store import ResultStore, add_reference_columns
from lavp_bench.model.errors import InstanceError
from lavp_bench.model.instance import load_instance, parse_instance, schema
from lavp_bench.model.route import check_best_known, check_route
from lavp_bench.sets.pdtsp import import_pdtsp, read_pdtsp, with_best_known

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data" / "pdtsp"
SHARED = REPO.parent / "shared" / "data" / "pdtsp-literature"
SHIPPED = REPO / "instances" / "pdtsp-literature"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"reference data {SHARED} not present")

# 2 requests: location 2 is a delivery (of 4), 3 a pick-up (of 5)... positions are 1-based lines
TOY = """5
1 0 0
2 3 4 1 4
3 0 10 0 5
4 6 8 0 2
5 0 20 1 3
"""


def write(tmp_path: Path, text: str, name: str = "toy.txt", sol: dict | None = None) -> Path:
    p = tmp_path / name
    p.write_text(text)
    if sol is not None:
        p.with_suffix(".sol").write_text(json.dumps(sol))
    return p


def nint(a, b) -> float:
    return float(int(math.hypot(a[0] - b[0], a[1] - b[1]) + 0.5))


def test_toy_maps_locations_to_the_spot_order(tmp_path):
    inst = read_pdtsp(write(tmp_path, TOY))
    assert inst.classic and inst.n_users == 2 and inst.costs.shape == (6, 6)
    # pick-ups in file order (positions 3, 4 -> 0-based 2, 3), then their deliveries (5, 2 -> 4, 1), then the depot
    assert inst.meta["locations"] == [0, 2, 3, 4, 1, 0]
    xy = {0: (0, 0), 1: (3, 4), 2: (0, 10), 3: (6, 8), 4: (0, 20)}
    locs = inst.meta["locations"]
    for a in range(6):
        for b in range(6):
            want = 0.0 if locs[a] == locs[b] else nint(xy[locs[a]], xy[locs[b]])
            assert inst.costs[a, b] == want
    assert inst.costs[1, 5] == 10.0 and inst.costs[1, 2] == nint((6, 8), (0, 10)) == 6.0  # sqrt(40) = 6.32 -> 6
    assert inst.best_known is None  # no .sol beside it


def test_index_column_is_ignored_position_counts(tmp_path):
    """The RBO00 trap: a line numbered ``1`` again is still the location at its own position."""
    lines = TOY.splitlines()
    lines[3] = "1 0 10 0 5"  # position 3 claims index 1
    a, b = read_pdtsp(write(tmp_path, TOY, "a.txt")), read_pdtsp(write(tmp_path, "\n".join(lines) + "\n", "b.txt"))
    assert np.array_equal(a.costs, b.costs) and a.meta["locations"] == b.meta["locations"]


def test_real_index_trap_file_and_its_bks():
    """KROA99A numbers the line after 88 as ``1`` again; read by position its .sol replays to its cost."""
    text = (DATA / "KROA99A.PDT").read_text().splitlines()
    assert text[89].split()[0] == "1"  # the trap is there
    inst = read_pdtsp(DATA / "KROA99A.PDT")
    sol = json.loads((DATA / "KROA99A.sol").read_text())
    assert inst.n_users == 49 and inst.best_known.cost == sol["cost"]
    check = check_route(inst, list(inst.best_known.tour))
    assert check.valid and check.distance == sol["cost"]


def test_terminator_optional_and_nothing_after_it(tmp_path):
    a = read_pdtsp(write(tmp_path, TOY, "a.txt"))
    b = read_pdtsp(write(tmp_path, TOY + "-999\n", "b.txt"))
    assert np.array_equal(a.costs, b.costs)
    with pytest.raises(InstanceError, match=r"c\.txt: line 9: unexpected content after the '-999'"):
        read_pdtsp(write(tmp_path, TOY + "-999\n\n5 1 1 0 2\n", "c.txt"))
    with pytest.raises(InstanceError, match=r"line 6: expected 5 location lines after the count, found 4"):
        read_pdtsp(write(tmp_path, "\n".join(TOY.splitlines()[:5]) + "\n-999\n", "d.txt"))


@pytest.mark.parametrize("edit, message", [
    (lambda ls: ["4", *ls[1:]], r"line 1: the number of locations must be odd"),
    (lambda ls: [*ls[:2], "2 3 4 1", *ls[3:]], r"line 3: expected 'index x y type pair', got 4 fields"),
    (lambda ls: [*ls[:2], "2 3 x 1 4", *ls[3:]], r"line 3: coordinates must be numbers"),
    (lambda ls: [*ls[:2], "2 3 4 2 4", *ls[3:]], r"line 3: type must be 0 \(pick-up\) or 1 \(delivery\)"),
    (lambda ls: [*ls[:2], "2 3 4 1 9", *ls[3:]], r"line 3: pair must be the line position 2..5"),
    (lambda ls: [*ls[:2], "2 3 4 1 3", *ls[3:]], r"line 3: location 2 \(delivery\) names 3 as its partner"),
    (lambda ls: [*ls[:2], "2 3 4 0 4", *ls[3:]], r"location 2 \(pick-up\) names 4 as its partner, but location 4 is "
                                                 r"a pick-up"),
    (lambda ls: [*ls[:2], "2 nan 4 1 4", *ls[3:]], r"line 3: coordinates must be finite"),
])
def test_malformed_files_name_file_and_line(tmp_path, edit, message):
    p = write(tmp_path, "\n".join(edit(TOY.splitlines())) + "\n")
    with pytest.raises(InstanceError, match=message) as e:
        read_pdtsp(p)
    assert str(p) in str(e.value)


def test_sol_becomes_best_known_and_stays_out_of_the_hash(tmp_path):
    # route over file positions: depot, 3 (P1), 4 (P2), 2 (D2), 5 (D1), depot
    p = write(tmp_path, TOY)
    plain = read_pdtsp(p)
    tour = [0, 2, 3, 1, 4, 0]
    walk = [0, 1, 2, 4, 3, 5]
    cost = check_route(plain, walk).distance
    write(tmp_path, TOY, sol={"instance": "toy", "cost": cost, "route": tour})
    inst = read_pdtsp(p)
    assert inst.best_known.cost == cost and list(inst.best_known.tour) == walk
    assert inst.best_known.source == "toy.sol"
    assert inst.content_hash == plain.content_hash
    back = parse_instance(json.loads(json.dumps(inst.to_dict())))
    assert back.best_known == inst.best_known
    import jsonschema

    jsonschema.validate(inst.to_dict(), schema())


@pytest.mark.parametrize("sol, message", [
    ({"cost": 1, "route": [0, 2, 3, 1, 4, 0]}, r"field 'best_known.cost': states 1 but its tour measures"),
    ({"cost": 1, "route": [0, 1, 2, 3, 4, 0]}, r"field 'best_known.tour': tour fails the route check at step 1: "
                                               r"passes through node 4 \(D2\) before its pick-up"),
    ({"cost": 1, "route": [0, 2, 3, 1, 0]}, r"passes through the car park \(node 5\) with 1 user\(s\) not served"),
    ({"cost": 1, "route": [0, 2, 3, 1, 4, 2, 0]}, r"visits node 1 a second time"),
    ({"cost": 1, "route": [0, 2, 3, 1, 7, 0]}, r"field 'route\[4\]': must be a location position in 0..4"),
    ({"cost": -1, "route": [0, 0]}, r"field 'cost': must be a non-negative number"),
    ({"cost": 1, "route": [1, 2, 3, 4, 0]}, r"field 'route': the closed tour must start and end at the depot 0"),
    ({"instance": "prob5a", "cost": 1, "route": [0, 2, 3, 1, 4, 0]}, r"field 'instance': names instance 'prob5a', "
                                                                    r"not 'toy'"),
])
def test_bad_sol_is_refused_naming_the_sol_file(tmp_path, sol, message):
    p = write(tmp_path, TOY, sol=sol)
    with pytest.raises(InstanceError, match=message) as e:
        read_pdtsp(p)
    assert str(p.with_suffix(".sol")) in str(e.value)


def test_malformed_sol_json(tmp_path):
    p = write(tmp_path, TOY)
    p.with_suffix(".sol").write_text("{\"cost\": 3,")
    with pytest.raises(InstanceError, match=r"toy\.sol: malformed JSON at line 1"):
        read_pdtsp(p)


def test_best_known_in_an_instance_file_is_checked_for_structure(tmp_path):
    doc = read_pdtsp(write(tmp_path, TOY)).to_dict()
    doc["best_known"] = {"cost": 3, "tour": [0, 9], "source": "x"}
    with pytest.raises(InstanceError, match=r"field 'best_known.tour\[1\]': must be a node index in 0..5"):
        parse_instance(doc)
    doc["best_known"] = {"cost": 3, "tour": [0, 5]}
    with pytest.raises(InstanceError, match=r"field 'best_known': must be an object with exactly"):
        parse_instance(doc)
    doc["best_known"] = {"cost": 3, "tour": [0, 1, 3, 2, 4, 5], "source": "x"}  # valid tour, wrong cost
    with pytest.raises(InstanceError, match=r"best_known.cost.*states 3 but its tour measures"):
        check_best_known(parse_instance(doc))


def test_dumitrescu_bks_replays_and_exact_proves_it():
    inst = read_pdtsp(DATA / "prob5a.txt")
    assert inst.n_users == 5 and check_best_known(inst).distance == 3585
    res = lb.solve(inst, "exact")
    assert res.row["status"] == "ok" and res.row["proven_optimal"] and res.row["distance"] == 3585
    assert "new_best_known" not in (res.row["stats"] or {})


def test_import_writes_instances_with_bks_and_reports_bad_files(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(DATA / "prob5a.txt", src)
    shutil.copy(DATA / "prob5a.sol", src)
    bad = write(src, TOY, "bad.txt", sol={"cost": 1, "route": [0, 2, 3, 1, 4, 0]})
    result = import_pdtsp([src], tmp_path / "out")
    assert [p.name for p in result.written] == ["prob5a.json"]
    assert len(result.failed) == 1 and str(bad.with_suffix(".sol")) in str(result.failed[0])
    inst = load_instance(result.written[0])
    assert inst.best_known.cost == 3585 and check_best_known(inst).distance == 3585
    cli = subprocess.run([sys.executable, "-m", "lavp_bench.cli", "import", "pdtsp", str(src), "--out",
                          str(tmp_path / "out2")], capture_output=True, text=True)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr
    assert cli.stderr.count("lavp-bench: error:") == 1 and "bad.sol" in cli.stderr and "states 1" in cli.stderr
    assert "wrote 1 instance" in cli.stdout


def test_new_best_known_flag_and_bks_gap(tmp_path):
    """A BKS worse than the optimum: exact's tour is below it (flagged, kept); rows carry bks_gap_pct."""
    plain = read_pdtsp(write(tmp_path, TOY))
    walks = [[0, 1, 2, 3, 4, 5], [0, 1, 2, 4, 3, 5], [0, 2, 4, 1, 3, 5], [0, 1, 3, 2, 4, 5]]
    worst = max(walks, key=lambda w: check_route(plain, w).distance)
    inst = with_best_known(plain, check_route(plain, worst).distance, worst, source="test")
    db = tmp_path / "runs.db"
    lb.run_sweep([inst], ["exact", "insertion"], db, workers=0, progress=False)
    with ResultStore(db, create=False) as s:
        rows = {r["solver"]: r for r in s.rows(with_walk=True)}
    ex = rows["exact"]
    assert ex["bks"] == inst.best_known.cost and ex["distance"] < ex["bks"]
    assert ex["bks_gap_pct"] == pytest.approx(100 * (ex["distance"] - ex["bks"]) / ex["bks"]) and ex["bks_gap_pct"] < 0
    assert ex["stats"]["new_best_known"] is True and "new best-known solution" in ex["message"]
    assert check_route(inst, ex["walk"]).distance == ex["distance"]  # the new tour is kept (decoded by the store)
    df = lb.read_runs(db)
    assert df["bks_gap_pct"].dtype == np.float64 and df["bks_gap_pct"].notna().all()
    from lavp_bench.reports.markdown import summary_by_solver

    with ResultStore(db, create=False) as s:
        md = summary_by_solver(s.rows())
    header = next(line for line in md.splitlines() if line.startswith("| solver"))
    exact_line = next(line for line in md.splitlines() if line.startswith("| exact"))
    assert header.rstrip(" |").endswith("mean gap to BKS %")
    assert exact_line.rstrip(" |").endswith(f"{ex['bks_gap_pct']:.2f}")


def test_bks_gap_columns_from_reference_rows():
    row = {"instance_hash": "h", "distance_kind": "matrix", "status": "ok", "distance": 110.0, "is_reference": False}
    out = add_reference_columns([dict(row), dict(row, status="timeout", distance=None)], best_known={"h": 100.0})
    assert out[0]["bks"] == 100.0 and out[0]["bks_gap_pct"] == pytest.approx(10.0)
    assert out[1]["bks"] == 100.0 and out[1]["bks_gap_pct"] is None
    assert add_reference_columns([dict(row)])[0]["bks_gap_pct"] is None  # no BKS: no gap


def test_a_proof_above_the_best_known_tour_is_a_suite_error():
    row = {"status": "ok", "proven_optimal": True, "message": None, "stats": {}}
    _compare_best_known(row, 100.0, 101.0)
    assert row["status"] == "error" and row["message"].startswith("SUITE ERROR") and not row["proven_optimal"]
    fine = {"status": "ok", "proven_optimal": True, "message": None, "stats": {}}
    _compare_best_known(fine, 100.0, 100.0)
    assert fine["status"] == "ok" and fine["message"] is None


def test_shipped_literature_instances_carry_replayable_bks():
    files = sorted(SHIPPED.rglob("*.json"))
    assert len([f for f in files if f.parent.name == "Dumitrescu"]) == 35
    for f in files:
        inst = load_instance(f)
        assert inst.classic and check_best_known(inst).distance == inst.best_known.cost


@needs_shared
def test_shipped_instances_equal_a_fresh_import(tmp_path):
    for f in sorted(SHIPPED.rglob("*.json"))[:6]:
        shipped = load_instance(f)
        src = next(SHARED.rglob(shipped.meta["source"]))
        fresh = read_pdtsp(src)
        assert fresh.content_hash == shipped.content_hash and fresh.best_known == shipped.best_known


@settings(max_examples=80, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(lines=st.lists(st.text(alphabet="0123456789 .-\nx", max_size=30), max_size=12))
def test_reader_raises_only_instance_errors(lines):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "h.txt"
        path.write_text("\n".join(lines))
        try:
            read_pdtsp(path)
        except InstanceError as e:
            assert str(path) in str(e) and "\n" not in str(e)
