"""Storage faults (issue 14): a damaged, read-only, full, truncated or hand-edited results db is one
:class:`StoreError` sentence (the CLI: one line, exit 2), never a traceback, and never costs a
committed row; rows reach the db file itself (not only its ``-wal``) during and after a sweep."""

from __future__ import annotations

import contextlib
import os
import random
import shutil
import sqlite3
import subprocess
from pathlib import Path

import pytest
from helpers import EMPTY5, REPO, make_grid, run_cli

from lavp_bench.harness import store as store_module
from lavp_bench.harness.store import ResultStore
from lavp_bench.harness.sweep import run_sweep
from lavp_bench.harness.tasks import InProcessExecutor
from lavp_bench.model.errors import StoreError

CITY = REPO / "instances/paper/fig5/fig5a-city.json"


def run_row(k: int, **extra) -> dict:
    r = {"instance": "i", "instance_hash": "h", "n_users": 1, "grid": "5x5", "solver": "random", "params": "",
         "seed": k, "status": "ok", "distance": 10.0 + k, "distance_kind": "grid", "message": "m" * 200,
         "run_key": f"k{k}"}
    r.update(extra)
    return r


def make_db(path: Path, n: int = 300) -> Path:
    with ResultStore(path) as store:
        for k in range(n):
            store.add_run(run_row(k))
    return path


def stored_count(path: Path) -> int:
    """Runs in the db file alone, read by plain sqlite."""
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT count(*) FROM runs").fetchone()[0]
    finally:
        con.close()


def commands(db: Path, tmp_path: Path) -> dict[str, list]:
    """``run``, ``report`` and ``check`` on ``db``."""
    baseline = tmp_path / "baseline.csv"
    baseline.write_text("instance,instance_hash,solver,params,seed,status,distance\ni,h,random,,0,ok,10.0\n")
    return {"run": ["run", CITY, "-s", "random:walks=1", "--workers", "0", "--no-progress", "--db", db],
            "report": ["report", db], "check": ["check", db, "--baseline", baseline]}


def assert_one_line_error(rc: int, err: str, *words: str) -> None:
    assert rc == 2 and err.startswith("lavp-bench: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and all(w in err for w in words), err


# ------------------------------------------------------------------------------ damaged dbs

def test_db_damaged_mid_file(tmp_path, capsys):
    db = make_db(tmp_path / "runs.db")
    size = db.stat().st_size
    with db.open("r+b") as f:  # what `dd` of random bytes at a third of its size does
        f.seek(size // 3)
        f.write(random.Random(0).randbytes(4096))
    for name, argv in commands(db, tmp_path).items():
        rc, _, err = run_cli(capsys, *argv)
        assert_one_line_error(rc, err, str(db), "is damaged")
    assert db.stat().st_size == size


def test_db_with_its_runs_table_dropped(tmp_path, capsys):
    db = make_db(tmp_path / "runs.db", 2)
    con = sqlite3.connect(db)
    con.execute("DROP TABLE runs")
    con.commit()
    con.close()
    for name, argv in commands(db, tmp_path).items():
        rc, _, err = run_cli(capsys, *argv)
        assert_one_line_error(rc, err, str(db), "schema damaged", "runs")


@pytest.mark.parametrize("column,value", [("distance", "'abc'"), ("seed", "'x'"), ("status", "NULL"),
                                          ("instance", "x'00ff'"), ("wall_s", "1.5e999")])
def test_hand_edited_wrong_types_in_a_row(tmp_path, capsys, column, value):
    db = make_db(tmp_path / "runs.db", 3)
    con = sqlite3.connect(db)
    con.execute(f"UPDATE runs SET {column} = {value} WHERE seed = 1")
    con.commit()
    con.close()
    rc, _, err = run_cli(capsys, "report", db)
    assert_one_line_error(rc, err, str(db), f"column {column}", "edited or damaged")


def test_zero_byte_file_is_not_turned_into_a_db(tmp_path, capsys):
    db = tmp_path / "runs.db"
    db.touch()
    for name, argv in commands(db, tmp_path).items():
        rc, _, err = run_cli(capsys, *argv)
        assert_one_line_error(rc, err, str(db), "empty file")
    assert db.stat().st_size == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["baseline.csv", "runs.db"]


def test_empty_sqlite_db_is_not_adopted(tmp_path):
    db = tmp_path / "other.db"
    con = sqlite3.connect(db)
    con.execute("PRAGMA user_version = 7")  # a valid sqlite file with no tables: someone else's
    con.close()
    before = db.read_bytes()
    with pytest.raises(StoreError, match=r"not a lavp-bench results database \(tables: none\)"):
        ResultStore(db)
    assert db.read_bytes() == before


# ----------------------------------------------------------------------------- read-only dbs

@contextlib.contextmanager
def read_only_folder(folder: Path):
    """Make ``folder`` read-only for this process: chmod, or as root (which writes through file
    modes) a tmpfs mounted over it and remounted read-only; skips where neither is possible."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield folder
        finally:
            folder.chmod(0o755)
        return
    if not shutil.which("mount"):
        pytest.skip("root ignores file modes and there is no mount(8) for a read-only tmpfs")
    saved = {p.name: p.read_bytes() for p in folder.iterdir()}
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(folder)], capture_output=True).returncode:
        pytest.skip("root ignores file modes and mounting a tmpfs failed (no CAP_SYS_ADMIN here)")
    try:
        for name, data in saved.items():
            (folder / name).write_bytes(data)
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_run_on_a_read_only_db_refuses_and_keeps_it(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    make_db(folder / "runs.db", 2)
    with read_only_folder(folder):
        rc, _, err = run_cli(capsys, *commands(folder / "runs.db", tmp_path)["run"])
        assert_one_line_error(rc, err, "is read-only")
        with ResultStore(folder / "runs.db", create=False) as store:
            assert len(store.rows()) == 2


def test_report_on_a_db_in_a_read_only_folder_reads_it(tmp_path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    make_db(folder / "runs.db", 2)
    with read_only_folder(folder):
        rc, out, err = run_cli(capsys, "report", folder / "runs.db")
        assert rc == 0 and "2 runs on 1 instances" in out, err
        assert sorted(p.name for p in folder.iterdir()) == ["runs.db"]


def test_readers_never_write(tmp_path):
    """Root-proof read-only case: a reader's connection refuses writes with sqlite's own
    SQLITE_READONLY, which the store reports as one sentence."""
    db = make_db(tmp_path / "runs.db", 1)
    with ResultStore(db, create=False) as store, pytest.raises(StoreError, match="is read-only"):
        store.add_run(run_row(5))
    assert stored_count(db) == 1


# --------------------------------------------------------------------------------- full disk

def tiny_set() -> list:
    return [make_grid(EMPTY5, (0, 0), (4, 4), [((0, 4), (4, 0))], name=f"t{k}") for k in range(3)]


def test_full_disk_during_a_sweep_keeps_committed_rows(tmp_path):
    db = tmp_path / "runs.db"
    run_sweep(tiny_set()[:1], ["random:walks=1"], db, seeds=2, workers=0, progress=False)
    with ResultStore(db) as store:
        pages = store.conn.execute("PRAGMA page_count").fetchone()[0]
        store.conn.execute(f"PRAGMA max_page_count = {pages + 1}")  # SQLITE_FULL once the db must grow
        with pytest.raises(StoreError, match="disk full.*every run committed before is kept"):
            run_sweep(tiny_set(), ["random:walks=1"], store, seeds=200, executor=InProcessExecutor(), progress=False)
    n = stored_count(db)
    assert n >= 2  # the first sweep's rows, and any that fitted, survive
    with ResultStore(db) as store:  # and the db is still usable
        assert len(store.rows()) == n


def test_full_disk_on_a_small_tmpfs(tmp_path, capsys):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "small"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)], capture_output=True).returncode:
        pytest.skip("mounting a tmpfs failed (no CAP_SYS_ADMIN here)")
    try:
        db = folder / "runs.db"
        rc, _, err = run_cli(capsys, *commands(db, tmp_path)["run"])
        assert rc == 0, err
        with contextlib.suppress(OSError), (folder / "fill").open("wb", buffering=0) as f:
            while True:  # until ENOSPC
                f.write(bytes(4096))
        argv = commands(db, tmp_path)["run"]
        rc, _, err = run_cli(capsys, *argv[:3], "random:walks=2", *argv[4:], "--seeds", "50")
        assert_one_line_error(rc, err, str(db), "every run committed before is kept")
        (folder / "fill").unlink()
        assert stored_count(db) >= 1
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


# ------------------------------------------------------------------------------- data safety

def db_file_alone(db: Path, tmp_path: Path) -> Path:
    """What a user who copies only ``X.db`` (not ``X.db-wal``) has."""
    copy = tmp_path / "copy" / db.name
    copy.parent.mkdir(exist_ok=True)
    shutil.copyfile(db, copy)
    return copy


def test_rows_reach_the_db_file_while_the_sweep_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(store_module, "CHECKPOINT_EVERY_S", 0.0)
    db = tmp_path / "runs.db"
    store = ResultStore(db)
    try:
        for k in range(5):
            store.add_run(run_row(k))
        assert Path(f"{db}-wal").exists()  # the sweep is still running (as after a kill -9)
        assert stored_count(db_file_alone(db, tmp_path)) == 5
    finally:
        store.close()


def test_interrupted_sweep_leaves_a_self_contained_db_file(tmp_path):
    class InterruptAfterTwo(InProcessExecutor):
        def run(self, tasks, time_limit):
            for n, item in enumerate(super().run(tasks, time_limit)):
                if n == 2:
                    raise KeyboardInterrupt
                yield item

    db = tmp_path / "runs.db"
    with ResultStore(db) as store:  # a caller keeping the store open
        summary = run_sweep(tiny_set(), ["random:walks=1"], store, seeds=3, executor=InterruptAfterTwo(),
                            progress=False)
        assert summary.interrupted and summary.ran == 2
        assert stored_count(db_file_alone(db, tmp_path)) == 2


def test_export_writes_one_self_contained_file(tmp_path, capsys):
    db = tmp_path / "runs.db"
    store = ResultStore(db)  # kept open, rows only in the -wal so far
    try:
        for k in range(4):
            store.add_run(run_row(k))
        rc, out, err = run_cli(capsys, "export", db, tmp_path / "out" / "copy.db")
        assert rc == 0 and "wrote 4 runs" in out, err
    finally:
        store.close()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["copy.db"]
    assert stored_count(db_file_alone(tmp_path / "out" / "copy.db", tmp_path)) == 4
    with ResultStore(tmp_path / "out" / "copy.db", create=False) as copy:
        assert len(copy.rows()) == 4
    rc, _, err = run_cli(capsys, "export", db, tmp_path / "out" / "copy.db")
    assert_one_line_error(rc, err, "already exists")
