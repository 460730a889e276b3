"""Exceptions of the runtime and the simulator, in one place.

Every error says what was wrong, with the value and where it came from. They all derive
from :class:`ServogenError`; those about bad arguments also derive from ``ValueError``.
"""

from __future__ import annotations


class ServogenError(Exception):
    """Base class of every servogen runtime/simulation error."""


class GainsError(ServogenError, ValueError):
    """A gain (or the sample time) is outside its valid range."""


class BoundsError(ServogenError, ValueError):
    """Parameter bounds are inconsistent (need ``L < l < m <= M < u < U``) or undefined."""


class CameraMisalignmentError(ServogenError, ValueError):
    """``|phi - phi'| >= pi/2``: ``R_phi' R_phi`` is not positive definite (35)."""


class SingularConfigurationError(ServogenError, ValueError):
    """A configuration at or near the singularity ``sin q2 = 0`` (``det J = 0``)."""


class UnreachableError(ServogenError, ValueError):
    """An image point whose robot-plane point lies outside the arm's reach."""


class WorkspaceError(ServogenError, ValueError):
    """The desired trajectory leaves the reachable, non-singular image region."""

    def __init__(self, message, t=None):
        super().__init__(message)
        self.t = t


class NonFiniteMeasurementError(ServogenError, ValueError):
    """A measurement (``q`` or ``y``) is NaN or infinite."""

    def __init__(self, message, index=None, t=None, signal=None):
        super().__init__(message)
        self.index, self.t, self.signal = index, t, signal


class DivergenceError(ServogenError, RuntimeError):
    """The closed loop diverged (image beyond its bound, or a non-finite torque)."""


class ScenarioError(ServogenError, ValueError):
    """A scenario file is invalid (unknown key, wrong type, bad value)."""
