"""The one driver of the ``bench`` experiments: an :class:`Experiment` says which instances, which
plan (solver specs over instance sets) and which tables and figures; :func:`run_experiment` runs
(or resumes) the plan into a results db on one warmed-up worker pool, reads the plan's rows back
and hands them, with the run metadata, to the experiment's :meth:`Experiment.reports`.

A new experiment is one subclass (``name``, ``command``, :meth:`~Experiment.instances`,
:meth:`~Experiment.plan`, :meth:`~Experiment.reports`, and the run options), a ``run_x`` function
that calls :func:`run_experiment`, and its sub-command in :mod:`lavp_bench.commands.bench`.
"""

from __future__ import annotations

import json
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from lavp_bench.harness.plans import PlanEntry, planned_rows, run_plan
from lavp_bench.harness.record import RunRecord
from lavp_bench.harness.sweep import SweepSummary
from lavp_bench.model.outputs import write_text
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.headers import commit_label, machine
from lavp_bench.reports.tables import setting_label


@dataclass
class BenchResult:
    """What a benchmark wrote, its sweep counts and whether it was interrupted."""

    written: dict[str, Path] = field(default_factory=dict)
    summaries: list[SweepSummary] = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0

    @property
    def ran(self) -> int:
        return sum(s.ran for s in self.summaries)

    @property
    def already_done(self) -> int:
        return sum(s.already_done for s in self.summaries)


@dataclass
class Finished:
    """What an experiment's reports are made from: the plan's stored rows and the run's metadata."""

    rows: list[RunRecord]
    plan: list[PlanEntry]
    instances: Any  # what Experiment.instances returned
    out: Path
    meta: dict[str, Any]  # bench_meta: commits, machine before/after, counts, wall time
    extra: Any = None  # what Experiment.after_runs returned


class Experiment(ABC):
    """One ``bench`` experiment (see the module docstring)."""

    #: Short name: the default db is ``OUT/<name>.db``.
    name: str
    #: The command line shown in the report header.
    command: str
    #: Seeds per (instance, spec) (deterministic solvers run once whatever it says).
    seeds: int | Sequence[int] = 1
    workers: int = 0
    #: Seconds after which the harness stops a run (the kill limit, above any solver budget).
    time_limit: float = 900.0

    @abstractmethod
    def instances(self) -> Any:
        """The instances (or named sets of them) the plan is made from."""

    @abstractmethod
    def plan(self, instances: Any) -> list[PlanEntry]:
        """The ``(spec, instances)`` pairs to run."""

    def after_runs(self, instances: Any, out: Path) -> Any:
        """Measurements beside the runs (timed into the experiment's wall time); None by default."""
        return None

    @abstractmethod
    def reports(self, done: Finished) -> dict[str, Path]:
        """Write the experiment's tables and figures into ``done.out``; returns name -> path."""


def run_experiment(exp: Experiment, out: str | Path, *, db: str | Path | None = None,
                   progress: bool = True) -> BenchResult:
    """Run (or resume) ``exp`` into ``db`` (default ``OUT/<name>.db``) and write its reports into ``out``."""
    t0 = time.perf_counter()
    start = machine()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    db = Path(db) if db else out / f"{exp.name}.db"
    instances = exp.instances()
    plan = exp.plan(instances)
    result = BenchResult()
    result.summaries = run_plan(plan, db, seeds=exp.seeds, workers=exp.workers, time_limit=exp.time_limit,
                                progress=progress)
    result.interrupted = any(s.interrupted for s in result.summaries)
    if result.interrupted:
        return result
    extra = exp.after_runs(instances, out)
    rows = planned_rows(db, plan)
    result.wall_s = time.perf_counter() - t0
    meta = bench_meta(result, start, rows)
    result.written.update(exp.reports(Finished(rows, plan, instances, out, meta, extra)))
    return result


def bench_meta(result: BenchResult, start: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The run metadata every report records (commits, the machine before and after, counts, wall time)."""
    return {"commit": commit_label(), "start": start, "end": machine(), "wall_s": result.wall_s, "ran": result.ran,
            "already_done": result.already_done, "runs_wall_s": sum(r.get("wall_s") or 0.0 for r in rows),
            "run_commits": sorted({r["commit"] for r in rows if r.get("commit")}),
            "run_hosts": sorted({r["host"] for r in rows if r.get("host")})}


def write_markdown(out: Path, name: str, parts: Sequence[str]) -> dict[str, Path]:
    """``OUT/<name>.md``: the report's parts, a blank line between them."""
    path = out / f"{name}.md"
    write_text(path, "\n\n".join(parts) + "\n", what="markdown report")
    return {path.name: path}


def write_meta(out: Path, name: str, meta: Mapping[str, Any], config: Any = None) -> dict[str, Path]:
    """``OUT/<name>_meta.json``: the run metadata (:func:`bench_meta`) and the experiment's config dataclass."""
    path = out / f"{name}_meta.json"
    doc = dict(meta) if config is None else {**meta, "config": asdict(config)}
    write_text(path, json.dumps(doc, indent=1, default=str) + "\n", what="run metadata")
    return {path.name: path}


def plan_order(plan: Sequence[PlanEntry]) -> dict[str, int]:
    """Table order of the settings' labels: the plan's order."""
    out: dict[str, int] = {}
    for spec, _ in plan:
        s = parse_spec(spec)
        out.setdefault(setting_label(s.name, s.params_str), len(out))
    return out


def run_order(r: Mapping[str, Any]) -> tuple:
    """Sort key of the per-run CSVs: instance, solver, params, seed."""
    return r["instance"], r["solver"], r["params"] or "", r["seed"]
