"""Running a plan: several solver specs, each over its own instance set, as one sweep per distinct
set, all on one pool of warmed-up workers (what every ``bench`` experiment does), and reading the
plan's rows back."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from lavp_bench.harness.record import RunRecord
from lavp_bench.harness.store import ResultStore
from lavp_bench.harness.sweep import SweepSummary, make_executor, run_sweep
from lavp_bench.harness.tasks import Executor
from lavp_bench.harness.workers import ProcessExecutor
from lavp_bench.model.instance import Instance
from lavp_bench.model.solver import parse_spec

#: One entry of a plan: a solver spec and the instances it runs on.
PlanEntry = tuple[str, list[Instance]]


def instance_key(inst: Instance) -> tuple[str, str]:
    """``(content hash, name)``: how a stored run names its instance."""
    return inst.content_hash, inst.name


def worker_pool(workers: int, families: Iterable[str]) -> Executor:
    """``workers`` processes that warm up ``families`` as they start (0: runs in this process, no warm-up)."""
    if workers == 0:
        return make_executor("local", workers=0)
    return ProcessExecutor(workers, warm_up=sorted(set(families)))  # workers warm up before they are ready


class SharedExecutor:
    """One worker pool for several sweeps: :func:`run_sweep` closes the executor it is given, so this
    hands it a view whose ``close`` does nothing, and the owner closes the pool after its last sweep
    (workers start, and warm up, once)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def run(self, tasks: Any, time_limit: Any) -> Any:
        return self.inner.run(tasks, time_limit)

    def close(self) -> None:
        pass


def run_plan(plan: Sequence[PlanEntry], db: Path, *, seeds: int | Sequence[int], workers: int, time_limit: float,
             progress: bool) -> list[SweepSummary]:
    """One :func:`run_sweep` per distinct instance set (specs sharing a set run together), all on one
    pool of ``workers`` processes (0: in this process); stops after a sweep that was interrupted
    (its summary is the last one returned)."""
    groups: dict[tuple, tuple[list[Instance], list[str]]] = {}
    for spec, insts in plan:
        key = tuple(sorted(instance_key(i) for i in insts))
        entry = groups.setdefault(key, (insts, []))
        if spec not in entry[1]:
            entry[1].append(spec)
    pool = worker_pool(workers, (spec.partition(":")[0] for spec, _ in plan))
    summaries: list[SweepSummary] = []
    try:
        for insts, specs in groups.values():
            summary = run_sweep(insts, specs, db, seeds=seeds, time_limit=time_limit,
                                executor=SharedExecutor(pool), progress=progress)
            summaries.append(summary)
            if summary.interrupted:
                break
    finally:
        pool.close()
    return summaries


def planned_rows(db: Path, plan: Sequence[PlanEntry]) -> list[RunRecord]:
    """The stored rows of ``plan`` (reference columns computed over the whole db)."""
    wanted = set()
    for spec, insts in plan:
        s = parse_spec(spec)
        for i in insts:
            wanted.add((*instance_key(i), s.name, s.params_str))
    with ResultStore(db, create=False) as store:
        rows = store.rows()
    return [r for r in rows if (r["instance_hash"], r["instance"], r["solver"], r["params"] or "") in wanted]
