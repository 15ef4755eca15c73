"""The results store: one SQLite database per sweep, one row per run, committed as each run ends.

Rows are written once and never updated (``run --retry-failed`` deletes a failed row before running it again). The reference columns (``optimum``, ``optimum_kind``,
``gap_pct``, ``gap_bound_pct``) are derived when rows are read, from every reference run of the same instance in the
db, so a reference run added later (another sweep into the same db) fills in earlier rows' gaps; ``bks`` and
``bks_gap_pct`` come from the stored instances' published best-known solutions (``best_known``).

Concurrency: WAL journal plus a busy timeout, and a unique ``run_key``, so two sweeps on one db
never corrupt it or duplicate a run.

Faults: every sqlite error (damaged file, read-only file or folder, full disk, dropped tables, rows
of the wrong type) becomes one :class:`StoreError` sentence naming the db; a failed write rolls back
only itself, so committed rows are never lost. Committed rows are checkpointed from the ``-wal``
file into the db file itself at most :data:`CHECKPOINT_EVERY_S` after they were written and when a
store closes, so a copy of the db file alone (after a ``kill -9``, say) holds them;
:meth:`ResultStore.export` writes a self-contained copy while the db is in use.
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
import time
import typing
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from urllib.parse import quote

from lavp_bench.harness.record import (
    DERIVED_COLUMNS,  # noqa: F401 (re-exported: the store's columns)
    JSON_COLUMNS,
    REPORT_COLUMNS,  # noqa: F401
    RUN_COLUMNS,
    SQL_TYPES,
    RunRecord,
    decode_column,
    encode_column,
    user_columns,
)
from lavp_bench.model.errors import StoreError
from lavp_bench.model.instance import Instance, parse_instance
from lavp_bench.model.outputs import atomic_output, printable
from lavp_bench.model.walks import walk_cells

SCHEMA_VERSION = 1
APP_ID = "lavp-bench"

# The columns (RUN_COLUMNS, DERIVED_COLUMNS, REPORT_COLUMNS) are declared once, in harness/record.py.
_SQL_NAME = {"order": "event_order", "commit": "commit_id"}
_TYPES = SQL_TYPES
_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS instances (
    hash TEXT NOT NULL, name TEXT NOT NULL, n_users INTEGER, grid TEXT, source TEXT, doc TEXT NOT NULL,
    PRIMARY KEY (hash, name));
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    {", ".join(f"{_SQL_NAME.get(c, c)} {_TYPES.get(c, 'TEXT')}" for c in RUN_COLUMNS)},
    UNIQUE (run_key));
CREATE INDEX IF NOT EXISTS runs_by_instance ON runs (instance_hash, distance_kind);
"""
#: The tables (and of ``runs``, the columns) a db must have to be read.
_TABLES = ("meta", "instances", "runs")
#: Seconds committed rows may stay only in the ``-wal`` file before a checkpoint copies them over.
CHECKPOINT_EVERY_S = 2.0

# sqlite primary result codes (sqlite3.Error.sqlite_errorcode & 0xff) and what they mean to a user
_BUSY, _READONLY, _IOERR, _CORRUPT, _FULL, _CANTOPEN, _NOTADB = 5, 8, 10, 11, 13, 14, 26
_REASONS = {
    _CORRUPT: "is damaged ({}): restore it from a copy or rerun into a new db",
    _NOTADB: "not a usable results database ({})",
    _READONLY: "is read-only ({}): make it and its folder writable, or give another --db",
    _FULL: "disk full ({}); every run committed before is kept: free space and rerun to resume",
    _CANTOPEN: "cannot open results database ({})",
    _IOERR: "disk I/O error ({}; a full or failing disk?); every run committed before is kept: rerun to resume",
    _BUSY: "locked by another process for too long ({})",
}


def store_error(path: Path, e: sqlite3.Error, doing: str) -> StoreError:
    """One sentence for a sqlite error while ``doing`` something with the db at ``path``."""
    code = getattr(e, "sqlite_errorcode", None)
    text = str(e)
    if code is not None and code & 0xFF in _REASONS:
        return StoreError(f"{path}: {_REASONS[code & 0xFF].format(text)}")
    if text.startswith(("no such table", "no such column")):
        return StoreError(f"{path}: schema damaged ({text}): not a complete lavp-bench results database")
    if text.startswith("Could not decode"):  # a TEXT cell holding bytes that are not UTF-8
        return StoreError(f"{path}: is damaged ({text}): restore it from a copy or rerun into a new db")
    return StoreError(f"{path}: {'not a usable results database' if doing == 'opening' else doing + ' failed'} ({text})")


class ResultStore:
    """A lavp-bench results database. Use as a context manager or call :meth:`close`.

    ``create=True`` (sweeps) opens it for writing, creating it if missing (never adopting an
    existing file that is not a lavp-bench db, empty ones included); ``create=False``
    (reports, ``check``) opens an existing db for reading only, so a read-only db file, or one in
    a read-only folder, still reads.
    """

    def __init__(self, path: str | Path, *, create: bool = True):
        self.path = Path(path)
        self.writable = create
        if self.path.is_symlink() and not self.path.exists():
            # sqlite would create an empty file at the link's target, refused on every later run
            raise StoreError(f"{printable(self.path)}: a symlink to a missing file: give the db's real path")
        if not create and not self.path.exists():
            raise StoreError(f"{self.path}: no such results database")
        if create and not self.path.exists():
            self._create()
        if self.path.is_file() and self.path.stat().st_size == 0:
            # new dbs appear complete (see _create), so this is no db of ours: perhaps a lost one
            raise StoreError(f"{self.path}: an empty file, not a results database (delete it to start a new one)")
        self._last_checkpoint = time.monotonic()
        try:
            self.conn = self._connect()
        except sqlite3.Error as e:
            raise self._open_error(e) from None
        try:
            self.conn.execute("PRAGMA busy_timeout = 30000")
            self._check()
        except (sqlite3.Error, StoreError) as e:
            self.conn.close()
            raise (self._open_error(e) if isinstance(e, sqlite3.Error) else e) from None

    def _connect(self) -> sqlite3.Connection:
        conn = sqlite3.connect(self.path, timeout=30.0)
        if self.writable:
            return conn
        conn.execute("PRAGMA query_only = ON")  # a reader never writes, whatever its caller does
        try:
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
        except sqlite3.Error as e:
            # a WAL db in a read-only folder cannot get its -shm file; when no -wal file holds
            # rows, reading the db file as immutable reads exactly what it holds
            wal = self.path.with_name(self.path.name + "-wal")
            conn.close()
            if getattr(e, "sqlite_errorcode", 0) & 0xFF not in (_CANTOPEN, _READONLY):
                raise
            if wal.exists() and wal.stat().st_size:
                raise StoreError(f"{self.path}: in a read-only folder, with rows still in {wal.name} ({e}): "
                                 "copy both files to a writable folder to read them") from None
            conn = sqlite3.connect(f"file:{quote(str(self.path.resolve()))}?mode=ro&immutable=1", uri=True)
        return conn

    def _open_error(self, e: sqlite3.Error) -> StoreError:
        # sqlite says "unable to open database file" when it cannot make the -wal/-shm files of a
        # writer in a read-only folder or file system: name the real cause
        if self.writable and (not os.access(self.path.parent, os.W_OK)
                              or (self.path.exists() and not os.access(self.path, os.W_OK))):
            return StoreError(f"{self.path}: {_REASONS[_READONLY].format(e)}")
        return store_error(self.path, e, "opening")

    @contextmanager
    def _guard(self, doing: str) -> Iterator[None]:
        """Turn any sqlite error inside the block into one :class:`StoreError` (see :func:`store_error`)."""
        try:
            yield
        except sqlite3.Error as e:
            raise store_error(self.path, e, doing) from None

    def _create(self) -> None:
        """Create a new db atomically: schema in a private file, hard-linked into place, so no other
        process ever sees a half-made db (several sweeps may create one db at once: one wins)."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise StoreError(f"{self.path}: cannot create its folder: {e.strerror or e}") from None
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.new")
        try:
            conn = sqlite3.connect(tmp)
            try:
                conn.execute("PRAGMA journal_mode = WAL")
                conn.executescript(_SCHEMA)
                with conn:
                    conn.executemany("INSERT INTO meta VALUES (?, ?)",
                                     [("app", APP_ID), ("schema_version", str(SCHEMA_VERSION))])
            finally:
                conn.close()
            try:
                os.link(tmp, self.path)
            except FileExistsError:
                pass  # another process created it first: use theirs
            except OSError:  # a file system without hard links: a rename, unless someone came first
                if not self.path.exists():
                    os.rename(tmp, self.path)
        except sqlite3.Error as e:
            raise self._open_error(e) from None
        except OSError as e:
            raise StoreError(f"{self.path}: cannot create results database: {e.strerror or e}") from None
        finally:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:  # a read-only file system refuses even that; the error above says why
                pass

    def _tables(self) -> set[str]:
        return {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}

    def _check(self) -> None:
        tables = self._tables()
        if "meta" not in tables:
            raise StoreError(f"{self.path}: not a lavp-bench results database (tables: {', '.join(sorted(tables)) or 'none'})")
        meta = dict(self.conn.execute("SELECT key, value FROM meta"))
        if meta.get("app") != APP_ID:
            raise StoreError(f"{self.path}: not a lavp-bench results database (app={meta.get('app')!r})")
        try:
            version = int(meta.get("schema_version", "0"))
        except (TypeError, ValueError):
            raise StoreError(f"{self.path}: corrupt schema_version {meta.get('schema_version')!r}") from None
        if version > SCHEMA_VERSION:
            raise StoreError(f"{self.path}: written by a newer lavp-bench (schema {version} > {SCHEMA_VERSION}); "
                             "upgrade lavp-bench to read it")
        if version < SCHEMA_VERSION:
            raise StoreError(f"{self.path}: old schema {version}; re-run the sweep into a new db")
        missing = [t for t in _TABLES if t not in tables]
        if missing:
            raise StoreError(f"{self.path}: schema damaged (no table {', '.join(missing)}): "
                             "not a complete lavp-bench results database")
        have = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
        lost = [c for c in RUN_COLUMNS if _SQL_NAME.get(c, c) not in have]
        if lost:
            raise StoreError(f"{self.path}: schema damaged (table runs lacks {', '.join(lost)})")
        check_own_objects(self.conn, self.path)
        if self.writable:
            # WAL keeps a committed row safe when a process crashes; NORMAL skips an fsync per commit
            self.conn.execute("PRAGMA synchronous = NORMAL")
            # fail now, not after the first run, on a db that cannot be written (read-only file, disk)
            self.conn.execute("BEGIN IMMEDIATE")
            self.conn.execute("ROLLBACK")

    def close(self) -> None:
        """Checkpoint (see :meth:`checkpoint`) and close."""
        self.checkpoint()
        self.conn.close()

    def checkpoint(self, mode: str = "TRUNCATE") -> bool:
        """Copy committed rows from the ``-wal`` file into the db file, so the db file alone holds
        them (``PRAGMA wal_checkpoint(MODE)``; ``PASSIVE`` never waits for other connections).
        Returns False if it could not (another sweep busy, a full disk): the rows are then still
        safe in the ``-wal`` file, and sqlite checkpoints when the last connection closes."""
        if not self.writable:
            return False
        self._last_checkpoint = time.monotonic()
        try:
            busy = self.conn.execute(f"PRAGMA wal_checkpoint({mode})").fetchone()[0]
        except sqlite3.Error:
            return False
        return not busy

    def export(self, dest: str | Path) -> Path:
        """Write a self-contained copy of the db (one file, no ``-wal``) to ``dest``, which must not
        exist; safe while sweeps write to the db (sqlite's online backup)."""
        dest = Path(dest)
        if dest.exists() or dest.is_symlink():
            raise StoreError(f"{dest}: already exists (export writes a new file)")
        with atomic_output(dest, what="db export", exclusive=True) as tmp:
            tmp.unlink()  # sqlite makes its own file (no -wal beside the copy)
            out = sqlite3.connect(tmp)
            try:
                with self._guard("reading for the export"):
                    self.conn.backup(out)
                try:
                    out.execute("PRAGMA journal_mode = DELETE")
                except sqlite3.Error as e:
                    raise store_error(dest, e, "writing the export") from None
            finally:
                out.close()
        return dest

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -------------------------------------------------------------------------------- writing
    def add_instance(self, instance: Instance) -> None:
        """Keep the instance (as a self-contained document) so reports and plots can redraw it."""
        with self._guard("storing an instance"), self.conn:
            self.conn.execute(
                "INSERT OR IGNORE INTO instances VALUES (?, ?, ?, ?, ?, ?)",
                (instance.content_hash, instance.name, instance.n_users, instance.grid_label, instance.source,
                 json.dumps(instance.to_dict(), separators=(",", ":"))))

    def add_run(self, row: RunRecord) -> bool:
        """Insert one run row and commit. Returns False if a row with its ``run_key`` already exists."""
        values = [_to_sql(c, row.get(c)) for c in RUN_COLUMNS]
        cols = ", ".join(_SQL_NAME.get(c, c) for c in RUN_COLUMNS)
        with self._guard("storing a run"), self.conn:
            cur = self.conn.execute(f"INSERT OR IGNORE INTO runs ({cols}) VALUES ({', '.join('?' * len(values))})", values)
        if time.monotonic() - self._last_checkpoint > CHECKPOINT_EVERY_S:
            self.checkpoint("PASSIVE")
        return cur.rowcount == 1

    def delete_runs(self, run_keys: Iterable[str]) -> None:
        """Drop rows (used to re-run failed runs on request)."""
        with self._guard("deleting runs"), self.conn:
            self.conn.executemany("DELETE FROM runs WHERE run_key = ?", [(k,) for k in run_keys])

    # -------------------------------------------------------------------------------- reading
    def run_statuses(self) -> dict[str, str]:
        """``run_key -> status`` of every stored run (what a resumed sweep skips)."""
        with self._guard("reading runs"):
            return dict(self.conn.execute("SELECT run_key, status FROM runs"))

    def instance(self, content_hash: str, name: str | None = None) -> Instance:
        """Rebuild a stored instance (by hash, and name when several share it)."""
        q, args = "SELECT doc FROM instances WHERE hash = ?", [content_hash]
        if name is not None:
            q, args = q + " AND name = ?", args + [name]
        with self._guard("reading an instance"):
            row = self.conn.execute(q, args).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no instance with hash {content_hash[:12]}")
        try:
            doc = json.loads(row[0])
        except (TypeError, ValueError):
            raise StoreError(f"{self.path}: instance {content_hash[:12]} is damaged (not a JSON document)") from None
        return parse_instance(doc, source=None)

    def instances(self) -> list[tuple[str, str]]:
        """``(hash, name)`` of every stored instance."""
        with self._guard("reading instances"):
            return list(self.conn.execute("SELECT hash, name FROM instances ORDER BY name"))

    def rows(self, *, with_walk: bool = False) -> list[RunRecord]:
        """All runs, oldest first, as :class:`RunRecord` dicts with the derived reference columns filled
        in and the JSON columns (``stats``, ``walk``, ``versions``) decoded.

        A cell of the wrong type (a db edited by hand or damaged) is a :class:`StoreError`, not a
        ``TypeError`` in some report later.
        """
        cols = [c for c in RUN_COLUMNS if with_walk or c != "walk"]
        sql_cols = ", ".join(_SQL_NAME.get(c, c) for c in cols)
        with self._guard("reading runs"):
            raw = self.conn.execute(f"SELECT id, {sql_cols} FROM runs ORDER BY id").fetchall()
        rows: list[RunRecord] = []
        for r in raw:
            row: dict[str, Any] = dict(zip(cols, r[1:]))
            for c, v in row.items():
                if not _type_ok(c, v):
                    raise StoreError(f"{self.path}: run {r[0]} column {c} holds {repr(v)[:40]}, not "
                                     f"{_EXPECTED.get(_TYPES.get(c, 'TEXT'))}: the db was edited or damaged")
            for c in JSON_COLUMNS:
                if c in row:
                    try:
                        row[c] = decode_column(c, row[c])
                    except RecursionError:  # JSON nested past Python's recursion limit: kept as text
                        pass
                    except ValueError:
                        raise StoreError(f"{self.path}: run {r[0]} column {c} holds {printable(row[c][:40])!r}, "
                                         f"not JSON (the {c} of run {r[0]} is damaged): the db was edited or "
                                         "damaged") from None
            rows.append(typing.cast(RunRecord, row))
        return add_reference_columns(rows, best_known=self.best_known_costs())

    def walk(self, run_key: str, *, max_cells: int | None = None, reader: str = "cells this reads") -> Any:
        """The decoded walk of one run (None if it has none), reading only that run's cell; with
        ``max_cells``, a walk longer than that is a :class:`StoreError` saying how long it is, found
        from its stored header (a compact walk) or its text's length (an old JSON walk), never by
        expanding it (``reader`` ends that sentence: who refuses it)."""
        with self._guard("reading a walk"):
            found = self.conn.execute("SELECT id, substr(walk, 1, 128), length(walk) FROM runs WHERE run_key = ?",
                                      (run_key,)).fetchone()
        if found is None:
            raise StoreError(f"{self.path}: no run {printable(run_key, limit=80)}")
        rid, head, size = found
        if head is None:
            return None
        if max_cells is not None:
            try:
                n = walk_cells(head)
            except ValueError:
                n = None
            # an old JSON walk: a cell takes at least 6 characters ("[0,0],")
            too_long = n > max_cells if n is not None else size > 24 * max_cells
            if too_long:
                raise StoreError(f"{self.path}: the walk of run {printable(run_key, limit=80)} has "
                                 f"{f'{n:,} cells' if n is not None else f'{size:,} characters'}, more than the "
                                 f"{max_cells:,} {reader}")
        with self._guard("reading a walk"):
            (text,) = self.conn.execute("SELECT walk FROM runs WHERE id = ?", (rid,)).fetchone()
        try:
            return decode_column("walk", text) if isinstance(text, str) else text
        except RecursionError:
            return text
        except ValueError:
            raise StoreError(f"{self.path}: the walk of run {printable(run_key, limit=80)} is damaged (neither a "
                             "compact walk nor JSON): the db was edited or damaged") from None

    def best_known_costs(self) -> dict[str, float]:
        """``content hash -> cost`` of the stored instances' best-known solutions (the lowest where
        several stored documents of one problem carry one)."""
        with self._guard("reading instances"):
            found = self.conn.execute("SELECT hash, json_extract(doc, '$.best_known.cost') FROM instances "
                                      "WHERE json_extract(doc, '$.best_known.cost') IS NOT NULL").fetchall()
        out: dict[str, float] = {}
        for h, cost in found:
            if isinstance(cost, (int, float)) and math.isfinite(cost):
                out[h] = min(out.get(h, math.inf), float(cost))
        return out


#: The schema objects this suite creates (sqlite's own ``sqlite_*`` objects aside).
_OWN_OBJECTS = {("table", "meta"), ("table", "instances"), ("table", "runs"), ("index", "runs_by_instance")}


def check_own_objects(conn: sqlite3.Connection, path: Path) -> None:
    """Refuse a db holding schema objects this suite did not create (a trigger that deletes rows on
    every insert, a view, a foreign table), a ``runs`` table without its unique ``run_key``, or
    runs without a key (a rerun would duplicate them)."""
    foreign = sorted(f"{t} {printable(n, limit=60)}" for t, n in conn.execute(
        "SELECT type, name FROM sqlite_master WHERE name NOT LIKE 'sqlite_%'") if (t, n) not in _OWN_OBJECTS)
    if foreign:
        raise StoreError(f"{path}: holds schema objects lavp-bench did not create ({', '.join(foreign[:5])}"
                         f"{', ...' if len(foreign) > 5 else ''}): not opened, so nothing in it runs")
    unique = any(idx[2] and [c[2] for c in conn.execute(f"PRAGMA index_info({_quote(idx[1])})")] == ["run_key"]
                 for idx in conn.execute("PRAGMA index_list(runs)"))
    if not unique:
        raise StoreError(f"{path}: schema damaged (runs.run_key is not unique): not a lavp-bench results database")
    n = conn.execute("SELECT count(*) FROM runs WHERE run_key IS NULL OR typeof(run_key) != 'text'").fetchone()[0]
    if n:
        raise StoreError(f"{path}: {n} runs have no valid run_key: the db was edited or damaged "
                         "(a rerun would duplicate them)")


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


#: Columns every row must have (what reports group and match runs by).
_REQUIRED = frozenset({"instance", "instance_hash", "solver", "status", "run_key"})
_EXPECTED = {"INTEGER": "an integer", "REAL": "a number", "TEXT": "text"}


def _type_ok(column: str, value: Any) -> bool:
    if value is None:
        return column not in _REQUIRED
    kind = _TYPES.get(column, "TEXT")
    if kind == "INTEGER":
        return isinstance(value, int)
    if kind == "REAL":
        return isinstance(value, (int, float)) and math.isfinite(value)
    return isinstance(value, str)


def add_reference_columns(rows: list[RunRecord], *, best_known: Mapping[str, float] | None = None) -> list[RunRecord]:
    """Fill ``optimum``, ``optimum_kind``, ``gap_pct`` and ``gap_bound_pct`` per (instance hash, distance kind),
    and ``bks`` / ``bks_gap_pct`` from ``best_known`` (content hash -> published best-known cost).

    - ``proven``: a reference run proved its distance optimal (the exact DP, CP-SAT OPTIMAL, ...).
    - ``best-known``: no proof; the best distance any reference solver (exact, ortools, ...) found.
      A heuristic may beat it: its gap is then negative, which is news, not an error.
    - ``bound``: no reference solution at all, only a proven lower bound; the gap is then an upper
      bound on the true gap.

    ``gap_bound_pct`` is what reports can state as "gap at most x %": the gap itself against a
    ``proven`` optimum, else the gap against the best certified lower bound of any reference run
    (exact branch-and-cut or CP-SAT stopped by a time limit, a float32 DP), which the true gap
    never exceeds; None where there is neither a proof nor a bound.

    A negative gap against a ``proven`` optimum means a model or check bug: reports flag it.
    ``bks_gap_pct`` is the gap to a published best-known solution (the literature's sets, kept in
    the instance, :class:`lavp_bench.model.instance.BestKnown`); negative means a new best-known
    solution (the row's walk holds it). It applies to the instance's own distances (not
    ``continuous`` rows).
    """
    best_known = best_known or {}
    refs: dict[tuple[str, str], dict[str, float]] = {}
    for r in rows:
        if not r.get("is_reference"):
            continue
        ref = refs.setdefault((r["instance_hash"], r.get("distance_kind") or "grid"), {})
        if r["status"] == "ok" and r["distance"] is not None:
            key = "proven" if r.get("proven_optimal") else "best-known"
            ref[key] = min(ref.get(key, math.inf), r["distance"])
        bound = r.get("bound")
        if bound is not None:
            ref["bound"] = max(ref.get("bound", -math.inf), bound)
    for r in rows:
        ref = refs.get((r["instance_hash"], r.get("distance_kind") or "grid"), {})
        kind = next((k for k in ("proven", "best-known", "bound") if k in ref), None)
        r["optimum"] = ref[kind] if kind else None
        r["optimum_kind"] = kind
        r["gap_pct"] = gap_pct(r["distance"], r["optimum"]) if r["status"] == "ok" else None
        at_most = ref.get("proven", ref.get("bound"))
        r["gap_bound_pct"] = gap_pct(r["distance"], at_most) if r["status"] == "ok" else None
        bks = best_known.get(r["instance_hash"]) if r.get("distance_kind") != "continuous" else None
        r["bks"] = bks
        r["bks_gap_pct"] = gap_pct(r["distance"], bks) if r["status"] == "ok" else None
        r.update(user_columns(r))  # type: ignore[typeddict-item]
    return rows


def gap_pct(distance: float | None, optimum: float | None) -> float | None:
    """``100 * (d - d*) / d*``; 0 when both are 0; None when either is missing."""
    if distance is None or optimum is None:
        return None
    if optimum == 0:
        return 0.0 if abs(distance) < 1e-12 else None
    return 100.0 * (distance - optimum) / optimum


def _to_sql(column: str, v: Any) -> Any:
    if isinstance(v, (dict, list, tuple)):  # the walk compact, the others JSON; text (a worker's walk) as it is
        return encode_column(column, v)
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
