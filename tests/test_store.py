"""Tests of lavp_bench.harness.store: creating a results db, writing rows once, the derived reference
columns (proven / best-known / bound, per distance kind), and refusing every db it must not touch."""

from __future__ import annotations

import sqlite3

import pytest
from helpers import EMPTY5, make_grid

from lavp_bench.harness.store import (
    APP_ID,
    DERIVED_COLUMNS,
    REPORT_COLUMNS,
    RUN_COLUMNS,
    SCHEMA_VERSION,
    ResultStore,
    add_reference_columns,
    gap_pct,
)
from lavp_bench.model.errors import StoreError

_n = iter(range(10**6))


def row(instance_hash="h1", solver="s", status="ok", distance=None, *, ref=False, proven=False, bound=None,
        kind="grid", **extra) -> dict:
    """A minimal run row; each gets its own run key."""
    r = {"instance": f"i-{instance_hash}", "instance_hash": instance_hash, "n_users": 2, "grid": "5x5",
         "solver": solver, "params": "", "seed": 0, "status": status, "distance": distance, "distance_kind": kind,
         "is_reference": ref, "proven_optimal": proven, "bound": bound, "run_key": f"k{next(_n)}"}
    r.update(extra)
    return r


def tables(path) -> set[str]:
    con = sqlite3.connect(path)
    try:
        return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    finally:
        con.close()


def test_create_marks_the_db_as_ours(tmp_path):
    path = tmp_path / "sub" / "dir" / "runs.db"  # folders are created
    with ResultStore(path) as s:
        assert s.rows() == [] and s.run_statuses() == {} and s.instances() == []
    assert {"meta", "runs", "instances"} <= tables(path)
    con = sqlite3.connect(path)
    meta = dict(con.execute("SELECT key, value FROM meta"))
    assert meta == {"app": APP_ID, "schema_version": str(SCHEMA_VERSION)}
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"  # concurrent sweeps on one db
    con.close()
    with ResultStore(path, create=False) as s:  # and it opens again
        assert s.rows() == []


def test_add_run_once_per_run_key(tmp_path):
    with ResultStore(tmp_path / "r.db") as s:
        first = row(distance=10.0, run_key="same", message="first")
        assert s.add_run(first) is True
        assert s.add_run({**first, "distance": 99.0, "message": "second"}) is False
        rows = s.rows()
        assert len(rows) == 1 and rows[0]["distance"] == 10.0 and rows[0]["message"] == "first"
        assert s.run_statuses() == {"same": "ok"}


def test_two_connections_never_duplicate_a_run(tmp_path):
    with ResultStore(tmp_path / "c.db") as a, ResultStore(tmp_path / "c.db") as b:
        r = row(distance=1.0, run_key="k")
        assert [a.add_run(r), b.add_run(r)] == [True, False]
        assert len(a.rows()) == len(b.rows()) == 1


def test_values_round_trip_through_sql(tmp_path):
    with ResultStore(tmp_path / "v.db") as s:
        s.add_run(row(distance=float("inf"), stats={"curve": [1, 2]}, walk=[(0, 0), (0, 1)], order="P1 D1",
                      commit="abc", proven=True))
        r = s.rows(with_walk=True)[0]
        assert r["distance"] is None  # inf is not a distance
        assert r["stats"] == {"curve": [1, 2]} and r["walk"] == [[0, 0], [0, 1]]  # JSON decoded once, here
        assert r["order"] == "P1 D1" and r["commit"] == "abc" and r["proven_optimal"] == 1
        assert "walk" not in s.rows()[0]  # bulky walks only on request
        assert set(s.rows()[0]) == (set(RUN_COLUMNS) - {"walk"}) | set(DERIVED_COLUMNS)
        assert set(REPORT_COLUMNS) <= set(s.rows()[0])


def test_json_columns_round_trip_through_the_csv(tmp_path):
    from lavp_bench.reports.tables import read_csv, write_csv

    stats = {"trace": [[0.1, 5.0]], "method": "dp", "x": None}
    with ResultStore(tmp_path / "j.db") as s:
        s.add_run(row(distance=3.0, stats=stats, versions={"numpy": "2"}, created_at="2026-01-01T00:00:00+00:00"))
        rows = s.rows()
        raw = s.conn.execute("SELECT stats FROM runs").fetchone()[0]
    path = write_csv(rows, tmp_path / "runs.csv")
    assert raw in path.read_text().replace('""', '"')  # the CSV holds the db's own JSON text
    back = read_csv(path)
    assert back[0]["stats"] == stats and back[0]["versions"] == {"numpy": "2"} and back[0]["distance"] == 3.0


def test_a_json_cell_that_is_not_json_is_one_store_error(tmp_path):
    with ResultStore(tmp_path / "bad.db") as s:
        s.add_run(row(distance=1.0, stats={"a": 1}))
        s.conn.execute("UPDATE runs SET stats = '{not json'")
        s.conn.commit()
        with pytest.raises(StoreError, match="column stats .* not JSON"):
            s.rows()


def test_rows_oldest_first_and_delete(tmp_path):
    with ResultStore(tmp_path / "o.db") as s:
        for k in ("b", "a", "c"):
            s.add_run(row(run_key=k, distance=1.0))
        assert [r["run_key"] for r in s.rows()] == ["b", "a", "c"]
        s.delete_runs(["a", "zz"])
        assert [r["run_key"] for r in s.rows()] == ["b", "c"]


def test_instances_are_kept_and_rebuilt(tmp_path):
    inst = make_grid(EMPTY5, (0, 0), (4, 4), [((1, 1), (2, 3))], name="kept", corner_cutting=False)
    with ResultStore(tmp_path / "i.db") as s:
        s.add_instance(inst)
        s.add_instance(inst)  # once
        assert s.instances() == [(inst.content_hash, "kept")]
        back = s.instance(inst.content_hash)
        assert back.content_hash == inst.content_hash and back.name == "kept" and back.corner_cutting is False
        with pytest.raises(StoreError, match="no instance with hash"):
            s.instance("0" * 64)


# --------------------------------------------------------------------------- derived columns


def derived(rows):
    return {(r["solver"], r["instance_hash"], r["distance_kind"]): (r["optimum"], r["optimum_kind"], r["gap_pct"])
            for r in add_reference_columns(rows)}


def test_proven_optimum_wins_over_best_known():
    out = derived([row(solver="exact", distance=10.0, ref=True, proven=True),
                   row(solver="ortools", distance=11.0, ref=True),
                   row(solver="dlaco", distance=12.0)])
    assert out[("dlaco", "h1", "grid")] == (10.0, "proven", pytest.approx(20.0))
    assert out[("exact", "h1", "grid")] == (10.0, "proven", 0.0)
    assert out[("ortools", "h1", "grid")] == (10.0, "proven", pytest.approx(10.0))


def test_best_known_is_the_best_non_proven_reference():
    out = derived([row(solver="ortools", distance=11.0, ref=True, bound=8.0),
                   row(solver="other-ref", distance=10.5, ref=True),
                   row(solver="dlaco", distance=12.0),
                   row(solver="dqn", distance=9.0, proven=True)])  # not a reference: its claim does not count
    opt, kind, gap = out[("dlaco", "h1", "grid")]
    assert (opt, kind) == (10.5, "best-known") and gap == pytest.approx(100 * 1.5 / 10.5)


def test_bound_only_when_no_reference_solution():
    out = derived([row(solver="ortools", status="incomplete", ref=True, bound=9.0),
                   row(solver="ortools2", status="timeout", ref=True, bound=8.0),  # the best bound is the largest
                   row(solver="exact", status="error", ref=True),
                   row(solver="dlaco", distance=12.0)])
    assert out[("dlaco", "h1", "grid")] == (9.0, "bound", pytest.approx(100 * 3 / 9))


def test_gap_bound_pct_states_the_gap_at_most():
    rows = add_reference_columns([row(solver="exact", distance=10.5, ref=True, bound=9.0),  # time-limited B&C
                                  row(solver="ortools", distance=10.0, ref=True, bound=8.0),
                                  row(solver="dlaco", distance=12.0),
                                  row(solver="exact", instance_hash="h2", distance=5.0, ref=True, proven=True),
                                  row(solver="dlaco", instance_hash="h2", distance=6.0),
                                  row(solver="dlaco", instance_hash="h3", distance=6.0)])
    at_most = {(r["solver"], r["instance_hash"]): (r["optimum_kind"], r["gap_pct"], r["gap_bound_pct"]) for r in rows}
    # no proof: the gap is against the best known value, and at most the gap to the best bound
    assert at_most[("dlaco", "h1")] == ("best-known", pytest.approx(20.0), pytest.approx(100 * 3 / 9))
    assert at_most[("exact", "h1")][2] == pytest.approx(100 * 1.5 / 9)
    assert at_most[("dlaco", "h2")] == ("proven", pytest.approx(20.0), pytest.approx(20.0))  # proven: the gap
    assert at_most[("dlaco", "h3")] == (None, None, None)


def test_no_reference_no_optimum_and_failed_rows_get_no_gap():
    out = derived([row(solver="dlaco", distance=12.0),
                   row(solver="exact", instance_hash="h2", distance=5.0, ref=True, proven=True),
                   row(solver="dqn", instance_hash="h2", status="invalid", distance=None)])
    assert out[("dlaco", "h1", "grid")] == (None, None, None)
    assert out[("dqn", "h2", "grid")] == (5.0, "proven", None)


def test_continuous_distances_are_kept_apart_from_grid():
    out = derived([row(solver="exact", distance=10.0, ref=True, proven=True),
                   row(solver="visibility", distance=9.0, ref=True, proven=True, kind="continuous"),
                   row(solver="ompl", distance=9.9, kind="continuous"),
                   row(solver="dlaco", distance=11.0)])
    assert out[("ompl", "h1", "continuous")] == (9.0, "proven", pytest.approx(10.0))
    assert out[("dlaco", "h1", "grid")] == (10.0, "proven", pytest.approx(10.0))


def test_reference_added_later_fills_earlier_rows(tmp_path):
    with ResultStore(tmp_path / "late.db") as s:
        s.add_run(row(solver="dlaco", distance=12.0))
        assert s.rows()[0]["optimum"] is None
        s.add_run(row(solver="exact", distance=10.0, ref=True, proven=True))
        r = s.rows()[0]
        assert (r["optimum"], r["optimum_kind"], r["gap_pct"]) == (10.0, "proven", pytest.approx(20.0))


def test_gap_pct():
    assert gap_pct(12.0, 10.0) == pytest.approx(20.0)
    assert gap_pct(10.0, 10.0) == 0.0
    assert gap_pct(None, 10.0) is None and gap_pct(1.0, None) is None
    assert gap_pct(0.0, 0.0) == 0.0 and gap_pct(1.0, 0.0) is None  # N=0 with IS == CP


# ------------------------------------------------------------------------------- refusals


def test_db_path_under_a_regular_file(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(StoreError) as e:
        ResultStore(tmp_path / "file" / "runs.db")
    assert str(tmp_path / "file" / "runs.db") in str(e.value)
    with pytest.raises(StoreError):
        ResultStore(tmp_path / "file" / "deeper" / "runs.db")


def test_db_path_that_is_a_folder(tmp_path):
    with pytest.raises(StoreError, match="cannot open results database"):
        ResultStore(tmp_path)


def test_missing_db_without_create(tmp_path):
    with pytest.raises(StoreError, match="no such results database"):
        ResultStore(tmp_path / "none.db", create=False)
    assert not (tmp_path / "none.db").exists()


def snapshot(path):
    return path.read_bytes(), sorted(p.name for p in path.parent.iterdir())


def test_foreign_sqlite_db_is_refused_and_not_modified(tmp_path):
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE customers (id INTEGER, name TEXT)")
    con.execute("INSERT INTO customers VALUES (1, 'ada')")
    con.commit()
    con.close()
    before = snapshot(path)
    with pytest.raises(StoreError, match="not a lavp-bench results database") as e:
        ResultStore(path)
    assert "customers" in str(e.value)
    assert snapshot(path) == before and tables(path) == {"customers"}


def test_sqlite_db_with_a_foreign_meta_table_is_refused(tmp_path):
    path = tmp_path / "meta.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    con.execute("INSERT INTO meta VALUES ('app', 'something-else')")
    con.commit()
    con.close()
    before = snapshot(path)
    with pytest.raises(StoreError, match="app='something-else'"):
        ResultStore(path)
    assert snapshot(path) == before


def set_schema_version(path, value: str):
    con = sqlite3.connect(path)
    con.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (value,))
    con.commit()
    con.close()


def test_newer_and_older_schema_versions_are_refused(tmp_path):
    path = tmp_path / "v.db"
    ResultStore(path).close()
    set_schema_version(path, str(SCHEMA_VERSION + 1))
    with pytest.raises(StoreError, match="newer lavp-bench"):
        ResultStore(path)
    set_schema_version(path, str(SCHEMA_VERSION - 1))
    with pytest.raises(StoreError, match="old schema"):
        ResultStore(path)


def test_corrupt_schema_version_is_a_store_error(tmp_path):
    path = tmp_path / "bad.db"
    ResultStore(path).close()
    set_schema_version(path, "one")
    with pytest.raises(StoreError):
        ResultStore(path)


@pytest.mark.parametrize("content", [b"this is not a database, just text\n" * 40, bytes(range(256)) * 8],
                         ids=["text", "binary"])
def test_non_sqlite_file_is_refused_and_not_modified(tmp_path, content):
    path = tmp_path / "junk.db"
    path.write_bytes(content)
    with pytest.raises(StoreError, match="not a usable results database"):
        ResultStore(path)
    assert path.read_bytes() == content and sorted(p.name for p in tmp_path.iterdir()) == ["junk.db"]
