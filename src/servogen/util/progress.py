"""Progress on a terminal, one definition for every long piece of work.

- :func:`progress_bar`: a `tqdm <https://tqdm.github.io>`_ bar on standard error for
  counted work (the simulator's samples, the sweep's runs), or None (callers write
  ``if bar is not None: bar.update(n)``). ``enabled=None`` decides by itself: on a
  terminal, and only for work above ``auto_above`` units (a short run shows nothing).
- :func:`step`: ``with step("panda: deriving", out):`` prints ``panda: deriving ...`` to
  ``out`` once the step has run for :data:`AFTER` seconds (from a timer thread; the step
  itself is not interrupted), so quick steps stay silent and a long one says what it is
  doing while it runs. ``out=None`` prints nothing.

Knows nothing of what progresses.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from tqdm import tqdm

AFTER = 1.0
"""Seconds a step runs before its progress line appears."""


def progress_bar(enabled: bool | None, total: int, desc: str, unit: str = "it",
                 initial: int = 0, auto_above: int = 0, leave: bool = True,
                 postfix: str | None = None) -> tqdm[Any] | None:
    """A tqdm bar, or None.

    Parameters
    ----------
    enabled : bool or None
        True: always; False: never; None: when standard error is a terminal and ``total >
        auto_above``.
    total : int
        Units of the whole work.
    desc : str
        The bar's label.
    unit : str
        What a unit is (``"sample"``, ``"run"``).
    initial : int
        Units already done (a resumed sweep).
    auto_above : int
        See ``enabled``.
    leave : bool
        Keep the finished bar on the screen.
    postfix : str or None
        Text after the counts (e.g. ``"failed 0"``).

    Returns
    -------
    tqdm.tqdm or None
        The bar (None when disabled).
    """
    if enabled is None:
        enabled = sys.stderr.isatty() and total > auto_above
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
               unit_scale=unit == "sample", leave=leave)
    if postfix:
        bar.set_postfix_str(postfix, refresh=False)
    return bar


@contextlib.contextmanager
def step(what: str, out: TextIO | None = None, after: float = AFTER) -> Iterator[None]:
    """Print ``"<what> ..."`` to ``out`` if the block is still running after ``after`` s.

    Parameters
    ----------
    what : str
        The step's name.
    out : file object or None
        Where the line goes (None: silent).
    after : float
        Seconds before the line appears.

    Yields
    ------
    None
        The block runs while the timer waits.
    """
    if out is None:
        yield
        return
    lock, done = threading.Lock(), [False]

    def say() -> None:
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


__all__ = ["AFTER", "progress_bar", "step"]
