"""What the ``bench`` experiments share: instance folders and solver presets, drawing instance sets,
one warmed-up worker pool for all sweeps of a benchmark, readable solver labels, grouped tables and
the run metadata every report records. Workers warm up the plan's solver families before their
first run (:mod:`lavp_bench.harness.warmup`)."""

from __future__ import annotations

import csv
import statistics
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lavp_bench.algorithms.sequencing import DEFAULT_MAX_USERS
from lavp_bench.harness import SweepSummary, make_executor, run_sweep
from lavp_bench.harness.store import REPORT_COLUMNS, ResultStore
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance
from lavp_bench.model.outputs import atomic_output
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.headers import commit_label, machine
from lavp_bench.reports.stats import fmt, fmt_s, mean
from lavp_bench.reports.tables import solver_label
from lavp_bench.sets.generate import draw_instance

REPO = Path(__file__).resolve().parents[2]


def shipped_instances() -> Path:
    """The instance sets that ship with lavp-bench: ``instances/`` of a source checkout, else the
    installed package's copy (``lavp_bench/data/instances``, via importlib.resources)."""
    if (REPO / "instances" / "city").is_dir():
        return REPO / "instances"
    from importlib.resources import files

    root = Path(str(files("lavp_bench") / "data" / "instances"))
    if not (root / "city").is_dir():
        raise LavpError(f"the shipped instance sets are missing (looked in {REPO / 'instances'} and {root}): "
                        "reinstall lavp-bench, or pass the instances explicitly (--map/--size-map, --instances, PATH)")
    return root


def _shipped(*parts: str) -> Path:
    try:
        return shipped_instances().joinpath(*parts)
    except LavpError:
        return (REPO / "instances").joinpath(*parts)  # named in the error the experiment raises on use


CITY_MAPS = _shipped("city", "maps")


#: Map of ``bench scale`` unless ``--map`` says otherwise (shipped in instances/city/maps).
DEFAULT_MAP = CITY_MAPS / "Berlin_1_256.map"


#: Map whose centred crops make the size sweep: Paris' centre is built up, so from 64 cells on most
#: spot pairs have no straight line and OMPL must plan (Berlin's centre is open up to 64 cells).
DEFAULT_SIZE_MAP = CITY_MAPS / "Paris_1_256.map"


DEFAULT_TSPPD = _shipped("tsppd-grubhub")


DEFAULT_CITY = _shipped("city")


#: Solver families ``--solvers`` can choose from (dqn is never run here: per-instance training).
FAMILIES = ("exact", "ortools", "dlaco", "ompl", "visibility", "random")


#: DL-ACO on 256x256 maps: the paper's options leave long pairs unconnected (t_max=100 moves and an
#: inverse heuristic whose pull fades with range; solvers/dlaco.py), these connect them all.
DLACO_BIG_MAP = "dlaco:eta=detour,heuristic=exact,t_max=auto"


DLACO_SEQUENCING = "dlaco:paths=exact"


#: DL-ACO's big-map options without the exact heuristic (octile): do the ants find the pairs alone?
DLACO_OCTILE_BIG_MAP = "dlaco:deadend=backtrack,eta=detour,t_max=auto"


GAP_EPS = 1e-7  # a gap below this (percent) counts as "at the optimum"


#: The committed per-run CSVs: the report columns without the bulky solver stats (layer matrices,
#: per-pair timings) and package versions; both stay in the db.
RUNS_CSV_COLUMNS = tuple(c for c in REPORT_COLUMNS if c not in ("stats", "versions"))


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


def crop_center(blocked: np.ndarray, side: int) -> tuple[np.ndarray, tuple[int, int]]:
    """The centred ``side x side`` window of a map and its top-left corner ``(x0, y0)``."""
    X, Y = blocked.shape
    if side > min(X, Y):
        raise LavpError(f"map size {side} is larger than the {X}x{Y} map")
    x0, y0 = (X - side) // 2, (Y - side) // 2
    return blocked[x0:x0 + side, y0:y0 + side].copy(), (x0, y0)


def draw_set(blocked: np.ndarray, n: int, count: int, seed: Sequence[int], name: str, meta: dict,
          corner_cutting: bool) -> list[Instance]:
    rng = np.random.default_rng(list(seed))
    try:
        return [draw_instance(blocked, n, rng, name=f"{name}-{k:02d}", corner_cutting=corner_cutting,
                              meta={**meta, "generator": {**meta.get("generator", {}), "index": k}})
                for k in range(count)]
    except ValueError as e:
        raise LavpError(f"{name}: {e}") from None


PlanEntry = tuple[str, list[Instance]]


def exact_spec(dp_max_users: int) -> str:
    """The exact DP up to ``dp_max_users`` (skipped above): what ``bench scale`` measures."""
    return "exact:method=dp" if dp_max_users == DEFAULT_MAX_USERS else f"exact:max_users={dp_max_users},method=dp"


def worker_pool(workers: int, families: Iterable[str]):
    """The executor of a benchmark's sweeps: ``workers`` processes that warm up ``families`` as they
    start (0: runs in this process, no warm-up)."""
    from lavp_bench.harness import ProcessExecutor

    if workers == 0:
        return make_executor("local", workers=0)
    return ProcessExecutor(workers, warm_up=sorted(set(families)))  # workers warm up before they are ready


def instance_key(inst: Instance) -> tuple[str, str]:
    return inst.content_hash, inst.name


class SharedExecutor:
    """One worker pool for all of a benchmark's sweeps: :func:`run_sweep` closes the executor it is
    given, so this hands it a view whose ``close`` does nothing, and the benchmark closes the pool
    after its last sweep (workers start, and warm up, once)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def run(self, tasks, time_limit):
        return self.inner.run(tasks, time_limit)

    def close(self) -> None:
        pass


def run_plan(plan: list[PlanEntry], db: Path, *, seeds: int | Sequence[int], workers: int, time_limit: float,
              progress: bool, result: BenchResult) -> None:
    """One :func:`run_sweep` per distinct instance set (specs sharing a set run together), all on
    one pool of ``workers`` processes (0: in this process)."""
    groups: dict[tuple, tuple[list[Instance], list[str]]] = {}
    for spec, insts in plan:
        key = tuple(sorted(instance_key(i) for i in insts))
        entry = groups.setdefault(key, (insts, []))
        if spec not in entry[1]:
            entry[1].append(spec)
    pool = worker_pool(workers, (spec.partition(":")[0] for spec, _ in plan))
    try:
        for insts, specs in groups.values():
            summary = run_sweep(insts, specs, db, seeds=seeds, time_limit=time_limit,
                                executor=SharedExecutor(pool), progress=progress)
            result.summaries.append(summary)
            if summary.interrupted:
                result.interrupted = True
                return
    finally:
        pool.close()


def planned_rows(db: Path, plan: list[PlanEntry]) -> list[dict[str, Any]]:
    """The stored rows of ``plan`` (reference columns computed over the whole db)."""
    wanted = set()
    for spec, insts in plan:
        s = parse_spec(spec)
        for i in insts:
            wanted.add((*instance_key(i), s.name, s.params_str))
    with ResultStore(db, create=False) as store:
        rows = store.rows()
    return [r for r in rows if (r["instance_hash"], r["instance"], r["solver"], r["params"] or "") in wanted]


_LABEL_CACHE: dict[tuple[str, str], str] = {}


def setting_label(solver: str, params: str | None) -> str:
    """A readable name for a solver configuration: ``ortools routing 5 s``, ``ortools cpsat 10 s``,
    ``exact branch-and-cut (no cuts) 60 s``, ``dlaco (paper defaults)``, ``dlaco paths=exact``; otherwise ``solver[:params]``."""
    key = (solver, params or "")
    if key in _LABEL_CACHE:
        return _LABEL_CACHE[key]
    label = solver_label({"solver": solver, "params": params})
    if solver == "ortools":
        o = parse_spec(label).build().options
        rest = ",".join(p for p in (params or "").split(",") if p and not p.startswith(("engine=", "time_limit=")))
        label = f"ortools {o.engine} {o.time_limit:g} s" + (f" ({rest})" if rest else "")
    elif solver == "exact" and "method=" in (params or ""):
        o = parse_spec(label).build().options
        rest = ",".join(p for p in (params or "").split(",")
                        if p and not p.startswith(("method=", "time_limit=", "cuts=")))
        label = (f"exact {o.method}" + ("" if o.cuts else " (no cuts)")
                 + (f" {o.time_limit:g} s" if o.time_limit is not None else "") + (f" ({rest})" if rest else ""))
    elif solver == "dlaco" and not params:
        label = "dlaco (paper defaults)"
    elif solver == "dlaco":
        label = f"dlaco {params}"
    _LABEL_CACHE[key] = label
    return label


def row_label(row: dict[str, Any]) -> str:
    return setting_label(row["solver"], row.get("params"))


def plan_order(plan: list[PlanEntry]) -> dict[str, int]:
    """Table order of labels: the plan's order."""
    out: dict[str, int] = {}
    for spec, _ in plan:
        s = parse_spec(spec)
        out.setdefault(setting_label(s.name, s.params_str), len(out))
    return out


def run_order(r: dict[str, Any]) -> tuple:
    return r["instance"], r["solver"], r["params"] or "", r["seed"]


def solver_time(r: dict[str, Any]) -> float:
    return (r.get("prep_s") or 0.0) + (r.get("solve_s") or 0.0)


def status_note(rs: list[dict[str, Any]]) -> str:
    counts: dict[str, int] = defaultdict(int)
    for r in rs:
        if r["status"] != "ok":
            counts[r["status"]] += 1
    return ", ".join(f"{s} {c}" for s, c in sorted(counts.items()))


def first_message(rs: list[dict[str, Any]]) -> str:
    msgs = [r.get("message") for r in rs if r["status"] != "ok" and r.get("message")]
    return (msgs[0] if msgs else "").replace("|", "/")[:110]


def group_table(rows: list[dict[str, Any]], xkey: Callable[[dict], int], xname: str,
                 order: dict[str, int]) -> tuple[list[str], list[list[Any]]]:
    """Per (solver setting, x): runs, ok, failures, times and gaps; rows sorted by plan order, x."""
    groups: dict[tuple[str, int], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(row_label(r), xkey(r))].append(r)
    header = ["solver", xname, "runs", "ok", "not ok", "mean time s", "max time s", "mean wall s",
              "mean gap %", "max gap %", "gap vs", "note"]
    table = []
    for (label, x), rs in sorted(groups.items(), key=lambda kv: (order.get(kv[0][0], 99), kv[0][0], kv[0][1])):
        ok = [r for r in rs if r["status"] == "ok"]
        gaps = [r["gap_pct"] for r in ok if r.get("gap_pct") is not None]
        kinds = "/".join(sorted({r["optimum_kind"] for r in ok if r.get("optimum_kind")}))
        times = [solver_time(r) for r in ok]
        table.append([label, x, len(rs), len(ok), status_note(rs), fmt_s(mean(times)), fmt_s(max(times) if times else None),
                      fmt_s(mean([r["wall_s"] or 0.0 for r in rs])), fmt(mean(gaps), 2),
                      fmt(max(gaps) if gaps else None, 2),
                      kinds, first_message(rs)])
    return header, table


def mean_series(rows: list[dict[str, Any]], xkey: Callable[[dict], float], ykey: Callable[[dict], float | None]
            ) -> dict[str, dict[float, float]]:
    """``label -> x -> mean y`` over ok rows with a y."""
    acc: dict[str, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r["status"] == "ok":
            y = ykey(r)
            if y is not None:
                acc[row_label(r)][xkey(r)].append(y)
    return {label: {x: statistics.fmean(v) for x, v in xs.items()} for label, xs in acc.items()}


def write_table_csv(path: Path, header: Sequence[str], table: Sequence[Sequence[Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(table)
    return path


def bench_meta(result: BenchResult, start: dict[str, Any], t0: float, rows: list[dict]) -> dict[str, Any]:
    result.wall_s = time.perf_counter() - t0
    return {"commit": commit_label(), "start": start, "end": machine(), "wall_s": result.wall_s, "ran": result.ran,
            "already_done": result.already_done, "runs_wall_s": sum(r.get("wall_s") or 0.0 for r in rows),
            "run_commits": sorted({r["commit"] for r in rows if r.get("commit")}),
            "run_hosts": sorted({r["host"] for r in rows if r.get("host")})}


def with_overrides(cfg: Any, **kw: Any) -> Any:
    """``dataclasses.replace`` with the keyword arguments that are not None."""
    return replace(cfg, **{k: v for k, v in kw.items() if v is not None})

