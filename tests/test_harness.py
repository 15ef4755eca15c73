"""Tests of lavp_bench.harness (and the solver specs it runs): sweeps in process and in worker
processes, every row status (ok, invalid, incomplete, error, timeout, skipped), reproducibility,
deterministic solvers, resume and --retry-failed.

Fake solvers live in ``tests/fake_core_solvers.py`` (registered per test by the ``fake_solvers``
fixture); worker processes import that module by the name the driver resolved (the harness's own
hook for registered solvers).
Crash / abort / hang / SIGINT cases of the workers are tests/test_faults.py's.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import fake_core_solvers as fakes
import pytest
from helpers import make_matrix

from lavp_bench.harness import (
    Outcome,
    ProcessExecutor,
    RunTask,
    execute,
    make_row,
    plan_runs,
    run_key,
    run_sweep,
    solve,
)
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.errors import SolverSpecError
from lavp_bench.model.route import check_route
from lavp_bench.model.solver import (
    SolverOutput,
    SolverSpec,
    describe_options,
    get_solver_class,
    parse_spec,
    register,
    solver_names,
)

pytestmark = pytest.mark.usefixtures("fake_solvers")

# ------------------------------------------------------------------------------ solver specs


def test_spec_without_options():
    s = parse_spec("random")
    assert s == SolverSpec("random") and s.params == () and s.params_str == "" and str(s) == "random"


def test_spec_canonical_sorted_order_and_types():
    a = parse_spec("random:walks=20,max_steps=100")
    b = parse_spec(" random:max_steps=100 , walks=20 ")
    assert a == b and a.params == (("max_steps", 100), ("walks", 20))
    assert a.params_str == "max_steps=100,walks=20" and str(a) == "random:max_steps=100,walks=20"
    assert parse_spec(str(a)) == a
    solver = a.build()
    assert solver.options.walks == 20 and solver.options.max_steps == 100


def test_spec_defaults_are_dropped():
    assert parse_spec("random:walks=500") == parse_spec("random")  # 500 is the default
    assert parse_spec("random:walks=500,max_steps=7").params_str == "max_steps=7"
    assert parse_spec("fake-options:limit=none,flag=false,mode=fast").params == ()


@pytest.mark.parametrize("text,words", [
    ("nope", ["unknown solver 'nope'", "random"]),
    ("random:speed=3", ["no option 'speed'", "walks", "max_steps"]),
    ("random:walks", ["'walks'", "needs a value"]),
    ("random:walks=abc", ["option 'walks'", "expected int", "'abc'"]),
    ("random:walks=1.5", ["expected int", "'1.5'"]),
    ("random:walks=0", ["at least 1"]),  # the Options dataclass's own range check
    ("fake-options:flag=maybe", ["option 'flag'", "expected bool"]),
    ("fake-options:mode=medium", ["'medium' is not one of fast, slow"]),
    ("fake-options:level=4", ["not one of 1, 2, 3"]),
    ("fake-options:limit=abc", ["option 'limit'", "'abc'"]),
    ("fake-options:either=x", ["option 'either'"]),
    ("fake-options:ratio=-1", ["ratio must be non-negative"]),
])
def test_bad_specs(text, words):
    with pytest.raises(SolverSpecError) as e:
        parse_spec(text)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_spec_option_types():
    s = parse_spec("fake-options:mode=slow,level=2,limit=5,ratio=0.25,flag=yes,label=hello,either=2")
    assert dict(s.params) == {"mode": "slow", "level": 2, "limit": 5, "ratio": 0.25, "flag": True,
                              "label": "hello", "either": 2}
    assert type(dict(s.params)["either"]) is int
    assert s.params_str == "either=2,flag=true,label=hello,level=2,limit=5,mode=slow,ratio=0.25"
    assert parse_spec(str(s)) == s
    assert dict(parse_spec("fake-options:either=2.5").params)["either"] == 2.5
    for raw in ("true", "1", "on", "YES"):
        assert dict(parse_spec(f"fake-options:flag={raw}").params) == {"flag": True}
    opts = {name: (typ, default) for name, typ, default, _ in describe_options(get_solver_class("fake-options"))}
    assert opts["mode"] == ("fast|slow", "fast") and opts["ratio"] == ("float", 0.5)


def test_registered_solvers_are_listed():
    @register
    class Temp(fakes.FakeDeterministic):
        name = "fake-temp"

    assert "fake-temp" in solver_names() and "random" in solver_names()
    assert get_solver_class("fake-temp") is Temp


# ----------------------------------------------------------------------------------- helpers


def stored(db) -> list[dict]:
    with ResultStore(db, create=False) as s:
        return s.rows(with_walk=True)


def walk_length(walk) -> float:
    """Length of a stored grid walk, summed here step by step."""
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(walk, walk[1:]))


def by_instance(rows):
    return {r["instance"]: r for r in rows}


# ------------------------------------------------------------------------------------ sweeps


def test_in_process_sweep_rows_are_checked(tmp_path, tiny_set):
    db = tmp_path / "runs.db"
    summary = run_sweep(tiny_set, ["random:walks=5"], db, seeds=2, workers=0, progress=False)
    assert summary.planned == 6 and summary.already_done == 0 and summary.by_status == {"ok": 6}
    assert summary.ran == 6 and not summary.interrupted
    rows = stored(db)
    assert len(rows) == 6 and {(r["instance"], r["seed"]) for r in rows} == {(i.name, s) for i in tiny_set
                                                                               for s in (0, 1)}
    insts = {i.name: i for i in tiny_set}
    for r in rows:
        inst, walk = insts[r["instance"]], r["walk"]
        check = check_route(inst, walk)
        assert r["status"] == "ok" and check.valid
        assert r["distance"] == pytest.approx(check.distance) == pytest.approx(walk_length(walk))
        assert r["order"] == check.order and r["wait_max"] == pytest.approx(max(check.wait))
        assert r["instance_hash"] == inst.content_hash and r["n_users"] == inst.n_users
        assert r["grid"] == inst.grid_label and r["params"] == "walks=5" and r["distance_kind"] == "grid"
        assert r["wall_s"] > 0 and r["run_key"] == run_key(inst, parse_spec("random:walks=5"), r["seed"])
        assert "numpy" in r["versions"] and r["host"] and r["created_at"]
        assert r["stats"]["walks"] == 5


def test_worker_sweep_matches_in_process_sweep(tmp_path, tiny_set):
    """Same instance + seed gives the same walk in this process and in a worker process."""
    run_sweep(tiny_set, ["random:walks=5"], tmp_path / "a.db", seeds=2, workers=0, progress=False)
    summary = run_sweep(tiny_set, ["random:walks=5"], tmp_path / "b.db", seeds=2, workers=1, progress=False)
    assert summary.by_status == {"ok": 6}
    key = lambda r: (r["instance"], r["seed"])  # noqa: E731
    a = {key(r): (r["distance"], r["walk"]) for r in stored(tmp_path / "a.db")}
    b = {key(r): (r["distance"], r["walk"]) for r in stored(tmp_path / "b.db")}
    assert a == b


def test_same_seed_same_result_different_seeds_differ(tiny_set):
    inst = tiny_set[1]
    runs = [solve(inst, "random:walks=3", seed=s) for s in (7, 7, 8, 9, 10)]
    assert all(r.status == "ok" for r in runs)
    assert runs[0].walk == runs[1].walk and runs[0].distance == runs[1].distance
    assert len({json.dumps(r.walk) for r in runs[1:]}) > 1  # 3 random seeds giving one walk: hardly


def test_deterministic_solver_runs_once_whatever_seeds(tmp_path, tiny_set):
    tasks = plan_runs(tiny_set, [parse_spec("fake-det"), parse_spec("random")], list(range(4)))
    assert [(t.instance.name, t.spec.name) for t in tasks].count(("t-a", "fake-det")) == 1
    assert [(t.instance.name, t.spec.name) for t in tasks].count(("t-a", "random")) == 4
    summary = run_sweep(tiny_set, ["fake-det"], tmp_path / "d.db", seeds=5, workers=0, progress=False)
    rows = stored(tmp_path / "d.db")
    assert summary.planned == 3 and len(rows) == 3 and {r["seed"] for r in rows} == {0}
    assert all(r["stats"]["seed"] == 0 for r in rows)  # the harness adds "users" (detour, load) beside it
    assert rows[0]["prep_s"] == 0.25 and rows[0]["solve_s"] == 0.5


def test_deterministic_solver_not_rerun_by_another_seed_list(tmp_path, tiny_set):
    db = tmp_path / "d.db"
    run_sweep(tiny_set[:1], ["fake-det"], db, seeds=[0, 1], workers=0, progress=False)
    summary = run_sweep(tiny_set[:1], ["fake-det"], db, seeds=[1, 2], workers=0, progress=False)
    assert summary.ran == 0 and len(stored(db)) == 1


def test_an_instance_listed_twice_is_stored_once(tmp_path, tiny_set):
    db = tmp_path / "twice.db"
    summary = run_sweep([tiny_set[0], tiny_set[0]], ["random:walks=3"], db, seeds=1, workers=0, progress=False)
    assert len(stored(db)) == 1 and summary.ran == 1


def test_an_instance_listed_twice_runs_once(tmp_path, tiny_set):
    summary = run_sweep([tiny_set[0], tiny_set[0]], ["random:walks=3"], tmp_path / "twice.db", seeds=1, workers=0,
                        progress=False)
    assert summary.planned == 1 and summary.duplicates == 0


def test_failing_solvers_become_rows_and_the_sweep_goes_on(tmp_path, tiny_set):
    """One worker sweep with a raising, an illegal, an incomplete and a badly returning solver
    between good ones: each gets its row, the good ones are unaffected."""
    specs = ["random:walks=3", "fake-raise", "fake-illegal", "fake-incomplete", "fake-badreturn", "fake-det"]
    db = tmp_path / "f.db"
    summary = run_sweep(tiny_set[:2], specs, db, seeds=1, workers=1, progress=False)
    assert summary.by_status == {"ok": 4, "error": 4, "invalid": 2, "incomplete": 2}
    rows = stored(db)
    status = {(r["instance"], r["solver"]): r for r in rows}
    for name in ("t-a", "t-b"):
        assert status[(name, "random")]["status"] == "ok" and status[(name, "fake-det")]["status"] == "ok"
        err = status[(name, "fake-raise")]
        assert err["status"] == "error" and err["distance"] is None
        assert err["message"].startswith(f"RuntimeError: boom on {name} (at fake_core_solvers.py:")
        bad = status[(name, "fake-illegal")]
        assert bad["status"] == "invalid" and bad["distance"] is None and bad["claimed_distance"] == 1.0
        assert bad["message"].startswith("route check failed at step 1: illegal move")
        assert bad["walk"] == [[0, 0], [4, 4]]  # kept for inspection
        inc = status[(name, "fake-incomplete")]
        assert inc["status"] == "incomplete" and inc["message"] == "gave up on purpose" and inc["solve_s"] == 0.1
        br = status[(name, "fake-badreturn")]
        assert br["status"] == "error" and "returned dict, not SolverOutput" in br["message"]


def test_timeout_kills_the_run_and_the_sweep_goes_on(tmp_path, tiny_set):
    db = tmp_path / "t.db"
    ex = ProcessExecutor(1, grace=0.3)
    specs = ["fake-sleep", "fake-det"]
    summary = run_sweep(tiny_set[:1], specs, db, seeds=1, time_limit=0.5, executor=ex, progress=False)
    assert summary.by_status == {"timeout": 1, "ok": 1}
    rows = {r["solver"]: r for r in stored(db)}
    t = rows["fake-sleep"]
    assert t["status"] == "timeout" and "time limit 0.5 s" in t["message"]
    assert 0.8 <= t["wall_s"] < 10  # limit 0.5 + 10% + grace 0.3, far less than the 30 s sleep
    assert rows["fake-det"]["status"] == "ok"  # the replacement worker ran it


def test_grid_only_solver_skipped_on_cost_matrix(tmp_path):
    m = make_matrix([[0, 4, 1], [2, 0, 5], [3, 7, 0]], 0, 2, [(1, 0)], name="m3")  # D1 == IS
    db = tmp_path / "m.db"
    summary = run_sweep([m], ["random", "fake-ref"], db, seeds=1, workers=0, progress=False)
    assert summary.by_status == {"skipped": 1, "ok": 1}
    rows = {r["solver"]: r for r in stored(db)}
    assert rows["random"]["status"] == "skipped" and "needs a grid instance" in rows["random"]["message"]
    ok = rows["fake-ref"]
    # walk 0 -> 1 -> 0 -> 2: 4 + 2 + 1; distance kind is the matrix's own
    assert ok["walk"] == [0, 1, 0, 2] and ok["distance"] == 7.0 and ok["distance_kind"] == "matrix"
    assert ok["grid"] == "matrix-3" and ok["order"] == "P1 D1"


def test_checked_distance_is_recorded_never_the_claim(tiny_set):
    inst = tiny_set[0]
    r = solve(inst, "fake-ref:claim=1.0", seed=0)
    assert r.status == "ok" and r.row["claimed_distance"] == 1.0
    assert r.distance == pytest.approx(walk_length(r.walk)) and r.distance > 1.0


def test_a_proof_about_another_walk_is_dropped(tiny_set):
    inst = tiny_set[0]
    honest = solve(inst, "fake-ref:proven=true", seed=0)
    assert honest.row["proven_optimal"] is True and honest.row["is_reference"] is True
    claimed = solve(inst, f"fake-ref:proven=true,claim={honest.distance}", seed=0)
    assert claimed.row["proven_optimal"] is True
    lying = solve(inst, "fake-ref:proven=true,claim=1.0", seed=0)
    assert lying.status == "ok" and lying.row["proven_optimal"] is False
    assert "proof dropped" in lying.row["message"]


def test_resume_skips_stored_runs(tmp_path, tiny_set):
    db = tmp_path / "r.db"
    first = run_sweep(tiny_set, ["random:walks=3"], db, seeds=1, workers=0, progress=False)
    before = stored(db)
    again = run_sweep(tiny_set, ["random:walks=3"], db, seeds=1, workers=0, progress=False)
    assert first.ran == 3 and again.planned == 3 and again.already_done == 3 and again.ran == 0
    more = run_sweep(tiny_set, ["random:walks=3"], db, seeds=2, workers=0, progress=False)
    assert more.planned == 6 and more.already_done == 3 and more.by_status == {"ok": 3}
    after = stored(db)
    assert after[:3] == before and {r["seed"] for r in after[3:]} == {1}
    assert len({r["run_key"] for r in after}) == 6


def test_retry_failed_reruns_error_rows_only(tmp_path, tiny_set):
    flag = tmp_path / "fail"
    flag.write_text("")
    inst = tiny_set[0].with_users(tiny_set[0].users, meta={"fail_flag": str(flag)})
    db = tmp_path / "retry.db"
    run_sweep([inst], ["fake-flaky", "fake-incomplete"], db, seeds=1, workers=0, progress=False)
    assert {r["solver"]: r["status"] for r in stored(db)} == {"fake-flaky": "error", "fake-incomplete": "incomplete"}
    flag.unlink()
    plain = run_sweep([inst], ["fake-flaky", "fake-incomplete"], db, seeds=1, workers=0, progress=False)
    assert plain.ran == 0  # a plain rerun keeps failed rows
    retry = run_sweep([inst], ["fake-flaky", "fake-incomplete"], db, seeds=1, workers=0, retry_failed=True,
                      progress=False)
    assert retry.already_done == 1 and retry.by_status == {"ok": 1}  # incomplete is not a failure to retry
    rows = stored(db)
    assert len(rows) == 2 and {r["solver"]: r["status"] for r in rows} == {"fake-flaky": "ok",
                                                                          "fake-incomplete": "incomplete"}


def test_interrupt_keeps_finished_rows(tmp_path, tiny_set):
    @dataclass
    class InterruptAfterOne:
        closed: bool = False

        def run(self, tasks, time_limit):
            yield tasks[0], execute(tasks[0], time_limit)
            raise KeyboardInterrupt

        def close(self):
            self.closed = True

    ex = InterruptAfterOne()
    db = tmp_path / "i.db"
    summary = run_sweep(tiny_set, ["random:walks=3"], db, seeds=1, executor=ex, progress=False)
    assert summary.interrupted and summary.ran == 1 and ex.closed
    assert len(stored(db)) == 1
    rest = run_sweep(tiny_set, ["random:walks=3"], db, seeds=1, workers=0, progress=False)
    assert rest.already_done == 1 and rest.ran == 2 and len(stored(db)) == 3


def test_sweep_into_an_open_store_leaves_it_open(tmp_path, tiny_set):
    with ResultStore(tmp_path / "s.db") as store:
        run_sweep(tiny_set[:1], ["fake-det"], store, workers=0, progress=False)
        assert len(store.rows()) == 1  # still usable
        assert store.instances() == [(tiny_set[0].content_hash, "t-a")]
        assert store.instance(tiny_set[0].content_hash).to_dict()["grid"] == tiny_set[0].to_dict()["grid"]


def test_make_row_for_failures_without_output(tiny_set):
    task = RunTask(tiny_set[0], parse_spec("fake-det"), 0)
    row = make_row(task, Outcome(None, 1.5, "timeout", "killed"))
    assert row["status"] == "timeout" and row["message"] == "killed" and row["wall_s"] == 1.5
    assert row.get("distance") is None and row.get("walk") is None


def test_solver_output_validates_itself():
    with pytest.raises(ValueError):
        SolverOutput(None)  # ok needs a walk
    with pytest.raises(ValueError):
        SolverOutput([(0, 0)], status="great")
