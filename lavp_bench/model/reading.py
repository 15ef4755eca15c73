"""The one way the suite reads an input file (instances, maps, TSPLIB files, baselines).

Every file a user or a data set hands the suite goes through :func:`read_text`: a regular file only
(a FIFO, a device such as ``/dev/zero`` or a directory would hang or exhaust memory), at most
:data:`MAX_FILE_BYTES`, decoded as UTF-8. Any failure is one :class:`InstanceError` naming the file
and the reason, never an ``OSError`` or ``UnicodeDecodeError`` traceback.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from lavp_bench.model.errors import InstanceError

#: Largest input file read (bytes): a 256x256 map is 66 kB, a 201-node full matrix ~250 kB.
MAX_FILE_BYTES = 64 * 2**20


def read_text(path: str | Path, *, what: str = "file", max_bytes: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` (at most ``max_bytes``); ``what`` names it in errors."""
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; the fstat below then refuses it.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise InstanceError(f"cannot read {what}: {e.strerror or e}", source=str(path)) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise InstanceError(f"cannot read {what}: not a regular file", source=str(path))
    with os.fdopen(fd, "rb") as f:
        if st.st_size > max_bytes:
            raise InstanceError(f"{what} is {st.st_size:,} bytes, more than the {max_bytes:,} read at most",
                                source=str(path))
        try:
            data = f.read(max_bytes + 1)
        except OSError as e:
            raise InstanceError(f"cannot read {what}: {e.strerror or e}", source=str(path)) from None
    if len(data) > max_bytes:  # grew while being read
        raise InstanceError(f"{what} is more than the {max_bytes:,} bytes read at most", source=str(path))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InstanceError(f"{what} is not UTF-8 text (byte {e.start}: {data[e.start:e.start + 1]!r})",
                            source=str(path)) from None


#: Largest model file (``dqn:model=``, ``spotnet:model=``) accepted: the shipped one is ~1 MB.
MAX_MODEL_BYTES = 512 * 2**20


def check_model_file(path: str | Path, *, what: str = "model file") -> Path:
    """``path`` if it is a readable regular file of at most :data:`MAX_MODEL_BYTES` in
    ``torch.save``'s format (a zip archive holding ``data.pkl``), else one :class:`InstanceError`
    naming it: a missing, empty, truncated or foreign file, a folder or a FIFO (refused without
    blocking) is caught before a sweep starts, not as an error row per run."""
    import zipfile

    path = Path(path)
    if not str(path) or "\0" in str(path):
        raise InstanceError(f"cannot read {what}: an empty path or one holding NUL", source=repr(str(path))[:80])
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise InstanceError(f"cannot read {what}: {e.strerror or e}", source=str(path)) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):  # before fdopen, which refuses a folder with an OSError of its own
        os.close(fd)
        raise InstanceError(f"cannot read {what}: not a regular file", source=str(path))
    with os.fdopen(fd, "rb") as f:
        if st.st_size > MAX_MODEL_BYTES:
            raise InstanceError(f"{what} is {st.st_size:,} bytes, more than the {MAX_MODEL_BYTES:,} read at most",
                                source=str(path))
        try:
            with zipfile.ZipFile(f) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError, ValueError, EOFError):
            names = None
    if not names or not any(n == "data.pkl" or n.endswith("/data.pkl") for n in names):
        raise InstanceError(f"not a {what} (torch.save's zip format): empty, truncated or another kind of file",
                            source=str(path))
    return path
