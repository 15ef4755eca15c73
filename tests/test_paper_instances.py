"""Tests of the committed paper instances (instances/paper) and lavp_bench.sets.paper: they load, carry
DESIGN section 5's Fig. 5 spots (typed in here from DESIGN, not taken from lavp_bench.sets.paper), say
so when they use our stand-in map, and lavp_bench.sets.paper regenerates exactly the committed files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import REPO

from lavp_bench.model.instance import load_instance, load_instances
from lavp_bench.sets.paper import PAPER_TABLE2, STANDIN_CITY, paper_instances

PAPER = REPO / "instances" / "paper"

# DESIGN section 5, Fig. 5 (3 users each)
FIG5 = {
    "a": ([[3, 4], [7, 9], [10, 5]], [[14, 7], [17, 16], [15, 12]]),
    "b": ([[0, 6], [5, 6], [10, 8]], [[15, 6], [15, 13], [19, 17]]),
    "c": ([[4, 3], [13, 7], [18, 6]], [[14, 11], [12, 16], [16, 16]]),
}


@pytest.fixture(scope="module")
def committed():
    insts = load_instances([PAPER])
    return {i.name: i for i in insts}


def test_every_file_loads_and_is_named_after_itself(committed):
    files = sorted(PAPER.rglob("*.json"))
    assert len(files) == len(committed) == 6 + 2 + 20
    for f in files:
        assert load_instance(f).name == f.stem
    assert {f.parent.name for f in files} == {"fig5", "table2", "fig7"}


@pytest.mark.parametrize("case", "abc")
@pytest.mark.parametrize("map_kind", ["empty", "city"])
def test_fig5_spots_match_design(committed, case, map_kind):
    inst = committed[f"fig5{case}-{map_kind}"]
    doc = inst.to_dict()
    pickups, dropoffs = FIG5[case]
    assert doc["start"] == [0, 0] and doc["car_park"] == [19, 19]
    assert [u["pickup"] for u in doc["users"]] == pickups
    assert [u["dropoff"] for u in doc["users"]] == dropoffs
    assert inst.shape == (20, 20) and inst.corner_cutting is True
    assert inst.meta["table2_case"] == "abc".index(case) + 1  # Table II cases 1-3 are Fig. 5 (a)-(c)
    if map_kind == "empty":
        assert not inst.blocked.any() and "note" not in inst.meta
    else:
        assert inst.blocked.any()


def test_standin_map_files_say_so(committed):
    city = np.array([[c == "#" for c in r] for r in STANDIN_CITY])
    on_city = [i for i in committed.values() if not i.name.endswith("-empty")]
    assert len(on_city) == 3 + 2 + 20
    for inst in on_city:
        assert np.array_equal(inst.blocked, city), inst.name
        note = inst.meta.get("note", "")
        assert "stand-in" in note and "not published" in note, inst.name
        assert inst.meta["map"] == "stand-in city"


def test_fig7_and_table2_sets(committed):
    for n in range(1, 6):
        group = [committed[f"fig7-n{n}-{k}"] for k in range(4)]
        assert all(i.n_users == n and i.start == (0, 0) and i.car_park == (19, 19) for i in group)
        assert len({i.content_hash for i in group}) == 4
    for k in (4, 5):
        inst = committed[f"table2-case{k}"]
        assert inst.n_users == 3 and inst.meta["table2_case"] == k
        assert inst.start == (0, 0) and inst.car_park == (19, 19)


def test_paper_instances_regenerate_the_committed_files(committed):
    groups = paper_instances()
    assert {g: len(v) for g, v in groups.items()} == {"fig5": 6, "table2": 2, "fig7": 20}
    for group, insts in groups.items():
        for inst in insts:
            path = PAPER / group / f"{inst.name}.json"
            assert inst.content_hash == committed[inst.name].content_hash, inst.name
            assert inst.to_dict() == json.loads(path.read_text()), inst.name  # meta included


def test_table2_reported_distances_are_8_connected_lengths():
    # DESIGN section 5: every reported distance has the form a + b*sqrt(2) (to the 3 decimals given)
    for d in PAPER_TABLE2["dlaco_distance"] + PAPER_TABLE2["dqn_distance"]:
        assert any(abs(a + b * math.sqrt(2) - d) < 6e-4 for b in range(40) for a in range(60)), d


def test_table2_figures_are_design_section_5s():
    assert PAPER_TABLE2["dlaco_distance"] == [38.971, 39.556, 53.213, 43.799, 38.971]
    assert PAPER_TABLE2["dqn_distance"] == [38.971, 39.556, 46.627, 40.385, 38.385]
    assert PAPER_TABLE2["dlaco_time_s_range"] == (112.99, 203.66) and PAPER_TABLE2["dqn_train_s"] == 1687.95
