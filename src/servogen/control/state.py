"""The controller's explicit state and its configuration (docs/runtime.md, "State").

:class:`ControllerState` is the state table of docs/runtime.md with its packed layout
(matrices column-major), the layout every evaluation path of the law uses.
:class:`ControllerConfig` is everything fixed at construction: the nominal camera, gains,
bounds, sample time, initial estimate and options. Pure data: no CasADi, no model, no
evaluation (that is :mod:`servogen.control.law` and :mod:`servogen.control.controller`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from servogen.camera_layout import CAMERA_NAMES, camera_problem
from servogen.control.bounds import Bounds
from servogen.control.gains import Gains, check_sample_time
from servogen.errors import BoundsError, CameraError, GainsError
from servogen.layout import Layout


def state_layout(p: int) -> Layout:
    """The law's packed state (docs/runtime.md, "State"): one :class:`~servogen.layout.Layout`
    for ``p`` base parameters (matrices column-major).

    Parameters
    ----------
    p : int
        The number of base parameters.

    Returns
    -------
    servogen.layout.Layout
        The layout.
    """
    return Layout.of(
        ("y_hat", (2,), "observer estimate of y"),
        ("w", (2,), "integral of z = y - y_hat"),
        ("sigma", (2,), "integral sliding state (22)"),
        ("F_f", (2,), "W(s) F_c"),
        ("P_f", (2, p), "W(s) Y_P, 2 x p column-major"),
        ("N_f", (2, p), "W(s) Y_N, 2 x p column-major"),
        ("Z", (p, p), "memory matrix, p x p column-major"),
        ("b", (p,), "memory vector"),
        ("theta_hat", (p,), "parameter estimate"),
        ("s0", (2,), "s_d at t0 (26)"),
        ("t0", (), "time of init"))


@dataclass
class ControllerState:
    """Explicit controller state (docs/runtime.md, table "State").

    ``y_hat, w, sigma`` observer and sliding states; ``F_f, P_f, N_f`` the filters
    ``W(s) F_c, W(s) Y_P, W(s) Y_N``; ``Z, b`` the memory terms (46); ``theta_hat`` the
    estimate; ``s0`` and ``t0`` fixed at reset (26).

    Attributes
    ----------
    y_hat, w, sigma : numpy.ndarray
        The observer's and the sliding states.
    F_f, P_f, N_f : numpy.ndarray
        The filtered ``F_c``, ``Y_P``, ``Y_N``.
    Z, b : numpy.ndarray
        The memory terms (46).
    theta_hat : numpy.ndarray
        The parameter estimate.
    s0 : numpy.ndarray
        ``s(0)``, fixed at reset (26).
    t0 : float
        The start time (s).
    """

    y_hat: np.ndarray
    w: np.ndarray
    sigma: np.ndarray
    F_f: np.ndarray
    P_f: np.ndarray
    N_f: np.ndarray
    Z: np.ndarray
    b: np.ndarray
    theta_hat: np.ndarray
    s0: np.ndarray
    t0: float = 0.0

    def pack(self) -> np.ndarray:
        """All states in one vector (:func:`state_layout`): the law's ``x``.

        Returns
        -------
        numpy.ndarray
            ``x``.
        """
        return state_layout(self.theta_hat.size).pack(
            {f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def unpack(cls, x: ArrayLike, p: int) -> ControllerState:
        """The state held in the packed vector ``x`` (copies).

        Parameters
        ----------
        x : array_like
            The packed state.
        p : int
            The number of base parameters.

        Returns
        -------
        ControllerState
            The state.
        """
        return cls(**state_layout(p).unpack(x))

    @classmethod
    def zeros(cls, p: int) -> ControllerState:
        """An all-zero state.

        Parameters
        ----------
        p : int
            The number of base parameters.

        Returns
        -------
        ControllerState
            The state.
        """
        return cls.unpack(np.zeros(state_layout(p).size), p)


@dataclass(frozen=True)
class ControllerConfig:
    """What the law is built from, fixed at construction (validated).

    Parameters
    ----------
    camera
        Tuple of 8 floats, the *nominal* camera (layout ``CAMERA_NAMES``).
    gains : Gains
        The gains.
    bounds : Bounds
        One entry per base parameter (None for the non-adaptive law).
    T : float
        Sample time (s).
    theta_hat0
        Tuple of floats, ``theta_hat(t0)``.
    adaptive : bool
        False for the non-adaptive law (30).
    theta_update
        {"implicit", "explicit"}; "explicit" only to show why §8 is needed.
    singular_tol : float
        ``|det J| / (l1 r) < singular_tol`` is a singular configuration.
    """

    camera: tuple[float, ...]
    gains: Gains
    bounds: Bounds | None
    T: float
    theta_hat0: tuple[float, ...]
    adaptive: bool = True
    theta_update: str = "implicit"
    singular_tol: float = 0.02

    def __post_init__(self) -> None:
        cam = camera_vector(self.camera)
        object.__setattr__(self, "camera", tuple(cam.tolist()))
        if not isinstance(self.gains, Gains):
            raise GainsError(f"gains must be a Gains instance, got {type(self.gains).__name__}")
        object.__setattr__(self, "T", check_sample_time(self.T))
        th = np.array(self.theta_hat0, float).ravel()
        if self.bounds is None and not self.adaptive:
            pass  # the non-adaptive law (30) has no bounding term
        elif not isinstance(self.bounds, Bounds) or self.bounds.n != th.size:
            raise BoundsError(f"bounds must be Bounds for {th.size} parameters, got {self.bounds!r}")
        if not np.all(np.isfinite(th)):
            raise GainsError(f"theta_hat0 must be {th.size} finite values, got {th.tolist()}")
        object.__setattr__(self, "theta_hat0", tuple(th.tolist()))
        if self.theta_update not in ("implicit", "explicit"):
            raise GainsError(f"theta_update must be 'implicit' or 'explicit', got "
                             f"{self.theta_update!r}")
        object.__setattr__(self, "adaptive", bool(self.adaptive))
        tol = float(self.singular_tol)
        if not (math.isfinite(tol) and 0 <= tol < 1):
            raise GainsError(f"singular_tol = {self.singular_tol!r} must be in [0, 1)")
        object.__setattr__(self, "singular_tol", tol)

    @property
    def p(self) -> int:
        """Number of base parameters."""
        return len(self.theta_hat0)


class _HasVector(Protocol):
    """A camera object (:class:`servogen.sim.camera.Camera`): ``vector()`` gives ``cam``."""

    def vector(self) -> np.ndarray: ...


def camera_vector(camera: _HasVector | ArrayLike) -> np.ndarray:
    """The 8-vector ``cam`` (layout :data:`~servogen.camera_layout.CAMERA_NAMES`) from a
    camera object (with ``vector()``) or a sequence; raises :class:`CameraError`.

    Parameters
    ----------
    camera : servogen.sim.camera.Camera or sequence of float
        The camera.

    Returns
    -------
    numpy.ndarray
        ``cam``.
    """
    if hasattr(camera, "vector"):
        camera = camera.vector()
    try:
        cam = np.array(camera, dtype=float).ravel()
    except (TypeError, ValueError):
        raise CameraError(f"camera must be 8 numbers {CAMERA_NAMES}, got {camera!r}") from None
    if cam.size != len(CAMERA_NAMES):
        raise CameraError(f"camera must be 8 numbers {CAMERA_NAMES}, got {cam.tolist()}")
    problem = camera_problem(dict(zip(CAMERA_NAMES, cam.tolist())))
    if problem:
        raise CameraError(problem)
    return cam
