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
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from lavp_bench.harness.store import REPORT_COLUMNS
from lavp_bench.model.outputs import MAX_MESSAGE_CHARS, atomic_output, printable
from lavp_bench.model.reading import read_text
from lavp_bench.reports.stats import fmt, fmt_time, mean

DISTANCE_KIND_NOTE = {
    "grid": "8-connected grid distance",
    "continuous": "continuous (any-angle) length: not comparable with grid distances",
    "matrix": "cost-matrix (TSPPD) cost",
}


def solver_label(row: dict[str, Any]) -> str:
    """``solver`` or ``solver:params`` (how a run's configuration is shown in tables and legends); an
    absolute path among the params shows as its file name and a short content hash."""
    params = row.get("params")
    if params and "=/" in params:
        params = ",".join(_short_path(p) for p in params.split(","))
    return f"{row['solver']}:{params}" if params else row["solver"]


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


def write_csv(rows: Iterable[dict[str, Any]], path: str | Path, columns: Sequence[str] = REPORT_COLUMNS) -> Path:
    """The per-run CSV (one row per run, ``REPORT_COLUMNS``); floats in full precision."""
    path = Path(path)
    with atomic_output(path, what="CSV") as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in columns})
    return path


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a per-run CSV back, with numbers as numbers and empty cells as None.

    Raises :class:`~lavp_bench.model.errors.LavpError` on an unreadable file and ``ValueError``
    naming the row and column of a cell that is not a finite number where one belongs.
    """
    ints = {"n_users", "seed"}
    floats = {"distance", "optimum", "gap_pct", "gap_bound_pct", "bound", "prep_s", "solve_s", "wall_s",
              "wait_mean", "wait_max", "ride_mean", "ride_max"}
    out = []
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
        out.append(row)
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


def summary_by_solver(rows: list[dict[str, Any]]) -> str:
    """Per solver and N: runs, valid, mean/max gap, mean distance and times (Fig. 7's numbers)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r.get("distance_kind") or "grid", solver_label(r), r["n_users"])].append(r)
    out = []
    for kind in sorted({k[0] for k in groups}):
        table = []
        for (_, label, n), rs in sorted((k, v) for k, v in groups.items() if k[0] == kind):
            ok = [r for r in rs if r["status"] == "ok"]
            gaps = [r["gap_pct"] for r in ok if r.get("gap_pct") is not None]
            kinds = {r["optimum_kind"] for r in ok if r.get("optimum_kind")}
            fails = defaultdict(int)
            for r in rs:
                if r["status"] != "ok":
                    fails[r["status"]] += 1
            table.append([label, n, len(rs), len(ok), ", ".join(f"{s} {c}" for s, c in sorted(fails.items())),
                          fmt(mean([r["distance"] for r in ok])), fmt(mean(gaps), 2), fmt(max(gaps), 2) if gaps else "",
                          "/".join(sorted(kinds)), fmt(mean([r["prep_s"] or 0.0 for r in ok])),
                          fmt(mean([r["solve_s"] or 0.0 for r in ok])), fmt(mean([r["wall_s"] or 0.0 for r in rs]))])
        out.append(f"### Per solver and number of users ({DISTANCE_KIND_NOTE.get(kind, kind)})\n\n" + markdown_table(
            ["solver", "N", "runs", "valid", "not ok", "mean distance", "mean gap %", "max gap %", "gap vs",
             "mean prep s", "mean solve s", "mean wall s"], table))
    return "\n\n".join(out)


def per_instance_table(rows: list[dict[str, Any]]) -> str:
    """Table II's shape: one line per instance, each solver's distance and time, plus the optimum;
    one table per distance kind, since each kind has its own optimum."""
    kinds = sorted({r.get("distance_kind") or "grid" for r in rows})
    return "\n\n".join(_per_instance_table([r for r in rows if (r.get("distance_kind") or "grid") == k], k)
                       for k in kinds)


def _per_instance_table(rows: list[dict[str, Any]], kind: str) -> str:
    labels = sorted({solver_label(r) for r in rows})
    by_inst: dict[tuple, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_inst[(r["instance"], r["instance_hash"])][solver_label(r)].append(r)
    table = []
    for (name, h), per in sorted(by_inst.items()):
        any_row = next(r for rs in per.values() for r in rs)
        line = [name, any_row["n_users"], fmt(any_row.get("optimum")), any_row.get("optimum_kind") or ""]
        for label in labels:
            ok = [r for r in per.get(label, []) if r["status"] == "ok"]
            if not per.get(label):
                line.append("")
            elif not ok:
                line.append(per[label][0]["status"])
            else:
                d = mean([r["distance"] for r in ok])
                t = mean([(r["prep_s"] or 0.0) + (r["solve_s"] or 0.0) for r in ok])
                line.append(f"{fmt(d)} ({fmt_time(t, 2)}{'' if fmt_time(t, 2).endswith('ms') else ' s'})")
        table.append(line)
    return f"### Per instance: mean checked distance (mean prep + solve time), {DISTANCE_KIND_NOTE.get(kind, kind)}\n\n" + markdown_table(
        ["instance", "N", "optimum", "kind", *labels], table)


def markdown_report(rows: list[dict[str, Any]], *, title: str = "lavp-bench report") -> str:
    """The whole markdown summary: per-solver table, per-instance table, notes on the figures."""
    n_inst = len({r["instance_hash"] for r in rows})
    parts = [f"# {title}", f"{len(rows)} runs on {n_inst} instances. Distances are the route check's, never a "
             "solver's claim. Gaps are `100 * (d - d*) / d*` against the reference named in `gap vs` "
             "(`proven` optimum, `best-known` value, or a lower `bound`).", summary_by_solver(rows),
             per_instance_table(rows)]
    alarms = [r for r in rows if r.get("optimum_kind") == "proven" and (r.get("gap_pct") or 0.0) < -1e-7]
    if alarms:
        parts.append("### ALARM: distances below a proven optimum (a model or route-check bug)\n\n" + markdown_table(
            ["instance", "solver", "seed", "distance", "optimum"],
            [[r["instance"], solver_label(r), r["seed"], fmt(r["distance"], 6), fmt(r["optimum"], 6)] for r in alarms]))
    failures = [r for r in rows if r["status"] not in ("ok", "skipped")]
    if failures:
        parts.append("### Runs that did not finish\n\n" + markdown_table(
            ["instance", "solver", "seed", "status", "message"],
            [[r["instance"], solver_label(r), r["seed"], r["status"], (r.get("message") or "")[:160]]
             for r in failures]))
    return "\n\n".join(parts) + "\n"
