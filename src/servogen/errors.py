"""Every exception servogen raises on purpose, in one hierarchy.

:class:`ServogenError` is the root: the CLI catches it and prints its message on one line
(exit code 2). Each subclass is one kind of user error, and also a ``ValueError``,
``FileNotFoundError`` or ``RuntimeError`` where that helps callers who catch the builtin.
Every message says what was wrong, with the value and where it came from, and what to do.

This module imports nothing from servogen (everything else may import it).
"""

from __future__ import annotations


class ServogenError(Exception):
    """Root of every error servogen raises on purpose."""


# -- inputs: files, descriptions, scenarios, gains --------------------------------------

class InputFileError(ServogenError, ValueError):
    """A file that cannot be read or parsed (not UTF-8 text, not TOML/URDF, unreadable)."""


class OutputError(ServogenError, OSError):
    """A result cannot be written (the folder cannot be created or is not writable)."""


class BadNameError(ServogenError, ValueError):
    """A name that would become a C symbol or a file name is not a safe identifier
    (:func:`servogen.util.names.check_name`)."""


class DescriptionError(ServogenError, ValueError):
    """A robot description is malformed; the message names the field and the value."""


class ScenarioError(ServogenError, ValueError):
    """A scenario file is invalid (unknown key, wrong type, bad value)."""


class SweepSpecError(ServogenError, ValueError):
    """A sweep specification is invalid (unknown key, bad value, empty axis)."""


class GainsError(ServogenError, ValueError):
    """A gain (or the sample time) is outside its valid range."""


class BoundsError(ServogenError, ValueError):
    """Parameter bounds are inconsistent (need ``L < l < m <= M < u < U``) or undefined."""


class CameraError(ServogenError, ValueError):
    """Camera parameters outside their valid range (non-positive focal length, ...)."""


class CameraMisalignmentError(CameraError):
    """``|phi - phi'| >= pi/2``: ``R_phi' R_phi`` is not positive definite (35)."""


# -- models and code generation ---------------------------------------------------------

class ModelNotFound(ServogenError, FileNotFoundError):
    """No generated artifacts for the requested robot."""


class InputError(ServogenError, ValueError):
    """A generated function was called with an input of the wrong shape or type."""


class ConversionError(ServogenError, ValueError):
    """An expression uses a function or a symbol the converter does not accept."""


class CompilerError(ServogenError, RuntimeError):
    """No C compiler, or the compiler failed (the message holds its full output)."""


class UnsupportedRobotError(ServogenError, ValueError):
    """The robot has no such model (e.g. the image-space model needs a two-joint planar arm)."""


class NotImagePlanar(UnsupportedRobotError):
    """The image-space model exists only for two-joint planar arms."""


# -- workspace and closed loop ----------------------------------------------------------

class SingularConfigurationError(ServogenError, ValueError):
    """A configuration at or near the singularity ``det J = 0`` (``index``, ``t``, ``q``:
    where it was met, when known)."""

    def __init__(self, message, index=None, t=None, q=None):
        super().__init__(message)
        self.index, self.t, self.q = index, t, q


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
    """The closed loop diverged (the image beyond its bound)."""


class NonFiniteError(DivergenceError):
    """A torque or the plant state became NaN or infinite during a run."""


class MarkerLostError(DivergenceError):
    """The rendered camera's frame shows no marker: the run ends with status ``lost``,
    keeping its samples."""


class RenderingError(ServogenError, RuntimeError):
    """Offscreen rendering is unavailable (the message names the packages to install)."""


class SchedulerError(ServogenError, ConnectionError):
    """A Dask scheduler cannot be reached."""
