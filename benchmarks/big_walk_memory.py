"""Write a big maze instance whose one-user route is a walk of millions of cells (issue 20 item 3),
for measuring the driver's and worker's peak memory and the db's growth with ``/usr/bin/time -v``::

    python benchmarks/big_walk_memory.py --side 2048 --out /tmp/maze2048.json
    /usr/bin/time -v lavp-bench run /tmp/maze2048.json --solver exact --db /tmp/m.db

The maze (or with ``--serpentine`` one corridor winding along every other row, a walk of about half
of all cells) is a perfect maze of 1-cell corridors (iterative depth-first search, seeded); IS and the
pick-up sit in one corner, the drop-off and CP in the opposite one, so the walk crosses the maze.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def maze(side: int, seed: int) -> np.ndarray:
    """``blocked`` of a ``side`` x ``side`` perfect maze (free cells at odd coordinates and the
    corridors between them)."""
    rng = np.random.default_rng(seed)
    h = (side - 1) // 2
    blocked = np.ones((side, side), bool)
    seen = np.zeros((h, h), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    blocked[1, 1] = False
    moves = ((0, 1), (1, 0), (0, -1), (-1, 0))
    while stack:
        x, y = stack[-1]
        options = [(x + dx, y + dy) for dx, dy in moves if 0 <= x + dx < h and 0 <= y + dy < h and not seen[x + dx, y + dy]]
        if not options:
            stack.pop()
            continue
        nx, ny = options[rng.integers(len(options))]
        seen[nx, ny] = True
        blocked[2 * nx + 1, 2 * ny + 1] = False
        blocked[x + nx + 1, y + ny + 1] = False
        stack.append((nx, ny))
    return blocked


def serpentine(side: int) -> np.ndarray:
    """``blocked`` of a ``side`` x ``side`` serpentine: corridors along every other row, joined at
    alternate ends, so the one route through it walks about half of all cells."""
    blocked = np.ones((side, side), bool)
    rows = range(1, side - 1, 2)
    for k, x in enumerate(rows):
        blocked[x, 1:side - 1] = False
        if x + 2 < side - 1:
            blocked[x + 1, side - 2 if k % 2 == 0 else 1] = False
    return blocked


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--side", type=int, default=2048)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--serpentine", action="store_true", help="one winding corridor instead of a maze")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    blocked = serpentine(a.side) if a.serpentine else maze(a.side, a.seed)
    far = 2 * ((a.side - 1) // 2) - 1
    if a.serpentine:
        far = max(x for x in range(a.side) if not blocked[x].all())
    end = next(y for y in (a.side - 2, 1) if not blocked[far, y])
    doc = {"format": "lavp-instance/1", "name": f"maze-{a.side}", "corner_cutting": False,
           "grid": {"cells": ["".join("#" if b else "." for b in row) for row in blocked]},
           "start": [1, 1], "car_park": [far, end], "users": [{"pickup": [1, 3], "dropoff": [far, end + (2 if end == 1 else -2)]}]}
    Path(a.out).write_text(json.dumps(doc))
    print(f"wrote {a.out}: {a.side}x{a.side}, {int((~blocked).sum())} free cells")


if __name__ == "__main__":
    main()
