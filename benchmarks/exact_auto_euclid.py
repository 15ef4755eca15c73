"""``exact`` as users run it (``auto``) on random Euclidean instances: proofs, methods and times.

Each instance is :func:`lavp_bench.experiments.exact.euclidean_instance` (``draw_euclidean``'s
matrix, tsppdlib random-uniform style) for N and seed, solved by ``ExactSolver`` with a time limit;
the distance is the route check's. Issue 22's target: every Euclidean instance to N=25 proven
within 60 s.

    .venv/bin/python benchmarks/exact_auto_euclid.py --users 20,22,23,24,25 --time-limit 60 \\
        --out results/exact/auto_euclid_20_25.md
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from exact_root_ablation import machine_line, markdown_table, write_report  # noqa: E402

from lavp_bench.experiments.exact import euclidean_instance  # noqa: E402
from lavp_bench.harness.warmup import warm_up  # noqa: E402
from lavp_bench.model.route import check_route  # noqa: E402
from lavp_bench.solvers.exact import ExactSolver  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--users", default="22,23,24,25")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True).stdout.strip()
    warm_up(["exact"])  # as the harness does: no timed run loads or compiles a kernel
    head = ["instance", "N", "distance", "bound", "proven", "s", "method", "gap %", "bounded DP"]
    rows, raw = [], []
    for n in map(int, a.users.split(",")):
        for seed in map(int, a.seeds.split(",")):
            inst = euclidean_instance(n, seed)
            t = time.perf_counter()
            out = ExactSolver(time_limit=a.time_limit).solve(inst, seed=0, time_limit=a.time_limit)
            s = time.perf_counter() - t
            chk = check_route(inst, out.walk, out.stops)
            assert out.status == "ok" and chk.valid, (inst.name, out.status, out.message)
            bound = chk.distance if out.proven_optimal else out.bound
            gap = 100.0 * (chk.distance - bound) / chk.distance
            bounded = out.stats.get("bounded", {}).get("note", "")
            lp = "root_lp" in out.stats or "root_lp" in out.stats.get("bounded", {})
            note = ("proved" + (" (reduced costs)" if "root_lp" in out.stats else "")
                    if out.stats.get("method") == "bounded-dp" else
                    "root gap over the cap" if "below the heuristic tour" in bounded else
                    "gave up" + (" (reduced costs too)" if lp else "") if bounded else "")
            raw.append({"instance": f"euclid-{n}-s{seed}", "n": n, "distance": chk.distance, "bound": bound,
                        "proven": bool(out.proven_optimal), "seconds": s, "method": out.stats.get("method"),
                        "bounded": bounded})
            rows.append([f"euclid-{n}-s{seed}", n, f"{chk.distance:.6g}", f"{bound:.6g}",
                         "yes" if out.proven_optimal else "no", f"{s:.1f}", out.stats.get("method"), f"{gap:.2f}", note])
            print(*rows[-1], flush=True)
    proven = [r for r in raw if r["proven"]]
    lines = [f"# `exact` (auto) on random Euclidean instances, {a.time_limit:g} s each\n",
             f"`.venv/bin/python benchmarks/exact_auto_euclid.py --users {a.users} --seeds {a.seeds} "
             f"--time-limit {a.time_limit:g}` {machine_line(commit)}, one thread per solve.\n",
             f"{len(proven)} of {len(raw)} proven"
             + (f" ({min(r['seconds'] for r in proven):.1f}-{max(r['seconds'] for r in proven):.1f} s)" if proven else "")
             + "; gap % = 100 (distance - certified bound) / distance; `bounded DP`: what the bounded DP did "
             "before branch-and-cut (proved, with the root LP's reduced costs or in its quick attempt without; "
             "gave up at its time or label budget; skipped, its root gap over `BOUNDED_MAX_ROOT_GAP`).\n",
             *markdown_table(head, rows)]
    write_report(a.out, "\n".join(lines) + "\n", raw)


if __name__ == "__main__":
    main()
