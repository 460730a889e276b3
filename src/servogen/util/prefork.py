"""Work done beside the main process: :func:`start` forks a helper *now*, which imports
and warms up what later work needs while the caller goes on; :meth:`Prefork.map` then
runs that work split between the helper and processes forked from it (which share
what it imported).

What it is for: a command whose last step needs a slow import (matplotlib for figures,
half a second) and a second core. ``with prefork.start("pkg.mod:warm_up") as helper:``
costs the caller one ``fork``; the import overlaps the caller's own work, and
``helper.map(fn, common, groups)`` runs ``fn(common, group)`` for each group at once, one
process per group, and returns their results in order.

Rules that keep it safe:

- :func:`start` forks only on Linux, with one Python thread (forking a multi-threaded
  process is unsafe) and two or more usable CPUs of which one is idle (:func:`spare_cpus`);
  otherwise it returns a helper that runs everything in the calling process. A helper that dies or cannot be reached also falls
  back to running in the caller: ``map`` always returns the results (or raises the
  exception a job raised: an ``OSError`` keeps its ``errno``).
- The helper and its workers ignore SIGINT (Ctrl-C is the caller's to honour; they have
  nothing to keep) and form their own process group, which :meth:`Prefork.close` (the
  end of the ``with`` block) ends with SIGKILL: no helper outlives the block. A helper
  whose caller died reads end-of-file and exits.
- ``fn`` and the data travel by :mod:`pickle` (``fn`` by its module and name); the
  helper leaves through ``os._exit``, never through the caller's code.

Knows nothing of what the work is.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Iterable
from typing import IO, Any

_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def usable_cpus() -> int:
    """The number of CPUs this process may run on.

    Returns
    -------
    int
        The count.
    """
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def spare_cpus() -> float:
    """Usable CPUs less the machine's load (the one-minute average of runnable processes):
    about how many cores are idle.

    Returns
    -------
    float
        Idle cores (may be negative).
    """
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    return usable_cpus() - load


def can_fork() -> bool:
    """True where :func:`start` forks: Linux, one Python thread, two or more usable CPUs of
    which one is idle (on a machine already busy a second process only adds its own
    imports to the work).

    Returns
    -------
    bool
        Whether to fork.
    """
    return (sys.platform.startswith("linux") and hasattr(os, "fork")
            and threading.active_count() == 1 and usable_cpus() >= 2 and spare_cpus() >= 1.0)


def _resolve(ref):
    """``"pkg.mod:name"`` -> the object (a callable is passed through)."""
    if callable(ref):
        return ref
    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


def _run(fn, common, group):
    """``("ok", fn(common, group))`` or ``("error", the exception)``."""
    try:
        return ("ok", fn(common, group))
    except BaseException as e:  # noqa: BLE001 -- reported to the caller, who raises it
        return ("error", e)


def _dump(outcome, f):
    """Write one outcome; an exception that does not pickle becomes a RuntimeError."""
    try:
        data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001
        kind, value = outcome
        data = pickle.dumps((kind, RuntimeError(f"{type(value).__name__}: {value}")
                             if kind == "error" else value))
    f.write(data)
    f.flush()


def _serve(rfd, wfd, warm):
    """The helper's life: warm up, then answer requests until end-of-file."""
    if warm is not None:
        with contextlib.suppress(Exception):  # a failed warm-up only costs its time
            _resolve(warm)()
    with os.fdopen(rfd, "rb") as r, os.fdopen(wfd, "wb") as w:
        while True:
            try:
                fn, common, groups = pickle.load(r)
            except EOFError:
                return
            workers = []
            for group in groups[1:]:
                pr, pw = os.pipe()
                pid = os.fork()
                if pid == 0:  # a worker: one group, its outcome, gone
                    try:
                        os.close(pr)
                        with os.fdopen(pw, "wb") as f:
                            _dump(_run(fn, common, group), f)
                    finally:
                        os._exit(0)
                os.close(pw)
                workers.append((pid, pr))
            outcomes = [_run(fn, common, groups[0])] if groups else []
            for pid, pr in workers:
                with os.fdopen(pr, "rb") as f:
                    try:
                        outcomes.append(pickle.load(f))
                    except Exception:  # noqa: BLE001 -- a worker that died
                        outcomes.append(("error", RuntimeError("a helper process died")))
                os.waitpid(pid, 0)
            _dump(outcomes, w)


class Prefork:
    """A helper process (see the module's description); made by :func:`start`.

    Attributes
    ----------
    pid : int or None
        The helper's process id (None: everything runs in the caller).
    """

    def __init__(self, warm: Callable[[], object] | str | None = None,
                 fork: bool | None = None) -> None:
        self.pid: int | None = None
        self._w: IO[bytes] | None = None
        self._r: IO[bytes] | None = None
        if not (can_fork() if fork is None else fork):
            return
        r1, w1 = os.pipe()  # caller -> helper
        r2, w2 = os.pipe()  # helper -> caller
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)  # none before SIG_IGN
        pid = None
        try:
            pid = os.fork()
            if pid == 0:  # the helper
                try:
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
                    signal.signal(signal.SIGTERM, signal.SIG_DFL)
                    signal.pthread_sigmask(signal.SIG_SETMASK, old)
                    os.setpgid(0, 0)
                    os.close(w1)
                    os.close(r2)
                    _serve(r1, w2, warm)
                finally:
                    os._exit(0)
        except OSError:  # no fork (no memory, too many processes): work in the caller
            for fd in (r1, w1, r2, w2):
                os.close(fd)
            return
        finally:
            if pid != 0:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        with contextlib.suppress(OSError):  # set from both sides: no race with killpg
            os.setpgid(pid, pid)
        os.close(r1)
        os.close(w2)
        self.pid = pid
        self._w = os.fdopen(w1, "wb")
        self._r = os.fdopen(r2, "rb")

    def map(self, fn: Callable[[Any, Any], Any], common: Any, groups: Iterable[Any]) -> list[Any]:
        """``[fn(common, g) for g in groups]``, each group in its own process when the
        helper is there (``fn`` a module-level function, ``common`` and the groups
        picklable); the first exception a job raised is raised here.

        Parameters
        ----------
        fn : callable
            A module-level function ``fn(common, group)``.
        common : object
            What every job gets.
        groups : iterable
            One job each.

        Returns
        -------
        list
            The jobs' values, in order.
        """
        groups = list(groups)
        outcomes = request = None
        if self.pid is not None:
            try:
                request = pickle.dumps((fn, common, groups), protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 -- data that does not pickle: done here
                request = None
        if request is not None:
            assert self._w is not None and self._r is not None  # set with self.pid
            try:
                self._w.write(request)
                self._w.flush()
                outcomes = pickle.load(self._r)
            except (OSError, EOFError, pickle.UnpicklingError):  # the helper is gone
                self.close()
                outcomes = None
        if outcomes is None:
            outcomes = [_run(fn, common, g) for g in groups]
        for kind, value in outcomes:
            if kind == "error":
                raise value
        return [value for _, value in outcomes]

    def close(self) -> None:
        """End the helper and its workers (SIGKILL to their process group, then reaped):
        between requests they hold nothing, during one (the caller stopped waiting: an
        error, Ctrl-C) only files the caller discards."""
        if self.pid is None:
            return
        pid, self.pid = self.pid, None
        for f in (self._w, self._r):
            with contextlib.suppress(OSError):
                if f is not None:  # both are set with self.pid
                    f.close()
        with contextlib.suppress(OSError):
            os.killpg(pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError, OSError):
            os.waitpid(pid, 0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def start(warm: Callable[[], object] | str | None = None, fork: bool | None = None) -> Prefork:
    """Fork a helper now (where :func:`can_fork`; ``fork`` True/False forces the choice)
    that runs ``warm`` (a callable or ``"pkg.mod:name"``, e.g. heavy imports) and then
    waits for :meth:`Prefork.map`.

    Parameters
    ----------
    warm : callable or str, optional
        What the helper runs first.
    fork : bool, optional
        Force forking (True) or not (False).

    Returns
    -------
    Prefork
        The helper (a context manager).
    """
    return Prefork(warm=warm, fork=fork)
