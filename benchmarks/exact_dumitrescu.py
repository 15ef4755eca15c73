"""``exact`` on Dumitrescu et al.'s PDTSP set: proofs, times and certified gaps against the BKS.

Each instance (read by :func:`lavp_bench.sets.pdtsp.read_pdtsp`) is a ``lavp-instance/1``
cost-matrix instance (depot as start and end, classic semantics) solved by the ``exact`` solver
with ``method=branch-and-cut`` (``--method auto``: the solver's default, the bounded DP first) and a
time limit; the distance is the route check's.

    .venv/bin/python benchmarks/exact_dumitrescu.py --users 5,10,15,20,25 --time-limit 60 \\
        --out results/exact/dumitrescu.md
    .venv/bin/python benchmarks/exact_dumitrescu.py --method auto --users 20,25 --time-limit 60 \\
        --out results/exact/dumitrescu_auto_20_25.md
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from exact_root_ablation import DUMITRESCU, machine_line, markdown_table, write_report  # noqa: E402

from lavp_bench.harness.warmup import warm_up  # noqa: E402
from lavp_bench.model.route import check_route  # noqa: E402
from lavp_bench.model.solver import parse_spec  # noqa: E402
from lavp_bench.sets.pdtsp import read_pdtsp  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--users", default="5,10,15,20,25,30,35")
    ap.add_argument("--letters", default="abcde")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--method", choices=("branch-and-cut", "auto"), default="branch-and-cut")
    a = ap.parse_args()
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True).stdout.strip()
    names = [f"prob{n}{c}" for n in map(int, a.users.split(",")) for c in a.letters]
    head = ["instance", "N", "BKS", "distance", "bound", "proven", "s", "root bound", "root gap %", "gap %", "nodes"]
    rows, raw = [], []
    solver = parse_spec(f"exact:method={a.method},time_limit={a.time_limit:g}").build()
    warm_up(["exact"])  # as the harness does: no timed run loads or compiles a kernel
    for name in names:
        inst = read_pdtsp(DUMITRESCU / f"{name}.txt")
        n, bks = inst.n_users, inst.best_known.cost if inst.best_known else None
        t = time.perf_counter()
        out = solver.solve(inst, seed=0)
        s = time.perf_counter() - t
        chk = check_route(inst, out.walk)
        assert chk.valid, (name, chk)
        dist = float(chk.distance)
        root = out.stats.get("root_bound")
        gap = 0.0 if out.proven_optimal else 100.0 * (dist - out.bound) / dist
        rg = None if root is None else 100.0 * (bks - root) / bks
        raw.append({"instance": name, "n": n, "bks": bks, "distance": dist, "bound": out.bound,
                    "proven": out.proven_optimal, "seconds": s, "root_bound": root, "nodes": out.stats.get("nodes"),
                    "cuts": out.stats.get("cuts"), "method": out.stats.get("method")})
        rows.append([name, n, f"{bks:g}", f"{dist:g}", f"{out.bound:g}", "yes" if out.proven_optimal else "no",
                     f"{s:.1f}", "" if root is None else f"{root:g}", "" if rg is None else f"{rg:.2f}", f"{gap:.2f}",
                     out.stats.get("nodes")])
        print(*rows[-1], flush=True)
    proven = [r for r in raw if r["proven"]]
    methods = ", ".join(f"{m}: {sum(r['method'] == m for r in raw)}" for m in dict.fromkeys(r["method"] for r in raw))
    lines = [f"# exact (method={a.method}) on the Dumitrescu PDTSP set\n",
             f"`.venv/bin/python benchmarks/exact_dumitrescu.py --method {a.method} --users {a.users} --letters {a.letters} "
             f"--time-limit {a.time_limit:g}` {machine_line(commit)}, one thread per solve.\n",
             f"{len(proven)}/{len(raw)} proven within {a.time_limit:g} s"
             + (f" (seconds to proof {min(r['seconds'] for r in proven):.1f}-{max(r['seconds'] for r in proven):.1f})"
                if proven else "") + "; distance = the route check's; gap % = 100 (distance - bound) / distance; "
             f"root gap % = 100 (BKS - root bound) / BKS. Methods that gave the result: {methods}.\n",
             *markdown_table(head, rows)]
    write_report(a.out, "\n".join(lines) + "\n", raw)


if __name__ == "__main__":
    main()
