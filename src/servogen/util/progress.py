"""A progress line for a step that takes more than a second, and nothing for one that does not.

``with step("panda: deriving", out):`` prints ``panda: deriving ...`` to ``out`` once the
step has run for :data:`AFTER` seconds (from a timer thread; the step itself is not
interrupted), so quick steps stay silent and a long one says what it is doing while it
runs. ``out=None`` prints nothing.
"""

from __future__ import annotations

import contextlib
import threading

AFTER = 1.0
"""Seconds a step runs before its progress line appears."""


@contextlib.contextmanager
def step(what: str, out=None, after: float = AFTER):
    """Print ``"<what> ..."`` to ``out`` if the block is still running after ``after`` s."""
    if out is None:
        yield
        return
    lock, done = threading.Lock(), [False]

    def say():
        with lock:
            if not done[0]:
                print(f"{what} ...", file=out, flush=True)

    timer = threading.Timer(after, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with lock:
            done[0] = True
        timer.cancel()


__all__ = ["AFTER", "step"]
