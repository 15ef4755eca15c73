"""The suite's PDTSP search (`lavp_bench.algorithms.pdtsp_search`) against the literature's best-known
solutions and PyVRP at equal time, one thread, in the same run.

    .venv/bin/python benchmarks/lns_literature.py --time 10 --out results/lns/runs.csv \
        ../shared/data/pdtsp-literature/Dumitrescu/prob35a.txt ...

Each instance file is read by the suite's reader (:func:`lavp_bench.sets.pdtsp.read_pdtsp`:
classic semantics, nint Euclidean, CP = the depot; the ``.sol`` beside it gives the BKS). Every reported cost is recomputed from the returned tour on the
instance's matrix, after a precedence check. PyVRP (``pip install pyvrp==0.14.1``) gets the same
integer matrix as one vehicle from the depot back to the depot with one shipment per request.
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lavp_bench.algorithms.pdtsp_search import search
from lavp_bench.algorithms.sequencing import is_valid_sequence
from lavp_bench.sets.pdtsp import read_pdtsp


def tour_cost(d: np.ndarray, n: int, seq) -> float:
    if not is_valid_sequence(seq, n):
        raise AssertionError(f"infeasible tour {list(seq)}")
    s = np.asarray(seq)
    return float(d[s[:-1], s[1:]].sum())


def run_pyvrp(d: np.ndarray, n: int, seconds: float, seed: int) -> list[int]:
    """PyVRP's HGS: locations 0..2n (spot 2n+1 is the depot again), one shipment per request, one
    vehicle from the depot back to it; returns the spot order."""
    from pyvrp import Model
    from pyvrp.stop import MaxRuntime

    m = Model()
    locs = [m.add_location(x=0, y=0) for _ in range(2 * n + 1)]
    depot = m.add_depot(locs[0])
    m.add_vehicle_type(num_available=1, start_depot=depot, end_depot=depot)
    di = d.astype(np.int64)
    for a in range(2 * n + 1):
        for b in range(2 * n + 1):
            if a != b:
                m.add_edge(locs[a], locs[b], distance=int(di[a, b]))
    for i in range(1, n + 1):
        m.add_shipment(locs[i], locs[n + i])
    res = m.solve(stop=MaxRuntime(seconds), seed=seed, display=False)
    route = res.best.routes()[0]
    order = [1 + a.idx + (n if a.is_delivery() else 0) for a in route.schedule() if a.is_shipment()]
    return [0, *order, 2 * n + 1]


def size_class(instance: str, nodes: int) -> str:
    """The issue's size classes (nodes incl. the depot); Dumitrescu's set on its own row."""
    if instance.startswith("prob"):
        return "Dumitrescu 11-71"
    return "RBO00 <=101" if nodes <= 101 else "RBO00 102-200" if nodes <= 200 else "RBO00 201-493"


def summary(paths: list[Path]) -> str:
    """Markdown: mean / max gap to BKS per size class and solver, and how often each solver won."""
    import pandas as pd

    df = pd.concat([pd.read_csv(p) for p in paths])
    df["class"] = [size_class(i, n) for i, n in zip(df["instance"], df["nodes"])]
    lines = ["| time limit | size class | instances | lns mean gap % | lns max gap % | pyvrp mean gap % | "
             "pyvrp max gap % | lns better / equal / worse |", "|---|---|---|---|---|---|---|---|"]
    for (tl, cls), g in df.groupby(["time_limit_s", "class"], sort=True):
        w = g.pivot_table(index="instance", columns="solver", values="gap_pct")
        if "pyvrp" not in w:
            w["pyvrp"] = float("nan")
        better, equal = int((w["lns"] < w["pyvrp"]).sum()), int((w["lns"] == w["pyvrp"]).sum())
        lines.append(f"| {tl:g} s | {cls} | {len(w)} | {w['lns'].mean():.3f} | {w['lns'].max():.3f} | "
                     f"{w['pyvrp'].mean():.3f} | {w['pyvrp'].max():.3f} | {better} / {equal} / "
                     f"{len(w) - better - equal} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--time", type=float, default=10.0, help="seconds per run and solver")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--no-pyvrp", action="store_true")
    ap.add_argument("--summary", action="store_true", help="print the markdown summary of the CSV files given as FILES")
    a = ap.parse_args()
    if a.summary:
        print(summary(a.files))
        return 0
    if a.out is None:
        ap.error("--out is required unless --summary")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    search(np.zeros((6, 6)), 2, time_limit=math.inf, seed=0, iterations=2)  # compile once, outside the clock
    a.out.parent.mkdir(parents=True, exist_ok=True)
    new = not a.out.exists()
    with a.out.open("a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(["instance", "nodes", "solver", "time_limit_s", "seed", "cost", "bks", "gap_pct",
                        "t_to_1pct_s", "t_to_01pct_s", "wall_s", "commit", "machine"])
        for f in a.files:
            inst = read_pdtsp(f)
            d, n, bks = np.asarray(inst.costs, dtype=float), inst.n_users, inst.best_known.cost
            runs = []
            t = time.perf_counter()
            r = search(d, n, time_limit=a.time, seed=a.seed)
            wall = time.perf_counter() - t
            hit = [next((s for s, c in r.trace if c <= bks * (1 + g)), "") for g in (0.01, 0.001)]
            runs.append(("lns", tour_cost(d, n, r.seq), hit, wall))
            if not a.no_pyvrp:
                t = time.perf_counter()
                seq = run_pyvrp(d, n, a.time, a.seed)
                runs.append(("pyvrp", tour_cost(d, n, seq), ["", ""], time.perf_counter() - t))
            for name, cost, hit, wall in runs:
                gap = 100.0 * (cost - bks) / bks
                w.writerow([f.stem, 2 * n + 1, name, a.time, a.seed, int(cost), int(bks), f"{gap:.3f}",
                            *(f"{h:.2f}" if h != "" else "" for h in hit), f"{wall:.1f}", commit,
                            f"{platform.node()} loaded shared 2-core VM"])
                print(f"{f.stem:14s} {2 * n + 1:4d} {name:6s} {cost:10.0f} bks {bks:10.0f} gap {gap:7.3f}% "
                      f"({wall:.1f}s)", flush=True)
            fh.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
