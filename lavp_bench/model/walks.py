"""The compact walk: how a stored run keeps its walk (the db's ``walk`` column).

A grid walk is a start cell and one of nine moves per step (the eight neighbours, or standing still),
so it is kept as ``W1;<cells>;<x>,<y>;<moves>``: the number of cells, the first cell, and one byte
per step, zlib-compressed and base64-encoded (a 4096x4096 maze walk of 15 M cells is a few MB,
not 190 MB of JSON). :func:`decode_walk` gives back exactly the list JSON gave (``[[x, y], ...]``,
Python ints); :func:`walk_cells` says how long it is without expanding it.

Anything else (a cost-matrix walk of node indices, continuous points, a walk that jumps or holds
floats, an illegal walk kept for its row) stays JSON text, as every walk was before, and old dbs'
JSON walks read as they always did.
"""

from __future__ import annotations

import base64
import json
import zlib
from typing import Any

import numpy as np

#: What a compact walk's text starts with (no JSON text starts with a letter W).
PREFIX = "W1;"
# move code (dx + 1) * 3 + (dy + 1): 0..8, 4 = standing still
_DX = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1], dtype=np.int64)
_DY = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=np.int64)
# ints that survive the int64 arithmetic of encoding and decoding (cells are far smaller)
_BOUND = 2**53


def _grid_array(walk: Any) -> np.ndarray | None:
    """``walk`` as an ``(n, 2)`` int64 array if it is a list of ``[x, y]`` integer cells (not bools,
    not floats) that steps to a neighbour or stays each step; else None."""
    if not isinstance(walk, (list, tuple, np.ndarray)) or len(walk) == 0:
        return None
    try:
        arr = np.asarray(walk)
    except (ValueError, TypeError, OverflowError):  # ragged, or ints past int64
        return None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind not in "iu":
        return None
    # bounds checked before any arithmetic: int64 differences of extreme values would wrap
    if int(arr.max()) >= _BOUND or int(arr.min()) <= -_BOUND:
        return None
    arr = arr.astype(np.int64, copy=False)
    if len(arr) > 1 and int(np.abs(np.diff(arr, axis=0)).max()) > 1:
        return None
    return arr


def encode_walk(walk: Any) -> str:
    """The stored text of a walk: compact for a grid walk of neighbour steps, JSON otherwise
    (``walk`` as a solver returns it: lists, tuples or arrays)."""
    arr = _grid_array(walk)
    if arr is None:
        return json.dumps(walk, separators=(",", ":"),
                          default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    steps = np.diff(arr, axis=0)
    moves = ((steps[:, 0] + 1) * 3 + (steps[:, 1] + 1)).astype(np.uint8)
    body = base64.b64encode(zlib.compress(moves.tobytes(), 9)).decode("ascii")
    return f"{PREFIX}{len(arr)};{int(arr[0, 0])},{int(arr[0, 1])};{body}"


def is_compact(text: Any) -> bool:
    """Whether a stored walk's text is the compact form (else JSON)."""
    return isinstance(text, str) and text.startswith(PREFIX)


def _header(text: str) -> tuple[int, int, int, str]:
    try:
        n, start, body = text[len(PREFIX):].split(";", 2)
        x, y = start.split(",")
        return int(n), int(x), int(y), body
    except ValueError:
        raise ValueError("a compact walk with a damaged header") from None


def walk_cells(text: str | None) -> int | None:
    """The number of cells of a stored walk without decoding it (None for a JSON walk or none)."""
    if not is_compact(text):
        return None
    assert text is not None
    return _header(text)[0]


def decode_walk_array(text: str) -> np.ndarray:
    """A compact walk's cells as an ``(n, 2)`` int64 array; ``ValueError`` if it is damaged."""
    n, x, y, body = _header(text)
    try:
        # bounded: a damaged or hostile text cannot inflate past the cell count it states
        inflater = zlib.decompressobj()
        raw = inflater.decompress(base64.b64decode(body, validate=True), max(n - 1, 0) + 1)
    except (ValueError, zlib.error) as e:
        raise ValueError(f"a damaged compact walk ({e})") from None
    moves = np.frombuffer(raw, dtype=np.uint8)
    if n < 1 or len(moves) != n - 1 or inflater.unconsumed_tail or (moves.size and int(moves.max()) > 8):
        raise ValueError(f"a damaged compact walk (states {n} cells, holds {len(moves) + 1})")
    out = np.empty((n, 2), dtype=np.int64)
    out[0] = x, y
    out[1:, 0] = _DX[moves]
    out[1:, 1] = _DY[moves]
    return np.cumsum(out, axis=0, out=out)


def decode_walk(text: str | None) -> Any:
    """A stored walk's value, as JSON gave it (a list of ``[x, y]`` cells for a compact walk);
    ``ValueError`` if the text is damaged."""
    if text is None or text == "":
        return None
    if is_compact(text):
        return decode_walk_array(text).tolist()
    return json.loads(text)
