"""Tests of lavp_bench.sets.generate: seeded reproducibility, valid spots (distinct, reachable, inside the
largest component of a given map) and the ``--users`` range syntax."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from helpers import write_map

from lavp_bench.model.instance import load_instances, read_movingai
from lavp_bench.sets.generate import generate_set, largest_component, parse_range, random_grid, write_set


def flood(blocked: np.ndarray, start, corner_cutting: bool) -> set:
    """Free cells reachable from ``start`` (plain BFS, independent of scipy)."""
    X, Y = blocked.shape
    free = lambda c: 0 <= c[0] < X and 0 <= c[1] < Y and not blocked[c]  # noqa: E731
    seen, todo = {start}, deque([start])
    while todo:
        x, y = todo.popleft()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                n = (x + dx, y + dy)
                if n in seen or not free(n) or (dx and dy and not corner_cutting and
                                                not (free((x + dx, y)) and free((x, y + dy)))):
                    continue
                seen.add(n)
                todo.append(n)
    return seen


def test_parse_range():
    assert parse_range("3") == [3]
    assert parse_range("1-5") == [1, 2, 3, 4, 5]
    assert parse_range("5,10,20") == [5, 10, 20]
    assert parse_range("1-3, 7") == [1, 2, 3, 7]
    for bad in ("x", "", "-2", "1.5", "3,,4"):
        with pytest.raises(ValueError):
            parse_range(bad)


def test_parse_range_rejects_a_reversed_range():
    with pytest.raises(ValueError):
        parse_range("5-3")


def test_same_seed_same_files(tmp_path):
    kw = dict(users=[1, 3], count=3, seed=11, size=(12, 9), obstacles=0.2)
    a, b = generate_set(**kw), generate_set(**kw)
    assert [i.to_dict() for i in a] == [i.to_dict() for i in b]
    pa, pb = write_set(a, tmp_path / "a"), write_set(b, tmp_path / "b")
    assert [p.name for p in pa] == [p.name for p in pb] == [f"rand12x9-n{n:02d}-{k:02d}.json" for n in (1, 3)
                                                           for k in range(3)]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(pa, pb))
    other = generate_set(**{**kw, "seed": 12})
    assert [i.content_hash for i in other] != [i.content_hash for i in a]
    back = load_instances([tmp_path / "a"])
    assert sorted(i.content_hash for i in back) == sorted(i.content_hash for i in a)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_random_sets_are_valid(corner_cutting):
    insts = generate_set(users=[0, 2, 5], count=4, seed=3, size=(15, 15), obstacles=0.3,
                         corner_cutting=corner_cutting, prefix="p")
    assert len(insts) == 12 and insts[0].name == "p-n00-00" and insts[-1].name == "p-n05-03"
    for inst in insts:
        assert inst.shape == (15, 15) and inst.corner_cutting is corner_cutting
        spots = inst.spots
        assert len(set(spots)) == len(spots) == 2 * inst.n_users + 2  # all distinct
        reach = flood(inst.blocked, inst.start, corner_cutting)
        assert all(s in reach for s in spots)
        # the start lies in the largest component of its grid
        assert len(reach) == int(largest_component(inst.blocked, corner_cutting).sum())
        g = inst.meta["generator"]
        assert g["seed"] == 3 and g["obstacles"] == 0.3 and g["size"] == [15, 15]
    density = np.mean([i.blocked.mean() for i in insts])
    assert 0.25 < density < 0.35


# x0-x1, y0-y1: A (4 cells); x0-x1, y3-y8: B (12); x3, y3-y8: C (6); [2,2]: one cell touching A, B
# and C only diagonally. Corner cutting: one component of 23 cells. Without: B (12) is the largest.
MAP = ["..@......",
       "..@......",
       "@@.@@@@@@",
       "@@@......"]


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_map_spots_inside_its_largest_component(tmp_path, corner_cutting):
    path = write_map(tmp_path / "maps" / "diag.map", MAP)
    blocked = read_movingai(path)
    big = flood(blocked, (2, 2), True)
    b_only = flood(blocked, (0, 5), False)
    assert len(big) == 23 and len(b_only) == 12
    insts = generate_set(users=[3], count=6, seed=5, map_path=path, corner_cutting=corner_cutting)
    region = big if corner_cutting else b_only
    spots = [s for i in insts for s in i.spots]
    assert all(s in region for s in spots)
    if corner_cutting:
        assert any(s not in b_only for s in spots)  # draws use the whole component
    assert all(np.array_equal(i.blocked, blocked) for i in insts)
    assert insts[0].name == "diag-n03-00" and insts[0].meta["map"] == "diag.map"
    # written files reference the map relative to themselves, and load back to the same problems
    paths = write_set(insts, tmp_path / "out" / "set", map_path=path)
    assert '"movingai": "../../maps/diag.map"' in paths[0].read_text()
    back = load_instances([tmp_path / "out"])
    assert sorted(i.content_hash for i in back) == sorted(i.content_hash for i in insts)


def test_generate_errors(tmp_path):
    with pytest.raises(ValueError, match="obstacle fraction"):
        random_grid((3, 3), 1.0, np.random.default_rng(0))
    path = write_map(tmp_path / "small.map", ["...", "@@@"])
    with pytest.raises(ValueError, match="only 3 free cells for 4 distinct spots"):
        generate_set(users=[1], count=1, seed=0, map_path=path)
    with pytest.raises(ValueError, match="no free cell"):
        largest_component(np.ones((2, 2), bool), True)
