"""Trusting compiled code no further than its owner: the per-user cache, folder checks and
library seals.

servogen loads the shared libraries it compiled (``dlopen`` runs their constructors), so a
library is loaded only from a folder that is the user's own and writable by nobody else
(:func:`trusted_folder`; the per-user cache :func:`cache_root` is created with mode
0700), and only when its seal matches (:func:`verified`): :func:`seal` writes next to
each library an HMAC-SHA256 of its bytes under a per-user secret kept in the cache
(``key``, mode 0600). A library planted in a build folder (a results folder, a cloned
repository), swapped or truncated has no valid seal and is compiled again instead of
loaded. Knows nothing of what the libraries compute.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

from servogen.errors import CompilerError

SEAL_SUFFIX = ".seal"
KEY_NAME = "key"


def cache_root() -> Path:
    """The per-user cache: ``$SERVOGEN_CACHE`` or the platform's user cache folder
    (``~/.cache/servogen`` on Linux). Never inside the installed package or the sources.

    Returns
    -------
    pathlib.Path
        The folder.
    """
    env = os.environ.get("SERVOGEN_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("servogen", appauthor=False))


def trusted_folder(folder: str | Path, create: bool = True) -> Path:
    """``folder`` (created with mode 0700 when missing, like each missing parent), checked to be a folder owned by the
    user and writable by nobody else; else a :class:`CompilerError` saying what to fix.

    Parameters
    ----------
    folder : str or Path
        The folder.
    create : bool
        Create it when missing.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    CompilerError
        The folder cannot be created, is not a folder, belongs to another user, or is
        writable by its group or by others.
    """
    folder = Path(folder)
    try:
        if create:
            missing = [folder, *(p for p in folder.parents)]
            missing = missing[:next(i for i, p in enumerate(missing) if p.exists())]
            for p in reversed(missing):  # each missing folder 0700, not only the last
                with contextlib.suppress(FileExistsError):
                    os.mkdir(p, 0o700)
        st = folder.stat()
    except OSError as e:
        raise CompilerError(f"build folder {folder}: {e.strerror or e}; choose a writable "
                            "folder ($SERVOGEN_CACHE)") from None
    if not stat.S_ISDIR(st.st_mode):
        raise CompilerError(f"build folder {folder} is not a folder; remove it or set "
                            "$SERVOGEN_CACHE")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise CompilerError(
            f"build folder {folder} belongs to user id {st.st_uid}, not to you "
            f"({os.getuid()}): servogen loads no code from it; remove it or set "
            "$SERVOGEN_CACHE to a folder of your own")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CompilerError(
            f"build folder {folder} is writable by others (mode {stat.S_IMODE(st.st_mode):o}): "
            f"servogen loads no code from it; `chmod go-w {folder}` or set $SERVOGEN_CACHE")
    return folder


def _key() -> bytes:
    """The per-user secret (32 random bytes in ``cache_root()/key``, mode 0600), created
    on first use; two processes creating it at once agree (link, never overwrite)."""
    root = trusted_folder(cache_root())
    path = root / KEY_NAME
    for _ in range(3):
        with contextlib.suppress(FileNotFoundError):
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
            with os.fdopen(fd, "rb") as f:
                st = os.fstat(f.fileno())
                data = f.read()
            if (len(data) == 32 and (not hasattr(os, "getuid") or st.st_uid == os.getuid())
                    and not st.st_mode & 0o077):
                return data
            raise CompilerError(f"{path} is not servogen's key (wrong size, owner or mode "
                                "0600); remove it")
        tmp = root / f".{KEY_NAME}.{os.getpid()}.{secrets.token_hex(4)}"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(secrets.token_bytes(32))
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        finally:
            os.unlink(tmp)
    raise CompilerError(f"cannot create {path}")


def _mac(lib: Path) -> str:
    return hmac.new(_key(), Path(lib).read_bytes(), hashlib.sha256).hexdigest()


def seal(lib: str | Path) -> None:
    """Write ``<lib>.seal``: the HMAC of the library's bytes (after it is compiled).

    Parameters
    ----------
    lib : str or Path
        The library.
    """
    lib = Path(lib)
    sig = lib.with_name(lib.name + SEAL_SUFFIX)
    tmp = sig.with_name(f".{sig.name}.{os.getpid()}.{secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    with os.fdopen(fd, "w") as f:
        f.write(_mac(lib) + "\n")
    os.replace(tmp, sig)


def verified(lib: str | Path) -> bool:
    """Whether ``lib`` exists, is a regular file (not a link) and matches its seal.

    Parameters
    ----------
    lib : str or Path
        The library.

    Returns
    -------
    bool
        Whether it can be loaded.
    """
    lib = Path(lib)
    sig = lib.with_name(lib.name + SEAL_SUFFIX)
    try:
        if not stat.S_ISREG(lib.lstat().st_mode) or not stat.S_ISREG(sig.lstat().st_mode):
            return False
        want = sig.read_text().strip()
        return hmac.compare_digest(want, _mac(lib))
    except (OSError, UnicodeDecodeError):
        return False
