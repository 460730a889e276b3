"""Desired image trajectories (the paper's section 4): ``y_d, y_d', y_d''`` at each sample;
and the joint references of the joint-space laws (:class:`JointSines`, and
:class:`FourierSeries` with its pure function :func:`fourier_series`, NumPy or CasADi).

Every trajectory has the same contract:

- ``reset(t0, y0)`` fixes the start (``y0`` is the measured image at ``t0``);
- ``evaluate(t, out)`` writes ``[y_d, y_d', y_d'']`` into the ``(3, 2)`` array ``out``;
- ``advance(t, T)`` moves its own state (if any) to ``t + T``;
- ``symbolic(t, xs, T)`` gives the same in CasADi (for the law graph):
  ``(y_d, y_d', y_d'', xs_next)`` with ``xs`` the trajectory state (``n_state`` values).

Pure numerics: this module knows nothing about robots or cameras.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from types import ModuleType
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import ScenarioError


class Trajectory:
    """Base class; subclasses implement ``evaluate`` and ``symbolic``."""

    n_state = 0

    def reset(self, t0: float, y0: ArrayLike) -> None:
        """Start the trajectory at time ``t0`` from the image ``y0``.

        Parameters
        ----------
        t0 : float
            The start time (s).
        y0 : array_like
            The image at the start (px).
        """
        self.t0 = float(t0)

    def advance(self, t: float, T: float) -> None:
        """Advance the trajectory's own state from ``t`` to ``t + T`` (stateless: no-op).

        Parameters
        ----------
        t : float
            The sample's time (s).
        T : float
            The control period (s).
        """

    def state(self) -> np.ndarray:
        """The trajectory state vector (empty for stateless trajectories).

        Returns
        -------
        numpy.ndarray
            ``n_state`` values.
        """
        return np.zeros(self.n_state)

    def __call__(self, t: float) -> np.ndarray:
        """Convenience: ``(y_d, y_d', y_d'')`` at ``t`` as a new ``(3, 2)`` array.

        Parameters
        ----------
        t : float
            The time (s).

        Returns
        -------
        numpy.ndarray
            ``(3, 2)``: ``y_d``, ``y_d'``, ``y_d''``.
        """
        out = np.empty((3, 2))
        self.evaluate(t, out)
        return out

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[y_d, y_d', y_d'']`` at ``t`` into the ``(3, 2)`` array ``out`` (a joint
        reference: ``[q_d, q_d', q_d'']``, ``(3, n)``).

        Parameters
        ----------
        t : float
            The time (s).
        out : numpy.ndarray
            Overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        raise NotImplementedError

    def symbolic(self, t: Any, xs: Any, T: Any) -> tuple[Any, Any, Any, Any]:
        """The same in CasADi: ``(y_d, y_d', y_d'', xs_next)`` at the symbol ``t``.

        Parameters
        ----------
        t : casadi.SX
            The time.
        xs : casadi.SX
            The trajectory's state (``n_state`` values).
        T : float or casadi.SX
            The control period (s).

        Returns
        -------
        tuple of casadi.SX
            ``(y_d, y_d', y_d'', xs_next)``.
        """
        raise NotImplementedError

    def initial(self, t0: float = 0.0) -> np.ndarray:
        """``y_d(t0)`` (before any reset: for inverse kinematics of the start).

        Parameters
        ----------
        t0 : float
            The start time (s).

        Returns
        -------
        numpy.ndarray
            ``y_d(t0)`` (px).
        """
        raise NotImplementedError

    def horizon(self) -> float | None:
        """Seconds after the start past which ``y_d`` takes no value it has not taken
        already (a period, or the end of a motion), or None (the whole run). A check of
        ``y_d`` over a run needs only ``[t0, t0 + horizon]``."""
        return None


@dataclass
class Circle(Trajectory):
    """Circle (52): ``y_d = c + r [sin(w t), -cos(w t)]`` (px).

    Parameters
    ----------
    center
        (2,) px, default (265, 185).
    radius
        px, default 60.
    omega
        rad/s, default 0.2.
    t0 : float
        The start time (s), set by ``reset``.
    """

    center: tuple[float, float] = (265.0, 185.0)
    radius: float = 60.0
    omega: float = 0.2
    t0: float = field(default=0.0, repr=False)

    def horizon(self) -> float:
        """One period, ``2 pi / |omega|`` (0 for a still circle).

        Returns
        -------
        float
            Seconds.
        """
        return 2 * math.pi / abs(self.omega) if self.omega else 0.0

    def initial(self, t0: float = 0.0) -> np.ndarray:
        return np.array([self.center[0] + self.radius * math.sin(self.omega * t0),
                         self.center[1] - self.radius * math.cos(self.omega * t0)])

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[y_d, y_d', y_d'']`` at ``t`` into ``out``.

        Parameters
        ----------
        t : float
            The time (s).
        out : numpy.ndarray
            ``(3, 2)``, overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        w, r = self.omega, self.radius
        s, c = math.sin(w * t), math.cos(w * t)
        out[0, 0] = self.center[0] + r * s  # (52)
        out[0, 1] = self.center[1] - r * c
        out[1, 0] = r * w * c
        out[1, 1] = r * w * s
        out[2, 0] = -r * w * w * s
        out[2, 1] = r * w * w * c
        return out

    def symbolic(self, t: Any, xs: Any, T: Any) -> tuple[Any, Any, Any, Any]:
        """The same in CasADi: ``(y_d, y_d', y_d'', xs_next)`` at the symbol ``t``.

        Parameters
        ----------
        t : casadi.SX
            The time.
        xs : casadi.SX
            The trajectory's state (empty for a circle).
        T : float
            The control period (s).

        Returns
        -------
        tuple of casadi.SX
            ``(y_d, y_d', y_d'', xs_next)``.
        """
        w, r = self.omega, self.radius
        s, c = ca.sin(w * t), ca.cos(w * t)
        yd = ca.vertcat(self.center[0] + r * s, self.center[1] - r * c)
        return yd, ca.vertcat(r * w * c, r * w * s), ca.vertcat(-r * w * w * s, r * w * w * c), xs


@dataclass
class Quintic(Trajectory):
    """Quintic point-to-point from ``y(t0)`` to ``y_f`` in ``t_f`` s, at rest at both ends.

    Parameters
    ----------
    y_f
        (2,) px, target image.
    t_f
        s, duration of the motion (held at ``y_f`` afterwards).
    y_start
        (2,) px or None; default the image at ``reset``.
    """

    y_f: tuple[float, float] = (300.0, 200.0)
    t_f: float = 5.0
    y_start: tuple[float, float] | None = None

    n_state = 2  # the start image y(t0), fixed at reset

    def __post_init__(self) -> None:
        if not (self.t_f > 0 and math.isfinite(self.t_f)):
            raise ScenarioError(f"trajectory quintic: t_f = {self.t_f!r} must be a finite "
                                "number > 0 (s)")
        self.t0 = 0.0
        self._y0: np.ndarray | None = (None if self.y_start is None
                                       else np.asarray(self.y_start, float).copy())
        self._yf = np.asarray(self.y_f, float).copy()

    def horizon(self) -> float:
        """``t_f``: held at ``y_f`` afterwards.

        Returns
        -------
        float
            Seconds.
        """
        return self.t_f

    def _start(self) -> np.ndarray:
        if self._y0 is None:
            raise ScenarioError("trajectory quintic: the start image is unknown before the run "
                                "starts; give y_start (or the scenario's y0)")
        return self._y0

    def initial(self, t0: float = 0.0) -> np.ndarray:
        return self._start().copy()

    def reset(self, t0: float, y0: ArrayLike) -> None:
        self.t0 = float(t0)
        if self.y_start is None:
            self._y0 = np.asarray(y0, float).copy()

    def state(self) -> np.ndarray:
        return self._start().copy()

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[y_d, y_d', y_d'']`` at ``t`` into ``out`` (after :meth:`reset`).

        Parameters
        ----------
        t : float
            The time (s).
        out : numpy.ndarray
            ``(3, 2)``, overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        tf = self.t_f
        tau = min(max((t - self.t0) / tf, 0.0), 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau * tau)
        pd = 30 * tau * tau * (1 - tau) ** 2 / tf
        pdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / (tf * tf)
        y0 = self._start()
        for i in range(2):
            d = self._yf[i] - y0[i]
            out[0, i] = y0[i] + d * p
            out[1, i] = d * pd
            out[2, i] = d * pdd
        return out

    def symbolic(self, t: Any, xs: Any, T: Any) -> tuple[Any, Any, Any, Any]:
        """The same in CasADi, the start image ``xs`` as the state.

        Parameters
        ----------
        t : casadi.SX
            The time.
        xs : casadi.SX
            The start image ``y(t0)`` (px).
        T : float
            The control period (s).

        Returns
        -------
        tuple of casadi.SX
            ``(y_d, y_d', y_d'', xs_next)``.
        """
        tf = self.t_f
        tau = ca.fmin(ca.fmax((t - self.t0) / tf, 0), 1)
        p = tau**3 * (10 - 15 * tau + 6 * tau * tau)
        pd = 30 * tau * tau * (1 - tau) ** 2 / tf
        pdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / (tf * tf)
        d = ca.DM(self._yf) - xs  # xs = y(t0)
        return xs + d * p, d * pd, d * pdd, xs


def velocity_field_rates(yd: Any, y_f: Any, k0: float, k1: float, eps: float,
                         lib: ModuleType = np) -> tuple[Any, Any]:
    """Velocity field (63) and its analytic derivative.

    ``y_d' = k1 (y_f - y_d) - k0 e/(|e| + eps)``, ``e = y_d - y_f`` (§9: ``y_d``, not
    ``y``), and ``y_d'' = -k1 y_d' - k0 [e'/(|e|+eps) - e (e.e')/(|e| (|e|+eps)^2)]``.

    Parameters
    ----------
    yd : array_like or casadi.SX
        The desired image ``y_d`` (px).
    y_f : array_like or casadi.DM
        The goal (px).
    k0, k1, eps : float
        The field's gains and smoothing (63).
    lib : module
        ``numpy`` or ``casadi`` (the functions used).

    Returns
    -------
    tuple
        ``(y_d', y_d'')``.
    """
    e = yd - y_f
    ne = lib.sqrt(e[0] * e[0] + e[1] * e[1])
    yd_d = k1 * (y_f - yd) - k0 * e / (ne + eps)  # (63)
    ed = yd_d
    ee = e[0] * ed[0] + e[1] * ed[1]
    if lib is np:
        corr = e * (ee / (ne * (ne + eps) ** 2)) if ne > 0 else 0.0 * e
    else:
        corr = e * ca.if_else(ne > 0, ee / (ne * (ne + eps) ** 2 + 1e-300), 0)
    yd_dd = -k1 * yd_d - k0 * (ed / (ne + eps) - corr)
    return yd_d, yd_dd


@dataclass
class VelocityField(Trajectory):
    """Velocity field (63) towards ``y_f``; ``y_d`` is its own state (Euler at the sample rate).

    Parameters
    ----------
    y_f
        (2,) px, goal.
    k0
        px/s, constant-speed part.
    k1
        1/s, linear part.
    eps
        px, smoothing of ``e/|e|``.
    """

    y_f: tuple[float, float] = (300.0, 200.0)
    k0: float = 10.0
    k1: float = 0.5
    eps: float = 5.0

    n_state = 2

    def __post_init__(self) -> None:
        self._yf = np.asarray(self.y_f, float).copy()
        self._yd: np.ndarray | None = None  # y_d, set by reset
        self.t0 = 0.0

    def initial(self, t0: float = 0.0) -> np.ndarray:
        raise ScenarioError("trajectory velocity_field starts at the measured image: give the "
                            "scenario's y0")

    def reset(self, t0: float, y0: ArrayLike) -> None:
        self.t0 = float(t0)
        self._yd = np.asarray(y0, float).copy()

    def _state(self) -> np.ndarray:
        if self._yd is None:
            raise ScenarioError("trajectory velocity_field: its state y_d is set by "
                                "reset(t0, y0), the measured image")
        return self._yd

    def state(self) -> np.ndarray:
        return self._state().copy()

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[y_d, y_d', y_d'']`` of the current state into ``out``.

        Parameters
        ----------
        t : float
            The time (s; the field is autonomous).
        out : numpy.ndarray
            ``(3, 2)``, overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        yd = self._state()
        yd_d, yd_dd = velocity_field_rates(yd, self._yf, self.k0, self.k1, self.eps)
        out[0] = yd
        out[1] = yd_d
        out[2] = yd_dd
        return out

    def advance(self, t: float, T: float) -> None:
        yd = self._state()
        yd_d, _ = velocity_field_rates(yd, self._yf, self.k0, self.k1, self.eps)
        yd += T * yd_d  # in place: the state

    def symbolic(self, t: Any, xs: Any, T: Any) -> tuple[Any, Any, Any, Any]:
        """The same in CasADi, the state ``y_d`` advanced by one Euler step of ``T``.

        Parameters
        ----------
        t : casadi.SX
            The time.
        xs : casadi.SX
            The state ``y_d`` (px).
        T : float
            The control period (s).

        Returns
        -------
        tuple of casadi.SX
            ``(y_d, y_d', y_d'', xs_next)``.
        """
        yd_d, yd_dd = velocity_field_rates(xs, ca.DM(self._yf), self.k0, self.k1, self.eps, lib=ca)
        return xs, yd_d, yd_dd, xs + T * yd_d


@dataclass
class JointSines(Trajectory):
    """A smooth joint reference, one sine per joint:
    ``q_d = offset + amplitude sin(2 pi frequency t)`` (rad, or m for a prismatic joint).

    Parameters
    ----------
    offset, amplitude, frequency : float or sequence
        One value per joint, or one for all (rad or m; Hz for ``frequency``).

    Notes
    -----
    ``evaluate(t, out)`` writes ``[q_d, q_d', q_d'']`` into the ``(3, n)`` array ``out``;
    the joint-space laws take the same values from their ``prm``
    (:func:`servogen.control.laws.joint.joint_reference`).
    """

    offset: float | Sequence[float] = 0.0
    amplitude: float | Sequence[float] = 0.2
    frequency: float | Sequence[float] = 0.2
    space = "joint"

    def _arrays(self, n: int | None = None) -> list[np.ndarray]:
        vals = [np.atleast_1d(np.asarray(v, float)).ravel()
                for v in (self.offset, self.amplitude, self.frequency)]
        n = n or max(v.size for v in vals)
        return [np.full(n, v[0]) if v.size == 1 else v for v in vals]

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[q_d, q_d', q_d'']`` at ``t`` into ``out``.

        Parameters
        ----------
        t : float
            The time (s).
        out : numpy.ndarray
            ``(3, n)``, overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        q0, A, f = self._arrays(out.shape[1])
        w = 2 * math.pi * f
        s, c = np.sin(w * t), np.cos(w * t)
        out[0], out[1], out[2] = q0 + A * s, A * w * c, -A * w * w * s
        return out

    def initial(self, t0: float = 0.0) -> np.ndarray:
        """``q_d(t0)``.

        Parameters
        ----------
        t0 : float
            The time (s).

        Returns
        -------
        numpy.ndarray
            ``q_d(t0)``.
        """
        q0, A, f = self._arrays()
        return q0 + A * np.sin(2 * math.pi * f * t0)


def fourier_basis(t: Any, base_frequency: Any, K: int,
                  lib: ModuleType = np) -> tuple[Any, Any, Any]:
    """The linear maps of a finite Fourier series: ``q = q0 + Pq [a, b]^T`` per joint.

    Parameters
    ----------
    t : float or array_like, shape (N,); or a CasADi scalar (``lib=casadi``)
        Times, s.
    base_frequency : float (or a CasADi scalar)
        ``f`` in Hz (``w = 2 pi f``).
    K : int
        Number of harmonics.
    lib : module
        ``numpy`` (default) or ``casadi``.

    Returns
    -------
    Pq, Pv, Pa
        Each ``(N, 2K)`` (one row for CasADi): ``q_j(t) = q0_j + Pq @ [a_j, b_j]``,
        ``q'_j = Pv @ [a_j, b_j]``, ``q''_j = Pa @ [a_j, b_j]``.
    """
    tt: Any
    k: Any
    cat: Callable[[list[Any]], Any]
    if lib is np:
        tt, k = np.asarray(t, float).reshape(-1, 1), np.arange(1, K + 1)[None, :]
        cat = np.hstack
    else:
        tt, k = t, ca.DM(np.arange(1, K + 1)).T
        cat = lambda parts: ca.horzcat(*parts)  # noqa: E731
    wk = 2.0 * math.pi * base_frequency * k
    s, c = lib.sin(tt * wk), lib.cos(tt * wk)
    return cat([s / wk, -c / wk]), cat([c, s]), cat([-s * wk, c * wk])


def fourier_series(t: Any, base_frequency: Any, q0: Any, a: Any, b: Any,
                   lib: ModuleType = np) -> tuple[Any, Any, Any]:
    """Positions, velocities and accelerations of a finite Fourier series per joint
    (Swevers, Ganseman, Tukel, De Schutter and Van Brussel 1997), ``w = 2 pi f``::

        q_j(t)   = q0_j + sum_k ( a_jk/(w k) sin(w k t) - b_jk/(w k) cos(w k t) )
        q'_j(t)  =        sum_k ( a_jk cos(w k t) + b_jk sin(w k t) )
        q''_j(t) =        sum_k ( -a_jk w k sin(w k t) + b_jk w k cos(w k t) )

    periodic with period ``1/f``, mean ``q0`` over a period; at rest at ``t = 0`` when
    ``sum_k a_jk = 0`` and ``sum_k k b_jk = 0``.

    Parameters
    ----------
    t : float or array_like
        Shape (N,); or a CasADi scalar (``lib=casadi``).
    base_frequency : float
        (or a CasADi scalar), Hz.
    q0 : array_like
        Shape (n,) (CasADi: a column).
    a, b : array_like, shape (n, K) (CasADi: matrices)
        Coefficients of ``cos`` and ``sin`` in ``q'`` (velocity amplitudes).
    lib : module
        ``numpy`` (default) or ``casadi`` (the same expression as a graph).

    Returns
    -------
    q, qd, qdd
        NumPy: shape ``(n,)`` for a scalar ``t``, else ``(N, n)``. CasADi: columns ``(n, 1)``.
    """
    if lib is not np:
        ab = ca.horzcat(a, b)                           # (n, 2K)
        Pq, Pv, Pa = fourier_basis(t, base_frequency, a.shape[1], lib)
        return q0 + ca.mtimes(ab, Pq.T), ca.mtimes(ab, Pv.T), ca.mtimes(ab, Pa.T)
    a = np.atleast_2d(np.asarray(a, float))
    b = np.atleast_2d(np.asarray(b, float))
    q0 = np.asarray(q0, float).reshape(1, -1)
    ab = np.hstack([a, b]).T                            # (2K, n)
    Pq, Pv, Pa = fourier_basis(t, base_frequency, a.shape[1])
    q, qd, qdd = q0 + Pq @ ab, Pv @ ab, Pa @ ab
    if np.ndim(t) == 0:
        return q[0], qd[0], qdd[0]
    return q, qd, qdd


def fourier_coefficients(base_frequency: float, q0: ArrayLike, a: ArrayLike, b: ArrayLike
                         ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``(f, q0, a, b)`` as a float and arrays ``(n,)``, ``(n, K)``, ``(n, K)``, checked:
    a ``ValueError`` naming the value otherwise.

    Parameters
    ----------
    base_frequency : float
        ``f`` (Hz).
    q0 : array_like
        One offset per joint.
    a, b : array_like
        ``(n, K)`` coefficients.

    Returns
    -------
    tuple
        ``(f, q0, a, b)``.
    """
    for name, x in (("a", a), ("b", b)):
        if isinstance(x, (list, tuple)) and len({len(r) if isinstance(r, (list, tuple)) else -1
                                                 for r in x}) > 1:
            lengths = [len(r) if isinstance(r, (list, tuple)) else 1 for r in x]
            raise ValueError(f"{name} has rows of {lengths} values: give one row of K coefficients "
                             "per joint, every row the same length")
    try:
        f = float(base_frequency)
        q0 = np.asarray(q0, float).reshape(-1)
        a, b = (np.atleast_2d(np.asarray(x, float)) for x in (a, b))
    except (TypeError, ValueError) as e:
        raise ValueError(f"base_frequency, q0, a and b must be numbers and lists of numbers ({e})") from None
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"base_frequency = {f!r} must be a positive number (Hz)")
    if a.ndim != 2 or a.shape != b.shape or a.shape[0] != q0.size or a.shape[1] < 1:
        raise ValueError(f"a {a.shape}, b {b.shape} and q0 ({q0.size},) must be (n, K), (n, K) "
                         "and (n,) with K >= 1")
    if not (np.isfinite(a).all() and np.isfinite(b).all() and np.isfinite(q0).all()):
        raise ValueError("a, b and q0 must be finite numbers")
    return f, q0, a, b


@dataclass
class FourierSeries(Trajectory):
    """A joint reference that is a finite Fourier series per joint
    (:func:`fourier_series`; the excitation trajectories of ``servogen excite``).

    Parameters
    ----------
    base_frequency : float
        The series' base frequency ``f`` (Hz).
    q0 : sequence
        One offset per joint (rad or m).
    a, b
        n rows of K coefficients (rad/s or m/s).

    Notes
    -----
    ``evaluate(t, out)`` writes ``[q_d, q_d', q_d'']`` into the ``(3, n)`` array ``out``;
    the joint-space laws take the same values from their ``prm``
    (:func:`servogen.control.laws.joint.joint_reference`, with ``lib=casadi``).
    """

    base_frequency: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    space = "joint"

    def __post_init__(self) -> None:
        try:
            self.base_frequency, self.q0, self.a, self.b = fourier_coefficients(
                self.base_frequency, self.q0, self.a, self.b)
        except ValueError as e:
            raise ScenarioError(f"fourier reference: {e}") from None

    @property
    def n(self) -> int:
        return int(self.q0.size)

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])

    def horizon(self) -> float:
        """One period, ``1 / base_frequency``.

        Returns
        -------
        float
            Seconds.
        """
        return 1.0 / self.base_frequency

    def evaluate(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write ``[q_d, q_d', q_d'']`` at ``t`` into ``out``.

        Parameters
        ----------
        t : float
            The time (s).
        out : numpy.ndarray
            ``(3, n)``, overwritten.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        out[0], out[1], out[2] = fourier_series(float(t), self.base_frequency, self.q0, self.a, self.b)
        return out

    def initial(self, t0: float = 0.0) -> np.ndarray:
        return fourier_series(float(t0), self.base_frequency, self.q0, self.a, self.b)[0]


def make_trajectory(spec: Mapping[str, Any]) -> Trajectory:
    """Build a trajectory from a mapping ``{"kind": "circle"|"quintic"|"velocity_field", ...}``.

    Parameters
    ----------
    spec : dict
        ``kind`` and the trajectory's parameters.

    Returns
    -------
    Trajectory
        The trajectory.
    """
    spec = dict(spec)
    kind = spec.pop("kind", "circle")
    kinds: dict[str, type[Circle] | type[Quintic] | type[VelocityField]] = {
        "circle": Circle, "quintic": Quintic, "velocity_field": VelocityField}
    if kind not in kinds:
        raise ScenarioError(f"unknown trajectory kind {kind!r}; expected one of {sorted(kinds)}")
    cls = kinds[kind]
    names = {f.name for f in fields(cls)} - {"t0"}
    for k in spec:
        if k not in names:
            raise ScenarioError(f"trajectory {kind!r}: unknown parameter {k!r}; expected "
                                f"{sorted(names)}")
    for k in ("center", "y_f", "y_start"):
        if k in spec and spec[k] is not None:
            spec[k] = tuple(float(v) for v in spec[k])
    return cls(**spec)
