"""Branch-and-cut (or the ``exact`` solver) under seats against the same without (issue 24's
target: ``exact`` proves every instance the unconstrained one proves, at most 2x its time).

For each instance (Grubhub TSPPD files shipped under ``instances/tsppd-grubhub``, classic
semantics; random Euclidean matrices, :func:`lavp_bench.sets.euclidean.draw_euclidean`) it runs
:func:`lavp_bench.algorithms.branch_cut.solve_branch_and_cut` without a capacity and with each
capacity ``K`` (same seed, same time limit), checks every proven capacitated optimum against the
capacitated DP where N <= ``--dp-check``, and writes one JSON row per run and a markdown summary.
``--solver exact`` runs the ``exact`` solver instead (its default ``auto``: the bounded DP first,
then the DP or branch-and-cut), on the instances themselves, distance and load from the route check.

    .venv/bin/python benchmarks/seats_exact.py --grubhub 10,12,14,15 --euclid 15,20 --time-limit 60 \\
        --out results/seats/exact_bc.md
    .venv/bin/python benchmarks/seats_exact.py --solver exact --grubhub 10,12,14,15 --euclid 15,20 \\
        --time-limit 60 --out results/seats/exact_auto.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

from lavp_bench.algorithms.branch_cut import solve_branch_and_cut
from lavp_bench.algorithms.paths import shortest_paths
from lavp_bench.algorithms.sequencing import sequence_load, solve_sequence_dp
from lavp_bench.experiments.exact import euclidean_instance
from lavp_bench.harness.warmup import warm_up
from lavp_bench.model.instance import Instance, load_instance
from lavp_bench.model.route import check_route
from lavp_bench.sets.euclidean import draw_euclidean
from lavp_bench.sets.shipped import DEFAULT_TSPPD
from lavp_bench.solvers.exact import ExactSolver


def instances(grubhub: list[int], g_count: int, euclid: list[int], e_count: int) -> list[tuple[str, Instance]]:
    out = []
    for n in grubhub:
        for i in range(g_count):
            inst = load_instance(Path(DEFAULT_TSPPD) / f"grubhub-{n:02d}-{i}.json")
            out.append((inst.name, inst))
    for n in euclid:
        for seed in range(e_count):
            out.append((f"euclid-{n}-s{seed}", euclidean_instance(n, seed)))  # draw_euclidean's matrix
    return out


def run_one(solver: str, inst: Instance, d: np.ndarray, k: int | None, time_limit: float) -> dict:
    """One run: proven, cost, bound, load and the method's stats."""
    n = inst.n_users
    if solver == "branch-and-cut":
        r = solve_branch_and_cut(d, n, capacity=k, time_limit=time_limit, seed=0)
        return {"proven": r.proven, "cost": r.cost, "bound": r.bound, "nodes": r.stats.get("nodes"),
                "load_max": sequence_load(r.order, n), "method": "branch-and-cut",
                "cuts": {c: v for c, v in r.stats.get("cuts", {}).items() if c.startswith("capacity")}}
    inst = inst if k is None else inst.with_capacity(k)
    out = ExactSolver(time_limit=time_limit).solve(inst, seed=0, time_limit=time_limit)
    chk = check_route(inst, out.walk, out.stops)
    assert out.status == "ok" and chk.valid, (inst.name, k, out.status, out.message)
    bound = chk.distance if out.proven_optimal else (out.bound if out.bound is not None else float("nan"))
    return {"proven": bool(out.proven_optimal), "cost": float(chk.distance), "bound": float(bound),
            "load_max": chk.load_max, "method": out.stats.get("method")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grubhub", default="10,12,14,15")
    ap.add_argument("--grubhub-count", type=int, default=2)
    ap.add_argument("--euclid", default="15,20")
    ap.add_argument("--euclid-count", type=int, default=2)
    ap.add_argument("--capacities", default="1,2,3,4")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--dp-check", type=int, default=12, help="check proven optima against the DP up to this N")
    ap.add_argument("--out", default="results/seats/exact_bc.md")
    ap.add_argument("--solver", choices=("branch-and-cut", "exact"), default="branch-and-cut",
                    help="solve_branch_and_cut itself, or the exact solver (auto)")
    a = ap.parse_args()
    ints = lambda s: [int(v) for v in s.split(",") if v]  # noqa: E731
    caps: list[int | None] = [None, *ints(a.capacities)]
    out = Path(a.out)
    rows_path = out.with_suffix(".jsonl")
    done = {}
    a.commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    if rows_path.exists():  # resume, from this commit's rows only (the report names one commit)
        rows = [json.loads(line) for line in rows_path.read_text().splitlines()]
        done = {(r["instance"], r["capacity"]): r for r in rows if r.get("commit") == a.commit}
        if len(done) < len(rows):
            print(f"{rows_path}: {len(rows) - len(done)} rows of another commit are run again", flush=True)
            rows_path.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    # compile or load the numba kernels first: branch-and-cut's capacity cuts, and `exact`'s as the
    # harness warms them (its bounded DP with reduced costs included: without, the first unlimited
    # run above N=15 paid ~2 s of compilation)
    solve_branch_and_cut(draw_euclidean(5, 0), 5, capacity=2)
    warm_up(["exact"])
    ExactSolver().solve(euclidean_instance(5, 0).with_capacity(2), seed=0)
    with rows_path.open("a") as fh:
        for name, inst in instances(ints(a.grubhub), a.grubhub_count, ints(a.euclid), a.euclid_count):
            n, d = inst.n_users, shortest_paths(inst).dist
            for k in caps:
                if (name, k) in done:
                    continue
                t = time.perf_counter()
                r = run_one(a.solver, inst, d, k, a.time_limit)
                sec = time.perf_counter() - t
                row = {"instance": name, "n": n, "capacity": k, "seconds": sec, **r, "loadavg": os.getloadavg()[0],
                       "commit": a.commit}
                if r["proven"] and n <= a.dp_check:
                    row["dp"] = solve_sequence_dp(d, n, capacity=k)[0]
                    assert abs(row["dp"] - r["cost"]) <= 1e-6 * max(1.0, abs(r["cost"])), row
                assert k is None or row["load_max"] <= k, row
                done[(name, k)] = row
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                print(json.dumps(row), flush=True)
    write_report(out, done, caps, a)


def write_report(out: Path, done: dict, caps: list[int | None], a: argparse.Namespace) -> None:
    names = list(dict.fromkeys(r["instance"] for r in done.values()))
    commit = a.commit  # the code the runs used
    loads = [r["loadavg"] for r in done.values()]
    what = "Branch-and-cut" if a.solver == "branch-and-cut" else "`exact` (auto)"
    lines = [f"# {what} under seats against the same without ({a.time_limit:g} s each)", "",
             f"Commit `{commit}`, {platform.node()} ({platform.machine()}, {os.cpu_count()} CPUs), a shared "
             f"2-core VM (1-minute load average {min(loads):.1f}-{max(loads):.1f} during the runs), SCIP single-threaded, "
             "seed 0. Command: `.venv/bin/python benchmarks/seats_exact.py "
             + ("" if a.solver == "branch-and-cut" else f"--solver {a.solver} ") + f"--grubhub {a.grubhub} --grubhub-count {a.grubhub_count} --euclid {a.euclid} "
             f"--euclid-count {a.euclid_count} --capacities {a.capacities} --time-limit {a.time_limit:g} --out {a.out}`. "
             f"Proven capacitated optima with N <= {a.dp_check} equal the capacitated DP (checked in the run).", "",
             "Each cell: seconds to proof (`-` = not proven in the limit, then the gap to the certified bound) "
             "and, for a capacity, the ratio to the unlimited run's time.", "",
             "| instance | N | unlimited | " + " | ".join(f"K={k}" for k in caps[1:]) + " |",
             "| :--- | ---: | ---: | " + " | ".join("---:" for _ in caps[1:]) + " |"]
    ratios: dict[int, list[float]] = {k: [] for k in caps[1:]}
    misses: dict[int, list[str]] = {k: [] for k in caps[1:]}
    for name in names:
        free = done.get((name, None))
        cells = []
        for k in caps:
            r = done.get((name, k))
            if r is None:
                cells.append("")
                continue
            gap = 100 * (r["cost"] - r["bound"]) / max(abs(r["cost"]), 1e-12)
            c = f"{r['seconds']:.2f}" if r["proven"] else f"- ({gap:.1f} %)"
            if k is not None and free is not None:
                if free["proven"] and r["proven"]:
                    ratio = r["seconds"] / max(free["seconds"], 1e-9)
                    ratios[k].append(ratio)
                    c += f" ({ratio:.2f}x)"
                elif free["proven"]:
                    misses[k].append(name)
            cells.append(c)
        lines.append(f"| {name} | {done[(name, caps[0])]['n']} | " + " | ".join(cells) + " |")
    lines += ["", "| capacity | proven where unlimited proves | median time ratio | max time ratio |",
              "| :--- | :--- | ---: | ---: |"]
    n_free = sum(1 for nm in names if done.get((nm, None), {}).get("proven"))
    for k in caps[1:]:
        rs = ratios[k]
        lines.append(f"| K={k} | {len(rs)} of {n_free}" + (f" (not: {', '.join(misses[k])})" if misses[k] else "")
                     + f" | {statistics.median(rs):.2f} | {max(rs):.2f} |" if rs else f"| K={k} | 0 of {n_free} | | |")
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


if __name__ == "__main__":
    main()
