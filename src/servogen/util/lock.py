"""One writer per folder: :func:`folder_lock`.

``with folder_lock(out, "servogen simulate"):`` takes an exclusive, non-blocking
``flock`` on ``out/.servogen.lock`` (created without following a symlink) and writes the
owner's pid and command into it. A second writer gets an
:class:`~servogen.errors.OutputError` at once, naming the folder and the owner, instead of
mixing its files with the first one's. The lock is the operating system's: it goes with
the process (a killed owner leaves a stale file but no lock), so nothing needs cleaning.

Knows nothing of what is written.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from servogen.errors import OutputError

LOCK_NAME = ".servogen.lock"


def _open_lock(path: Path) -> int:
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(path, flags, 0o644)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise OutputError(f"{path} is a symbolic link: servogen does not follow it; "
                              "remove it") from None
        raise OutputError(f"cannot lock {path.parent}: {e.strerror or e}") from None


def _owner(fd: int) -> str:
    with contextlib.suppress(OSError):
        text = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
        if text:
            return text.splitlines()[0][:120]
    return "another process"


@contextlib.contextmanager
def folder_lock(folder: str | Path, what: str = "servogen") -> Iterator[Path]:
    """Hold the folder's lock for the block.

    Parameters
    ----------
    folder : str or Path
        An existing folder.
    what : str
        The owner's command, written into the lock file for the message a second writer
        gets.

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    OutputError
        When another process holds the lock (the message names it), or the lock file
        cannot be created.
    """
    path = Path(folder) / LOCK_NAME
    fd = _open_lock(path)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise OutputError(
                    f"{folder} is in use by {_owner(fd)}: wait for it to finish, or give "
                    "another output folder") from None
            raise OutputError(f"cannot lock {folder}: {e.strerror or e}") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{what} (pid {os.getpid()})\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
