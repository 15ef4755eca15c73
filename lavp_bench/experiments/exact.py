"""``lavp-bench bench exact``: time to proof of the exact sequencing methods by size, side by side.

On the Grubhub TSPPD set and on Euclidean instances drawn as the TSPPD literature draws them
(:func:`lavp_bench.sets.euclidean.draw_euclidean`), one run per (method, instance): the DP
(``exact:method=dp``, up to ``dp_max_users``), branch-and-cut with separated cuts, the same MIP
without them (``cuts=false``, the plain MIP) and CP-SAT, each within ``budget`` seconds; OR-Tools
routing (and VROOM where that solver is installed) as heuristic rows, with their gap to the proof
or, where there is none, the gap at most to the best certified bound (``gap_bound_pct``).
Everything goes through the harness (route-checked distances, resumable db).
"""

from __future__ import annotations

import json
import math
import statistics
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lavp_bench.experiments import driver
from lavp_bench.experiments.presets import RUNS_CSV_COLUMNS
from lavp_bench.harness.plans import PlanEntry
from lavp_bench.harness.record import Rows
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance, load_instances, parse_instance
from lavp_bench.model.outputs import write_text
from lavp_bench.model.solver import parse_spec, solver_names
from lavp_bench.reports.headers import bench_header
from lavp_bench.reports.plots import line_plot
from lavp_bench.reports.stats import fmt, fmt_s, solver_time
from lavp_bench.reports.tables import markdown_table, row_label, setting_label, write_csv, write_table_csv
from lavp_bench.sets.euclidean import draw_euclidean
from lavp_bench.sets.shipped import DEFAULT_TSPPD

#: The roles of the plan, in table order; ``heuristic`` rows are never counted as proofs.
PROVERS = ("dp", "branch-and-cut", "mip", "cpsat")


@dataclass(frozen=True)
class ExactBenchConfig:
    """What ``bench exact`` runs."""

    grubhub: str | None = str(DEFAULT_TSPPD)  # None: no Grubhub rows
    grubhub_max_users: int | None = None
    grubhub_per_size: int | None = None
    euclid_users: tuple[int, ...] = (5, 10, 15, 20, 25, 30, 35, 40, 50, 75, 100)
    euclid_count: int = 3
    euclid_seed: int = 0
    dp_max_users: int = 13
    mip_max_users: int = 40  # the plain MIP and CP-SAT only up to here: beyond, they only burn the budget
    budget: float = 600.0
    heuristic_limit: float = 5.0
    workers: int = 2


EXACT_FULL = ExactBenchConfig()

#: ``--quick``: seconds, not hours: Grubhub N <= 5 (one per size), Euclidean N = 5 and 8.
EXACT_QUICK = ExactBenchConfig(grubhub_max_users=5, grubhub_per_size=1, euclid_users=(5, 8), euclid_count=1,
                               dp_max_users=8, budget=10.0, heuristic_limit=0.2, mip_max_users=8)


def euclidean_instance(n_users: int, seed: int) -> Instance:
    """A literature Euclidean TSPPD instance as a ``lavp-instance/1`` cost-matrix instance (node
    ``0`` the depot start, ``2N+1`` its copy as the end; classic semantics where instances have them)."""
    costs = draw_euclidean(n_users, seed)
    doc: dict[str, Any] = {
        "format": "lavp-instance/1", "name": f"euclid-n{n_users:03d}-s{seed:02d}", "costs": costs.tolist(),
        "start": 0, "car_park": 2 * n_users + 1,
        "users": [{"pickup": u, "dropoff": n_users + u} for u in range(1, n_users + 1)],
        "meta": {"generator": {"kind": "euclidean", "square": 1000, "costs": "nint", "n_users": n_users,
                               "seed": seed}}}
    doc["semantics"] = "classic"  # the literature's objective (DESIGN section 8)
    return parse_instance(doc)


def exact_instances(cfg: ExactBenchConfig) -> dict[str, list[Instance]]:
    """``{"grubhub": [...], "euclidean": [...]}``: the two instance sets of the benchmark."""
    sets: dict[str, list[Instance]] = {}
    if cfg.grubhub:
        insts = [i for i in load_instances([cfg.grubhub]) if not i.is_grid
                 and (cfg.grubhub_max_users is None or i.n_users <= cfg.grubhub_max_users)]
        if cfg.grubhub_per_size is not None:
            by: dict[int, list[Instance]] = defaultdict(list)
            for i in sorted(insts, key=lambda i: i.name):
                by[i.n_users].append(i)
            insts = [i for n in sorted(by) for i in by[n][:cfg.grubhub_per_size]]
        sets["grubhub"] = insts
    sets["euclidean"] = [euclidean_instance(n, cfg.euclid_seed + k) for n in cfg.euclid_users
                         for k in range(cfg.euclid_count)]
    if not any(sets.values()):
        raise LavpError("bench exact: no instances to run")
    return sets


def method_specs(cfg: ExactBenchConfig) -> dict[str, str]:
    """Role -> solver spec: the provers within ``budget``, the heuristics within ``heuristic_limit``."""
    b, h = f"{cfg.budget:g}", f"{cfg.heuristic_limit:g}"
    specs = {"dp": "exact:method=dp", "branch-and-cut": f"exact:method=branch-and-cut,time_limit={b}",
             "mip": f"exact:cuts=false,method=branch-and-cut,time_limit={b}",
             "cpsat": f"ortools:engine=cpsat,time_limit={b}", "routing": f"ortools:time_limit={h}"}
    if "vroom" in solver_names():  # an entry point: absent when the package is installed without it
        specs["vroom"] = "vroom"
    return specs


def exact_plan(cfg: ExactBenchConfig, sets: dict[str, list[Instance]]) -> list[PlanEntry]:
    """The (spec, instances) pairs of ``bench exact``."""
    every = [i for insts in sets.values() for i in insts]
    cap = {"dp": cfg.dp_max_users, "mip": cfg.mip_max_users, "cpsat": cfg.mip_max_users}
    plan = [(spec, [i for i in every if i.n_users <= cap.get(role, math.inf)])
            for role, spec in method_specs(cfg).items()]
    return [(s, i) for s, i in plan if i]


class ExactBench(driver.Experiment):
    """``bench exact`` as :class:`ExactBenchConfig` says."""

    name = "exact"

    def __init__(self, cfg: ExactBenchConfig, command: str) -> None:
        self.cfg, self.command, self.workers = cfg, command, cfg.workers
        self.time_limit = 1.25 * cfg.budget + 30  # the provers' budget plus the path layer and the hand-over

    def instances(self) -> dict[str, list[Instance]]:
        return exact_instances(self.cfg)

    def plan(self, instances: dict[str, list[Instance]]) -> list[PlanEntry]:
        return exact_plan(self.cfg, instances)

    def reports(self, done: driver.Finished) -> dict[str, Path]:
        set_of = {i.content_hash: name for name, insts in done.instances.items() for i in insts}
        return _reports(done.rows, done.plan, self.cfg, set_of, done.out, done.meta, self.command)


def run_exact_bench(out: str | Path, cfg: ExactBenchConfig = EXACT_FULL, *, db: str | Path | None = None,
                    progress: bool = True, command: str = "lavp-bench bench exact") -> driver.BenchResult:
    """Run (or resume) the benchmark into ``db`` (default ``OUT/exact.db``) and write ``exact.md``,
    ``exact_proof.csv``, ``exact_heuristics.csv``, ``exact_traces.json``, ``runs.csv`` and the plots."""
    return driver.run_experiment(ExactBench(cfg, command), out, db=db, progress=progress)


def _role(label: str, roles: dict[str, str]) -> str:
    return roles.get(label, label)


def time_to_proof(rows: Rows) -> float | None:
    """Median seconds to proof, a run without proof counting as never (None unless over half proved)."""
    times = sorted(solver_time(r) if r["status"] == "ok" and r.get("proven_optimal") else math.inf for r in rows)
    if not times:
        return None
    med = statistics.median(times)  # an even count averages the middle two: inf unless over half proved
    return med if math.isfinite(med) else None


def own_gap_pct(r: Mapping[str, Any]) -> float | None:
    """A run's certified gap at most, ``100 (distance - own bound) / own bound`` (0 when proven)."""
    if r["status"] != "ok" or r.get("distance") is None:
        return None
    if r.get("proven_optimal"):
        return 0.0
    b = r.get("bound")
    return None if b is None or b <= 0 else 100.0 * (r["distance"] - b) / b


def root_gap_pct(r: Mapping[str, Any]) -> float | None:
    """A branch-and-cut run's root gap at most, ``100 (distance - root bound) / distance`` (the root
    LP with every separated family, against the run's own tour; None without a root bound)."""
    if r["status"] != "ok" or not r.get("distance") or not r.get("stats"):
        return None
    root = r["stats"].get("root_bound")
    return None if root is None else max(0.0, 100.0 * (r["distance"] - root) / r["distance"])


def _summary(pt: list[list[Any]], series: dict[str, dict[str, dict[float, float]]], label_of: dict[str, str],
             order: dict[str, int]) -> list[str]:
    """Proofs per method and set, and branch-and-cut's speed-up over the others where both proved."""
    proofs: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    for name, _, label, runs, proven, *_ in pt:
        proofs[(name, label)][0] += proven
        proofs[(name, label)][1] += runs
    lines = [f"- {name}, {label}: {k}/{m} proven." for (name, label), (k, m)
             in sorted(proofs.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99)))]
    bc = label_of["branch-and-cut"]
    for name, s in sorted(series.items()):
        for n in sorted(s.get(bc, {})):
            others = [f"{label} {s[label][n] / s[bc][n]:.3g}x" for role in ("mip", "cpsat", "dp")
                      if (label := label_of.get(role)) and n in s.get(label, {})]
            if others:
                lines.append(f"- {name} N={n}: branch-and-cut {fmt_s(s[bc][n])} s median to proof; others' time "
                             "to proof relative to it: " + ", ".join(others) + ".")
    return lines


def _reports(rows: Rows, plan: list[PlanEntry], cfg: ExactBenchConfig, set_of: dict[str, str], out: Path,
             meta: dict, command: str) -> dict[str, Path]:
    written: dict[str, Path] = {}
    order = driver.plan_order(plan)
    specs = method_specs(cfg)
    roles = {setting_label(p.name, p.params_str): role for role, p in ((k, parse_spec(s)) for k, s in specs.items())}
    by: dict[tuple[str, str, int], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        by[(set_of.get(r["instance_hash"], "?"), row_label(r), r["n_users"])].append(r)
    host = meta["end"]["host"]
    # time to proof and certified gaps of the provers
    ph = ["set", "N", "method", "runs", "proven", "median s to proof", "max s to proof", "unproven: mean / max gap at most %",
          "root gap at most % (mean / max)"]
    pt: list[list[Any]] = []
    series: dict[str, dict[str, dict[float, float]]] = defaultdict(dict)
    gap_series: dict[str, dict[float, float]] = {}
    for (name, label, n), rs in sorted(by.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][2])):
        if _role(label, roles) not in PROVERS:
            continue
        proven = [r for r in rs if r["status"] == "ok" and r.get("proven_optimal")]
        open_gaps = [g for r in rs if not r.get("proven_optimal") and (g := own_gap_pct(r)) is not None]
        ttp = time_to_proof(rs)
        if ttp is not None:
            series[name].setdefault(label, {})[n] = ttp
        if name == "euclidean":
            gaps = [g for r in rs if (g := own_gap_pct(r)) is not None]
            if gaps and len(gaps) == len(rs):
                gap_series.setdefault(label, {})[n] = statistics.fmean(gaps)
        roots = [g for r in rs if (g := root_gap_pct(r)) is not None]
        pt.append([name, n, label, len(rs), len(proven), fmt_s(ttp), fmt_s(max(map(solver_time, proven)) if proven else None),
                   f"{fmt(statistics.fmean(open_gaps), 2)} / {fmt(max(open_gaps), 2)}" if open_gaps else "",
                   f"{fmt(statistics.fmean(roots), 2)} / {fmt(max(roots), 2)}" if roots else ""])
    # heuristics against the proof or the bound
    hh = ["set", "N", "solver", "runs", "ok", "mean s", "mean gap %", "gap vs", "mean / max gap at most %"]
    ht: list[list[Any]] = []
    for (name, label, n), rs in sorted(by.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][2])):
        if _role(label, roles) in PROVERS:
            continue
        ok = [r for r in rs if r["status"] == "ok"]
        gaps = [r["gap_pct"] for r in ok if r.get("gap_pct") is not None]
        at_most = [r["gap_bound_pct"] for r in ok if r.get("gap_bound_pct") is not None]
        kinds = "/".join(sorted({r["optimum_kind"] for r in ok if r.get("optimum_kind")}))
        ht.append([name, n, label, len(rs), len(ok), fmt_s(statistics.fmean(map(solver_time, ok)) if ok else None),
                   fmt(statistics.fmean(gaps), 2) if gaps else "", kinds,
                   f"{fmt(statistics.fmean(at_most), 2)} / {fmt(max(at_most), 2)}" if at_most else ""])
    written["exact_proof.csv"] = write_table_csv(out / "exact_proof.csv", ph, pt)
    written["exact_heuristics.csv"] = write_table_csv(out / "exact_heuristics.csv", hh, ht)
    written["runs.csv"] = write_csv(sorted(rows, key=driver.run_order), out / "runs.csv", RUNS_CSV_COLUMNS)
    traces = [{"instance": r["instance"], "n_users": r["n_users"], "solver": row_label(r),
               "trace": (r.get("stats") or {}).get("trace")}
              for r in sorted(rows, key=driver.run_order) if r["solver"] == "exact"]
    write_text(out / "exact_traces.json", json.dumps(traces, separators=(",", ":")) + "\n", what="traces")
    written["exact_traces.json"] = out / "exact_traces.json"
    budget = f"budget {cfg.budget:g} s per run, {host}"
    for name, s in series.items():
        p = line_plot(s, out / f"exact_time_{name}.png", xlabel="number of requests N",
                      ylabel="median seconds to proof (log)", title=f"{name}: time to proof ({budget})",
                      logx=False, logy=True, order=order)
        if p:
            written[p.name] = p
    p = line_plot(gap_series, out / "exact_gap_euclidean.png", xlabel="number of requests N",
                  ylabel="mean certified gap at most % (0 = proven)", title=f"euclidean: gap left at the budget ({budget})",
                  logx=False, logy=False, order=order)
    if p:
        written[p.name] = p
    summary = _summary(pt, series, {role: label for label, role in roles.items()}, order)
    neg = [r for r in rows if r.get("optimum_kind") == "proven" and (r.get("gap_pct") or 0.0) < -1e-7]
    if neg:
        summary.append(f"- ALARM: {len(neg)} runs below a proven optimum: "
                       + ", ".join(f"{r['instance']} {row_label(r)}" for r in neg[:5]))
    bad = [r for r in rows if r.get("proven_optimal") and r.get("optimum") is not None
           and r["distance"] > r["optimum"] + 1e-6 * max(1.0, r["optimum"])]
    if bad:
        summary.append(f"- ALARM: {len(bad)} runs proved a value above another proof: "
                       + ", ".join(f"{r['instance']} {row_label(r)}" for r in bad[:5]))
    text = [bench_header("Exact sequencing at scale: time to proof and certified gaps", command, meta),
            f"Methods: the DP (N <= {cfg.dp_max_users}), branch-and-cut (SCIP, separated subtour and precedence cuts), "
            f"the same MIP without the separated cuts and CP-SAT (N <= {cfg.mip_max_users}), each within "
            f"{cfg.budget:g} s per run; OR-Tools routing ({cfg.heuristic_limit:g} s) as a heuristic. Instances: Grubhub "
            f"TSPPD and Euclidean ones drawn as in the literature (uniform on 1000x1000, nint costs, depot start and "
            f"end; N = {', '.join(map(str, cfg.euclid_users))}, {cfg.euclid_count} each). Time to proof is the median "
            "solver time with unproven runs counted as never (shown where over half are proven). \"Gap at most\" is "
            "the run's distance against its own certified lower bound (provers) or the best bound of any reference "
            f"run (heuristics, `gap_bound_pct`). Machine: {host}, shared with other jobs (times are noisy).",
            "## Summary\n\n" + "\n".join(summary),
            "## Time to proof\n\n" + markdown_table(ph, pt),
            "## Heuristics against the proof or the bound\n\n" + markdown_table(hh, ht)]
    written.update(driver.write_markdown(out, "exact", text))
    written.update(driver.write_meta(out, "exact", meta, cfg))
    return written

