"""Sweep configuration files: ``lavp-bench run --config sweep.toml``.

A TOML file names what ``run``'s flags name; paths are relative to the file::

    instances = ["instances/paper/fig5", "sets/rand"]   # files or folders
    solvers = ["exact", "dlaco", "ortools:time_limit=2"]
    seeds = 3                 # a count (0..K-1) or a list of seeds
    time_limit = 120          # s per run
    memory_limit = 2000       # MiB per run (optional)
    workers = 2
    db = "runs.db"
    # executor = "local", address = "HOST:6379", retries = 1, retry_failed = false

Flags given on the command line win over the file. The file's text and the resolved settings are
stored in the db's ``meta`` table (key ``sweep_config``; one entry per sweep started from a file, under
``sweep_config:<UTC time>``), so a results db says how it was made.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import tomllib
from pathlib import Path
from typing import Any

from lavp_bench.model.errors import LavpError
from lavp_bench.model.limits import MAX_MEMORY_MIB, MAX_RETRIES, MAX_SEEDS, MAX_THREADS, MAX_TIME_LIMIT_S
from lavp_bench.model.outputs import printable
from lavp_bench.model.reading import read_text

#: Largest sweep config read (bytes): a config lists folders, not every file.
MAX_CONFIG_BYTES = 1 * 2**20

KEYS = {"instances": list, "solvers": list, "seeds": (int, list), "time_limit": (int, float),
        "memory_limit": (int, float), "workers": int, "db": str, "executor": str, "address": str, "retries": int,
        "retry_failed": bool}


def load_sweep_config(path: str | Path) -> dict[str, Any]:
    """Read and check a sweep file; returns its settings (paths resolved against the file's folder)
    plus ``_text`` (the file as written) and ``_path``."""
    path = Path(path)
    text = read_text(path, what="sweep config", max_bytes=MAX_CONFIG_BYTES)  # regular files only: no FIFO, /dev/zero
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise LavpError(f"{printable(path)}: not a valid TOML sweep config ({printable(e, limit=200)})") from None
    except RecursionError:  # tomllib recurses per nesting level
        raise LavpError(f"{printable(path)}: not a valid TOML sweep config (nested too deeply)") from None
    unknown = sorted(set(doc) - set(KEYS))
    if unknown:
        raise LavpError(f"{path}: unknown key(s) {', '.join(unknown)} (known: {', '.join(KEYS)})")
    for key, types in KEYS.items():
        if key in doc and (not isinstance(doc[key], types) or isinstance(doc[key], bool) and types is not bool):
            raise LavpError(f"{path}: {key} has the wrong type ({type(doc[key]).__name__})")
    for key in ("instances", "solvers"):
        if key in doc and not all(isinstance(v, str) for v in doc[key]):
            raise LavpError(f"{path}: {key} must be a list of strings")
    seeds = doc.get("seeds")
    if isinstance(seeds, list) and (not seeds or len(set(seeds)) != len(seeds) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in seeds)):
        raise LavpError(f"{path}: seeds must be a count >= 1 or a non-empty list of distinct integers >= 0")
    if isinstance(seeds, list) and len(seeds) > MAX_SEEDS:
        raise LavpError(f"{path}: seeds lists {len(seeds):,} seeds, more than the {MAX_SEEDS:,} allowed")
    for key, ok, what in (("seeds", lambda v: isinstance(v, list) or 1 <= v <= MAX_SEEDS, f"a count 1..{MAX_SEEDS:,}"),
                          ("time_limit", lambda v: math.isfinite(v) and 0 < v <= MAX_TIME_LIMIT_S,
                           f"a number of seconds in (0, {MAX_TIME_LIMIT_S:,.0f}]"),
                          ("memory_limit", lambda v: math.isfinite(v) and 0 < v <= MAX_MEMORY_MIB,
                           f"a number of MiB in (0, {MAX_MEMORY_MIB:,.0f}]"),
                          ("workers", lambda v: 0 <= v <= MAX_THREADS, f"an integer in 0..{MAX_THREADS}"),
                          ("retries", lambda v: 0 <= v <= MAX_RETRIES, f"an integer in 0..{MAX_RETRIES}")):
        if key in doc and not ok(doc[key]):
            raise LavpError(f"{path}: {key} must be {what}, got {printable(repr(doc[key]), limit=60)}")
    for key in ("instances", "solvers", "db", "address", "executor"):
        for v in doc.get(key, []) if isinstance(doc.get(key), list) else [doc.get(key) or ""]:
            if "\0" in v:
                raise LavpError(f"{path}: {key} holds a NUL character ({printable(v, limit=80)!r})")
    base = path.resolve().parent
    cfg = dict(doc)
    if "instances" in cfg:
        cfg["instances"] = [str(base / p) for p in cfg["instances"]]
    if "db" in cfg:
        cfg["db"] = str(base / cfg["db"])
    if "solvers" in cfg:
        cfg["solvers"] = [resolve_spec_paths(s, base) for s in cfg["solvers"]]
    cfg["_text"], cfg["_path"] = text, str(path)
    return cfg


#: Solver options that name a file: in a sweep TOML they resolve next to the file, like ``db``.
PATH_OPTIONS = ("model", "out")


def resolve_spec_paths(spec: str, base: Path) -> str:
    """``spec`` with its file-naming options (:data:`PATH_OPTIONS`) made absolute against ``base``."""
    name, colon, rest = spec.partition(":")
    if not colon:
        return spec
    items = []
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        if eq and key.strip() in PATH_OPTIONS and value.strip() and not Path(value.strip()).is_absolute():
            item = f"{key}={base / value.strip()}"
        items.append(item)
    return f"{name}:{','.join(items)}"


def record_sweep_config(store: Any, cfg: dict[str, Any], resolved: dict[str, Any]) -> None:
    """Keep the config (its text and the settings the sweep ran with) in the db's ``meta`` table."""
    when = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    value = json.dumps({"file": cfg.get("_path"), "text": cfg.get("_text"), "resolved": resolved, "at": when})
    with store.conn:
        store.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", ("sweep_config", value))
        store.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (f"sweep_config:{when}", value))


def stored_sweep_config(store: Any) -> dict[str, Any] | None:
    """The last sweep config recorded in a db (None if its sweeps were started from flags only)."""
    row = store.conn.execute("SELECT value FROM meta WHERE key = 'sweep_config'").fetchone()
    return json.loads(row[0]) if row else None
