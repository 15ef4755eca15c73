"""Importer for TSPPD files (tsppdlib, Grubhub's public TSPPD test library) into cost-matrix instances.

Two file kinds are read:

- TSPLIB files (``.tsp``, :mod:`lavp_bench.sets.tsplib`) with a ``PRECEDENCE_SECTION``: any edge
  weight type the reader knows (the Grubhub set is ``EXPLICIT`` / ``LOWER_DIAG_ROW`` travel times,
  the random-uniform set ``EUC_2D`` on a 1000x1000 square);
- tsppdlib's JSON files (``.json``): ``{"name", "comment", "nodes", "precedence", "edges"}``, the
  same instance with the edge costs written out as a full matrix.

Nodes are labelled ``+0, -0, +1, -1, ...``; their order is the node index of the matrix (and of
the instance's ``costs``). ``+0`` is the start, ``-0`` the end, ``+i`` / ``-i`` request ``i``'s
pick-up and drop-off, and the precedence lists ``+i -i`` once per request (``+0 -0`` included).
The import maps ``+0`` to ``start``, ``-0`` to ``car_park`` and each request to a user. The end is
whatever the weights make it, recorded in ``meta.end``: ``"open"`` when every arc into ``-0`` costs
0 (Grubhub: the route ends at its last drop-off), ``"closed"`` when ``-0`` costs what ``+0`` costs
(random-uniform: ``-0`` sits on ``+0``, a tour back to the start), else ``"fixed"``.

Semantics (:mod:`lavp_bench.model.instance`): ``classic`` (the default: the library's objective,
so optima equal the literature's) keeps the file's weights as they are. ``closure`` lets a route
pass through other nodes; there a symmetric open-end matrix would make every arc *out of* ``-0``
free too, and ``i -> -0 -> j`` a free jump between any two nodes. The TSPPD has no arcs out of its
end, so under closure they cost ``M = (nodes - 1) * max + 1``, more than any route that visits
each node once (``meta.end_out_cost``).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lavp_bench.model.errors import InstanceError
from lavp_bench.model.instance import FORMAT, SEMANTICS, Instance, parse_instance, parse_json
from lavp_bench.model.outputs import write_text
from lavp_bench.model.reading import read_text
from lavp_bench.sets.tsplib import MAX_DIMENSION, MAX_VALUE, read_tsplib

__all__ = ["read_tsppd", "import_tsppd", "import_files", "tsppd_files", "expand_files", "safe_file_name", "ImportResult", "ATTRIBUTION"]

ATTRIBUTION = ("tsppdlib, Grubhub's public TSPPD test library (github.com/grubhub/tsppdlib): TSPLIB format "
               "extended with a PRECEDENCE_SECTION")
SUFFIXES = (".tsp", ".json")
MAX_NAME = 200
_LABEL = re.compile(r"^([+-])(\d{1,6})$")
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass
class _Raw:
    """What either file kind says, before it becomes an instance."""

    name: str | None
    comment: str
    labels: list[str]
    costs: np.ndarray
    coords: list[list[float]] | None
    pairs: list[tuple[int | None, list[str]]]  # (line number, tokens) per precedence entry
    weights: str  # "EXPLICIT LOWER_DIAG_ROW", "EUC_2D", "json", ...
    nodes_field: str
    precedence_field: str


@dataclass
class ImportResult:
    """What :func:`import_tsppd` did: the files written (input order) and one error per file that failed."""

    written: list[Path] = field(default_factory=list)
    failed: list[InstanceError] = field(default_factory=list)


def read_tsppd(path: str | Path, *, semantics: str = "classic") -> Instance:
    """Read one TSPPD file (``.json``: tsppdlib's JSON form; anything else: TSPLIB) as a cost-matrix
    :class:`~lavp_bench.model.instance.Instance` with the given ``semantics``.

    Raises :class:`~lavp_bench.model.errors.InstanceError` naming the file, the section or field
    and the line on malformed input: a bad header or number, a wrong count of weights, a broken
    precedence (missing partner, duplicate, unknown node) or node list.
    """
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics must be one of {SEMANTICS}, got {semantics!r}")
    path = Path(path)
    src = str(path)
    raw = _read_json(path) if path.suffix.lower() == ".json" else _read_tsp(path)
    index = _check_nodes(raw.labels, src, raw.nodes_field)
    _check_precedence(raw.pairs, index, src, raw.precedence_field)
    if raw.name is not None and (not raw.name.strip() or len(raw.name) > MAX_NAME):
        raise InstanceError(f"must be a non-empty name of at most {MAX_NAME} characters", source=src, field="NAME")
    costs, n_nodes = raw.costs, len(raw.labels)
    start, end = index["+0"], index["-0"]
    others = [i for i in range(n_nodes) if i != end]
    if np.all(costs[others, end] == 0):
        end_kind = "open"
    elif np.array_equal(costs[others, end], costs[others, start]) and costs[start, end] == 0:
        end_kind = "closed"
    else:
        end_kind = "fixed"
    full = costs.copy()
    meta: dict[str, Any] = {"source": path.name, "attribution": ATTRIBUTION, "comment": raw.comment,
                            "end": end_kind}
    if semantics == "closure":
        big_m = float((n_nodes - 1) * costs.max() + 1.0)
        full[end, :] = big_m  # the TSPPD has no arcs out of its end
        full[end, end] = 0.0
        meta["end_out_cost"] = big_m
    meta.update(node_labels=raw.labels, coords=raw.coords, edge_weights=raw.weights)
    users = [{"pickup": index[f"+{i}"], "dropoff": index[f"-{i}"]} for i in range(1, n_nodes // 2)]
    doc = {"format": FORMAT, "name": raw.name or path.stem, "costs": full.tolist(), "semantics": semantics,
           "start": start, "car_park": end, "users": users, "meta": meta}
    return parse_instance(doc, source=src)


def _read_tsp(path: Path) -> _Raw:
    f = read_tsplib(path, extra_sections=("PRECEDENCE_SECTION",))
    if f.coords is None:
        raise InstanceError("section missing (TSPPD nodes are labelled +i / -i there)", source=str(path),
                            field="NODE_COORD_SECTION")
    if "PRECEDENCE_SECTION" not in f.extra:
        raise InstanceError("section missing", source=str(path), field="PRECEDENCE_SECTION")
    weights = f.weight_type
    if weights == "EXPLICIT":
        weights += " " + f.header["EDGE_WEIGHT_FORMAT"].upper()
    return _Raw(f.name, f.header.get("COMMENT", ""), f.labels, f.weights, f.coords,
                [(no, line.split()) for no, line in f.extra["PRECEDENCE_SECTION"]], weights,
                "NODE_COORD_SECTION", "PRECEDENCE_SECTION")


def _read_json(path: Path) -> _Raw:
    src = str(path)
    # strict JSON, as for instance files: a key given twice (which value wins?), deep nesting and
    # 5,000-digit integers are errors naming the file
    data = parse_json(read_text(path, what="TSPPD JSON file"), source=src)

    def fail(fld: str, reason: str) -> InstanceError:
        return InstanceError(reason, source=src, field=fld)

    if not isinstance(data, dict):
        raise fail("(top level)", f"expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - {"name", "comment", "nodes", "precedence", "edges"})
    if unknown:
        raise fail(unknown[0], "unknown key (allowed: comment, edges, name, nodes, precedence)")
    for key in ("nodes", "precedence", "edges"):
        if key not in data:
            raise fail(key, "missing")
    name, comment = data.get("name"), data.get("comment", "")
    if name is not None and not isinstance(name, str):
        raise fail("name", f"must be a string, got {type(name).__name__}")
    if not isinstance(comment, str):
        raise fail("comment", f"must be a string, got {type(comment).__name__}")
    labels = data["nodes"]
    if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels) or not labels:
        raise fail("nodes", "must be a non-empty list of node labels ('+0', '-0', ...)")
    if len(labels) > MAX_DIMENSION:
        raise fail("nodes", f"at most {MAX_DIMENSION} nodes, got {len(labels)}")
    n = len(labels)
    edges = data["edges"]
    if not isinstance(edges, list) or len(edges) != n or not all(isinstance(r, list) and len(r) == n for r in edges):
        raise fail("edges", f"must be a {n} x {n} matrix (one row per node)")
    for r, row in enumerate(edges):
        for c, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= MAX_VALUE:
                raise fail(f"edges[{r}][{c}]", f"must be a number in 0..{MAX_VALUE:g}, got {str(v)[:40]}")
    prec = data["precedence"]
    if not isinstance(prec, dict) or not all(isinstance(v, str) for v in prec.values()):
        raise fail("precedence", "must be an object mapping each pick-up '+i' to its drop-off '-i'")
    return _Raw(name, comment, labels, np.array(edges, dtype=np.float64), None,
                [(None, [a, b]) for a, b in prec.items()], "json", "nodes", "precedence")


def _check_nodes(labels: list[str], src: str, where: str) -> dict[str, int]:
    n = len(labels)
    if n < 2 or n % 2:
        raise InstanceError(f"a TSPPD has an even number >= 2 of nodes (start, end and pick-up/drop-off pairs), "
                            f"got {n}", source=src, field=where)
    index: dict[str, int] = {}
    for k, lab in enumerate(labels):
        if not _LABEL.match(lab):
            raise InstanceError(f"node label must be +i or -i, got {lab[:40]!r}", source=src, field=where)
        if lab in index:
            raise InstanceError(f"node {lab} listed twice", source=src, field=where)
        index[lab] = k
    for i in range(n // 2):
        for lab in (f"+{i}", f"-{i}"):
            if lab not in index:
                raise InstanceError(f"node {lab} missing (nodes must be +0, -0, ..., +{n // 2 - 1}, -{n // 2 - 1})",
                                    source=src, field=where)
    return index


def _check_precedence(pairs: list[tuple[int | None, list[str]]], index: dict[str, int], src: str, where: str) -> None:
    def fail(no: int | None, reason: str) -> InstanceError:
        return InstanceError((f"line {no}: " if no else "") + reason, source=src, field=where)

    seen: dict[int, int | None] = {}
    for no, toks in pairs:
        shown = " ".join(toks)[:60]
        if len(toks) != 2:
            raise fail(no, f"expected a pair '+i -i', got {shown!r}")
        for t in toks:
            if t not in index:
                raise fail(no, f"unknown node {t[:40]!r} (not among the nodes)")
        a, b = (_LABEL.match(t) for t in toks)
        if a.group(1) != "+" or b.group(1) != "-" or a.group(2) != b.group(2):  # type: ignore[union-attr]
            raise fail(no, f"expected '+i -i' (a pick-up, then its own drop-off), got {shown!r}")
        i = int(a.group(2))  # type: ignore[union-attr]
        if i in seen:
            raise fail(no, f"duplicate pair for +{i}" + (f" (first on line {seen[i]})" if seen[i] else ""))
        seen[i] = no
    missing = [i for i in range(len(index) // 2) if i not in seen]
    if missing:
        raise fail(None, f"no pair '+{missing[0]} -{missing[0]}': node +{missing[0]} has no drop-off partner listed")


def safe_file_name(name: str) -> str:
    """A file name made from data: runs of characters outside ``[A-Za-z0-9._-]`` become ``_`` and
    leading dots go, so ``../x`` or ``/tmp/x`` cannot leave the output folder."""
    safe = _UNSAFE.sub("_", name).lstrip(".")
    return safe or "_"


def tsppd_files(paths: Iterable[str | Path]) -> list[Path]:
    """Files and folders (each folder's ``*.tsp`` and ``*.json``, sorted) as a list of files;
    raises :class:`InstanceError` on a missing path or a folder with neither."""
    return expand_files(paths, lambda f: f.suffix.lower() in SUFFIXES, "*.tsp or *.json files", recursive=False)


def expand_files(paths: Iterable[str | Path], accept: Callable[[Path], bool], what: str, *,
                 recursive: bool) -> list[Path]:
    """The importers' file lists: each file as given, each folder's files that ``accept`` takes
    (sorted; below it too when ``recursive``); :class:`InstanceError` on a missing path or a
    folder with none of ``what``."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in (p.rglob("*") if recursive else p.iterdir()) if accept(f) and f.is_file())
            if not found:
                raise InstanceError(f"no {what} in this folder", source=str(p))
            files += found
        elif p.exists():
            files.append(p)
        else:
            raise InstanceError("no such file or folder", source=str(p))
    return files


def import_tsppd(paths: Iterable[str | Path], out_dir: str | Path, *, semantics: str = "classic",
                 strict: bool = False) -> ImportResult:
    """Convert TSPPD files (files or folders, :func:`tsppd_files`) into ``lavp-instance/1`` JSON
    files in ``out_dir``, named after each file's ``NAME`` (:func:`safe_file_name`).

    A file that fails (malformed, or a name another input already took) is one error in
    ``failed`` and the rest still import. ``strict`` stops at the first failure instead, raising
    it before anything is written.
    """
    return import_files(tsppd_files(paths), out_dir, lambda f: read_tsppd(f, semantics=semantics), strict=strict)


def import_files(files: list[Path], out_dir: str | Path, read: Callable[[Path], Instance], *,
                 strict: bool = False) -> ImportResult:
    """Write ``read(file)`` of each file as ``out_dir/NAME.json`` (the importers' shared loop; see
    :func:`import_tsppd` for the failure rules)."""
    out = Path(out_dir)
    if strict:  # all or nothing: check every file before writing any (one at a time, memory stays flat)
        _convert_all(files, out, read, strict=True, write=False)
    return _convert_all(files, out, read, strict=strict, write=True)


def _convert_all(files: list[Path], out: Path, read: Callable[[Path], Instance], *, strict: bool,
                 write: bool) -> ImportResult:
    result = ImportResult()
    taken: dict[str, str] = {}  # output file name -> input that took it
    inputs = {os.path.realpath(f) for f in files}  # an output never replaces an input of the import
    if write:
        out.mkdir(parents=True, exist_ok=True)
    for f in files:
        try:
            inst = read(f)
            target = safe_file_name(inst.name) + ".json"
            if target in taken:
                raise InstanceError(f"name {inst.name[:60]!r} gives the output file {target}, already taken by "
                                    f"{taken[target]}", source=str(f), field="NAME")
            if write and os.path.realpath(out / target) in inputs:
                raise InstanceError(f"the output file {out / target} is an input of this import: refusing to "
                                    "overwrite it (give another --out)", source=str(f))
        except InstanceError as e:
            if strict:
                raise
            result.failed.append(e)
            continue
        taken[target] = str(f)
        if write:
            write_text(out / target, _dumps(inst.to_dict()), what="imported instance")
            result.written.append(out / target)
    return result


def _num(v: float) -> int | float:
    return int(v) if float(v).is_integer() else float(v)


def _dumps(doc: dict[str, Any]) -> str:
    """JSON with one matrix row per line and integral costs as integers (the files stay small and
    diffable; :func:`json.loads` reads back the same instance)."""
    parts = []
    for k, v in doc.items():
        if k == "costs":
            rows = ",\n  ".join(json.dumps([_num(c) for c in row], separators=(",", ":")) for row in v)
            parts.append(f' "costs": [\n  {rows}\n ]')
        elif k == "meta":
            meta = {mk: (_num(mv) if mk == "end_out_cost" else mv) for mk, mv in v.items()}
            parts.append(f' "meta": {json.dumps(meta, separators=(",", ":"))}')
        else:
            parts.append(f" {json.dumps(k)}: {json.dumps(v)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"
