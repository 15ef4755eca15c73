"""Tests of lavp_bench.model.instance: loading grid / Moving AI / cost-matrix instances, every invalid
case (message names file, field and reason), content hashes, round trips, instance sets and the
shipped JSON schema."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from helpers import REPO, grid_doc, make_grid, matrix_doc, write_json, write_map

from lavp_bench.model.errors import InstanceError, LavpError
from lavp_bench.model.instance import (
    Instance,
    User,
    load_instance,
    load_instances,
    parse_instance,
    reachable_component,
    read_movingai,
    schema,
)

# 3 x 4 grid: obstacles at [0,1] and [2,2]; 4-connected, so valid with and without corner cutting
CELLS = [".#..", "....", "..#."]
MAP_ROWS = [".@..", ".G..", "S.T."]  # same obstacles, Moving AI terrain letters
BASE = grid_doc(CELLS, (0, 0), (2, 3), [((2, 0), (0, 3)), ((1, 2), (1, 3))], name="base", meta={"k": 1})


def load_doc(tmp_path: Path, doc, name: str = "inst.json") -> Instance:
    return load_instance(write_json(tmp_path / name, doc))


# ------------------------------------------------------------------------------------ valid


def test_cells_grid_loads_with_x_as_row_and_y_as_column(tmp_path):
    inst = load_doc(tmp_path, BASE)
    assert inst.is_grid and inst.shape == (3, 4) and inst.grid_label == "3x4"
    assert {tuple(c) for c in np.argwhere(inst.blocked)} == {(0, 1), (2, 2)}
    assert inst.start == (0, 0) and inst.car_park == (2, 3)
    assert inst.users == (User((2, 0), (0, 3)), User((1, 2), (1, 3)))
    assert inst.n_users == 2 and inst.corner_cutting is True  # the paper's default
    assert inst.spots == [(0, 0), (2, 0), (1, 2), (0, 3), (1, 3), (2, 3)]
    assert [inst.pickup_index(1), inst.dropoff_index(0), inst.dropoff_index(1), inst.car_park_index] == [2, 3, 4, 5]
    assert inst.source == str(tmp_path / "inst.json") and inst.meta == {"k": 1}


def test_movingai_map_relative_to_instance_file(tmp_path, monkeypatch):
    write_map(tmp_path / "maps" / "tiny.map", MAP_ROWS)
    doc = {**BASE, "grid": {"movingai": "../maps/tiny.map"}}
    path = write_json(tmp_path / "sets" / "inst.json", doc)
    (tmp_path / "a" / "b").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "a" / "b")  # where ../maps/tiny.map does not exist: relative to the file it is
    inst = load_instance(path)
    assert inst.shape == (3, 4)
    assert {tuple(c) for c in np.argwhere(inst.blocked)} == {(0, 1), (2, 2)}


def test_read_movingai_terrain_letters(tmp_path):
    # every blocked letter, every free letter; row = x, column = y
    blocked = read_movingai(write_map(tmp_path / "m.map", ["@O.", "TW.", ".GS"]))
    assert blocked.shape == (3, 3)
    assert blocked.tolist() == [[True, True, False], [True, True, False], [False, False, False]]
    # a non-square map keeps height as X
    assert read_movingai(write_map(tmp_path / "w.map", ["..@.."])).shape == (1, 5)


def test_cost_matrix_instance(tmp_path):
    costs = [[0, 2, 9, 4], [1, 0, 3, 7], [5, 6, 0, 1], [8, 2, 2, 0]]
    inst = load_doc(tmp_path, matrix_doc(costs, 0, 3, [(1, 2)]))
    assert not inst.is_grid and inst.blocked is None
    assert inst.shape == (4, 4) and inst.grid_label == "matrix-4"
    assert inst.spots == [0, 1, 2, 3]
    assert inst.costs[0, 1] == 2.0 and inst.costs[1, 0] == 1.0  # asymmetric, row = from


def test_zero_users_allowed(tmp_path):
    inst = load_doc(tmp_path, grid_doc(CELLS, (0, 0), (2, 3), []))
    assert inst.n_users == 0 and inst.spots == [(0, 0), (2, 3)] and inst.car_park_index == 1


def test_coinciding_spots_of_different_users_allowed():
    # D_1 == P_2 and P_1 == IS, D_2 == CP are legitimate (DESIGN section 1)
    inst = make_grid(["...."], (0, 0), (0, 3), [((0, 0), (0, 2)), ((0, 2), (0, 3))])
    assert inst.n_users == 2


def test_corner_cutting_false_diagonal_gap_is_unreachable_but_true_is_fine():
    rows = [".#", "#."]
    assert make_grid(rows, (0, 0), (1, 1), corner_cutting=True).car_park == (1, 1)
    with pytest.raises(InstanceError) as e:
        make_grid(rows, (0, 0), (1, 1), corner_cutting=False)
    assert e.value.field == "car_park" and "unreachable" in str(e.value)


def test_reachable_component_connectivity():
    blocked = np.array([[False, True, False], [True, False, True], [False, True, False]])
    eight = reachable_component(blocked, (0, 0), True)
    four = reachable_component(blocked, (0, 0), False)
    assert eight.sum() == 5  # the X pattern connects diagonally
    assert four.sum() == 1 and four[0, 0]


# ---------------------------------------------------------------------------------- invalid


DELETE = object()


def mutate(**changes):
    """BASE with keys replaced (or removed with DELETE)."""
    doc = copy.deepcopy(BASE)
    for k, v in changes.items():
        if v is DELETE:
            del doc[k]
        else:
            doc[k] = v
    return doc


U = BASE["users"]

INVALID = [
    # (id, document, field, words the reason must contain)
    ("format-wrong", mutate(format="lavp-instance/2"), "format", "lavp-instance/1"),
    ("format-missing", mutate(format=DELETE), "format", "lavp-instance/1"),
    ("unknown-key", mutate(colour="red"), "colour", "unknown key"),
    ("name-missing", mutate(name=DELETE), "name", "non-empty string"),
    ("name-empty", mutate(name=""), "name", "non-empty string"),
    ("meta-list", mutate(meta=[1]), "meta", "object"),
    ("start-string", mutate(start="a"), "start", "two integers"),
    ("start-one", mutate(start=[1]), "start", "two integers"),
    ("start-three", mutate(start=[0, 0, 0]), "start", "two integers"),
    ("start-float", mutate(start=[1.5, 2]), "start", "two integers"),
    ("start-bool", mutate(start=True), "start", "two integers"),
    ("start-bool-pair", mutate(start=[True, False]), "start", "two integers"),
    ("start-missing", mutate(start=DELETE), "start", "two integers"),
    ("car-park-null", mutate(car_park=None), "car_park", "two integers"),
    ("pickup-string", mutate(users=[{"pickup": "x", "dropoff": [0, 3]}]), "users[0].pickup", "two integers"),
    ("dropoff-float", mutate(users=[U[0], {"pickup": [1, 2], "dropoff": [1, 3.0]}]), "users[1].dropoff",
     "two integers"),
    ("users-object", mutate(users={"pickup": [2, 0]}), "users", "list"),
    ("user-extra-key", mutate(users=[{**U[0], "time": 3}]), "users[0]", "exactly"),
    ("user-missing-dropoff", mutate(users=[{"pickup": [2, 0]}]), "users[0]", "exactly"),
    ("corner-cutting-string", mutate(corner_cutting="yes"), "corner_cutting", "true or false"),
    ("grid-and-costs", mutate(costs=[[0]]), "grid", "exactly one"),
    ("neither-grid-nor-costs", mutate(grid=DELETE), "grid", "exactly one"),
    ("grid-both-kinds", mutate(grid={"cells": CELLS, "movingai": "x.map"}), "grid", "movingai"),
    ("grid-string", mutate(grid="...."), "grid", "cells"),
    ("cells-empty", mutate(grid={"cells": []}), "grid.cells", "non-empty"),
    ("cells-ragged", mutate(grid={"cells": [".#..", ".#.", "..#."]}), "grid.cells", "same"),
    ("cells-bad-char", mutate(grid={"cells": [".#..", ".x..", "..#."]}), "grid.cells[1]", "'x'"),
    ("cells-not-strings", mutate(grid={"cells": [[0, 1], [1, 0]]}), "grid.cells", "strings"),
    ("movingai-not-string", mutate(grid={"movingai": 3}), "grid.movingai", "path"),
    ("spot-off-grid-x", mutate(car_park=[3, 0]), "car_park", "off the 3x4 grid"),
    ("spot-off-grid-y", mutate(users=[{"pickup": [0, 4], "dropoff": [0, 3]}]), "users[0].pickup", "off the"),
    ("spot-negative", mutate(start=[-1, 0]), "start", "off the"),
    ("spot-on-obstacle", mutate(users=[U[0], {"pickup": [1, 2], "dropoff": [2, 2]}]), "users[1].dropoff",
     "obstacle"),
    ("start-on-obstacle", mutate(start=[0, 1]), "start", "obstacle"),
    ("pickup-is-dropoff", mutate(users=[U[0], {"pickup": [1, 3], "dropoff": [1, 3]}]), "users[1]", "same spot"),
]


@pytest.mark.parametrize("doc,field,words", [c[1:] for c in INVALID], ids=[c[0] for c in INVALID])
def test_invalid_instance_names_file_field_and_reason(tmp_path, doc, field, words):
    path = write_json(tmp_path / "bad.json", doc)
    with pytest.raises(InstanceError) as e:
        load_instance(path)
    msg = str(e.value)
    assert str(path) in msg, msg
    assert f"field '{field}'" in msg and e.value.field == field, msg
    assert words in msg, msg
    assert "\n" not in msg  # fit to print as one line
    assert isinstance(e.value, LavpError)  # the CLI turns it into exit 2


def test_walled_off_spot_is_unreachable(tmp_path):
    rows = ["..#..", "..#..", "###..", ".....", "....."]
    # the pocket [0..1, 0..1] is closed on all sides (diagonals included): start inside it, and the
    # drop-off [0,3] outside is the first unreachable spot in spot order (the pick-up [1,1] is inside)
    doc = grid_doc(rows, (0, 0), (4, 4), [((1, 1), (0, 3))])
    with pytest.raises(InstanceError) as e:
        load_doc(tmp_path, doc)
    assert e.value.field == "users[0].dropoff" and "unreachable from the start [0, 0]" in str(e.value)
    # the same spots with the start outside the pocket: the pick-up inside is now the unreachable one
    doc = grid_doc(rows, (4, 0), (4, 4), [((1, 1), (0, 3))])
    with pytest.raises(InstanceError) as e:
        load_doc(tmp_path, doc)
    assert e.value.field == "users[0].pickup"


def test_malformed_json_names_file_and_position(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "lavp-instance/1",\n "name": }')
    with pytest.raises(InstanceError) as e:
        load_instance(path)
    assert str(path) in str(e.value) and "malformed JSON at line 2" in str(e.value)


def test_top_level_not_an_object(tmp_path):
    with pytest.raises(InstanceError, match="expected a JSON object, got list"):
        load_doc(tmp_path, [BASE])


def test_missing_instance_file(tmp_path):
    with pytest.raises(InstanceError, match="cannot read file") as e:
        load_instance(tmp_path / "nope.json")
    assert "nope.json" in str(e.value)


MATRIX = [[0, 1, 2], [1, 0, 1], [2, 1, 0]]
MATRIX_INVALID = [
    ("not-square", {"costs": [[0, 1], [1, 0, 2]]}, "costs", "square"),
    ("empty", {"costs": []}, "costs", "square"),
    ("negative", {"costs": [[0, -1], [1, 0]]}, "costs[0][1]", "non-negative"),
    ("not-number", {"costs": [[0, "a"], [1, 0]]}, "costs[0][1]", "number"),
    ("node-out-of-range", {"start": 3}, "start", "0..2"),
    ("node-negative", {"car_park": -1}, "car_park", "0..2"),
    ("node-bool", {"start": True}, "start", "node index"),
    ("node-cell", {"start": [0, 0]}, "start", "node index"),
    ("corner-cutting", {"corner_cutting": True}, "corner_cutting", "grid"),
    ("pickup-is-dropoff", {"users": [{"pickup": 1, "dropoff": 1}]}, "users[0]", "same spot"),
]


@pytest.mark.parametrize("change,field,words", [c[1:] for c in MATRIX_INVALID], ids=[c[0] for c in MATRIX_INVALID])
def test_invalid_cost_matrix_instance(tmp_path, change, field, words):
    path = write_json(tmp_path / "m.json", {**matrix_doc(MATRIX, 0, 2, [(1, 2)]), **change})
    with pytest.raises(InstanceError) as e:
        load_instance(path)
    assert str(path) in str(e.value) and e.value.field == field and words in str(e.value), str(e.value)


MAP_INVALID = [
    # (id, .map text, words of the reason)
    ("no-header", "....\n....\n", "bad header line"),
    ("no-height", "type octile\nwidth 4\nmap\n....\n", "height"),
    ("height-not-int", "type octile\nheight two\nwidth 4\nmap\n....\n", "height"),
    ("wrong-row-width", "type octile\nheight 2\nwidth 4\nmap\n....\n...\n", "map row 1 has 3 characters"),
    ("too-few-rows", "type octile\nheight 3\nwidth 4\nmap\n....\n....\n", "expected 3 map rows"),
    ("no-map-line", "type octile\nheight 1\nwidth 4\n", "expected 1 map rows"),
    ("unknown-terrain", "type octile\nheight 2\nwidth 4\nmap\n....\n..X.\n", "row 1 column 2: unknown terrain 'X'"),
]


@pytest.mark.parametrize("text,words", [c[1:] for c in MAP_INVALID], ids=[c[0] for c in MAP_INVALID])
def test_malformed_map_file(tmp_path, text, words):
    (tmp_path / "bad.map").write_text(text)
    path = write_json(tmp_path / "inst.json", grid_doc([], (0, 0), (0, 1)) | {"grid": {"movingai": "bad.map"}})
    with pytest.raises(InstanceError) as e:
        load_instance(path)
    msg = str(e.value)
    assert str(path) in msg and str(tmp_path / "bad.map") in msg, msg  # names the instance and the map
    assert e.value.field == "grid.movingai" and words in msg, msg


def test_unreadable_map_file(tmp_path):
    path = write_json(tmp_path / "inst.json", {**BASE, "grid": {"movingai": "missing.map"}})
    with pytest.raises(InstanceError) as e:
        load_instance(path)
    assert e.value.field == "grid.movingai" and "cannot read map file" in str(e.value)
    # a folder is not a map file either
    (tmp_path / "dir.map").mkdir()
    path = write_json(tmp_path / "inst2.json", {**BASE, "grid": {"movingai": "dir.map"}})
    with pytest.raises(InstanceError, match="cannot read map file"):
        load_instance(path)


# ----------------------------------------------------------------------------- identity


def test_content_hash_same_from_cells_and_from_map(tmp_path):
    write_map(tmp_path / "tiny.map", MAP_ROWS)
    from_cells = load_doc(tmp_path, BASE, "a.json")
    from_map = load_doc(tmp_path, {**BASE, "grid": {"movingai": "tiny.map"}}, "b.json")
    assert len(from_cells.content_hash) == 64
    assert from_cells.content_hash == from_map.content_hash


def test_content_hash_ignores_name_and_meta_and_default_corner_cutting():
    h = parse_instance(BASE).content_hash
    assert parse_instance({**BASE, "name": "other", "meta": {"note": "x"}}).content_hash == h
    assert parse_instance({**BASE, "corner_cutting": True}).content_hash == h  # true is the default


@pytest.mark.parametrize("change", [
    {"grid": {"cells": [".#..", "....", "...."]}},  # one obstacle removed
    {"grid": {"cells": [".##.", "....", "..#."]}},  # one free non-spot cell blocked
    {"corner_cutting": False},
    {"car_park": [2, 1]},
    {"users": [U[1], U[0]]},  # user order gives P1/P2 their labels: another instance
], ids=["cell-freed", "cell-blocked", "corner-cutting", "car-park", "user-order"])
def test_content_hash_changes_with_the_problem(change):
    assert parse_instance({**BASE, **change}).content_hash != parse_instance(BASE).content_hash


def test_cost_matrix_hash_ints_and_floats_agree_and_entries_matter():
    a = parse_instance(matrix_doc([[0, 1], [2, 0]], 0, 1))
    b = parse_instance(matrix_doc([[0.0, 1.0], [2.0, 0.0]], 0, 1))
    c = parse_instance(matrix_doc([[0, 1], [3, 0]], 0, 1))
    assert a.content_hash == b.content_hash != c.content_hash


def test_save_and_to_dict_round_trip(tmp_path):
    write_map(tmp_path / "tiny.map", MAP_ROWS)
    inst = load_doc(tmp_path, {**BASE, "grid": {"movingai": "tiny.map"}, "corner_cutting": False})
    saved = inst.save(tmp_path / "out" / "copy.json")  # cells inlined: loads from anywhere
    back = load_instance(saved)
    assert json.loads(saved.read_text())["grid"] == {"cells": CELLS}
    assert back.to_dict() == inst.to_dict()
    assert back.content_hash == inst.content_hash and back.name == "base" and back.meta == {"k": 1}
    assert back.corner_cutting is False and np.array_equal(back.blocked, inst.blocked)
    m = parse_instance(matrix_doc([[0, 1.5], [2, 0]], 1, 0, name="m"))
    m2 = load_instance(m.save(tmp_path / "m.json"))
    assert m2.to_dict() == m.to_dict() and m2.content_hash == m.content_hash and np.array_equal(m2.costs, m.costs)


def test_with_users_validates():
    inst = parse_instance(BASE)
    other = inst.with_users([User((2, 0), (2, 1))], name="other")
    assert other.name == "other" and other.n_users == 1 and other.car_park == inst.car_park
    with pytest.raises(InstanceError, match="obstacle"):
        inst.with_users([User((2, 0), (2, 2))])


# ------------------------------------------------------------------------------------ sets


def test_load_instances_folder_recursive_and_sorted(tmp_path):
    write_json(tmp_path / "set" / "b.json", {**BASE, "name": "b"})
    write_json(tmp_path / "set" / "sub" / "deeper" / "a.json", {**BASE, "name": "a"})
    write_json(tmp_path / "set" / "a.json", {**BASE, "name": "a0"})
    write_map(tmp_path / "set" / "tiny.map", MAP_ROWS)  # not an instance: ignored
    (tmp_path / "set" / "notes.txt").write_text("hello")
    single = write_json(tmp_path / "single.json", {**BASE, "name": "single"})
    insts = load_instances([tmp_path / "set", single])
    assert [i.name for i in insts] == ["a0", "b", "a", "single"]  # sorted paths, then the file


def test_load_instances_missing_path(tmp_path):
    with pytest.raises(InstanceError, match="no such file or folder") as e:
        load_instances([tmp_path / "nowhere"])
    assert "nowhere" in str(e.value)


def test_load_instances_stops_at_an_invalid_file(tmp_path):
    write_json(tmp_path / "a.json", BASE)
    write_json(tmp_path / "b.json", {**BASE, "start": "a"})
    with pytest.raises(InstanceError) as e:
        load_instances([tmp_path])
    assert "b.json" in str(e.value) and e.value.field == "start"


# ---------------------------------------------------------------------------------- schema


def validator():
    s = schema()
    jsonschema.Draft202012Validator.check_schema(s)
    return jsonschema.Draft202012Validator(s)


def test_schema_validates_every_shipped_instance():
    files = sorted((REPO / "instances").rglob("*.json"))
    assert len(files) >= 28  # fig5 (6) + table2 (2) + fig7 (20)
    v = validator()
    for f in files:
        errors = list(v.iter_errors(json.loads(f.read_text())))
        assert not errors, f"{f}: {errors[0].message}"


def test_schema_accepts_the_three_kinds():
    v = validator()
    for doc in (BASE, {**BASE, "grid": {"movingai": "x.map"}}, matrix_doc(MATRIX, 0, 2, [(1, 2)])):
        v.validate(doc)


@pytest.mark.parametrize("case", ["unknown-key", "format-wrong", "start-string", "start-one", "start-float",
                                  "start-bool", "user-extra-key", "user-missing-dropoff", "grid-and-costs",
                                  "neither-grid-nor-costs", "cells-bad-char", "corner-cutting-string"])
def test_schema_rejects_structurally_invalid_docs(case):
    doc = next(c[1] for c in INVALID if c[0] == case)
    assert list(validator().iter_errors(doc)), f"schema accepted {case}"


def test_schema_rejects_corner_cutting_on_cost_matrix():
    assert list(validator().iter_errors({**matrix_doc(MATRIX, 0, 2), "corner_cutting": True}))
