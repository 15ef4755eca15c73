"""``lavp-bench bench city``: grid vs continuous on the city maps, i.e. what the 8-connected model
costs against the any-angle optimum."""

from __future__ import annotations

import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from lavp_bench.algorithms.sequencing import DEFAULT_MAX_USERS
from lavp_bench.experiments.driver import (
    BenchResult,
    Experiment,
    Finished,
    run_experiment,
    run_order,
    write_markdown,
    write_meta,
)
from lavp_bench.experiments.presets import RUNS_CSV_COLUMNS, exact_spec
from lavp_bench.harness.plans import PlanEntry, instance_key
from lavp_bench.harness.record import Rows
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance, load_instances
from lavp_bench.reports.headers import bench_header
from lavp_bench.reports.plots import line_plot
from lavp_bench.reports.stats import fmt, mean
from lavp_bench.reports.tables import markdown_table, row_label, write_csv, write_table_csv
from lavp_bench.sets.shipped import DEFAULT_CITY


def city_plan(instances: list[Instance], *, dp_max_users: int = DEFAULT_MAX_USERS,
              ortools_time: float = 10.0) -> list[PlanEntry]:
    """Grid reference (exact up to ``dp_max_users``, OR-Tools routing beyond) and the visibility
    graph (continuous reference; OR-Tools sequencing beyond its DP) on every instance."""
    small = [i for i in instances if i.n_users <= dp_max_users]
    big = [i for i in instances if i.n_users > dp_max_users]
    vis = "visibility" if ortools_time == 10.0 else f"visibility:ortools_time={ortools_time:g}"
    plan = [(exact_spec(dp_max_users), small), (f"ortools:time_limit={ortools_time:g}", big), (vis, instances)]
    return [(s, i) for s, i in plan if i]


class CityGap(Experiment):
    """``bench city`` on the grid instances under ``paths``."""

    name = "city"

    def __init__(self, paths: Sequence[str | Path], *, dp_max_users: int, ortools_time: float, workers: int,
                 time_limit: float, command: str) -> None:
        self.paths, self.dp_max_users, self.ortools_time = paths, dp_max_users, ortools_time
        self.workers, self.time_limit, self.command = workers, time_limit, command

    def instances(self) -> list[Instance]:
        instances = [i for i in load_instances(self.paths) if i.is_grid]
        if not instances:
            raise LavpError(f"{', '.join(map(str, self.paths))}: no grid instances")
        return instances

    def plan(self, instances: list[Instance]) -> list[PlanEntry]:
        return city_plan(instances, dp_max_users=self.dp_max_users, ortools_time=self.ortools_time)

    def reports(self, done: Finished) -> dict[str, Path]:
        return _city_reports(done.rows, done.instances, done.out, done.meta, self.command, self.ortools_time)


def run_city_gap(out: str | Path, paths: Sequence[str | Path] = (DEFAULT_CITY,), *, db: str | Path | None = None,
                 dp_max_users: int = DEFAULT_MAX_USERS, ortools_time: float = 10.0, workers: int = 2,
                 time_limit: float = 900.0, progress: bool = True,
                 command: str = "lavp-bench bench city") -> BenchResult:
    """What the 8-connected grid costs against the continuous optimum, per map, corner-cutting flag
    and N: ``city.md``, ``city.csv`` (per instance), ``city_gap.png``, ``runs.csv``."""
    exp = CityGap(paths, dp_max_users=dp_max_users, ortools_time=ortools_time, workers=workers,
                  time_limit=time_limit, command=command)
    return run_experiment(exp, out, db=db, progress=progress)


def _city_reports(rows: Rows, instances: list[Instance], out: Path, meta: dict, command: str,
                  ortools_time: float) -> dict[str, Path]:
    written: dict[str, Path] = {}
    ref: dict[tuple[str, str], dict[str, tuple[float, str]]] = defaultdict(dict)
    for r in rows:
        if r.get("optimum") is not None:
            kind = r.get("distance_kind") or "grid"
            ref[(r["instance_hash"], r["instance"])][kind] = (r["optimum"], r["optimum_kind"])
    per_inst = []
    for inst in instances:
        got = ref.get(instance_key(inst), {})
        if "grid" not in got or "continuous" not in got:
            continue
        (g, gk), (c, ck) = got["grid"], got["continuous"]
        kind = "proven" if gk == ck == "proven" else "best-known"
        per_inst.append({"instance": inst.name, "map": inst.meta.get("map", ""), "corner_cutting": inst.corner_cutting,
                         "n_users": inst.n_users, "grid": g, "grid_kind": gk, "continuous": c, "continuous_kind": ck,
                         "gap_pct": 100.0 * (g - c) / c if c else None, "kind": kind})
    cols = ["instance", "map", "corner_cutting", "n_users", "grid", "grid_kind", "continuous", "continuous_kind",
            "gap_pct", "kind"]
    written["city.csv"] = write_table_csv(out / "city.csv", cols, [[p[c] for c in cols] for p in per_inst])
    written["runs.csv"] = write_csv(sorted(rows, key=run_order), out / "runs.csv", RUNS_CSV_COLUMNS)
    groups: dict[tuple, list[Mapping[str, Any]]] = defaultdict(list)
    for p in per_inst:
        groups[(p["map"], p["corner_cutting"], p["n_users"])].append(p)
        groups[("all maps", p["corner_cutting"], p["n_users"])].append(p)
    header = ["map", "corner cutting", "N", "instances", "mean grid", "mean continuous", "mean gap %", "min gap %",
              "max gap %", "kind"]
    table = []
    for (m, cc, n), ps in sorted(groups.items(),
                                 key=lambda kv: (kv[0][0] == "all maps", kv[0][0], not kv[0][1], kv[0][2])):
        gaps = [p["gap_pct"] for p in ps if p["gap_pct"] is not None]
        table.append([m, str(cc).lower(), n, len(ps), fmt(mean([p["grid"] for p in ps]), 1),
                      fmt(mean([p["continuous"] for p in ps]), 1), fmt(mean(gaps), 2), fmt(min(gaps), 2), fmt(max(gaps), 2),
                      "/".join(sorted({p["kind"] for p in ps}))])
    fails = [r for r in rows if r["status"] != "ok"]
    summary = []
    for cc in (True, False):
        proven = [p["gap_pct"] for p in per_inst if p["corner_cutting"] == cc and p["kind"] == "proven"]
        other = [p["gap_pct"] for p in per_inst if p["corner_cutting"] == cc and p["kind"] != "proven"]
        if proven:
            summary.append(f"- corner_cutting {str(cc).lower()}: the 8-connected optimum is "
                           f"{statistics.fmean(proven):.2f} % longer than the continuous optimum on average "
                           f"({min(proven):.2f}-{max(proven):.2f} %, "
                           f"{len(proven)} instances with both optima proven)"
                           + (f"; {statistics.fmean(other):.2f} % on {len(other)} larger instances (best-known vs "
                              "best-known, OR-Tools sequencing on both sides)" if other else "") + ".")
    heuristic = [p for p in per_inst if p["kind"] != "proven" and p["gap_pct"] is not None]
    below = [p for p in heuristic if p["gap_pct"] < 0]
    if below:
        summary.append(f"- Beyond the DP both sides are OR-Tools sequencing ({ortools_time:g} s): {len(below)} of "
                       f"{len(heuristic)} such gaps are negative (the grid route shorter than the continuous one, "
                       "which no optimum allows), so there the heuristic's noise is as large as what the grid costs: "
                       "those rows measure OR-Tools' sequencing, the proven rows measure the grid model.")
    if fails:
        summary.append(f"- {len(fails)} runs did not finish ok: "
                       + "; ".join(f"{r['instance']} {row_label(r)}: {r['status']} {(r.get('message') or '')[:80]}"
                                   for r in fails[:5]))
    text = [bench_header("Grid vs continuous: what the 8-connected model costs on the city maps", command, meta),
            "Grid optimum: `exact` (proven) up to the DP's limit, OR-Tools routing "
            f"({ortools_time:g} s, best-known) beyond. Continuous optimum: `visibility` (exact any-angle shortest paths "
            "between the spots + DP sequencing, proven; OR-Tools sequencing beyond N=12, best-known). Gap = "
            "`100 * (grid - continuous) / continuous`. With corner cutting a diagonal may squeeze between two "
            "blocked cells (and a continuous path through their shared corner); without it neither may.",
            "## Summary\n\n" + "\n".join(summary), markdown_table(header, table)]
    written.update(write_markdown(out, "city", text))
    series: dict[str, dict[float, float]] = defaultdict(dict)
    for (m, cc, n), ps in groups.items():
        if m == "all maps":
            gaps = [p["gap_pct"] for p in ps if p["gap_pct"] is not None]
            if gaps:
                series[f"corner_cutting {str(cc).lower()}"][n] = statistics.fmean(gaps)
    p = line_plot(dict(series), out / "city_gap.png", xlabel="number of users N", ylabel="grid over continuous, mean %",
              title="What the 8-connected grid costs (city maps)", logy=False)
    if p:
        written["city_gap.png"] = p
    written.update(write_meta(out, "city", meta))
    return written
