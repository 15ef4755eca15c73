"""The solver conformance suite behind ``lavp-bench check-solver`` and :func:`lavp_bench.check_solver`.

In the spirit of Gymnasium's ``check_env`` and benchopt's solver tests: it runs one registered solver
(built-in or plug-in, with the options of its spec) through the harness, in worker processes, on
tiny instances written out below, and checks what every solver must do to be benchmarked fairly:

- ``declarations``: its options, label, warm-up, regression specs and tolerance parse; its flags are
  what the harness expects;
- ``grid``, ``matrix-closure``, ``matrix-classic``: one run on a small grid and on a cost matrix in
  each semantics (DESIGN section 8) is ``ok``, passes the route check and is not below the optimum
  (the exact DP on the same instance); a solver that does not apply says why (``skipped``);
- ``determinism``: the same seed gives the same walk; a ``deterministic`` solver gives it for every seed;
- ``capacity``: on an instance with one seat a ``seats`` solver never seats two users (an ``incomplete``
  run, no tour, passes this check: it is about the seat rule); others skip;
- ``time-limit``: with a harness time limit of ``time_limit`` seconds on a larger grid the run
  returns by itself within it (plus 10 % and 0.5 s), never killed as ``timeout``;
- ``claims``: every claimed distance equals the route check's; a ``proven_optimal`` walk is optimal;
- ``route-check``: the harness turns this solver's walk made illegal into an ``invalid`` row, and
  a false claim about it into a counted mismatch (so the other checks can be trusted).

Each check is one :class:`CheckResult` (``pass``, ``fail`` or ``skipped`` with the reason). Budgets in
seconds make runs irreproducible: check a time-budgeted solver with count budgets (its options).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.algorithms.sequencing import solve_sequence_dp
from lavp_bench.harness.rows import make_row
from lavp_bench.harness.tasks import Outcome, RunTask
from lavp_bench.harness.warmup import warmup_specs
from lavp_bench.harness.workers import ProcessExecutor, check_not_bootstrapping
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance, parse_instance
from lavp_bench.model.limits import MAX_TIME_LIMIT_S
from lavp_bench.model.route import claim_mismatch
from lavp_bench.model.solver import SolverOutput, SolverSpec, get_solver_class, parse_spec
from lavp_bench.model.walks import decode_walk
from lavp_bench.reports.regression import parse_tolerance

__all__ = ["CheckResult", "ConformanceError", "check_solver", "conformance_instances", "format_results"]

#: The checks, in the order they run and print.
CHECKS = ("declarations", "grid", "matrix-closure", "matrix-classic", "determinism", "capacity", "time-limit",
          "claims", "route-check")
_EPS = 1e-9


@dataclass(frozen=True)
class CheckResult:
    """One conformance check: ``outcome`` is ``pass``, ``fail`` or ``skipped``; ``why`` says what was seen."""

    check: str
    outcome: str
    why: str

    def __str__(self) -> str:
        return f"{self.outcome.upper():<7} {self.check:<15} {self.why}"


class ConformanceError(AssertionError):
    """Raised by :func:`check_solver` with ``strict=True`` when a check fails (its message lists them)."""


def conformance_instances() -> dict[str, Instance]:
    """The suite's instances by check name: small enough for an exact solver, each rule exercised."""
    grid = {"format": "lavp-instance/1", "name": "conformance-grid",
            "grid": {"cells": ["......", ".##...", "......", "...#..", "......", "......"]},
            "start": [0, 0], "car_park": [5, 5],
            # both pick-ups near IS, both drop-offs near CP: one seat changes the optimum
            "users": [{"pickup": [0, 2], "dropoff": [5, 3]}, {"pickup": [2, 0], "dropoff": [3, 5]}]}
    # node 6 is a hub no spot is on: under closure a walk through it (3-5 per leg) beats most direct
    # arcs (6-9), under classic semantics it may not be used: the two optima differ (19 and 31)
    costs = [[0, 7, 9, 6, 9, 9, 2],
             [7, 0, 8, 6, 7, 8, 1],
             [9, 7, 0, 6, 6, 6, 3],
             [6, 6, 8, 0, 7, 7, 2],
             [9, 7, 6, 8, 0, 6, 1],
             [9, 8, 7, 7, 6, 0, 3],
             [2, 1, 3, 2, 1, 3, 0]]
    matrix = {"format": "lavp-instance/1", "name": "conformance-matrix", "costs": costs, "start": 0, "car_park": 5,
              "users": [{"pickup": 1, "dropoff": 2}, {"pickup": 3, "dropoff": 4}]}
    return {"grid": parse_instance(grid),
            "matrix-closure": parse_instance(matrix),
            "matrix-classic": parse_instance({**matrix, "name": "conformance-classic", "semantics": "classic"}),
            "capacity": parse_instance({**grid, "name": "conformance-seats", "capacity": 1}),
            "time-limit": _time_limit_instance()}


def _time_limit_instance() -> Instance:
    """A 32x32 grid with a wall and 10 users at seeded cells: anytime solvers use their whole budget."""
    size, rng = 32, np.random.default_rng(0)
    rows = ["".join("#" if y == 16 and x < 26 else "." for y in range(size)) for x in range(size)]
    free = [(x, y) for x in range(size) for y in range(size) if rows[x][y] == "." and (x, y) not in ((0, 0), (31, 31))]
    cells = [free[i] for i in rng.choice(len(free), size=20, replace=False)]
    return parse_instance({"format": "lavp-instance/1", "name": "conformance-time-limit", "grid": {"cells": rows},
                           "start": [0, 0], "car_park": [31, 31],
                           "users": [{"pickup": list(cells[2 * k]), "dropoff": list(cells[2 * k + 1])}
                                     for k in range(10)]})


def _optimum(instance: Instance) -> float:
    """The exact optimum of a suite instance on the spot-level path layer (the DP; capacity included)."""
    layer = shortest_paths(instance)
    cost, _ = solve_sequence_dp(layer.dist, instance.n_users, capacity=instance.capacity)
    return cost


def check_solver(spec: str | SolverSpec, *, time_limit: float = 2.0, run_limit: float = 120.0,
                 strict: bool = False, on_result: Callable[[CheckResult], None] | None = None) -> list[CheckResult]:
    """Run the conformance suite on the registered solver ``spec`` (``name[:key=value,...]``).

    ``time_limit``: the harness's limit in the ``time-limit`` check (seconds); ``run_limit``: the
    limit of every other run (a run past it is a failure, not a hang). ``on_result`` is called with
    each result as it is known (the CLI prints it). ``strict``: raise :class:`ConformanceError`
    listing the failures, for a pytest test (``lb.check_solver("mine:iters=50", strict=True)``).
    Bad input (an unknown solver, a bad option, a limit out of range) raises :class:`LavpError`.
    """
    for what, v in (("time_limit", time_limit), ("run_limit", run_limit)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 0 < v <= MAX_TIME_LIMIT_S):
            raise LavpError(f"check-solver: {what} must be seconds in (0, {MAX_TIME_LIMIT_S:,.0f}], got {v!r}")
    check_not_bootstrapping()  # workers re-import the caller's main module: a script needs the guard
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    results: list[CheckResult] = []

    def emit(check: str, outcome: str, why: str) -> None:
        results.append(CheckResult(check, outcome, why))
        if on_result is not None:
            on_result(results[-1])

    cls = get_solver_class(spec.name)
    emit("declarations", *_declarations(spec))
    instances = conformance_instances()
    executor = ProcessExecutor(1, grace=1.0)
    try:
        first = {k: RunTask(instances[k], spec, 0) for k in ("grid", "matrix-closure", "matrix-classic", "capacity")}
        again = {k: RunTask(instances[k], spec, 0) for k in ("grid", "matrix-closure")}
        other = {k: RunTask(instances[k], spec, 1) for k in again} if cls.deterministic else {}
        rows = _run(executor, list(first.values()), run_limit)
        for key in ("grid", "matrix-closure", "matrix-classic"):
            emit(key, *_solved(rows[first[key].key], first[key].instance))
        emit("determinism", *_determinism(executor, rows, first, again, other, run_limit, cls.deterministic))
        emit("capacity", *_capacity(rows[first["capacity"].key], first["capacity"].instance, cls.seats))
        limited = RunTask(instances["time-limit"], spec, 0)
        emit("time-limit", *_time_limit(_run(executor, [limited], time_limit)[limited.key], time_limit))
    finally:
        executor.close()
    emit("claims", *_claims([rows[t.key] for t in first.values()], instances))
    emit("route-check", *_route_check(first["grid"], first["matrix-closure"], rows))
    failed = [r for r in results if r.outcome == "fail"]
    if strict and failed:
        raise ConformanceError(f"{spec} fails {len(failed)} conformance check(s):\n" + "\n".join(map(str, failed)))
    return results


def format_results(spec: str, results: Sequence[CheckResult]) -> str:
    """A one-line summary of ``results``: counts of each outcome."""
    counts = {o: sum(r.outcome == o for r in results) for o in ("pass", "fail", "skipped")}
    return f"{spec}: {counts['pass']} passed, {counts['fail']} failed, {counts['skipped']} skipped"


# ------------------------------------------------------------------------------------- the runs


def _run(executor: ProcessExecutor, tasks: Sequence[RunTask], time_limit: float) -> dict[str, dict[str, Any]]:
    """Run ``tasks`` through the harness's worker processes: the checked row of each, by run key."""
    out: dict[str, dict[str, Any]] = {}
    for task, outcome in executor.run(tasks, time_limit):
        row: dict[str, Any] = dict(make_row(task, outcome))
        if isinstance(row.get("walk"), str):  # the compact text a worker sends
            row["walk"] = decode_walk(row["walk"])
        out[task.key] = row
    return out


def _status(row: dict[str, Any]) -> str:
    msg = f": {row['message']}" if row.get("message") else ""
    return f"{row['status']}{msg}"


def _declarations(spec: SolverSpec) -> tuple[str, str]:
    cls = get_solver_class(spec.name)
    problems = []
    try:
        cls.Options()
    except Exception as e:  # a required option without a default: `name` alone cannot run
        problems.append(f"Options() without arguments fails ({type(e).__name__}: {e})")
    for flag in ("deterministic", "needs_grid", "seats", "reference", "marks_optimum"):
        if not isinstance(getattr(cls, flag), bool):
            problems.append(f"{flag} must be a bool, is {getattr(cls, flag)!r}")
    label = cls.label(spec.params_str)
    if not (isinstance(label, str) and label.strip()):
        problems.append(f"label({spec.params_str!r}) must be a non-empty string, is {label!r}")
    for what, options in ([("warmup", w) for w in cls.warmup_options()]
                          + [("regression_specs", o) for o in cls.regression_specs]):
        try:
            parse_spec(f"{spec.name}:{options}" if options else spec.name)
        except LavpError as e:
            problems.append(f"{what} {options!r} does not parse: {e}")
    try:
        parse_tolerance(cls.regression_tolerance)
    except (LavpError, ValueError) as e:
        problems.append(f"regression_tolerance {cls.regression_tolerance!r}: {e}")
    if cls.colour is not None and not re.fullmatch(r"#[0-9a-fA-F]{6}", str(cls.colour)):
        problems.append(f"colour must be '#rrggbb' or None, is {cls.colour!r}")
    if problems:
        return "fail", "; ".join(problems)
    flags = ", ".join(f"{f}={getattr(cls, f)}" for f in ("deterministic", "needs_grid", "seats"))
    return "pass", f"options, label, warm-up ({'; '.join(warmup_specs(spec.name)) or 'import only'}) and regression parse; {flags}"


def _solved(row: dict[str, Any], instance: Instance) -> tuple[str, str]:
    """An ``ok`` run that passed the route check and is not below the optimum, or a stated skip."""
    if row["status"] == "skipped":
        return "skipped", row.get("message") or "skipped without a reason"
    if row["status"] != "ok":
        return "fail", f"{instance.name}: {_status(row)}"
    if row.get("distance_kind") == "continuous":  # any-angle polylines may be shorter than grid walks
        return "pass", f"{instance.name}: ok, route-checked polyline, distance {row['distance']:.4f}"
    best = _optimum(instance)
    d = row["distance"]
    if d < best - _EPS * max(1.0, best):
        return "fail", f"{instance.name}: distance {d:.6f} below the optimum {best:.6f}: the suite is wrong"
    return "pass", f"{instance.name}: ok, route-checked, distance {d:.4f} (optimum {best:.4f})"


def _determinism(executor: ProcessExecutor, rows: dict[str, dict[str, Any]], first: dict[str, RunTask],
                 again: dict[str, RunTask], other: dict[str, RunTask], run_limit: float,
                 deterministic: bool) -> tuple[str, str]:
    todo = {k: t for k, t in again.items() if rows[first[k].key]["status"] == "ok"}
    if not todo:
        return "skipped", "no ok run to repeat (see the runs above)"
    repeat = _run(executor, list(todo.values()), run_limit)  # a second batch: same run keys as the first
    seeded = _run(executor, [other[k] for k in todo if k in other], run_limit) if other else {}
    problems = []
    for k, t in todo.items():
        a, b = rows[first[k].key], repeat[t.key]
        if (a["status"], a.get("walk")) != (b["status"], b.get("walk")):
            problems.append(f"{t.instance.name}: seed 0 twice gave different walks ({_status(a)} vs {_status(b)}, "
                            f"distance {a.get('distance')} vs {b.get('distance')})")
        if k in other:
            c = seeded[other[k].key]
            if (a["status"], a.get("walk")) != (c["status"], c.get("walk")):
                problems.append(f"{t.instance.name}: declared deterministic, but seeds 0 and 1 gave different walks")
    if problems:
        return "fail", "; ".join(problems) + " (a time budget in seconds is not reproducible: use a count budget)"
    how = "same walk for seed 0 twice" + (" and for seed 1 (deterministic)" if deterministic else "")
    return "pass", f"{how} on {', '.join(t.instance.name for t in todo.values())}"


def _capacity(row: dict[str, Any], instance: Instance, seats: bool) -> tuple[str, str]:
    if not seats:
        if row["status"] == "skipped":
            return "skipped", f"seats=False: {row.get('message')}"
        return "fail", f"seats=False but the run was not skipped ({_status(row)})"
    if row["status"] == "incomplete":  # what is checked here is the seat rule, not the solver's reach
        return "pass", f"{instance.name}: incomplete, no tour returned, so none over capacity ({row.get('message')})"
    verdict, why = _solved(row, instance)
    if verdict != "pass":
        return verdict, why
    load = row.get("load_max")
    if load is not None and load > instance.capacity:
        return "fail", f"{instance.name}: {load} users on board with capacity {instance.capacity}"
    return "pass", f"{why}, at most {load} on board of capacity {instance.capacity}"


def _time_limit(row: dict[str, Any], limit: float) -> tuple[str, str]:
    allowed = limit * 1.1 + 0.5
    if row["status"] == "timeout":
        return "fail", f"killed past the {limit:g} s time limit: {row.get('message')}"
    if row["status"] == "skipped":
        return "skipped", row.get("message") or "skipped"
    if row["status"] in ("error", "memout"):
        return "fail", _status(row)
    took = row["wall_s"]
    if took > allowed:
        return "fail", f"returned after {took:.2f} s with a {limit:g} s time limit (allowed {allowed:.2f} s)"
    return "pass", f"returned {row['status']} after {took:.2f} s with a {limit:g} s time limit"


def _claims(rows: Sequence[dict[str, Any]], instances: dict[str, Instance]) -> tuple[str, str]:
    ok = [r for r in rows if r["status"] == "ok"]
    claimed = [r for r in ok if r.get("claimed_distance") is not None]
    problems = [f"{r['instance']}: claimed {r['claimed_distance']:.6f}, the route check measures {r['distance']:.6f}"
                for r in claimed if claim_mismatch(r["claimed_distance"], r["distance"])]
    by_name = {inst.name: inst for inst in instances.values()}
    for r in ok:
        if r.get("proven_optimal") and r.get("distance_kind") != "continuous":
            best = _optimum(by_name[r["instance"]])
            if r["distance"] > best + _EPS * max(1.0, best):
                problems.append(f"{r['instance']}: proven_optimal at {r['distance']:.6f}, the optimum is {best:.6f}")
    if problems:
        return "fail", "; ".join(problems)
    if not claimed:
        return "skipped", "no ok run claims a distance (claimed_distance is optional)"
    proofs = sum(bool(r.get("proven_optimal")) for r in ok)
    return "pass", f"{len(claimed)} claimed distances equal the route check's" + (
        f"; {proofs} proven optimal, each the optimum" if proofs else "")


def _route_check(grid: RunTask, matrix: RunTask, rows: dict[str, dict[str, Any]]) -> tuple[str, str]:
    """The harness rejects this solver's own walk once broken, and counts a false claim about it."""
    task = next((t for t in (grid, matrix) if rows[t.key]["status"] == "ok"), None)
    if task is None:
        return "skipped", "no ok run whose walk to break"
    row = rows[task.key]
    walk, stops = list(row["walk"]), (row.get("stats") or {}).get("stops")
    continuous = row.get("distance_kind") == "continuous"
    out = SolverOutput(walk, claimed_distance=row.get("claimed_distance"), continuous=continuous,
                       stops=None if stops is None else [(int(t), int(s)) for t, s in stops])
    problems = []
    for what, broken in _broken_walks(task.instance, walk, continuous):
        checked = make_row(task, Outcome(replace(out, walk=broken), 0.0))
        if checked["status"] != "invalid":
            problems.append(f"{what} was recorded {checked['status']}, not invalid")
    lie = make_row(task, Outcome(replace(out, claimed_distance=row["distance"] + 1.0), 0.0))
    if not (lie.get("stats") or {}).get("claim_mismatch"):
        problems.append("a claim 1.0 above the route check's distance was not flagged")
    if problems:
        return "fail", f"{task.instance.name}: " + "; ".join(problems)
    return "pass", f"{task.instance.name}: the walk cut short and with a jump is invalid, a false claim is flagged"


def _broken_walks(instance: Instance, walk: list[Any], continuous: bool) -> list[tuple[str, list[Any]]]:
    """This walk cut before CP, and (grids) with one cell dropped where that makes a jump of two cells
    or (matrices) with its first step sent to a node off the instance."""
    out = [("the walk cut one step short of CP", walk[:-1])]
    if continuous or len(walk) < 3:
        return out
    if instance.is_grid:
        for k in range(1, len(walk) - 1):
            (ax, ay), (bx, by) = walk[k - 1], walk[k + 1]
            if max(abs(ax - bx), abs(ay - by)) > 1:
                out.append((f"the walk without cell {k} (a jump)", walk[:k] + walk[k + 1:]))
                break
    else:
        out.append(("the walk through a node off the matrix", [walk[0], instance.shape[0] + 3, *walk[1:]]))
    return out

