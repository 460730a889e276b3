"""Writing result files atomically: a temporary file in the same folder, then ``os.replace``.

A process killed while writing leaves either the old file or the new one, never a
truncated one (``os.replace`` is atomic on one file system, which the same folder
guarantees). :func:`atomic_write` gives a file object, :func:`atomic_path` a temporary
path for libraries that write by name (matplotlib's ``savefig``, pandas'
``to_parquet``); :func:`write_text` and :func:`write_bytes` are the one-call forms. A
failure while writing (an exception, a full disk) removes the temporary file and keeps
the old one. A folder that cannot be written is an :class:`~servogen.errors.OutputError`.

Knows nothing of what is written (results, figures, sweep tables).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

from servogen.errors import OutputError


def _temp_name(path):
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def _open_temp(path):
    """Create the temporary file next to ``path`` (mode 0o666 less the umask)."""
    tmp = _temp_name(path)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as e:
        raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
    return tmp, fd


def _commit(tmp, path):
    try:
        os.replace(tmp, path)
    except OSError as e:
        _discard(tmp)
        raise OutputError(f"cannot write {path}: {e.strerror or e}") from None


def _discard(tmp):
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path, mode="wb", fsync=True):
    """``with atomic_write(path) as f: f.write(...)``: ``path`` appears, complete, when
    the block ends without an exception; an exception leaves the old file (if any).

    Parameters
    ----------
    path : str or Path
    mode : "wb" or "w" (text, UTF-8)
    fsync : flush the data to disk before the rename
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write: mode {mode!r}; use 'wb' or 'w'")
    path = Path(path)
    tmp, fd = _open_temp(path)
    try:
        kw = {"encoding": "utf-8", "newline": ""} if mode == "w" else {}
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            if fsync:
                os.fsync(f.fileno())
    except BaseException:
        _discard(tmp)
        raise
    _commit(tmp, path)


@contextlib.contextmanager
def atomic_path(path):
    """``with atomic_path(path) as tmp: writer(tmp)``: a temporary path next to ``path``
    (same folder; its suffix is ``.tmp``, so tell the writer the format), renamed to
    ``path`` when the block ends without an exception."""
    path = Path(path)
    tmp, fd = _open_temp(path)
    os.close(fd)
    try:
        yield tmp
    except BaseException:
        _discard(tmp)
        raise
    if not tmp.exists():
        raise OutputError(f"cannot write {path}: the writer produced no file")
    _commit(tmp, path)


def write_bytes(path, data):
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_write(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode("utf-8"))
