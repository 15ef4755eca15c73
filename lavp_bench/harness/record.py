"""The run record: one run as :func:`lavp_bench.harness.rows.make_row` builds it, the store keeps it
and :meth:`lavp_bench.harness.store.ResultStore.rows` gives it back, typed (:class:`RunRecord`).

Every column is declared once, here, in report order, with its type and where it lives:

- ``STORED``: a column of the db's ``runs`` table (:data:`RUN_COLUMNS`);
- ``DERIVED``: computed when rows are read (:data:`DERIVED_COLUMNS`; the reference columns);
- ``REPORT``: in the per-run CSV and ``check`` baselines (:data:`REPORT_COLUMNS`);
- ``JSON``: a dict or list, kept as JSON text in the db and the CSV and decoded once, on reading
  (:func:`decode_column`), so no caller ever sees its text; the ``walk`` is kept compact
  (:mod:`lavp_bench.model.walks`; old dbs' JSON walks read the same).

A new column is one line in :class:`RunRecord` (and the code that fills it: ``make_row`` for a stored
one, :func:`lavp_bench.harness.store.add_reference_columns` for a derived one). Existing dbs lack a
new stored column: add it as derived, or bump the store's ``SCHEMA_VERSION``.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, TypedDict

from lavp_bench.model.walks import decode_walk, encode_walk

STORED, DERIVED, REPORT, JSON = "stored", "derived", "report", "json"

Json = dict[str, Any]


class RunRecord(TypedDict, total=False):
    """One run (a row of the ``runs`` table plus the derived reference columns)."""

    instance: Annotated[str, STORED, REPORT]
    instance_hash: Annotated[str, STORED, REPORT]
    n_users: Annotated[int, STORED, REPORT]
    grid: Annotated[str, STORED, REPORT]  # "10x10", "matrix 8"
    solver: Annotated[str, STORED, REPORT]
    params: Annotated[str, STORED, REPORT]  # canonical key=value,... ("" = defaults)
    seed: Annotated[int, STORED, REPORT]
    status: Annotated[str, STORED, REPORT]  # ok, invalid, incomplete, skipped, error, timeout, memout
    distance: Annotated[float | None, STORED, REPORT]  # the route check's, never the solver's claim
    distance_kind: Annotated[str, STORED, REPORT]  # grid, matrix, continuous
    claimed_distance: Annotated[float | None, STORED]
    optimum: Annotated[float | None, DERIVED, REPORT]
    optimum_kind: Annotated[str | None, DERIVED, REPORT]  # proven, best-known, bound
    gap_pct: Annotated[float | None, DERIVED, REPORT]
    gap_bound_pct: Annotated[float | None, DERIVED, REPORT]
    bound: Annotated[float | None, STORED, REPORT]
    proven_optimal: Annotated[int | None, STORED]  # a bool when made, 0/1 when read back
    is_reference: Annotated[int | None, STORED]  # the solver class's ``reference`` (as proven_optimal)
    prep_s: Annotated[float | None, STORED, REPORT]
    solve_s: Annotated[float | None, STORED, REPORT]
    wall_s: Annotated[float | None, STORED, REPORT]
    order: Annotated[str | None, STORED, REPORT]  # "P1 D1 P2 D2"
    wait_mean: Annotated[float | None, STORED, REPORT]
    wait_max: Annotated[float | None, STORED, REPORT]
    ride_mean: Annotated[float | None, STORED, REPORT]
    ride_max: Annotated[float | None, STORED, REPORT]
    # per-user detour (ride / own shortest path) and the most users on board: kept in stats["users"]
    # (so dbs written before these columns read as they are), lifted out when rows are read
    detour_mean: Annotated[float | None, DERIVED, REPORT]
    detour_max: Annotated[float | None, DERIVED, REPORT]
    load_max: Annotated[int | None, DERIVED, REPORT]
    message: Annotated[str | None, STORED, REPORT]
    stats: Annotated[Json | None, STORED, REPORT, JSON]  # the solver's JSON-able extras (trace, ...); the harness adds attempts, users (detour, load), stops
    walk: Annotated[list[Any] | str | None, STORED, JSON]  # read: a list; made by a worker: its stored text
    versions: Annotated[dict[str, str] | None, STORED, REPORT, JSON]
    commit: Annotated[str | None, STORED, REPORT]
    host: Annotated[str | None, STORED, REPORT]
    created_at: Annotated[str, STORED, REPORT]  # ISO 8601, UTC
    bks: Annotated[float | None, DERIVED, REPORT]  # the instance's published best-known cost (its ``best_known``)
    bks_gap_pct: Annotated[float | None, DERIVED, REPORT]  # gap to it; negative: a new best-known solution
    run_key: Annotated[str, STORED]  # unique per (instance, solver, params, seed): what a resumed sweep skips


#: What readers of runs accept: stored records, CSV rows, or plain dicts with the same keys.
Rows = Sequence[Mapping[str, Any]]

_HINTS = typing.get_type_hints(RunRecord, include_extras=True)


def _with(flag: str) -> tuple[str, ...]:
    return tuple(c for c, h in _HINTS.items() if flag in h.__metadata__)


#: Columns of the ``runs`` table, in report order.
RUN_COLUMNS = _with(STORED)
#: Columns computed when reading.
DERIVED_COLUMNS = _with(DERIVED)
#: The per-run CSV's columns (reports and ``check`` baselines), without the bulky walk.
REPORT_COLUMNS = _with(REPORT)
#: Columns that hold a dict or list (JSON text in the db and the CSV).
JSON_COLUMNS = _with(JSON)


def _sql_type(hint: Any) -> str:
    base = {a for a in typing.get_args(hint.__origin__) or (hint.__origin__,) if a is not type(None)}
    if base <= {int, bool}:
        return "INTEGER"
    if base == {float}:
        return "REAL"
    return "TEXT"


#: SQLite type of each stored column (JSON columns are TEXT).
SQL_TYPES = {c: _sql_type(_HINTS[c]) for c in RUN_COLUMNS}
#: The Python types of the numeric columns, for readers of text (the per-run CSV).
INT_COLUMNS = tuple(c for c in (*RUN_COLUMNS, *DERIVED_COLUMNS) if _sql_type(_HINTS[c]) == "INTEGER")
FLOAT_COLUMNS = tuple(c for c in (*RUN_COLUMNS, *DERIVED_COLUMNS) if _sql_type(_HINTS[c]) == "REAL")


#: The derived columns :func:`user_columns` lifts out of ``stats["users"]``.
USER_COLUMNS = ("detour_mean", "detour_max", "load_max")


def user_columns(row: Mapping[str, Any]) -> dict[str, Any]:
    """``detour_mean``, ``detour_max``, ``load_max`` of a run, from ``stats["users"]`` (None if absent)."""
    stats = row.get("stats")
    users = stats.get("users") if isinstance(stats, dict) else None
    users = users if isinstance(users, dict) else {}
    return {c: users.get(c) for c in USER_COLUMNS}


def encode_json(value: Any) -> str:
    """A JSON column's text (compact; what the db and the CSV hold)."""
    return json.dumps(value, separators=(",", ":"))


def decode_json(text: str | None) -> Any:
    """A JSON column's value from its text; ``ValueError`` if the text is not JSON."""
    return None if text is None or text == "" else json.loads(text)


def encode_column(column: str, value: Any) -> str:
    """A JSON column's stored text: the walk compact where it can be (:func:`lavp_bench.model.walks.encode_walk`;
    a walk already encoded, as workers send it, as it is), the others JSON."""
    if column == "walk":
        return value if isinstance(value, str) else encode_walk(value)
    return encode_json(value)


def decode_column(column: str, text: str | None) -> Any:
    """A JSON column's value from its stored text (a compact or JSON walk alike); ``ValueError`` if damaged."""
    return decode_walk(text) if column == "walk" else decode_json(text)
