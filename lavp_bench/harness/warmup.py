"""Warm-up: solve a tiny instance once with each solver family a worker will run, before the worker
reports ready, so that numba compilation or cache loading, lazy imports and first-call set-up are
never timed as part of a run (the first ``exact`` run of a cold worker otherwise shows 0.3-0.4 s of
prep where the others take 0.000 s). Every built-in family but ``dqn`` (which trains per instance) runs
numba kernels (the path layer, at least), so each declares a warm-up run; :func:`warm_core`, run once
by the forkserver, loads the shared ones for every worker it forks."""

from __future__ import annotations

import time
from collections.abc import Iterable

from lavp_bench.harness.tasks import RunTask, ensure_solver, execute
from lavp_bench.model.instance import Instance, parse_instance
from lavp_bench.model.solver import get_solver_class, parse_spec

_DONE: set[str] = set()


def warmup_specs(family: str) -> tuple[str, ...]:
    """The warm-up specs the solver class declares (``Solver.warmup``: one options string or several),
    in order; none: import only."""
    return tuple(f"{family}:{o}" if o else family for o in get_solver_class(family).warmup_options())


def _tiny() -> Instance:
    return parse_instance({"format": "lavp-instance/1", "name": "warm-up",
                           "grid": {"cells": ["....", ".#..", "....", "...."]}, "corner_cutting": False,
                           "start": [0, 0], "car_park": [3, 3], "users": [{"pickup": [0, 3], "dropoff": [3, 0]}]})


def warm_core() -> float:
    """Warm what every family shares, once per process: the path layer and the route check on the
    tiny instance (numba's first dispatch and its kernel cache loads); the seconds it took. The
    forkserver runs it, so each worker it forks starts warm. Failures are ignored, as in :func:`warm_up`."""
    t0 = time.perf_counter()
    try:
        from lavp_bench.algorithms.paths import shortest_paths
        from lavp_bench.model.route import check_route

        inst = _tiny()
        check_route(inst, shortest_paths(inst).route_walk([0, 1, 2, 3]))
    except Exception:
        pass
    return time.perf_counter() - t0


def warm_up(families: Iterable[str]) -> dict[str, float]:
    """Solve a tiny instance once with each named solver family (once per process); returns the
    seconds each took. Failures are ignored: only timing is at stake, real runs report real errors."""
    took: dict[str, float] = {}
    inst = None
    for fam in dict.fromkeys(f.partition(":")[0].strip() for f in families if f):
        if not fam or fam in _DONE:
            continue
        _DONE.add(fam)
        t0 = time.perf_counter()
        try:
            ensure_solver(fam, None)
            for spec in warmup_specs(fam):
                inst = inst or _tiny()
                execute(RunTask(inst, parse_spec(spec), 0), None)
        except Exception:
            pass
        took[fam] = time.perf_counter() - t0
    return took
