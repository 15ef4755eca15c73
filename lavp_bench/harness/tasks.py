"""Runs as tasks: what one run is, its outcome, solver lookup in worker processes, executing one run
in this process, and the :class:`Executor` protocol every executor implements."""

from __future__ import annotations

import importlib
import os
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from lavp_bench.model.errors import LavpError, SolverSpecError
from lavp_bench.model.instance import Instance
from lavp_bench.model.solver import SolverOutput, SolverSpec, get_solver_class, register

#: Statuses a stored run can have (``memout``: killed past ``--memory-limit``).
STATUSES = ("ok", "invalid", "incomplete", "error", "timeout", "memout", "skipped")
#: Statuses ``--retry-failed`` runs again.
FAILED_STATUSES = ("error", "timeout", "memout")
#: Environment variable naming extra solver modules (comma-separated) to import in driver and workers.
SOLVER_MODULES_ENV = "LAVP_BENCH_SOLVER_MODULES"


@dataclass(frozen=True)
class RunTask:
    """One run to make: an instance, a solver spec and a seed."""

    instance: Instance
    spec: SolverSpec
    seed: int

    @property
    def key(self) -> str:
        """Unique run key: instance hash + name, solver spec, seed."""
        return run_key(self.instance, self.spec, self.seed)


def portable_spec(spec: SolverSpec, root: str | Path | None = None) -> SolverSpec:
    """``spec`` with absolute file paths under ``root`` (default: the working directory, the project)
    made relative to it, so run keys, ``params``, labels and baselines do not embed a home directory
    (``dqn:model=/home/me/proj/model.pt`` -> ``dqn:model=model.pt``). Other values stay as given."""
    base = Path(root or os.getcwd()).resolve()
    params, changed = [], False
    for k, v in spec.params:
        if isinstance(v, str) and os.path.isabs(v):
            try:
                rel = Path(v).resolve().relative_to(base)
            except (ValueError, OSError):
                rel = None
            if rel is not None:
                v, changed = rel.as_posix(), True
        params.append((k, v))
    return SolverSpec(spec.name, tuple(params)) if changed else spec


def run_key(instance: Instance, spec: SolverSpec, seed: int) -> str:
    return f"{instance.content_hash[:16]}/{instance.name}/{spec}/{seed}"


@dataclass
class Outcome:
    """What came back from executing one task: the solver's output, or why there is none."""

    output: SolverOutput | None
    wall_s: float
    failure: str | None = None  # "error", "timeout" or "memout" when output is None
    message: str = ""
    attempts: int = 1  # > 1 when the run was retried after its worker died
    host: str | None = None  # the machine that ran it, when not the driver's (Ray)
    versions: dict[str, str] | None = None  # that machine's package versions, likewise
    walk: str | None = None  # the walk's stored text, when the worker checked it (output.walk is then [])
    check: Any = None  # that worker's route check of it (status ok only)


def plan_runs(instances: Sequence[Instance], specs: Sequence[SolverSpec], seeds: Sequence[int]) -> list[RunTask]:
    """Every instance x spec x seed, each run key once (an instance or spec listed twice, overlapping
    folders); a deterministic solver runs once, with seed 0, whatever ``seeds`` says, so sweeps with
    other seed lists find it stored."""
    tasks: dict[str, RunTask] = {}
    for inst in instances:
        for spec in specs:
            deterministic = get_solver_class(spec.name).deterministic
            for seed in ([0] if deterministic else seeds):
                task = RunTask(inst, spec, seed)
                tasks.setdefault(task.key, task)
    return list(tasks.values())


# ---------------------------------------------------------------------------------- solver lookup

_loaded_modules: set[str] = set()


def load_solver_modules(*, strict: bool = True) -> list[str]:
    """Import the modules named in ``$LAVP_BENCH_SOLVER_MODULES`` (comma-separated), once each.

    A module that registers solvers with :func:`lavp_bench.model.solver.register` on import makes them
    available to ``--solver`` in the driver and to every worker, without an entry point. With
    ``strict`` a module that fails to import raises :class:`LavpError`; otherwise it is reported on
    stderr (workers: the driver has already said so).
    """
    names = [m.strip() for m in os.environ.get(SOLVER_MODULES_ENV, "").replace(" ", ",").split(",") if m.strip()]
    for name in names:
        if name in _loaded_modules:
            continue
        try:
            importlib.import_module(name)
        except Exception as e:
            if strict:
                raise LavpError(f"{SOLVER_MODULES_ENV}: cannot import {name!r}: {type(e).__name__}: {e}") from None
            print(f"lavp-bench worker: {SOLVER_MODULES_ENV}: cannot import {name!r}: {e}", file=sys.stderr)
            continue
        _loaded_modules.add(name)
    return names


def solver_ref(name: str) -> tuple[str, str]:
    """``(module, qualname)`` of the solver class registered under ``name`` (for :func:`ensure_solver`)."""
    cls = get_solver_class(name)
    return cls.__module__, cls.__qualname__


def ensure_solver(name: str, ref: tuple[str, str] | None) -> None:
    """Make ``name`` resolvable in this (worker) process: if no entry point or registration provides
    it, import the class the driver used from ``ref`` and register it."""
    try:
        get_solver_class(name)
        return
    except SolverSpecError:
        if ref is None:
            raise
    module, qualname = ref
    if module == "__main__":
        raise SolverSpecError(f"solver {name!r} is defined in the driver's __main__, which worker processes "
                              "cannot import: move it to a module (or run in-process with workers=0)")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    register(obj)


# ---------------------------------------------------------------------------------- executing


def execute(task: RunTask, time_limit: float | None) -> Outcome:
    """Run one task in this process; exceptions become an ``error`` outcome (never raised)."""
    t0 = time.perf_counter()
    try:
        solver = task.spec.build()
        reason = solver.skip(task.instance)
        if reason:
            output = SolverOutput(None, "skipped", reason)
        else:
            output = solver.solve(task.instance, seed=task.seed, time_limit=time_limit)
        if not isinstance(output, SolverOutput):
            raise TypeError(f"{task.spec.name}.solve returned {type(output).__name__}, not SolverOutput")
        return Outcome(output, time.perf_counter() - t0)
    except Exception as e:  # a failing solver is a recorded row, never a crashed sweep
        return Outcome(None, time.perf_counter() - t0, "error", _describe_exception(e))


def _describe_exception(e: BaseException) -> str:
    tb = traceback.extract_tb(e.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(e).__name__}: {e}{where}"


class Executor(Protocol):
    """Runs tasks and yields ``(task, outcome)`` as each finishes, in any order.

    ``close`` must stop whatever still runs (it is called after Ctrl-C too) and release workers.
    """

    def run(self, tasks: Sequence[RunTask], time_limit: float | None) -> Iterator[tuple[RunTask, Outcome]]: ...

    def close(self) -> None: ...


class InProcessExecutor:
    """Runs tasks one by one in this process: no isolation, no kill on timeout (for notebooks, debugging)."""

    def run(self, tasks: Sequence[RunTask], time_limit: float | None) -> Iterator[tuple[RunTask, Outcome]]:
        for task in tasks:
            yield task, execute(task, time_limit)

    def close(self) -> None:
        pass


