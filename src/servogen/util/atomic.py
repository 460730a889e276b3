"""Writing result files atomically: a temporary file in the same folder, then ``os.replace``.

A process killed while writing leaves either the old file or the new one, never a
truncated one (``os.replace`` is atomic on one file system, which the same folder
guarantees). :func:`atomic_write` gives a file object, :func:`atomic_path` a temporary
path for libraries that write by name (matplotlib's ``savefig``, pandas'
``to_parquet``); :func:`write_text` and :func:`write_bytes` are the one-call forms. A
failure while writing (an exception, a full disk) removes the temporary file and keeps
the old one; an ``OSError`` of the system then names the file being written. A folder
that cannot be written is an :class:`~servogen.errors.OutputError`.

Knows nothing of what is written (results, figures, sweep tables).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, Literal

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


def _naming(e, path, tmp):
    """``e``, or for an ``OSError`` of the system (a full disk) that names no file or the
    temporary one, the same error naming ``path``: the one line a user sees says which
    file could not be written, whatever library wrote it."""
    other = e.filename and Path(str(e.filename)).name not in (path.name, tmp.name)
    if e.errno is None or other:
        return e
    return OSError(e.errno, os.strerror(e.errno), str(path))


def _discard(tmp):
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: Literal["wb", "w"] = "wb",
                 fsync: bool = True) -> Iterator[IO[Any]]:
    """``with atomic_write(path) as f: f.write(...)``: ``path`` appears, complete, when
    the block ends without an exception; an exception leaves the old file (if any).

    Parameters
    ----------
    path : str or Path
        The file.
    mode : {"wb", "w"}
        "wb" or "w" (text, UTF-8).
    fsync : bool
        Flush the data to disk before the rename.

    Yields
    ------
    IO
        The temporary file to write (binary for "wb", text for "w").
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write: mode {mode!r}; use 'wb' or 'w'")
    kw: dict[str, Any] = {"encoding": "utf-8", "newline": ""} if mode == "w" else {}
    with atomic_path(path) as tmp, open(tmp, mode, **kw) as f:
        yield f
        f.flush()
        if fsync:
            os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """``with atomic_path(path) as tmp: writer(tmp)``: a temporary path next to ``path``
    (same folder; its suffix is ``.tmp``, so tell the writer the format), renamed to
    ``path`` when the block ends without an exception.

    Parameters
    ----------
    path : str or Path
        The final path.

    Yields
    ------
    pathlib.Path
        The temporary path.
    """
    path = Path(path)
    tmp, fd = _open_temp(path)
    os.close(fd)
    try:
        yield tmp
    except OSError as e:
        _discard(tmp)
        raise _naming(e, path, tmp) from e
    except BaseException:
        _discard(tmp)
        raise
    if not tmp.exists():
        raise OutputError(f"cannot write {path}: the writer produced no file")
    _commit(tmp, path)


def writable_folder(folder: str | Path, option: str = "--out") -> Path:
    """Create ``folder`` if needed and check that files can be created in it; else an
    :class:`OutputError` naming it and ``option`` (a file in the way, a read-only file
    system, no permission). The probe is a fresh temporary file (``O_EXCL``, no symlink
    followed, removed at once): a planted ``.servogen-write-test`` symlink is never
    written through.

    Parameters
    ----------
    folder : str or Path
        The folder.
    option : str
        The option that named it, for the message.

    Returns
    -------
    pathlib.Path
        The folder.
    """
    import tempfile

    folder = Path(folder)
    try:
        if folder.exists() and not folder.is_dir():
            raise OutputError(f"cannot write into {folder}: it is a file, not a folder; "
                              f"choose another {option}")
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".servogen-write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(f"cannot write into {folder}: {e.strerror or e}; choose another "
                          f"{option}") from None
    return folder


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path.

    Parameters
    ----------
    path : str or Path
        The file.
    data : bytes
        Its content.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    with atomic_write(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path.

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its content.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_bytes(path, text.encode("utf-8"))


# ------------------------------------------------------------------ a set of files
SET_LIST = ".servogen-files"  # the names of the set last committed into a folder


class FileSet:
    """Files that appear in ``folder`` as one set (:func:`file_set`).

    Writers write into a staging folder ``folder/.partial-<pid>-<token>/`` (by name:
    :meth:`path`); :meth:`commit` removes the previous set's ``manifest`` first, moves
    the staged files in (each rename atomic), removes what the previous set had and this
    one has not, and renames the ``manifest`` last. A name is a plain file name or
    ``sub/name`` (one sub-folder, e.g. ``figures/image.png``; never through a symbolic
    link). A process killed at any moment leaves
    either the old set with its manifest, or files without a manifest (an incomplete set
    that readers refuse), never a manifest beside another run's files; the staging folder
    it leaves is removed by the next :func:`file_set` in that folder.

    Parameters
    ----------
    folder : str or Path
        The folder.
    manifest : str
        The file renamed last (``summary.json``).
    """

    def __init__(self, folder: str | Path, manifest: str) -> None:
        self.folder = Path(folder)
        self.manifest = str(manifest)
        self.staging = self.folder / f".partial-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            self.staging.mkdir()
        except OSError as e:
            raise OutputError(f"cannot write into {self.folder}: {e.strerror or e}") from None
        self.names: list[str] = []

    def path(self, name: str) -> Path:
        """Where the writer of ``name`` writes it before the commit: a plain file name, or
        ``sub/name`` (one plain sub-folder, such as ``figures/image.png``).

        Parameters
        ----------
        name : str
            The file's name in the set.

        Returns
        -------
        pathlib.Path
            The staging path.
        """
        name = str(name)
        if not _set_name(name):
            raise ValueError(f"FileSet: {name!r} is not a plain file name (or sub/name)")
        if name not in self.names:
            self.names.append(name)
        p = self.staging / name
        if "/" in name:
            p.parent.mkdir(exist_ok=True)
        return p

    def _previous(self):
        with contextlib.suppress(OSError, UnicodeDecodeError):
            return [n for n in (self.folder / SET_LIST).read_text().splitlines()
                    if _set_name(n)]
        return []

    def _subfolder(self, name):
        """Create ``folder/sub`` for ``sub/name`` (never through a symbolic link)."""
        if "/" not in name:
            return
        sub = self.folder / name.split("/")[0]
        if sub.is_symlink():
            raise OutputError(f"{sub} is a symbolic link: servogen does not write through it; "
                              "remove it")
        try:
            sub.mkdir(exist_ok=True)
        except OSError as e:
            raise OutputError(f"cannot write into {sub}: {e.strerror or e}") from None

    def commit(self) -> None:
        """Move the staged files into the folder, the manifest last."""
        written = [n for n in self.names if (self.staging / n).is_file()]
        if self.manifest not in written:
            self.discard()
            raise OutputError(f"cannot write {self.folder / self.manifest}: the set has no "
                              "manifest")
        previous = self._previous()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.folder / self.manifest)  # the old set is no longer complete
        for n in written:
            if n != self.manifest:
                self._subfolder(n)
                _commit(self.staging / n, self.folder / n)
        for n in previous:
            if n not in written and not (self.folder / n.split("/")[0]).is_symlink():
                with contextlib.suppress(FileNotFoundError, IsADirectoryError,
                                         NotADirectoryError):
                    os.unlink(self.folder / n)
        now = {n.split("/")[0] for n in written if "/" in n}
        for sub in {n.split("/")[0] for n in previous if "/" in n} - now:
            with contextlib.suppress(OSError):  # the previous set's sub-folder, if empty
                (self.folder / sub).rmdir()
        write_text(self.folder / SET_LIST, "".join(n + "\n" for n in written))
        _commit(self.staging / self.manifest, self.folder / self.manifest)
        self.discard()

    def discard(self) -> None:
        """Remove the staging folder and what is in it."""
        import shutil

        shutil.rmtree(self.staging, ignore_errors=True)


def _plain(part: str) -> bool:
    return bool(part) and "/" not in part and "\\" not in part and part not in (".", "..") \
        and not part.startswith(".partial-")


def _set_name(name: str) -> bool:
    """A name a :class:`FileSet` takes: ``name`` or ``sub/name``, each part plain."""
    parts = name.split("/")
    return len(parts) <= 2 and all(_plain(p) for p in parts) and parts[0] != SET_LIST


def pid_alive(pid: int) -> bool:
    """True while the process ``pid`` exists (someone else's counts).

    Parameters
    ----------
    pid : int
        A process id.

    Returns
    -------
    bool
        Whether it exists.
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder: str | Path) -> list[Path]:
    """Remove what killed writers left in ``folder``: staging folders ``.partial-<pid>-*``
    and temporary files ``.<name>.<pid>.<token>.tmp`` whose process is gone. Returns them.

    Parameters
    ----------
    folder : str or Path
        The folder.

    Returns
    -------
    list of pathlib.Path
        What was removed.
    """
    import re
    import shutil

    folder = Path(folder)
    gone = []
    pat = re.compile(r"^(?:\.partial-(\d+)-[0-9a-f]+|\..+\.(\d+)\.[0-9a-f]+\.tmp)$")
    with contextlib.suppress(OSError):
        for p in folder.iterdir():
            m = pat.match(p.name)
            if not m or p.is_symlink():
                continue
            pid = int(m.group(1) or m.group(2))
            if pid != os.getpid() and not pid_alive(pid):
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    _discard(p)
                gone.append(p)
    return gone


@contextlib.contextmanager
def file_set(folder: str | Path, manifest: str) -> Iterator[FileSet]:
    """``with file_set(out, "summary.json") as fs: np.savez(fs.path("result.npz"), ...)``:
    the files written through ``fs.path(name)`` appear in ``folder`` as one set when the
    block ends without an exception (:class:`FileSet`); an exception leaves the previous
    set as it was. Stale staging and temporary files of killed writers are removed first
    (:func:`clean_stale`).

    Parameters
    ----------
    folder : str or Path
        The folder.
    manifest : str
        The file renamed last.

    Yields
    ------
    FileSet
        The set to write.
    """
    clean_stale(folder)
    fs = FileSet(folder, manifest)
    try:
        yield fs
    except BaseException:
        fs.discard()
        raise
    try:
        fs.commit()
    finally:
        fs.discard()  # after a failed commit too (a commit discards it itself)
