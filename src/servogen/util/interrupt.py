"""Stopping long work cleanly on SIGINT or SIGTERM: :func:`interruptible`.

``with interruptible() as stop:`` replaces the SIGINT and SIGTERM handlers by one that
only records the signal; the work checks ``stop.requested`` (or ``bool(stop)``) at
points where it can stop with consistent partial results (between chunks of a
simulation, between runs of a sweep), finishes them with status ``interrupted`` and the
caller exits with :attr:`StopRequest.exit_code` (128 + the signal number: 130 for
SIGINT, 143 for SIGTERM). A *second* signal while the first is being honoured raises
:class:`KeyboardInterrupt` at once (the user insists). The previous handlers come back
when the block ends. Outside the main thread signals cannot be caught: the block then
installs nothing and ``stop.requested`` stays False unless :meth:`StopRequest.request`
is called.

Work that has nothing to keep yet (a run's set-up, a long check) need not be handed the
request: :func:`honour_stop` raises :class:`~servogen.errors.StopRequested` when the
innermost active block's stop was asked for (:func:`current_stop`).

Knows nothing of what is being interrupted.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator, Sequence
from types import FrameType
from typing import Any

from servogen.errors import StopRequested

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_ACTIVE: list[StopRequest] = []  # the StopRequests of the interruptible() blocks now open, innermost last


class StopRequest:
    """A stop asked for by a signal (or by :meth:`request`).

    Attributes
    ----------
    signum : int or None
        The first signal received.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def requested(self) -> bool:
        """True once a stop was asked for."""
        return self.signum is not None

    def __bool__(self) -> bool:
        return self.requested

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask for a stop (as if ``signum`` had been received); a second request raises
        :class:`KeyboardInterrupt`.

        Parameters
        ----------
        signum : int
            The signal it stands for.
        """
        if self.signum is not None:
            raise KeyboardInterrupt(f"second stop request ({signal.Signals(signum).name})")
        self.signum = int(signum)

    @property
    def signame(self) -> str:
        """``"SIGINT"``, ``"SIGTERM"`` or ``""``."""
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @property
    def exit_code(self) -> int:
        """128 + the signal number (the shell's convention), or 0 with no stop."""
        return 128 + self.signum if self.signum is not None else 0


@contextlib.contextmanager
def interruptible(signals: Sequence[int] = SIGNALS) -> Iterator[StopRequest]:
    """Record SIGINT/SIGTERM in a :class:`StopRequest` for the duration of the block.

    Parameters
    ----------
    signals : sequence of int
        The signals recorded.

    Yields
    ------
    StopRequest
        The block's stop request.
    """
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous: dict[int, Any] = {}

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.request(signum)

    _ACTIVE.append(stop)
    try:
        for s in signals:
            previous[s] = signal.signal(s, handler)
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _ACTIVE.remove(stop)


def current_stop() -> StopRequest | None:
    """The :class:`StopRequest` of the innermost open :func:`interruptible` block (in the
    main thread), or None.

    Returns
    -------
    StopRequest or None
        The request.
    """
    return _ACTIVE[-1] if _ACTIVE else None


def honour_stop(what: str = "the work") -> None:
    """Raise :class:`~servogen.errors.StopRequested` if the current stop was asked for.

    Cheap (a list look-up): call it every few thousand iterations of a long loop that
    keeps nothing (``what`` names it in the message).

    Parameters
    ----------
    what : str
        What is stopped, for the message.

    Raises
    ------
    StopRequested
        A stop was asked for.
    """
    stop = current_stop()
    if stop is not None and stop.requested:
        raise StopRequested(f"interrupted by {stop.signame or 'a stop request'} during {what}")
