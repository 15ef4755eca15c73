"""Walks stored compactly (issue 20 item 3): the codec of lavp_bench.model.walks round-trips every walk
exactly, old dbs' JSON walks read the same, workers send the compact walk with their route check (the
driver never expands it), and ``show`` refuses a walk too long to draw with one error."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from helpers import EMPTY5, make_grid
from hypothesis import given, settings
from hypothesis import strategies as st

from lavp_bench.harness.record import RUN_COLUMNS
from lavp_bench.harness.rows import make_row, settle
from lavp_bench.harness.store import ResultStore
from lavp_bench.harness.tasks import Outcome, RunTask
from lavp_bench.model.solver import SolverOutput, parse_spec
from lavp_bench.model.walks import PREFIX, decode_walk, encode_walk, is_compact, walk_cells

_n = iter(range(10**6))


def row(walk, **extra) -> dict:
    r = {"instance": "i", "instance_hash": "h", "n_users": 1, "grid": "5x5", "solver": "s", "params": "",
         "seed": 0, "status": "ok", "distance": 1.0, "distance_kind": "grid", "run_key": f"k{next(_n)}",
         "walk": walk}
    r.update(extra)
    return r


def json_round_trip(walk):
    """What the old store gave back: the walk through JSON."""
    return json.loads(json.dumps(walk, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


STEPS = st.sampled_from([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])


@st.composite
def grid_walks(draw):
    x, y = draw(st.integers(-10**6, 10**6)), draw(st.integers(-10**6, 10**6))
    walk = [[x, y]]
    for dx, dy in draw(st.lists(STEPS, max_size=300)):
        x, y = x + dx, y + dy
        walk.append([x, y])
    return walk


ANY_WALK = st.one_of(
    grid_walks(),
    st.lists(st.integers(-2**70, 2**70)),  # node indices, big ints
    st.lists(st.lists(st.integers(-5, 5), min_size=0, max_size=3)),  # ragged, jumps, wrong arity
    st.lists(st.tuples(st.floats(allow_nan=False, allow_infinity=False), st.floats(allow_nan=False,
                                                                                   allow_infinity=False))),
    st.lists(st.lists(st.booleans(), min_size=2, max_size=2)),
    st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3))),
)


@settings(max_examples=300, deadline=None)
@given(ANY_WALK)
def test_every_walk_reads_back_exactly_as_json_gave_it(walk):
    text = encode_walk(walk)
    back = decode_walk(text)
    assert back == json_round_trip(walk)
    assert [type(v) for c in back if isinstance(c, list) for v in c] == \
        [type(v) for c in json_round_trip(walk) if isinstance(c, list) for v in c]  # 1 stays 1, 1.0 stays 1.0


@settings(max_examples=200, deadline=None)
@given(grid_walks())
def test_a_grid_walk_is_compact_and_knows_its_length(walk):
    text = encode_walk(walk)
    assert is_compact(text) and text.startswith(PREFIX) and walk_cells(text) == len(walk)
    assert decode_walk(text) == walk
    assert decode_walk(encode_walk(np.asarray(walk))) == walk  # arrays and tuples as solvers return them
    assert decode_walk(encode_walk([tuple(c) for c in walk])) == walk


@pytest.mark.parametrize("walk", [[[-2**63, 0], [2**63 - 1, 0]], [[2**63, 0], [2**63, 1]], [[2**53, 0], [2**53, 1]],
                                  np.array([[0, 0], [2**64 - 1, 0]], dtype=np.uint64)])
def test_extreme_ints_never_wrap(walk):
    assert decode_walk(encode_walk(walk)) == json_round_trip(walk)


def test_a_long_corridor_walk_is_small():
    walk = [[0, y] for y in range(100_000)] + [[x, 99_999] for x in range(1, 100_000)]
    text = encode_walk(walk)
    assert len(text) < len(json.dumps(walk)) / 1000
    assert decode_walk(text) == walk


@pytest.mark.parametrize("damaged", [PREFIX + "3;0,0;AAAA", PREFIX + "x;0,0;", PREFIX + "2;0,0;!!",
                                     PREFIX + "1000000000000;0,0;eJwDAAAAAAE=",  # states more than it holds
                                     encode_walk([[0, 0], [0, 1], [0, 2]])[:-4] + "AAAA"])
def test_a_damaged_compact_walk_is_a_value_error(damaged):
    with pytest.raises(ValueError):
        decode_walk(damaged)


def test_a_damaged_compact_walk_in_the_db_is_one_store_error(tmp_path):
    from lavp_bench.model.errors import StoreError

    with ResultStore(tmp_path / "d.db") as s:
        s.add_run(row([[0, 0], [0, 1]]))
        s.conn.execute("UPDATE runs SET walk = ?", (PREFIX + "9;0,0;AAAA",))
        s.conn.commit()
        with pytest.raises(StoreError, match="column walk"):
            s.rows(with_walk=True)


def test_the_store_keeps_grid_walks_compact_and_others_as_json(tmp_path):
    grid_walk = [[0, 0], [0, 1], [1, 2], [1, 2]]
    with ResultStore(tmp_path / "c.db") as s:
        s.add_run(row(grid_walk))
        s.add_run(row([0, 3, 1], distance_kind="matrix"))
        s.add_run(row([[0.5, 0.25], [1.0, 2.0]], distance_kind="continuous"))
        stored = [r[0] for r in s.conn.execute("SELECT walk FROM runs ORDER BY id")]
        got = [r["walk"] for r in s.rows(with_walk=True)]
    assert is_compact(stored[0]) and stored[1:] == ["[0,3,1]", "[[0.5,0.25],[1.0,2.0]]"]
    assert got == [grid_walk, [0, 3, 1], [[0.5, 0.25], [1.0, 2.0]]]


def test_a_db_written_the_old_way_reads_identically(tmp_path):
    """A db whose walks are JSON text (every db before the compact walk) reads exactly as before."""
    walks = [[[0, 0], [0, 1], [1, 1]], [0, 2, 1], [[0.5, 0.5], [2.0, 1.0]], [[0, 0], [3, 3]]]
    path = tmp_path / "old.db"
    with ResultStore(path) as s:
        for w in walks:
            s.add_run(row(None))
    con = sqlite3.connect(path)
    for i, w in enumerate(walks, 1):  # the old writer: compact JSON text in the walk column
        con.execute("UPDATE runs SET walk = ? WHERE id = ?", (json.dumps(w, separators=(",", ":")), i))
    con.commit()
    con.close()
    with ResultStore(path, create=False) as s:
        assert [r["walk"] for r in s.rows(with_walk=True)] == walks
    from lavp_bench.reports.frame import read_runs

    assert read_runs(path, with_walk=True)["walk"].tolist() == walks


def _corridor_task(length: int = 5):
    inst = make_grid(["." * length], [0, 0], [0, length - 1], [([0, 1], [0, length - 2])])
    return RunTask(inst, parse_spec("exact"), 0), inst


def test_settle_checks_in_the_worker_and_the_row_is_the_same():
    """A worker's compact walk plus its route check make exactly the row the driver made from the
    walk itself (what changes is only where the check runs and what crosses the pipe)."""
    task, inst = _corridor_task(6)
    walk = [(0, y) for y in range(6)]
    out = SolverOutput(walk, prep_s=0.1, solve_s=0.2, claimed_distance=5.0)
    here = make_row(task, Outcome(out, 0.5))
    settled = settle(task, Outcome(out, 0.5))
    assert settled.output.walk == [] and is_compact(settled.walk) and settled.check.valid
    there = make_row(task, settled)
    for c in RUN_COLUMNS:
        if c not in ("walk", "created_at"):
            assert there.get(c) == here.get(c), c
    assert decode_walk(there["walk"]) == here["walk"] == [[0, y] for y in range(6)]
    assert here["distance"] == there["distance"] == 5.0 and there["status"] == "ok"


def test_settle_keeps_an_invalid_walk_invalid():
    task, _ = _corridor_task(6)
    bad = SolverOutput([(0, 0), (0, 2), (0, 3), (0, 4), (0, 5)])  # a jump: kept as JSON, fails the check
    r = make_row(task, settle(task, Outcome(bad, 0.1)))
    assert r["status"] == "invalid" and "illegal move" in r["message"]
    assert decode_walk(r["walk"]) == [[0, 0], [0, 2], [0, 3], [0, 4], [0, 5]]


def test_a_sweep_through_workers_stores_the_compact_walk(tmp_path):
    from lavp_bench.harness.sweep import run_sweep

    inst = make_grid(EMPTY5, [0, 0], [4, 4], [([0, 4], [4, 0])])
    db = tmp_path / "w.db"
    run_sweep([inst], ["exact"], seeds=[0], db=db, workers=1, progress=False)
    with ResultStore(db, create=False) as s:
        (text,) = s.conn.execute("SELECT walk FROM runs").fetchone()
        (r,) = s.rows(with_walk=True)
    assert is_compact(text) and r["status"] == "ok"
    assert decode_walk(text) == r["walk"] and r["walk"][0] == [0, 0] and r["walk"][-1] == [4, 4]
    assert r["distance"] == pytest.approx(4 + 4 + 4 * 2**0.5)  # (0,0)->(0,4)->(4,0)->(4,4): 4 + 4*sqrt2 + 4


def test_show_refuses_a_walk_too_long_to_draw(tmp_path, monkeypatch, capsys):
    from lavp_bench.cli import main as cli_main
    from lavp_bench.commands import show

    inst = make_grid(["." * 40], [0, 0], [0, 39], [([0, 1], [0, 38])])
    path = tmp_path / "line.json"
    path.write_text(json.dumps(inst.to_dict()))
    db = tmp_path / "s.db"
    with ResultStore(db) as s:
        s.add_instance(inst)
        s.add_run(row([[0, y] for y in range(40)], instance_hash=inst.content_hash, instance=inst.name,
                      solver="exact", distance=39.0))
    monkeypatch.setattr(show, "MAX_SHOW_CELLS", 10)
    assert cli_main(["show", str(path), "--db", str(db), "--out", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err
    assert "40 cells" in err and "Traceback" not in err and not (tmp_path / "s.png").exists()
    monkeypatch.setattr(show, "MAX_SHOW_CELLS", 1000)
    assert cli_main(["show", str(path), "--db", str(db), "--out", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").stat().st_size > 0


def test_the_driver_receives_the_compact_walk_and_the_check_not_the_cells():
    """What crosses the pipe from a worker: the walk's stored text and the route check (the driver's
    memory is the answer's size however long the walk is)."""
    from lavp_bench.harness.workers import ProcessExecutor

    inst = make_grid(["." * 30], [0, 0], [0, 29], [([0, 1], [0, 28])])
    ex = ProcessExecutor(1)
    try:
        ((task, outcome),) = list(ex.run([RunTask(inst, parse_spec("exact"), 0)], time_limit=60))
    finally:
        ex.close()
    assert outcome.output.walk == [] and is_compact(outcome.walk) and walk_cells(outcome.walk) == 30
    assert outcome.check.valid and outcome.check.distance == 29.0
    r = make_row(task, outcome)
    assert r["status"] == "ok" and r["distance"] == 29.0 and decode_walk(r["walk"]) == [[0, y] for y in range(30)]
