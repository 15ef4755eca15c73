"""The source paper's data: Fig. 5 spot sets, Table II's reported figures, and our stand-in city map.

Khalid, Wang, Wang, Pan, Aslam, Cao: *Deep Reinforcement Learning-Based Long-Range Autonomous
Valet Parking for Smart Cities*. The paper does not publish its obstacle layout, so
:data:`STANDIN_CITY` is a 20x20 map of roads and building blocks designed for this project, with
every Fig. 5 spot on a free cell; instance files built on it say so in their ``meta``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lavp_bench.model.instance import Instance, User, validate
from lavp_bench.model.paper_spots import CAR_PARK, FIG5_SPOTS, START  # noqa: F401 (FIG5_SPOTS: the paper's data)
from lavp_bench.sets.generate import draw_instance

#: Table II as reported (cases 1-5): DL-ACO time range and distances, DQN training/testing and distances.
PAPER_TABLE2 = {
    "dlaco_distance": [38.971, 39.556, 53.213, 43.799, 38.971],
    "dqn_distance": [38.971, 39.556, 46.627, 40.385, 38.385],
    "dlaco_time_s_range": (112.99, 203.66),
    "dqn_train_s": 1687.95,
    "dqn_test_s_range": (0.93, 2.40),
}

#: Our 20x20 stand-in for the paper's unpublished city map ('#' = building block).
STANDIN_CITY = (
    "....................",
    ".###..###..###..###.",
    ".###..###..###..###.",
    "......###.......###.",
    "....................",
    ".##.......###..###..",
    ".##...###.###..###..",
    "......###..###......",
    "......###..###......",
    ".###...........####.",
    ".###...........####.",
    ".###..####...##.....",
    ".............##.....",
    ".####........##.....",
    ".####...###...##....",
    "........###...##....",
    "........###...##....",
    ".####..#####..##.##.",
    ".####..#####.....##.",
    "....................",
)

STANDIN_NOTE = ("20x20 stand-in city map designed by lavp-bench: the paper's obstacle layout is not published, "
                "so distances on this map are not comparable with the paper's Table II.")


def standin_blocked() -> np.ndarray:
    return np.array([[c == "#" for c in row] for row in STANDIN_CITY], dtype=bool)


def fig5_instance(case: str, *, city: bool) -> Instance:
    """Fig. 5 spot set ``case`` (a, b, c) on the empty 20x20 map or the stand-in city map."""
    pickups, dropoffs = FIG5_SPOTS[case]
    blocked = standin_blocked() if city else np.zeros((20, 20), bool)
    meta = {"source": f"paper Fig. 5({case}) spots", "map": "stand-in city" if city else "empty 20x20",
            "table2_case": "abc".index(case) + 1}
    if city:
        meta["note"] = STANDIN_NOTE
    inst = Instance(f"fig5{case}-{'city' if city else 'empty'}", START, CAR_PARK,
                    tuple(User(p, d) for p, d in zip(pickups, dropoffs)), blocked, True, meta=meta)
    validate(inst)
    return inst


def paper_instances(fig7_per_size: int = 4, seed: int = 2024) -> dict[str, list[Instance]]:
    """The paper reproduction's instance set, by group: ``fig5`` (the three sets on both maps, which
    are also Table II's cases 1-3), ``table2`` (cases 4 and 5: seeded random 3-user sets on the
    stand-in map), ``fig7`` (1..5 users,
    ``fig7_per_size`` seeded instances each, on the stand-in map)."""
    rng = np.random.default_rng(seed)
    city = standin_blocked()
    fig5 = [fig5_instance(c, city=city_map) for city_map in (False, True) for c in "abc"]

    def random_case(name: str, n: int, **extra) -> Instance:
        meta = {"source": f"seeded random {n}-user set (seed {seed})", "map": "stand-in city", "note": STANDIN_NOTE}
        return draw_instance(city, n, rng, name=name, start=START, car_park=CAR_PARK, meta={**meta, **extra})

    table2 = [random_case(f"table2-case{k}", 3, table2_case=k) for k in (4, 5)]
    fig7 = [random_case(f"fig7-n{n}-{k}", n) for n in range(1, 6) for k in range(fig7_per_size)]
    return {"fig5": fig5, "table2": table2, "fig7": fig7}


def write_paper_instances(out_dir: str | Path) -> list[Path]:
    """Write :func:`paper_instances` as ``out_dir/<group>/<name>.json``."""
    out = []
    for group, insts in paper_instances().items():
        out += [inst.save(Path(out_dir) / group / f"{inst.name}.json") for inst in insts]
    return out
