"""Hostile inputs (issue 14): every bad instance file, flag, solver option or baseline ends in one
clear error (the loader raises only :class:`InstanceError`; the CLI prints one line and exits 2),
in bounded time, writing nothing outside the output folder."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
import time
from pathlib import Path

import pytest
from helpers import REPO, grid_doc, matrix_doc, run_cli, write_json
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lavp_bench.harness.store import ResultStore
from lavp_bench.model.errors import InstanceError, SolverSpecError
from lavp_bench.model.instance import load_instance, parse_instance
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.markdown import markdown_report
from lavp_bench.reports.tables import markdown_table, write_csv

CITY = REPO / "instances/paper/fig5/fig5a-city.json"
GRID = grid_doc(["....", "....", "...."], (0, 0), (2, 3), [((0, 3), (2, 0))], name="h")
MATRIX = matrix_doc([[0, 1, 2], [1, 0, 1], [2, 1, 0]], 0, 2, [(1, 2)], name="hm")


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``."""

    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_file(capsys, path: Path, out: Path, *extra) -> tuple[int, str]:
    """``lavp-bench run PATH`` in this process (one cheap random walk); (exit code, stderr)."""
    rc, _, err = run_cli(capsys, "run", path, "-s", "random:walks=1", "--workers", "0", "--no-progress",
                         "--db", out / "runs.db", *extra)
    return rc, err


def assert_one_line_error(rc: int, err: str, *words: str) -> None:
    assert rc == 2 and err.startswith("lavp-bench: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and all(w in err for w in words), err


# ---------------------------------------------------------------------------- instance files

def _with(doc: dict, **change) -> str:
    return json.dumps({**doc, **change})


BAD_FILES = {  # id: (file text, field named in the error or None, words in the message)
    "5000-digit-spot": (json.dumps(GRID).replace('"start": [0, 0]', '"start": [' + "9" * 5000 + ', 0]'),
                        "start[0]", "5000 digits"),
    "deep-nesting": ('{"format": "lavp-instance/1", "meta": ' + "[" * 100000 + "]" * 100000 + "}", None, "nested"),
    "nesting-past-the-limit": (_with(GRID, meta={"x": json.loads("[" * 80 + "]" * 80)}), "meta.x", "nested"),
    "400-digit-cost": (json.dumps(MATRIX).replace('[[0, 1, 2]', '[[0, ' + "7" * 400 + ', 2]'), "costs[0][1]",
                       "400 digits"),
    "string-cost": (_with(MATRIX, costs=[[0, "389", 2], [1, 0, 1], [2, 1, 0]]), "costs[0][1]", "'389'"),
    "bool-cost": (_with(MATRIX, costs=[[0, True, 2], [1, 0, 1], [2, 1, 0]]), "costs[0][1]", "True"),
    "6x6x1-costs": (_with(MATRIX, costs=[[[1]] * 6] * 6), "costs[0][0]", "number"),
    "huge-cost": (_with(MATRIX, costs=[[0, 1e308, 2], [1, 0, 1], [2, 1, 0]]), "costs[0][1]", "at most"),
    "nan-cost": (json.dumps(MATRIX).replace('[[0, 1, 2]', '[[0, NaN, 2]'), "costs[0][1]", "not finite"),
    "overflowing-float": (json.dumps(MATRIX).replace('[[0, 1, 2]', '[[0, 1e999, 2]'), "costs[0][1]", "not finite"),
    "infinity-in-meta": (json.dumps(GRID).replace('"name": "h"', '"name": "h", "meta": {"w": -Infinity}'),
                         "meta.w", "not finite"),
    "duplicate-key": (json.dumps(GRID).replace('"name": "h"', '"name": "h", "start": [9, 9]'), "start", "twice"),
    "duplicate-nested-key": (json.dumps(GRID).replace('"pickup": [0, 3]', '"pickup": [0, 3], "pickup": [1, 1]'),
                             "pickup", "twice"),
}


@pytest.mark.parametrize("text,field,words", BAD_FILES.values(), ids=BAD_FILES.keys())
def test_bad_instance_file_is_one_instance_error(tmp_path, text, field, words):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with deadline(20), pytest.raises(InstanceError) as e:
        load_instance(path)
    assert e.value.source == str(path) and words in str(e.value), str(e.value)
    assert e.value.field == field or (field and e.value.field.startswith(field + "[")), e.value.field
    assert len(str(e.value)) < 300  # one readable line, not the 5000 digits


def test_latin1_instance_file(tmp_path, capsys):
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps({**GRID, "name": "café"}, ensure_ascii=False).encode("latin-1"))
    rc, err = run_file(capsys, path, tmp_path / "out")
    assert_one_line_error(rc, err, str(path), "not UTF-8")


@pytest.mark.parametrize("case", ["5000-digit-spot", "deep-nesting", "string-cost", "duplicate-key", "huge-cost"])
def test_bad_instance_file_cli_exits_2(tmp_path, capsys, case):
    path = tmp_path / "bad.json"
    path.write_text(BAD_FILES[case][0])
    rc, err = run_file(capsys, path, tmp_path / "out")
    assert_one_line_error(rc, err, str(path))
    assert not (tmp_path / "out").exists()  # nothing written for a sweep that never started


def test_costs_of_valid_magnitude_still_load(tmp_path):
    inst = load_instance(write_json(tmp_path / "m.json", {**MATRIX, "costs": [[0, 1e12, 2.5], [1, 0, 1], [2, 1, 0]]}))
    assert inst.costs[0, 1] == 1e12


# --------------------------------------------------------------------------- non-regular files

def test_movingai_fifo_and_device_end_cleanly(tmp_path, capsys):
    os.mkfifo(tmp_path / "fifo.map")
    for target in (str(tmp_path / "fifo.map"), "/dev/zero"):
        path = write_json(tmp_path / "m.json", {**GRID, "grid": {"movingai": target}})
        with deadline(20):
            rc, err = run_file(capsys, path, tmp_path / "out")
        assert_one_line_error(rc, err, "grid.movingai", "not a regular file")


def test_fifo_json_in_an_instance_folder_is_refused_unopened(tmp_path, capsys):
    folder = tmp_path / "set"
    write_json(folder / "a.json", GRID)
    os.mkfifo(folder / "b.json")
    with deadline(20):
        rc, err = run_file(capsys, folder, tmp_path / "out")
    assert_one_line_error(rc, err, str(folder / "b.json"), "not a regular file")


def test_empty_instance_folder_is_an_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    rc, err = run_file(capsys, tmp_path / "empty", tmp_path / "out")
    assert_one_line_error(rc, err, "no *.json instance files")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ numeric flags

BAD_RUN_FLAGS = [("--time-limit", "-5"), ("--time-limit", "nan"), ("--time-limit", "0"), ("--time-limit", "inf"),
                 ("--seeds", "-3"), ("--seeds", "0"), ("--workers", "-2"), ("--memory-limit", "nan"),
                 ("--memory-limit", "-1"), ("--retries", "-1")]


@pytest.mark.parametrize("flag,value", BAD_RUN_FLAGS, ids=[f"{f}={v}" for f, v in BAD_RUN_FLAGS])
def test_bad_numeric_run_flag_names_the_flag(tmp_path, capsys, flag, value):
    with pytest.raises(SystemExit) as e:
        run_file(capsys, CITY, tmp_path / "out", flag, value)
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"argument {flag}:" in err and value in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,words", [(["--size", "100000x100000"], "cells supported"),
                                        (["--count", "-1"], "argument --count"),
                                        (["--obstacles", "nan"], "argument --obstacles"),
                                        (["--obstacles", "1"], "argument --obstacles")])
def test_generate_refuses_huge_sizes_and_bad_counts(tmp_path, capsys, args, words):
    with deadline(20):
        try:
            rc, _, err = run_cli(capsys, "generate", *args, "--out", tmp_path / "set")
        except SystemExit as e:
            rc, err = e.code, capsys.readouterr().err
    assert rc == 2 and words in err and "Traceback" not in err, err
    assert not (tmp_path / "set").exists()


@pytest.mark.parametrize("spec", ["dlaco:alpha=nan", "dlaco:beta=inf", "dlaco:tau0=inf", "dlaco:t_max_factor=inf"])
def test_solver_options_must_be_finite_and_in_range(spec):
    with pytest.raises(SolverSpecError, match=spec.split(":")[1].split("=")[0]):
        parse_spec(spec)


# --------------------------------------------------------------------------------- check / report

@pytest.fixture
def checked_db(tmp_path):
    """A db with two ok runs and its baseline CSV."""
    db = tmp_path / "runs.db"
    with ResultStore(db) as store:
        for seed in (0, 1):
            store.add_run({"instance": "i", "instance_hash": "h", "n_users": 1, "grid": "5x5", "solver": "random",
                           "params": "", "seed": seed, "status": "ok", "distance": 10.0, "distance_kind": "grid",
                           "run_key": f"k{seed}"})
        baseline = write_csv(store.rows(), tmp_path / "baseline.csv")
    return db, baseline


def check_rc(capsys, db, baseline, *extra) -> tuple[int, str]:
    try:
        rc, out, err = run_cli(capsys, "check", db, "--baseline", baseline, *extra)
    except SystemExit as e:
        return e.code, capsys.readouterr().err
    return rc, err


def test_check_passes_its_own_baseline(capsys, checked_db):
    assert check_rc(capsys, *checked_db)[0] == 0  # the fixture is sound: the refusals below are not noise


def test_check_refuses_an_emptied_baseline(capsys, checked_db):
    db, baseline = checked_db
    baseline.write_text(baseline.read_text().splitlines()[0] + "\n")
    rc, err = check_rc(capsys, db, baseline)
    assert_one_line_error(rc, err, "no runs")


def test_check_refuses_unknown_statuses(capsys, checked_db):
    db, baseline = checked_db
    baseline.write_text(baseline.read_text().replace(",ok,", ",bogus,", 1))
    rc, err = check_rc(capsys, db, baseline)
    assert_one_line_error(rc, err, "line 2", "unknown status 'bogus'")


def test_check_refuses_non_finite_baseline_numbers(capsys, checked_db):
    db, baseline = checked_db
    baseline.write_text(baseline.read_text().replace(",10.0,", ",nan,", 1))
    rc, err = check_rc(capsys, db, baseline)
    assert_one_line_error(rc, err, "column distance", "not a finite number")


def test_check_refuses_nan_max_slowdown(capsys, checked_db):
    rc, err = check_rc(capsys, *checked_db, "--max-slowdown", "nan")
    assert rc == 2 and "argument --max-slowdown" in err


def test_check_baseline_fifo_does_not_hang(tmp_path, capsys, checked_db):
    os.mkfifo(tmp_path / "fifo.csv")
    with deadline(20):
        rc, err = check_rc(capsys, checked_db[0], tmp_path / "fifo.csv")
    assert_one_line_error(rc, err, "not a regular file")


def test_markdown_report_of_a_hostile_instance_name(tmp_path):
    with ResultStore(tmp_path / "r.db") as store:
        store.add_run({"instance": "evil|name\nsecond line", "instance_hash": "h", "n_users": 1, "solver": "s",
                       "params": "", "seed": 0, "status": "error", "message": "boom", "run_key": "k"})
        md = markdown_report(store.rows())
    table = [line for line in md.splitlines() if line.startswith("| evil")]
    assert table and all(line.count(" | ") == line.replace("\\|", "").count(" | ") for line in table)
    assert all("second line" in line for line in table)  # the newline did not end the row


def test_markdown_table_escapes_pipes_and_newlines():
    md = markdown_table(["name", "n"], [["a|b\nc", 1], ["d\r\ne", 2]])
    lines = md.splitlines()
    assert len(lines) == 4 and lines[2] == "| a\\|b c | 1 |" and lines[3] == "| d e | 2 |"


# ----------------------------------------------------------------------------- property-based

_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
                     st.text(max_size=8), st.just("9" * 5000))
_VALUES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4),
                                                                                            inner, max_size=4),
                       max_leaves=12)
_FIELDS = st.sampled_from(sorted({"format", "name", "grid", "costs", "corner_cutting", "start", "car_park", "users",
                                  "meta", "extra"}))


def _hostile_doc(base: dict, changes: dict) -> str:
    text = json.dumps({**base, **{k: v for k, v in changes.items() if v != "9" * 5000}})
    for k, v in changes.items():  # a bare 5000-digit number is no Python value json.dumps can write
        if v == "9" * 5000:
            text = text[:-1] + f', "{k}": {v}' + "}"
    return text


@settings(max_examples=60, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.sampled_from([GRID, MATRIX]), changes=st.dictionaries(_FIELDS, _VALUES, min_size=1, max_size=3))
def test_loader_raises_only_instance_errors(base, changes):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "h.json"
        path.write_text(_hostile_doc(base, changes))
        try:
            load_instance(path)
        except InstanceError as e:
            assert str(path) in str(e) and "\n" not in str(e)


@settings(max_examples=40, deadline=2000)
@given(data=st.binary(max_size=200))
def test_loader_on_arbitrary_bytes(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "h.json"
        path.write_bytes(data)
        with pytest.raises(InstanceError):
            load_instance(path)


@settings(max_examples=15, deadline=10000, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(changes=st.dictionaries(_FIELDS, _VALUES, min_size=1, max_size=2))
def test_cli_run_on_hostile_documents(capsys, changes):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        path = root / "in" / "h.json"
        path.parent.mkdir()
        path.write_text(_hostile_doc(GRID, changes))
        t0 = time.monotonic()
        rc, err = run_file(capsys, path, root / "out")
        assert time.monotonic() - t0 < 10
        if rc != 0:  # some changes leave a valid instance (another meta, say): it just runs
            assert_one_line_error(rc, err, str(path))
        written = {p.relative_to(root) for p in root.rglob("*") if p.is_file()}
        assert all(p.parts[0] in ("in", "out") for p in written) and Path("in/h.json") in written
        assert rc == 0 or not (root / "out").exists()


def test_parse_instance_from_python_objects_refuses_non_json_values():
    with pytest.raises(InstanceError, match="not finite"):
        parse_instance({**MATRIX, "costs": [[0, float("nan"), 1], [1, 0, 1], [1, 1, 0]]})
