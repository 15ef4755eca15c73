"""Tests of ``lavp-bench import tsppd`` (lavp_bench/commands/import_.py): files and folders in,
loadable cost-matrix instances out, and malformed input (a broken precedence section among them)
reported in one line with exit 2, before anything is written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import TOY_TSPPD, run_cli

from lavp_bench.algorithms.sequencing import brute_force_sequence
from lavp_bench.cli import build_parser, main
from lavp_bench.model.instance import load_instance, load_instances
from lavp_bench.sets.tsppd import ATTRIBUTION

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "tsppdlib-grubhub"

TOY = TOY_TSPPD


cli = run_cli


def toy(path: Path, name: str = "toy", text: str | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text((text or TOY).format(name=name))
    return path


def test_parser_name_and_help():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert "import" in sub.choices
    imp = sub.choices["import"]
    kinds = next(a for a in imp._actions if a.dest == "kind")
    assert list(kinds.choices) == ["tsppd"]


def test_import_one_file(tmp_path, capsys):
    src = toy(tmp_path / "in" / "toy.tsp")
    rc, out, err = cli(capsys, "import", "tsppd", src, "--out", tmp_path / "out")
    assert rc == 0 and err == "" and out.strip() == f"wrote 1 instance to {tmp_path / 'out'}"
    inst = load_instance(tmp_path / "out" / "toy.json")
    assert not inst.is_grid and inst.n_users == 2 and inst.start == 0 and inst.car_park == 1
    assert inst.meta["attribution"] == ATTRIBUTION and inst.meta["source"] == "toy.tsp"
    assert np.all(inst.costs[:, 1] == 0) and inst.classic  # open end kept; classic by default
    # the optimum over the imported matrix, by hand: +0 +1 -1 +2 -2 -0 costs 4 + 3 + 2 + 1 + 0
    from lavp_bench.algorithms.paths import shortest_paths

    cost, _ = brute_force_sequence(shortest_paths(inst).dist, 2)
    assert cost == pytest.approx(10.0)


def test_import_folder_and_files(tmp_path, capsys):
    for k in range(3):
        toy(tmp_path / "dir" / f"t{k}.tsp", name=f"t{k}")
    (tmp_path / "dir" / "notes.txt").write_text("not a tsp file")
    extra = toy(tmp_path / "extra.tsp", name="extra")
    rc, out, _ = cli(capsys, "import", "tsppd", tmp_path / "dir", extra, "--out", tmp_path / "out")
    assert rc == 0 and out.startswith("wrote 4 instances")
    names = sorted(i.name for i in load_instances([tmp_path / "out"]))
    assert names == ["extra", "t0", "t1", "t2"]
    # integral costs stay integers in the file
    assert json.loads((tmp_path / "out" / "t0.json").read_text())["costs"][2] == [4, 0, 0, 3, 6, 8]


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("+2 -2\n", ""), ["PRECEDENCE_SECTION", "+2 has no drop-off partner"]),
    (lambda t: t.replace("+2 -2\n", "-2 +2\n"), ["PRECEDENCE_SECTION", "line 24", "expected '+i -i'"]),
    (lambda t: t.replace("+2 -2\n", "+2 -1\n"), ["PRECEDENCE_SECTION", "its own drop-off"]),
    (lambda t: t.replace("+2 -2\n", "+9 -9\n"), ["PRECEDENCE_SECTION", "unknown node '+9'"]),
    (lambda t: t.split("PRECEDENCE_SECTION")[0], ["PRECEDENCE_SECTION", "section missing"]),
    (lambda t: t.replace("5 0 8 6 1 0\n", "5 0 8 6 1\n"), ["EDGE_WEIGHT_SECTION", "needs 21 weights"]),
])
def test_broken_file_is_one_error_and_the_rest_import(tmp_path, capsys, edit, words):
    toy(tmp_path / "in" / "a-good.tsp", name="good")
    bad = toy(tmp_path / "in" / "b-bad.tsp", text=edit(TOY), name="bad")
    toy(tmp_path / "in" / "c-good.tsp", name="good2")
    rc, out, err = cli(capsys, "import", "tsppd", tmp_path / "in", "--out", tmp_path / "out")
    assert rc == 2 and out.strip() == f"wrote 2 instances to {tmp_path / 'out'}; 1 file failed"
    assert err.count("\n") == 1 and err.startswith("lavp-bench: error: ") and "Traceback" not in err
    assert str(bad) in err and all(w in err for w in words), err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["good.json", "good2.json"]
    # --strict: stops at the bad file, writes nothing
    rc, out, err = cli(capsys, "import", "tsppd", tmp_path / "in", "--out", tmp_path / "strict", "--strict")
    assert rc == 2 and out == "" and str(bad) in err and err.count("\n") == 1
    assert not (tmp_path / "strict").exists()


@pytest.mark.parametrize("name, file", [("../escaped", "_escaped.json"), ("/tmp/x", "_tmp_x.json"),
                                        ("..", "_.json"), ("a b/c", "a_b_c.json")])
def test_names_from_data_stay_in_out(tmp_path, capsys, name, file):
    toy(tmp_path / "in" / "t.tsp", name=name)
    rc, out, err = cli(capsys, "import", "tsppd", tmp_path / "in", "--out", tmp_path / "out")
    assert rc == 0, err
    assert [p.name for p in (tmp_path / "out").iterdir()] == [file]
    assert load_instance(tmp_path / "out" / file).name == name  # the instance keeps its NAME
    assert not (tmp_path / "escaped.json").exists()


def test_duplicate_names_are_an_error(tmp_path, capsys):
    first = toy(tmp_path / "in" / "a.tsp", name="same")
    second = toy(tmp_path / "in" / "b.tsp", name="same")
    rc, out, err = cli(capsys, "import", "tsppd", tmp_path / "in", "--out", tmp_path / "out")
    assert rc == 2 and "1 file failed" in out
    assert str(second) in err and "already taken by" in err and str(first) in err and "'NAME'" in err
    assert load_instance(tmp_path / "out" / "same.json").meta["source"] == "a.tsp"


def test_semantics_option(tmp_path, capsys):
    src = toy(tmp_path / "in" / "toy.tsp")
    for sem in ("classic", "closure"):
        rc, _, _ = cli(capsys, "import", "tsppd", src, "--out", tmp_path / sem, "--semantics", sem)
        assert rc == 0 and load_instance(tmp_path / sem / "toy.json").semantics == sem
    a, b = load_instance(tmp_path / "classic" / "toy.json"), load_instance(tmp_path / "closure" / "toy.json")
    assert a.content_hash != b.content_hash


@pytest.mark.parametrize("case", ["missing", "empty-dir"])
def test_bad_paths(tmp_path, capsys, case):
    path = tmp_path / "nope.tsp"
    if case == "empty-dir":
        path = tmp_path / "empty"
        path.mkdir()
    rc, _, err = cli(capsys, "import", "tsppd", path, "--out", tmp_path / "out")
    assert rc == 2 and str(path) in err and err.count("\n") == 1
    assert ("no such file" if case == "missing" else "no *.tsp or *.json files") in err


def test_import_needs_out(capsys):
    with pytest.raises(SystemExit) as e:
        main(["import", "tsppd", "x.tsp"])
    assert e.value.code == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.skipif(not SHARED.is_dir(), reason=f"reference data {SHARED} not present")
def test_import_matches_shipped_set(tmp_path, capsys):
    src = SHARED / "grubhub-04-3.tsp"
    rc, _, _ = cli(capsys, "import", "tsppd", src, "--out", tmp_path)
    assert rc == 0
    mine = load_instance(tmp_path / "grubhub-04-3.json")
    shipped = load_instance(REPO / "instances" / "tsppd-grubhub" / "grubhub-04-3.json")
    assert mine.content_hash == shipped.content_hash and mine.n_users == 4
