"""Write the instances of ``bench seats``' city set (one per map folder and N, both corner-cutting
variants) with capacity 1, 2, 3, 4 and unlimited as instance files, so that one slice of that
benchmark can be run on its own by ``lavp-bench run`` (issue 24: ``exact`` above the DP's reach).

    .venv/bin/python benchmarks/seats_city_instances.py --users 20 --out /tmp/seats-city20
    .venv/bin/lavp-bench run /tmp/seats-city20 --solver exact:time_limit=30 --time-limit 300 \\
        --workers 1 --db /tmp/seats-city20.db --no-progress

The files are the instances ``bench seats`` builds in memory (the same names and content hashes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lavp_bench.experiments.seats import Seats, SeatsConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--users", default="20", help="comma-separated N of the city instances")
    ap.add_argument("--out", required=True, help="folder to write the instance files into")
    a = ap.parse_args()
    cfg = SeatsConfig(sets=("city",), city_users=tuple(int(v) for v in a.users.split(",")))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = Seats(cfg, command="").instances()["city"]  # bench seats' own (instance, base, capacity)
    for inst, _, _ in runs:
        inst.save(out / f"{inst.name}.json")
    print(f"wrote {len(runs)} instances to {out}")


if __name__ == "__main__":
    main()
