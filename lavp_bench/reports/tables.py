"""Reports from run rows: the per-run CSV and markdown summaries (paper Table II / Fig. 7 shapes); plots
are in :mod:`lavp_bench.reports.plots`.

Everything here is computed from stored rows (never the other way round), so a report can be
rebuilt from any db at any time.
"""

from __future__ import annotations

import csv
import html
import io
import math
import typing
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from lavp_bench.harness.record import (
    FLOAT_COLUMNS,
    INT_COLUMNS,
    JSON_COLUMNS,
    REPORT_COLUMNS,
    RunRecord,
    decode_json,
    encode_json,
)
from lavp_bench.model.outputs import MAX_MESSAGE_CHARS, atomic_output, printable
from lavp_bench.model.reading import read_text
from lavp_bench.model.solver import get_solver_class

DISTANCE_KIND_NOTE = {
    "grid": "8-connected grid distance",
    "continuous": "continuous (any-angle) length: not comparable with grid distances",
    "matrix": "cost-matrix (TSPPD) cost",
}


def solver_label(row: Mapping[str, Any]) -> str:
    """``solver`` or ``solver:params`` (how a run's configuration is shown in tables and legends); an
    absolute path among the params shows as its file name and a short content hash."""
    params = row.get("params")
    if params and "=/" in params:
        params = ",".join(_short_path(p) for p in params.split(","))
    return f"{row['solver']}:{params}" if params else row["solver"]


_LABEL_CACHE: dict[tuple[str, str], str] = {}


def setting_label(solver: str, params: str | None) -> str:
    """A readable name for a solver configuration, as its class says (``Solver.label``), for the
    experiments' tables; by default ``solver[:params]`` (an absolute path among the params shortened
    as in :func:`solver_label`)."""
    key = (solver, params or "")
    if key not in _LABEL_CACHE:
        shown = solver_label({"solver": solver, "params": params}).partition(":")[2]
        _LABEL_CACHE[key] = get_solver_class(solver).label(shown)
    return _LABEL_CACHE[key]


def row_label(row: Mapping[str, Any]) -> str:
    """:func:`setting_label` of a run."""
    return setting_label(row["solver"], row.get("params"))


def _short_path(item: str) -> str:
    import hashlib
    import os

    key, eq, value = item.partition("=")
    if not (eq and os.path.isabs(value)):
        return item
    try:
        digest = hashlib.sha256(Path(value).read_bytes()).hexdigest()[:8]
    except OSError:
        digest = hashlib.sha256(value.encode()).hexdigest()[:8]
    return f"{key}={Path(value).name}#{digest}"


def write_csv(rows: Iterable[Mapping[str, Any]], path: str | Path, columns: Sequence[str] = REPORT_COLUMNS) -> Path:
    """The per-run CSV (one row per run, ``REPORT_COLUMNS``); floats in full precision, JSON columns
    (``stats``, ``versions``) as the compact JSON text the db holds."""
    return write_table_csv(path, columns, ([_csv_cell(k, r.get(k)) for k in columns] for r in rows))


def _csv_cell(column: str, value: Any) -> Any:
    if value is None:
        return ""
    if column in JSON_COLUMNS and not isinstance(value, str):  # text: JSON the store could not decode
        return encode_json(value)
    return value


def write_table_csv(path: str | Path, header: Sequence[str], table: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV table (the one CSV writer: per-run CSVs, summaries, the experiments' tables)."""
    path = Path(path)
    with atomic_output(path, what="CSV") as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(table)
    return path


def read_csv(path: str | Path) -> list[RunRecord]:
    """Read a per-run CSV back, with numbers as numbers, JSON columns decoded and empty cells as None.

    Raises :class:`~lavp_bench.model.errors.LavpError` on an unreadable file and ``ValueError``
    naming the row and column of a cell that is not a finite number where one belongs.
    """
    ints, floats = set(INT_COLUMNS), set(FLOAT_COLUMNS)
    out: list[RunRecord] = []
    reader = csv.DictReader(io.StringIO(read_text(path, what="CSV file"), newline=""))
    for line, r in enumerate(reader, start=2):
        row: dict[str, Any] = {}
        for k, v in r.items():
            if v is None or k is None:  # csv's markers of a row with fewer or more cells than the header
                raise ValueError(f"line {line}: not as many cells as the header has columns")
            try:
                row[k] = None if v == "" else int(v) if k in ints else float(v) if k in floats else v
            except ValueError:
                raise ValueError(f"line {line} column {k}: {v[:40]!r} is not a number") from None
            if isinstance(row[k], float) and not math.isfinite(row[k]):
                raise ValueError(f"line {line} column {k}: {v[:40]!r} is not a finite number")
            if k in JSON_COLUMNS:
                try:
                    row[k] = decode_json(v)
                except RecursionError:  # nested past Python's recursion limit: kept as text (as the store does)
                    pass
                except ValueError:
                    raise ValueError(f"line {line} column {k}: {v[:40]!r} is not JSON") from None
        out.append(typing.cast(RunRecord, row))
    return out


def escape_cell(value: Any) -> str:
    """A value as one markdown table cell: line breaks turned into spaces, control characters
    (ANSI escapes) written as ``\\xNN``, HTML markup (``<script>``) escaped as the HTML report
    does, ``|`` escaped; at most 1,000 characters."""
    text = printable(" ".join(str(value).splitlines()), limit=2 * MAX_MESSAGE_CHARS)
    return html.escape(text, quote=False).replace("|", "\\|")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub markdown table; numbers right-aligned; every cell escaped (:func:`escape_cell`)."""
    rows = [list(map(escape_cell, r)) for r in rows]
    align = ["---:" if rows and all(_is_num(r[i]) for r in rows if r[i]) else ":---" for i in range(len(header))]
    lines = ["| " + " | ".join(map(escape_cell, header)) + " |", "| " + " | ".join(align) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _is_num(s: str) -> bool:
    try:
        float(s.rstrip("%"))
        return True
    except ValueError:
        return False
