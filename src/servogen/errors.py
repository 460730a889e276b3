"""Every exception servogen raises on purpose, in one hierarchy.

:class:`ServogenError` is the root: the CLI catches it and prints its message on one line
(exit code 2). Each subclass is one kind of user error, and also a ``ValueError``,
``FileNotFoundError`` or ``RuntimeError`` where that helps callers who catch the builtin.
Every message says what was wrong, with the value and where it came from, and what to do.

A run's outcome is a :class:`Status` (``"ok"``, ``"interrupted"``, ``"diverged"``...):
each error class that ends a run carries its status (the class attribute ``status``) and
:func:`status_of` reads it off any exception — the one place that decides a status.

This module imports nothing from servogen (everything else may import it).
"""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


class Status(enum.StrEnum):
    """How a run ended (a ``str``: ``Status.OK == "ok"``; the value is what results record).

    ``ok`` ran to the end; ``interrupted`` stopped by a stop request (SIGINT, SIGTERM),
    its samples kept; ``diverged`` the image beyond its bound; ``non-finite`` a NaN or
    infinite torque, plant state or measurement; ``singular`` a configuration at or near
    the singularity (or a start outside the reach, or a trajectory leaving the workspace);
    ``lost`` the rendered camera lost the marker; ``error`` anything else.
    """

    OK = "ok"
    INTERRUPTED = "interrupted"
    DIVERGED = "diverged"
    NON_FINITE = "non-finite"
    SINGULAR = "singular"
    LOST = "lost"
    ERROR = "error"


class ServogenError(Exception):
    """Root of every error servogen raises on purpose."""

    status = Status.ERROR  # the status of a run this error ends


def status_of(exc: BaseException) -> Status:
    """The :class:`Status` of a run ended by ``exc`` (any exception: ``error`` unless its
    class carries another ``status``).

    Parameters
    ----------
    exc : BaseException
        What ended the run.

    Returns
    -------
    Status
        The run's status.
    """
    st = getattr(type(exc), "status", None)
    return st if isinstance(st, Status) else Status.ERROR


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


class DescriptionFileError(InputFileError, DescriptionError):
    """A robot description that is not UTF-8 text or not TOML: both a bad input file and a
    bad description (callers may catch either)."""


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


class UnknownBackendError(ServogenError, ValueError):
    """A model backend servogen does not have (``compiled``, ``casadi``, ``sympy``)."""


class BackendMismatchError(ServogenError, RuntimeError):
    """A backend's own derivation disagrees with the generated model it serves (the
    manifest's layouts or functions): the model folder is stale or edited by hand."""


class InputError(ServogenError, ValueError):
    """A generated function was called with an input of the wrong shape or type."""


class ConversionError(ServogenError, ValueError):
    """An expression uses a function or a symbol the converter does not accept."""


class CompilerError(ServogenError, RuntimeError):
    """No C compiler, or the compiler failed (the message holds its full output)."""


class IdentificationError(ServogenError, ValueError):
    """Parameter identification or excitation design cannot proceed: bad data (missing
    columns, mismatched lengths, non-finite values, too few samples), a rank-deficient
    regressor (the message names the unexcited parameters) or a solver that failed."""


class UnsupportedRobotError(ServogenError, ValueError):
    """The robot has no such model (e.g. the image-space model needs a two-joint planar arm)."""


class NotImagePlanar(UnsupportedRobotError):
    """The image-space model exists only for two-joint planar arms."""


# -- workspace and closed loop ----------------------------------------------------------

class SingularConfigurationError(ServogenError, ValueError):
    """A configuration at or near the singularity ``det J = 0`` (``index``, ``t``, ``q``:
    where it was met, when known).

    Parameters
    ----------
    message : str
        The one-line message.
    index : int, optional
        The sample.
    t : float, optional
        Its time (s).
    q : array_like, optional
        The joint angles.
    """

    status = Status.SINGULAR

    def __init__(self, message: str, index: int | None = None, t: float | None = None,
                 q: ArrayLike | None = None) -> None:
        super().__init__(message)
        self.index, self.t, self.q = index, t, q


class UnreachableError(ServogenError, ValueError):
    """An image point whose robot-plane point lies outside the arm's reach."""

    status = Status.SINGULAR


class WorkspaceError(ServogenError, ValueError):
    """The desired trajectory leaves the reachable, non-singular image region.

    Parameters
    ----------
    message : str
        The one-line message.
    t : float, optional
        The first time (s) where the trajectory leaves.
    """

    status = Status.SINGULAR

    def __init__(self, message: str, t: float | None = None) -> None:
        super().__init__(message)
        self.t = t


class NonFiniteMeasurementError(ServogenError, ValueError):
    """A measurement (``q`` or ``y``) is NaN or infinite.

    Parameters
    ----------
    message : str
        The one-line message.
    index : int, optional
        The sample.
    t : float, optional
        Its time (s).
    signal : str, optional
        Which measurement (``"q"``, ``"y"``).
    """

    status = Status.NON_FINITE

    def __init__(self, message: str, index: int | None = None, t: float | None = None,
                 signal: str | None = None) -> None:
        super().__init__(message)
        self.index, self.t, self.signal = index, t, signal


class DivergenceError(ServogenError, RuntimeError):
    """The closed loop diverged (the image beyond its bound)."""

    status = Status.DIVERGED


class NonFiniteError(DivergenceError):
    """A torque or the plant state became NaN or infinite during a run."""

    status = Status.NON_FINITE


class MarkerLostError(DivergenceError):
    """The rendered camera's frame shows no marker: the run ends with status ``lost``,
    keeping its samples."""

    status = Status.LOST


class StopRequested(ServogenError):
    """A stop request (SIGINT, SIGTERM) ended work before it had anything to keep (a run's
    set-up, a sweep's check); work that has results ends with status ``interrupted``."""

    status = Status.INTERRUPTED


class RenderingError(ServogenError, RuntimeError):
    """Offscreen rendering is unavailable (the message names the packages to install)."""


class SchedulerError(ServogenError, ConnectionError):
    """A Dask scheduler cannot be reached."""
