"""A TSPLIB 95 reader: header, ``NODE_COORD_SECTION`` and ``EDGE_WEIGHT_SECTION`` as Reinelt's
spec (TSPLIB 95, Universitaet Heidelberg, 1995) defines them.

Edge weights:

- ``EXPLICIT`` in every ``EDGE_WEIGHT_FORMAT``: ``FULL_MATRIX``, ``UPPER_ROW``, ``LOWER_ROW``,
  ``UPPER_DIAG_ROW``, ``LOWER_DIAG_ROW``, ``UPPER_COL``, ``LOWER_COL``, ``UPPER_DIAG_COL``,
  ``LOWER_DIAG_COL``. The triangular formats are symmetric; a ``*_COL`` format lists the same
  triangle column by column, i.e. ``UPPER_COL`` reads like ``LOWER_ROW`` and so on. Diagonal
  entries of the ``*_ROW`` / ``*_COL`` formats without ``DIAG`` are 0.
- ``EUC_2D``: ``nint(sqrt(xd^2 + yd^2))`` with ``nint(x) = (int)(x + 0.5)``; ``CEIL_2D``: its
  ceiling; ``ATT`` (pseudo-Euclidean): ``r = sqrt((xd^2 + yd^2) / 10)``, ``t = nint(r)``, ``t + 1``
  if ``t < r`` else ``t``; ``GEO``: coordinates are ``DDD.MM`` (degrees and minutes, the integer
  part truncated as in TSPLIB's FAQ), radians with ``PI = 3.141592``, earth radius ``6378.388``,
  ``(int)(RRR * acos(0.5 * ((1 + q1) * q2 - (1 - q1) * q3)) + 1)``.

Node labels are the first token of each ``NODE_COORD_SECTION`` line. Plain TSPLIB numbers nodes
``1..n`` (node ``k`` is matrix index ``k - 1``, in any line order); other labels (TSPPD's ``+i`` /
``-i``) keep their line order. Sections a format adds (TSPPD's ``PRECEDENCE_SECTION``) are passed in
``extra_sections`` and returned as raw lines for the caller to interpret.

Every number is checked (a plain decimal, finite, in range) and every failure is one
:class:`~lavp_bench.model.errors.InstanceError` naming the file, the section or header key, the
line and the reason.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lavp_bench.model.errors import InstanceError
from lavp_bench.model.reading import read_text

__all__ = ["TsplibFile", "read_tsplib", "parse_tsplib", "WEIGHT_TYPES", "WEIGHT_FORMATS", "geo_distance",
           "att_distance", "nint"]

WEIGHT_TYPES = ("EXPLICIT", "EUC_2D", "CEIL_2D", "ATT", "GEO")
WEIGHT_FORMATS = ("FULL_MATRIX", "UPPER_ROW", "LOWER_ROW", "UPPER_DIAG_ROW", "LOWER_DIAG_ROW",
                  "UPPER_COL", "LOWER_COL", "UPPER_DIAG_COL", "LOWER_DIAG_COL")
#: Every data section of TSPLIB 95; the ones not read here are skipped.
SECTIONS = ("NODE_COORD_SECTION", "EDGE_WEIGHT_SECTION", "DEPOT_SECTION", "DEMAND_SECTION", "EDGE_DATA_SECTION",
            "FIXED_EDGES_SECTION", "DISPLAY_DATA_SECTION", "TOUR_SECTION")
#: Largest DIMENSION read: a full float64 matrix of it is 200 MB.
MAX_DIMENSION = 5000
#: Largest |coordinate| or weight: squares and sums of these stay exact enough in float64.
MAX_VALUE = 1e15
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d{1,3})?$")  # no inf / nan / 1_000
_PLAIN_ID = re.compile(r"^\d{1,9}$")
# a *_COL triangle listed column by column is the transposed *_ROW triangle (symmetric matrix)
_COL_AS_ROW = {"UPPER_COL": "LOWER_ROW", "LOWER_COL": "UPPER_ROW", "UPPER_DIAG_COL": "LOWER_DIAG_ROW",
               "LOWER_DIAG_COL": "UPPER_DIAG_ROW"}


@dataclass(frozen=True)
class TsplibFile:
    """One parsed TSPLIB file: ``header`` (keys upper case), the ``(n, n)`` ``weights`` matrix,
    node ``labels`` and ``coords`` in matrix index order (``coords`` None without a
    ``NODE_COORD_SECTION``), and the raw ``(line number, text)`` lines of ``extra`` sections."""

    source: str
    header: dict[str, str]
    dimension: int
    weights: np.ndarray
    labels: list[str]
    coords: list[list[float]] | None
    extra: dict[str, list[tuple[int, str]]]

    @property
    def name(self) -> str | None:
        return self.header.get("NAME") or None

    @property
    def weight_type(self) -> str:
        return self.header["EDGE_WEIGHT_TYPE"].upper()


def nint(x: np.ndarray | float) -> np.ndarray:
    """TSPLIB's ``nint``: ``(int)(x + 0.5)``, i.e. round half up for the non-negative distances it is used on."""
    return np.floor(np.asarray(x, dtype=np.float64) + 0.5)


def euc_2d(xy: np.ndarray) -> np.ndarray:
    """TSPLIB's ``EUC_2D`` matrix of points ``(n, 2)``: ``nint`` of the Euclidean distance."""
    xy = np.asarray(xy, dtype=np.float64)
    a, b = xy[:, None, :], xy[None, :, :]
    return nint(np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]))


def att_distance(a: np.ndarray | tuple[float, float], b: np.ndarray | tuple[float, float]) -> np.ndarray:
    """TSPLIB's pseudo-Euclidean ``ATT`` distance between points ``(..., 2)`` (broadcast)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    xd, yd = a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]
    r = np.sqrt((xd * xd + yd * yd) / 10.0)
    t = nint(r)
    return np.where(t < r, t + 1.0, t)


def _geo_radians(v: np.ndarray) -> np.ndarray:
    deg = np.trunc(v)  # DDD.MM: integer part degrees, fraction minutes / 100
    return 3.141592 * (deg + 5.0 * (v - deg) / 3.0) / 180.0


def geo_distance(a: np.ndarray | tuple[float, float], b: np.ndarray | tuple[float, float]) -> np.ndarray:
    """TSPLIB's ``GEO`` distance in km between ``(latitude, longitude)`` points ``(..., 2)`` given
    as ``DDD.MM`` (broadcast)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    lat_a, lon_a, lat_b, lon_b = (_geo_radians(v) for v in (a[..., 0], a[..., 1], b[..., 0], b[..., 1]))
    q1, q2, q3 = np.cos(lon_a - lon_b), np.cos(lat_a - lat_b), np.cos(lat_a + lat_b)
    arg = np.clip(0.5 * ((1.0 + q1) * q2 - (1.0 - q1) * q3), -1.0, 1.0)  # rounding may step past +-1
    return np.trunc(6378.388 * np.arccos(arg) + 1.0)


def read_tsplib(path: str | Path, *, extra_sections: Iterable[str] = ()) -> TsplibFile:
    """Read and parse one TSPLIB file (:func:`lavp_bench.model.reading.read_text`: a regular UTF-8
    file of bounded size); raises :class:`InstanceError` naming the file on any failure."""
    return parse_tsplib(read_text(path, what="TSPLIB file"), source=str(path), extra_sections=extra_sections)


def parse_tsplib(text: str, *, source: str, extra_sections: Iterable[str] = ()) -> TsplibFile:
    """Parse TSPLIB text; ``source`` names it in errors. See the module docstring."""
    extra_names = tuple(extra_sections)

    def fail(where: str, lineno: int | None, reason: str) -> InstanceError:
        return InstanceError((f"line {lineno}: " if lineno else "") + reason, source=source, field=where)

    header: dict[str, str] = {}
    sections: dict[str, list[tuple[int, str]]] = {}
    current: str | None = None
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        word = line.split()[0].rstrip(":").upper()
        if word == "EOF":
            break
        if word in SECTIONS or word in extra_names:
            if word in sections:
                raise fail(word, no, "section given twice")
            current = word
            sections[word] = []
            continue
        if current is None:
            key, colon, value = line.partition(":")
            key = key.strip().upper()
            if not colon or not key:
                raise fail("header", no, f"expected 'KEY: value' or a section name, got {_show(raw)}")
            if key in header:
                raise fail(key, no, "header key given twice")
            header[key] = value.strip()
        else:
            sections[current].append((no, line))

    n = _dimension(header, fail)
    wtype = header.get("EDGE_WEIGHT_TYPE", "").upper()
    if wtype not in WEIGHT_TYPES:
        raise fail("EDGE_WEIGHT_TYPE", None, f"must be one of {', '.join(WEIGHT_TYPES)}, got "
                   f"{_show(header.get('EDGE_WEIGHT_TYPE'))}")
    labels, coords = _nodes(sections.get("NODE_COORD_SECTION"), n, wtype != "EXPLICIT", fail)
    if wtype == "EXPLICIT":
        weights = _explicit(header, sections.get("EDGE_WEIGHT_SECTION"), n, fail)
    else:
        if "EDGE_WEIGHT_SECTION" in sections:
            raise fail("EDGE_WEIGHT_SECTION", sections["EDGE_WEIGHT_SECTION"][0][0] if sections["EDGE_WEIGHT_SECTION"]
                       else None, f"given, but EDGE_WEIGHT_TYPE {wtype} computes the weights from coordinates")
        if coords is None:
            raise fail("NODE_COORD_SECTION", None, f"section missing (EDGE_WEIGHT_TYPE {wtype} computes weights "
                       "from coordinates)")
        weights = _computed(wtype, coords, fail)
    return TsplibFile(source, header, n, weights, labels, coords, {k: sections.get(k, []) for k in extra_names
                                                                  if k in sections})


def _show(v: object) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _number(tok: str, where: str, lineno: int, fail, *, what: str = "a number") -> float:
    if not _NUMBER.match(tok):
        raise fail(where, lineno, f"not {what}: {_show(tok)}")
    v = float(tok)
    if not math.isfinite(v) or abs(v) > MAX_VALUE:
        raise fail(where, lineno, f"{_show(tok)} is out of range (|value| <= {MAX_VALUE:g})")
    return v


def _dimension(header: dict[str, str], fail) -> int:
    if "DIMENSION" not in header:
        raise fail("DIMENSION", None, "missing from the header")
    raw = header["DIMENSION"]
    if not raw.isascii() or not raw.isdigit():
        raise fail("DIMENSION", None, f"must be a positive integer, got {_show(raw)}")
    if len(raw) > 9 or not 1 <= int(raw) <= MAX_DIMENSION:  # no int() of a 400-digit string
        raise fail("DIMENSION", None, f"must be in 1..{MAX_DIMENSION}, got {_show(raw)}")
    n = int(raw)
    return n


def _nodes(lines, n: int, need_xy: bool, fail) -> tuple[list[str], list[list[float]] | None]:
    """Labels and coordinates in matrix index order (see the module docstring)."""
    if lines is None:
        return [str(k) for k in range(1, n + 1)], None
    where = "NODE_COORD_SECTION"
    rows: list[tuple[str, list[float], int]] = []
    seen: dict[str, int] = {}
    for no, line in lines:
        toks = line.split()
        label = toks[0]
        if label in seen:
            raise fail(where, no, f"node {label} listed twice (first on line {seen[label]})")
        seen[label] = no
        xy = [_number(t, where, no, fail, what="a coordinate") for t in toks[1:]]
        if need_xy and len(xy) != 2:
            raise fail(where, no, f"node {label} needs 2 coordinates, got {len(xy)}")
        rows.append((label, xy, no))
    if len(rows) != n:
        raise fail(where, None, f"DIMENSION is {n} but {len(rows)} nodes are listed")
    if all(_PLAIN_ID.match(lab) for lab, _, _ in rows):
        ids = sorted(int(lab) for lab, _, _ in rows)
        if ids != list(range(1, n + 1)):
            bad = next(lab for lab, _, _ in rows if not 1 <= int(lab) <= n)
            raise fail(where, None, f"node {bad}: TSPLIB nodes are numbered 1..{n}")
        rows.sort(key=lambda r: int(r[0]))
    return [lab for lab, _, _ in rows], [xy for _, xy, _ in rows]


def _explicit(header: dict[str, str], lines, n: int, fail) -> np.ndarray:
    fmt = header.get("EDGE_WEIGHT_FORMAT", "").upper()
    if fmt not in WEIGHT_FORMATS:
        raise fail("EDGE_WEIGHT_FORMAT", None, f"must be one of {', '.join(WEIGHT_FORMATS)} with EXPLICIT weights, "
                   f"got {_show(header.get('EDGE_WEIGHT_FORMAT'))}")
    where = "EDGE_WEIGHT_SECTION"
    if lines is None:
        raise fail(where, None, "section missing (EDGE_WEIGHT_TYPE is EXPLICIT)")
    need = _weight_count(_COL_AS_ROW.get(fmt, fmt), n)
    tokens = sum(len(line.split()) for _, line in lines)
    if tokens != need:  # checked before any n x n allocation: a 75 kB file cannot claim 25 M weights
        first = lines[0][0] if lines else None
        raise fail(where, first, f"{fmt} with DIMENSION {n} needs {need:,} weights, found {tokens:,}")
    values: list[float] = []
    for no, line in lines:
        for tok in line.split():
            v = _number(tok, where, no, fail, what="a weight")
            if v < 0:
                raise fail(where, no, f"weights must be non-negative, got {tok}")
            values.append(v)
    cells = _cells(_COL_AS_ROW.get(fmt, fmt), n)
    m = np.zeros((n, n), dtype=np.float64)
    r, c = cells
    m[r, c] = values
    if fmt != "FULL_MATRIX":
        m[c, r] = values
    return m


def _cells(fmt: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of each weight of a row-wise format, in file order."""
    if fmt == "FULL_MATRIX":
        r, c = np.divmod(np.arange(n * n), n)
        return r, c
    # numpy's triangle indices are in row-major order, the file's order (no list of n^2/2 tuples)
    r, c = {"UPPER_ROW": np.triu_indices(n, 1), "LOWER_ROW": np.tril_indices(n, -1),
            "UPPER_DIAG_ROW": np.triu_indices(n, 0), "LOWER_DIAG_ROW": np.tril_indices(n, 0)}[fmt]
    return r.astype(np.int64), c.astype(np.int64)


def _weight_count(fmt: str, n: int) -> int:
    """How many weights a row-wise format lists for ``n`` nodes."""
    return {"FULL_MATRIX": n * n, "UPPER_ROW": n * (n - 1) // 2, "LOWER_ROW": n * (n - 1) // 2,
            "UPPER_DIAG_ROW": n * (n + 1) // 2, "LOWER_DIAG_ROW": n * (n + 1) // 2}[fmt]


def _computed(wtype: str, coords: list[list[float]], fail) -> np.ndarray:
    xy = np.array(coords, dtype=np.float64)
    if wtype == "GEO":  # DDD.MM: |latitude| <= 90 and |longitude| <= 180 degrees, minutes below 60
        deg = np.trunc(xy)
        bad = (np.abs(xy[:, 0]) > 90) | (np.abs(xy[:, 1]) > 180) | (np.abs(xy - deg) >= 0.6).any(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise fail("NODE_COORD_SECTION", None, f"node {k + 1}: GEO coordinates ({xy[k, 0]:g}, {xy[k, 1]:g}) "
                       "are not a DDD.MM latitude in [-90, 90] and longitude in [-180, 180]")
    a, b = xy[:, None, :], xy[None, :, :]
    if wtype == "EUC_2D":
        m = euc_2d(xy)
    elif wtype == "CEIL_2D":
        m = np.ceil(np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]))
    else:
        m = att_distance(a, b) if wtype == "ATT" else geo_distance(a, b)
    if not np.all(np.isfinite(m)):
        raise fail("NODE_COORD_SECTION", None, f"coordinates too large: {wtype} distances overflow")
    np.fill_diagonal(m, 0.0)  # GEO's formula gives 1 for a node and itself; no tour uses that arc
    return m
