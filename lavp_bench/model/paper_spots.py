"""The source paper's Fig. 5 spot sets (Khalid et al., 3 users each) on its 20x20 map, IS [0,0],
CP [19,19]: the one copy of them, here at the bottom of the layers so that both the instance sets
(:mod:`lavp_bench.sets.paper`) and the Gymnasium environment (:mod:`lavp_bench.rl.env`) use it."""

from __future__ import annotations

Cell = tuple[int, int]

#: The paper's start (IS) and car park (CP) on its 20x20 map.
START: Cell = (0, 0)
CAR_PARK: Cell = (19, 19)

#: Fig. 5's three spot sets: (pick-ups, drop-offs).
FIG5_SPOTS: dict[str, tuple[tuple[Cell, ...], tuple[Cell, ...]]] = {
    "a": (((3, 4), (7, 9), (10, 5)), ((14, 7), (17, 16), (15, 12))),
    "b": (((0, 6), (5, 6), (10, 8)), ((15, 6), (15, 13), (19, 17))),
    "c": (((4, 3), (13, 7), (18, 6)), ((14, 11), (12, 16), (16, 16))),
}
