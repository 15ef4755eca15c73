"""The one way the suite writes a file, and the checks every command that writes makes first.

- :func:`check_paths`: no output of a command is one of its inputs (compared as resolved real
  paths, through symlinks, and as ``(st_dev, st_ino)``, so hard links count) nor another of its
  outputs. ``report runs.db --csv runs.db`` would otherwise replace the db with a CSV.
- :func:`atomic_output` / :func:`write_text` / :func:`write_bytes`: every file is written to a
  temporary file in the same folder and moved into place with ``os.replace``, so a failure (full
  disk, Ctrl-C, an exception half way) leaves the old file or none, never a partial one; the
  target must be a regular file or absent (a device such as ``/dev/full``, a FIFO or a folder is
  refused).
- :func:`confined_name`: a file name made from user input (``generate --prefix``) stays inside
  the folder it is written to.
- :func:`printable`: a message fit for a terminal or a markdown cell (control characters escaped,
  length bounded).

Every failure is one :class:`~lavp_bench.model.errors.LavpError` naming the file and the reason.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from lavp_bench.model.errors import LavpError

PathLike = str | os.PathLike
#: Longest message or cell :func:`printable` returns (characters).
MAX_MESSAGE_CHARS = 500


def printable(text: object, *, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` with control characters (ANSI escapes, NUL, newlines inside a name) escaped as
    ``\\xNN`` and at most ``limit`` characters (the rest replaced by a count)."""
    s = str(text)
    if len(s) > limit:
        s = s[:limit] + f"... ({len(s) - limit:,} more characters)"
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in s)


def _identity(path: PathLike) -> tuple[str, tuple[int, int] | None]:
    real = os.path.realpath(path)
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return real, None
    return real, (st.st_dev, st.st_ino)


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether ``a`` and ``b`` name one file: the same real path (symlinks resolved) or, for files
    that exist, the same device and inode (hard links)."""
    (ra, ia), (rb, ib) = _identity(a), _identity(b)
    return ra == rb or (ia is not None and ia == ib)


def db_files(db: PathLike) -> list[Path]:
    """A SQLite db and the ``-wal`` / ``-shm`` files beside it (all inputs of a command reading it)."""
    db = Path(db)
    return [db, db.with_name(db.name + "-wal"), db.with_name(db.name + "-shm")]


def check_paths(outputs: Mapping[str, PathLike | None], inputs: Mapping[str, PathLike | list | None] | None = None,
                *, databases: Mapping[str, PathLike | None] | None = None) -> None:
    """Refuse outputs that are an input or another output of the same command, and outputs that
    :func:`check_target` refuses (devices, folders, dbs), before anything is written.

    ``outputs`` / ``inputs`` map what names a path (``--csv``, ``DB``) to it (None: not given);
    an input may map to a list of paths (a db and its ``-wal``/``-shm`` files, instance files).
    ``databases``: results dbs the command writes (``run --db``): checked for aliasing only (the
    store checks the file itself).
    """
    dbs = [(k, os.fspath(v)) for k, v in (databases or {}).items() if v is not None]
    outs = [(k, os.fspath(v)) for k, v in outputs.items() if v is not None]
    ins = []
    for k, v in (inputs or {}).items():
        for p in (v if isinstance(v, list) else [v]):
            if p is not None:
                ins.append((k, os.fspath(p)))
    for i, (name, path) in enumerate(dbs + outs):
        if "\0" in path:
            raise LavpError(f"{name}: the path holds a NUL character")
        for in_name, in_path in ins:
            if same_file(path, in_path):
                raise LavpError(f"{printable(path)}: {name} is the input {in_name} ({printable(in_path)}) of this "
                                "command: refusing to overwrite it")
        for other, other_path in (dbs + outs)[:i]:
            if same_file(path, other_path):
                raise LavpError(f"{printable(path)}: {other} and {name} name the same file: give each its own")
    for name, path in outs:  # a device, folder or db is refused before anything is written
        check_target(path, what=name)


def check_target(path: PathLike, *, what: str = "output") -> Path:
    """``path`` as a file this suite may (re)place: absent, or a regular file (a symlink to one
    counts) that is not a SQLite database; a device, FIFO, socket, folder, dangling symlink or db is
    refused (only the results store writes a db, and never through this module)."""
    path = Path(path)
    if "\0" in str(path):
        raise LavpError(f"{what}: the path holds a NUL character")
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if path.is_symlink():
            raise LavpError(f"{printable(path)}: a symlink to a missing file: refusing to write {what} "
                            "through it") from None
        return path
    except OSError as e:
        raise LavpError(f"{printable(path)}: cannot write {what}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a device, FIFO or socket)"
        raise LavpError(f"{printable(path)}: {kind}: refusing to write {what} there")
    if _is_sqlite(path):  # a results db is never replaced by a report, figure or baseline
        raise LavpError(f"{printable(path)}: a SQLite database (a results db?): refusing to replace it with {what}")
    return path


def _is_sqlite(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(16) == b"SQLite format 3\0"
    except OSError:
        return False


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def atomic_output(path: PathLike, *, what: str = "output", exclusive: bool = False) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder to write; on success it becomes ``path``
    (``os.replace``; ``exclusive``: only if ``path`` does not exist yet), on any failure it is
    removed and ``path`` is untouched. A symlink to a regular file is written through."""
    path = check_target(path, what=what)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:80]}.", suffix=".tmp")
        os.close(fd)
    except OSError as e:
        raise LavpError(f"{printable(path)}: cannot write {what}: {e.strerror or e}") from None
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        mode = os.stat(path).st_mode & 0o7777 if path.exists() else _umask_mode()
        os.chmod(tmp_path, mode)
        if exclusive:
            try:
                os.link(tmp_path, path)  # fails if path appeared meanwhile: never replaces it
            except FileExistsError:
                raise LavpError(f"{printable(path)}: already exists (this writes a new file)") from None
        else:
            os.replace(tmp_path, path)
    except OSError as e:
        raise LavpError(f"{printable(path)}: cannot write {what}: {e.strerror or e}") from None
    finally:
        try:
            tmp_path.unlink(missing_ok=True)
        except OSError:
            pass


def write_bytes(path: PathLike, data: bytes, *, what: str = "output") -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_output`); returns ``path``."""
    with atomic_output(path, what=what) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: PathLike, text: str, *, what: str = "output") -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_output`); returns ``path``."""
    return write_bytes(path, text.encode("utf-8"), what=what)


def confined_name(name: str, *, what: str = "name") -> str:
    """``name`` if it is one plain file name (no folder part, not ``.``/``..``, no NUL or control
    character), so a file made from it stays in the folder it is written to."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name or os.sep in name
            or (os.altsep and os.altsep in name) or not name.isprintable()):
        raise LavpError(f"{what} {printable(name)!r}: must be a plain file name (no folder part, '..', "
                        "NUL or control characters)")
    return name
