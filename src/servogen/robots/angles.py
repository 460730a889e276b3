"""The one snapping rule for fixed angles: within a tolerance of a multiple of pi/2 is that multiple.

Robot files write a right angle as ``1.5708``, ``1.57079632679`` or
``1.5707963267948966``; all three mean pi/2. An angle within ``tolerance`` (default
:data:`SNAP_TOLERANCE`, 1e-4 rad) of ``k pi/2`` is replaced by ``k pi/2`` when a chain is
built (:func:`~servogen.robots.urdf.load_urdf`, :func:`~servogen.robots.description.chain_from_description`),
and the chain records the tolerance and every angle that moved
(``Chain.snap_tolerance``, ``Chain.snapped``; the generated manifest's ``angles``). Then
the derivation sees exact right angles (cosines and sines 0 and +-1, structural zeros
stay zero) and handles every other angle numerically. A tolerance of 0 turns snapping
off: only the floating-point multiples of pi/2 themselves (0, ``math.pi / 2``,
``-math.pi``, within :data:`ULPS` units in the last place) count as right angles.

This module knows nothing of chains, files or SymPy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from servogen.errors import DescriptionError

SNAP_TOLERANCE = 1e-4
"""Default snapping tolerance (rad): a 1.5708 (4e-6 off) snaps, a 1.57 (8e-4 off) does not."""

ULPS = 4
"""How many units in the last place a float may be from ``k pi/2`` and still be ``k pi/2``
(``math.radians(90)``, ``3 * math.pi / 2`` and ``1.5 * math.pi`` all are)."""

HALF_PI = math.pi / 2


def quarter_turns(angle: float, tolerance: float = 0.0) -> int | None:
    """``k`` when ``angle`` is within ``tolerance`` (rad) of ``k pi/2``, else ``None``.

    With ``tolerance = 0`` only the floating-point value of ``k pi/2`` itself (within
    :data:`ULPS` units in the last place; for ``k = 0``, 0 itself) counts.

    Parameters
    ----------
    angle : float
        An angle (rad).
    tolerance : float
        The tolerance (rad).

    Returns
    -------
    int or None
        ``k``.
    """
    a = float(angle)
    if not math.isfinite(a):
        return None
    k = round(a / HALF_PI)
    ref = k * HALF_PI
    if abs(a - ref) <= max(float(tolerance), ULPS * math.ulp(ref) if k else 0.0):
        return int(k)
    return None


def quarter_turn_name(k: int) -> str:
    """``k pi/2`` written out: ``0``, ``pi/2``, ``-pi``, ``3*pi/2``.

    Parameters
    ----------
    k : int
        The number of quarter turns.

    Returns
    -------
    str
        The angle in words.
    """
    if k == 0:
        return "0"
    num, den = (k // 2, "") if k % 2 == 0 else (k, "/2")
    coef = {1: "", -1: "-"}.get(num, f"{num}*")
    return f"{coef}pi{den}"


def check_tolerance(tolerance: float | str) -> float:
    """``tolerance`` as a float in ``[0, pi/4)``, or a :class:`DescriptionError` saying what to give.

    Parameters
    ----------
    tolerance : float
        The snapping tolerance (rad).

    Returns
    -------
    float
        The tolerance.
    """
    try:
        t = float(tolerance)
    except (TypeError, ValueError):
        raise DescriptionError(f"snap tolerance {tolerance!r} is not a number; give radians, e.g. 1e-4 (0: off)") from None
    if not (0.0 <= t < math.pi / 4):
        raise DescriptionError(f"snap tolerance {tolerance!r} rad is out of range; allowed: 0 (off) <= tolerance < pi/4")
    return t


def snap_option(tolerance: float) -> tuple[str, ...]:
    """The ``servogen generate`` options that ask for ``tolerance`` (none for the default).

    Parameters
    ----------
    tolerance : float
        The snapping tolerance (rad).

    Returns
    -------
    tuple of str
        The options.
    """
    t = float(tolerance)
    if t == SNAP_TOLERANCE:
        return ()
    return ("--no-snap",) if t == 0 else ("--snap-tolerance", repr(t))


class Snapper:
    """Applies the rule to the angles of one chain and records what moved.

    ``snapper(angle, where)`` returns ``k pi/2`` when ``angle`` is within the tolerance
    of it (else ``angle`` unchanged); every angle that changed is listed in
    :attr:`snapped` as ``"<where>: <written> -> <k pi/2>"``.

    Parameters
    ----------
    tolerance : float
        The snapping tolerance (rad; 0: only exact multiples).
    """

    def __init__(self, tolerance: float = SNAP_TOLERANCE):
        self.tolerance = check_tolerance(tolerance)
        self.snapped: list[str] = []

    def __call__(self, angle: float, where: str) -> float:
        """``k pi/2`` when ``angle`` is within the tolerance of it, else ``angle``; a change is
        recorded in ``snapped``.

        Parameters
        ----------
        angle : float
            The angle (rad).
        where : str
            Where it is written, for the record (``"links[2] alpha"``).

        Returns
        -------
        float
            The angle to use.
        """
        a = float(angle)
        k = quarter_turns(a, self.tolerance)
        if k is None:
            return a
        out = k * HALF_PI
        if out != a:
            self.snapped.append(f"{where}: {a!r} -> {quarter_turn_name(k)}")
        return out

    def rpy(self, rpy: Sequence[float], where: str) -> tuple[float, float, float]:
        """The three angles of an ``rpy`` triple, each snapped.

        Parameters
        ----------
        rpy : sequence of float
            Roll, pitch, yaw (rad).
        where : str
            Where they are written.

        Returns
        -------
        tuple of float
            The angles to use.
        """
        r, p, y = (self(a, f"{where} rpy[{i}]") for i, a in enumerate(rpy))
        return r, p, y


__all__ = ["SNAP_TOLERANCE", "ULPS", "Snapper", "check_tolerance", "quarter_turn_name", "quarter_turns",
           "snap_option"]
