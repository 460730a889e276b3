"""The sampled-data adaptive IBVS controller (docs/runtime.md), one sample per ``step``.

:class:`Controller` is built from a generated model (``servogen.load(...)``), the
*nominal* camera, :class:`~servogen.runtime.gains.Gains`,
:class:`~servogen.runtime.bounds.Bounds`, a trajectory and the sample time ``T``. Its
state is the explicit :class:`ControllerState`; ``reset(t0, q0, y0)`` initialises it and
``step(t, q, y) -> tau`` evaluates (17)–(49) and advances it. The per-sample path works in
preallocated arrays and the model's ``FastFunction`` buffers. The non-adaptive law (30) is
the same controller with ``adaptive=False``.

Imports numpy only (and the model object it is given): never SymPy, never ``derive``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from servogen.runtime.adaptive import (
    bounding_term,
    explicit_theta_update,
    filter_coefficients,
    filtered_regressor,
    gershgorin_lower,
    implicit_theta_update,
    zeta_1_rule,
)
from servogen.runtime.bounds import Bounds
from servogen.runtime.errors import (
    GainsError,
    NonFiniteMeasurementError,
    SingularConfigurationError,
)
from servogen.runtime.gains import Gains, check_sample_time
from servogen.runtime.observer import observer_advance, observer_rates

CAMERA_FIELDS = ("alpha", "lam", "o3", "phi", "o1", "o2", "u0", "v0")


def camera_vector(camera):
    """The 8-vector ``[alpha, lambda, o3, phi, o1, o2, u0, v0]`` from a camera or sequence."""
    if hasattr(camera, "vector"):
        camera = camera.vector()
    cam = np.array(camera, dtype=float).ravel()
    if cam.size != 8 or not np.all(np.isfinite(cam)):
        raise ValueError(f"camera must be 8 finite values {CAMERA_FIELDS}, got {cam}")
    if not cam[2] > cam[1] > 0 or cam[0] <= 0:
        raise ValueError(f"camera needs alpha > 0 and o3 > lambda > 0, got {cam}")
    return cam


def rotation_phi(phi):
    """``R_phi = [[cos, sin], [sin, -cos]]`` (3); its own inverse."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, s], [s, -c]])


@dataclass
class ControllerState:
    """Explicit controller state (docs/runtime.md, table "State")."""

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

    @classmethod
    def zeros(cls, p):
        return cls(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros((2, p)),
                   np.zeros((2, p)), np.zeros((p, p)), np.zeros(p), np.zeros(p), np.zeros(2))

    def pack(self):
        """All states in one vector (matrices column-major), the whole-step layout."""
        parts = []
        for f in fields(self):
            v = getattr(self, f.name)
            parts.append(np.ravel(np.asarray(v, float), order="F"))
        return np.concatenate(parts)

    @classmethod
    def sizes(cls, p):
        return {"y_hat": 2, "w": 2, "sigma": 2, "F_f": 2, "P_f": 2 * p, "N_f": 2 * p,
                "Z": p * p, "b": p, "theta_hat": p, "s0": 2, "t0": 1}

    @classmethod
    def unpack(cls, x, p):
        out, i = {}, 0
        shapes = {"P_f": (2, p), "N_f": (2, p), "Z": (p, p)}
        for name, n in cls.sizes(p).items():
            v = np.asarray(x[i:i + n], float)
            if name in shapes:
                v = v.reshape(shapes[name], order="F")
            out[name] = float(v[0]) if name == "t0" else v.copy()
            i += n
        return cls(**out)


class Controller:
    """Adaptive (or non-adaptive) IBVS controller with velocity observer.

    Parameters
    ----------
    model : servogen model
        From ``servogen.load(...)``; needs ``jacobian``, ``regressor_y``,
        ``momentum_regressor_y``, ``regressor_n_y``.
    camera : Camera or sequence of 8
        The *nominal* camera ``[alpha, lambda, o3, phi', o1, o2, u0, v0]``.
    trajectory : servogen.runtime.trajectories.Trajectory
    gains : Gains, optional (ALGORITHM §10 defaults)
    bounds : Bounds, optional (default from ``model.theta_nominal``)
    T : float, sample time (s)
    theta_hat0 : array_like, optional; default ``theta_hat0_factor * model.theta_nominal``
    theta_hat0_factor : float, default 0.5
    adaptive : bool, False for the non-adaptive law (30)
    theta_update : {"implicit", "explicit"}; "explicit" only to show why §8 is needed
    singular_tol : float, a configuration with ``|sin q2| < singular_tol`` is an error
    """

    def __init__(self, model, camera, trajectory, gains=None, bounds=None, T=1e-3,
                 theta_hat0=None, theta_hat0_factor=0.5, adaptive=True,
                 theta_update="implicit", singular_tol=0.02):
        self.model = model
        self.cam = camera_vector(camera)
        self.trajectory = trajectory
        self.gains = gains if gains is not None else Gains()
        if not isinstance(self.gains, Gains):
            raise GainsError(f"gains must be a Gains instance, got {type(self.gains).__name__}")
        self.T = check_sample_time(T)
        self.adaptive = bool(adaptive)
        if theta_update not in ("implicit", "explicit"):
            raise ValueError(f"theta_update must be 'implicit' or 'explicit', got {theta_update!r}")
        self.theta_update = theta_update
        self.singular_tol = float(singular_tol)
        p = self.p = int(model.n_theta)
        if bounds is None:
            bounds = Bounds.from_nominal(model.theta_nominal, names=tuple(model.theta_names))
        if bounds.n != p:
            raise ValueError(f"bounds have {bounds.n} parameters, model has {p}")
        self.bounds = bounds
        if theta_hat0 is None:
            theta_hat0 = theta_hat0_factor * np.asarray(model.theta_nominal, float)
        self.theta_hat0 = np.array(theta_hat0, float).ravel()
        if self.theta_hat0.size != p or not np.all(np.isfinite(self.theta_hat0)):
            raise ValueError(f"theta_hat0 must be {p} finite values, got {self.theta_hat0}")
        g = self.gains
        self.Lz, self.Ly = g.diag("Lambda_z"), g.diag("Lambda_y")
        self.Kb, self.Kg, self.Kp = g.diag("K_beta"), g.diag("K_gamma"), g.diag("K_p")
        self.Gamma = g.diag("Gamma", p)
        self.rho = g.diag("rho", p)
        self.a_f, self.a_m, self.c_m = filter_coefficients(g.lambda_f, g.lam, self.T)
        self.R_nom = rotation_phi(self.cam[3])
        # generated functions, bound buffers
        self._jac = model.fast("jacobian")
        self._Ya = model.fast("regressor_y")
        self._YP = model.fast("momentum_regressor_y")
        self._YN = model.fast("regressor_n_y")
        self._Ya.inputs[3][:] = self.cam
        self._YP.inputs[2][:] = self.cam
        self._YN.inputs[2][:] = self.cam
        # workspace
        self.state = ControllerState.zeros(p)
        v2 = lambda: np.zeros(2)  # noqa: E731
        (self.z, self.s_d, self.yhat_d, self.yo_d, self.s, self.s1, self.sigma_d, self.yr_d,
         self.yr_dd, self.s_o, self.F_c, self.RF, self.tau, self._t2) = (v2() for _ in range(14))
        self.yd3 = np.zeros((3, 2))
        self.Y_f = np.zeros((2, p))
        self.YfTYf = np.zeros((p, p))
        self.P = np.zeros((p, p))
        self._App = np.zeros((p, p))
        self._Wpp = np.zeros((p, p))
        self.YaTso, self.YfTFf, self.G, self.f_b = (np.zeros(p) for _ in range(4))
        self._p1, self._p2, self._rhs = (np.zeros(p) for _ in range(3))
        self.zeta_1 = 0.0
        self.k = 0
        self._reset_done = False

    # ------------------------------------------------------------------ reset
    def reset(self, t0, q0, y0):
        """Initialise the state at ``t0`` from the measured ``q0`` (robot at rest) and ``y0``."""
        q0 = np.asarray(q0, float)
        y0 = np.asarray(y0, float)
        self._check_finite(q0, "q", 0, t0)
        self._check_finite(y0, "y", 0, t0)
        self._check_singular(q0, 0, t0)
        st = self.state
        for f in fields(st):
            v = getattr(st, f.name)
            if isinstance(v, np.ndarray):
                v.fill(0.0)
        st.y_hat[:] = y0
        st.theta_hat[:] = self.theta_hat0
        st.t0 = float(t0)
        self.trajectory.reset(t0, y0)
        self.trajectory.evaluate(t0, self.yd3)
        st.s0[:] = -self.yd3[1] + self.Ly * (y0 - self.yd3[0])  # (26), robot at rest
        self.k = 0
        self.zeta_1 = 0.0
        self._reset_done = True

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _check_finite(v, name, k, t):
        for x in v:
            if not math.isfinite(x):
                raise NonFiniteMeasurementError(
                    f"measurement {name} = {np.asarray(v).tolist()} is not finite at sample "
                    f"{k} (t = {t:.6g} s)", index=k, t=t, signal=name)

    def _check_singular(self, q, k, t):
        s2 = math.sin(q[1])
        if abs(s2) < self.singular_tol:
            raise SingularConfigurationError(
                f"configuration q = {np.asarray(q).tolist()} at sample {k} (t = {t:.6g} s) is "
                f"at or near the singularity: |sin q2| = {abs(s2):.3g} < {self.singular_tol:g}"
                " (det J ~ 0); start away from a stretched or folded arm")

    # ------------------------------------------------------------------ step
    def step(self, t, q, y):
        """Controller output ``tau_k`` for the sample ``(t_k, q_k, y_k)``; advances the state.

        Returns the internal ``tau`` array (copy it to keep it).
        """
        if not self._reset_done:
            raise RuntimeError("Controller.step called before reset(t0, q0, y0)")
        k = self.k
        if not (math.isfinite(q[0]) and math.isfinite(q[1])):
            self._check_finite(q, "q", k, t)
        if not (math.isfinite(y[0]) and math.isfinite(y[1])):
            self._check_finite(y, "y", k, t)
        if abs(math.sin(q[1])) < self.singular_tol:
            self._check_singular(q, k, t)
        g, st, T = self.gains, self.state, self.T
        yd3, t2 = self.yd3, self._t2
        self.trajectory.evaluate(t, yd3)
        yd, yd_d, yd_dd = yd3[0], yd3[1], yd3[2]
        np.multiply(st.s0, math.exp(-g.k * (t - st.t0)), out=self.s_d)  # (26)
        observer_rates(y, st.y_hat, st.w, yd, yd_d, self.s_d, self.Lz, self.Ly, g.k_d,
                       self.z, self.yhat_d, self.yo_d, t2)  # (17)-(20)
        s, s1, sigma_d, yr_d, yr_dd = self.s, self.s1, self.sigma_d, self.yr_d, self.yr_dd
        np.subtract(st.y_hat, yd, out=t2)
        t2 *= self.Ly  # Lambda_y (y_hat - y_d)
        np.subtract(self.yhat_d, yd_d, out=s)
        s += t2  # (24)
        np.subtract(s, self.s_d, out=s1)  # (25)
        np.multiply(self.Kb, s1, out=sigma_d)
        sigma_d += np.sign(s1)  # (29)
        np.subtract(yd_d, t2, out=yr_d)
        yr_d += self.s_d
        np.multiply(self.Kg, st.sigma, out=t2)
        yr_d -= t2  # (22)
        np.subtract(self.yhat_d, yd_d, out=t2)
        t2 *= self.Ly
        np.subtract(yd_dd, t2, out=yr_dd)
        np.multiply(self.s_d, g.k, out=t2)
        yr_dd -= t2
        np.multiply(self.Kg, sigma_d, out=t2)
        yr_dd -= t2  # (23)
        np.subtract(self.yo_d, yr_d, out=self.s_o)  # (31)
        s_o = self.s_o
        jac = self._jac
        jac.inputs[0][:] = q
        jac()
        J = jac.outputs[0]
        if self.adaptive:
            self._adaptive(q)
        else:
            np.multiply(self.Kp, s_o, out=self.F_c)
            self.F_c *= -1.0  # (30) = (33) with theta_hat = 0
        np.dot(self.R_nom, self.F_c, out=self.RF)
        np.dot(J.T, self.RF, out=self.tau)  # (36): tau = J^T R_phi' F_c
        # ---- advance to t_{k+1}
        self.trajectory.advance(t, T)
        observer_advance(st.y_hat, st.w, self.yhat_d, self.z, T)
        np.multiply(sigma_d, T, out=t2)
        st.sigma += t2
        if self.adaptive:
            self._advance_adaptive()
        self.k = k + 1
        return self.tau

    def _adaptive(self, q):
        g, st = self.gains, self.state
        fa, fp, fn = self._Ya, self._YP, self._YN
        fa.inputs[0][:] = q
        fa.inputs[1][:] = self.yr_d
        fa.inputs[2][:] = self.yr_dd
        fa()
        fp.inputs[0][:] = q
        fp.inputs[1][:] = self.yhat_d
        fp()
        fn.inputs[0][:] = q
        fn.inputs[1][:] = self.yhat_d
        fn()
        Y_a, Y_P, Y_N = fa.outputs[0], fp.outputs[0], fn.outputs[0]
        Y_f = filtered_regressor(Y_P, st.P_f, st.N_f, g.lambda_f, self.Y_f)
        np.dot(Y_f.T, Y_f, out=self.YfTYf)
        np.multiply(self.YfTYf, g.zeta_0, out=self.P)
        self.P += st.Z  # P = Z + zeta_0 Y_f^T Y_f
        lmin = gershgorin_lower(self.P, self._Wpp, self._p1)
        np.dot(Y_a.T, self.s_o, out=self.YaTso)
        self.zeta_1 = z1 = zeta_1_rule(math.sqrt(float(np.dot(self.YaTso, self.YaTso))), lmin,
                                       g.alpha_1, g.alpha_2, g.eps_1, g.eps_2)  # (48)
        np.dot(Y_f.T, st.F_f, out=self.YfTFf)
        G = self.G
        np.dot(self.P, st.theta_hat, out=G)
        G -= st.b
        np.multiply(self.YfTFf, g.zeta_0, out=self._p1)
        G -= self._p1
        G *= z1
        G += self.YaTso  # G = Y_a^T s_o + zeta_1 (P theta_hat - b - zeta_0 Y_f^T F_f)
        bounding_term(st.theta_hat, G, self.bounds, self.rho, self.f_b, self._p1)  # (49)
        np.dot(Y_a, st.theta_hat, out=self.F_c)
        np.multiply(self.Kp, self.s_o, out=self._t2)
        self.F_c -= self._t2  # (33)

    def _advance_adaptive(self):
        g, st, T = self.gains, self.state, self.T
        if self.theta_update == "implicit":
            implicit_theta_update(self.Gamma, T, self.zeta_1, self.P, st.theta_hat, self.YaTso,
                                  st.b, self.YfTFf, g.zeta_0, self.f_b, self._App, self._rhs)
        else:
            explicit_theta_update(self.Gamma, T, self.G, self.f_b, st.theta_hat)
        a_f, a, c = self.a_f, self.a_m, self.c_m
        b1 = 1.0 - a_f
        st.F_f *= a_f
        np.multiply(self.F_c, b1, out=self._t2)
        st.F_f += self._t2
        st.P_f *= a_f
        st.P_f += b1 * self._YP.outputs[0]
        st.N_f *= a_f
        st.N_f += b1 * self._YN.outputs[0]
        st.Z *= a
        np.multiply(self.YfTYf, c * g.zeta_2, out=self._Wpp)
        st.Z += self._Wpp
        st.b *= a
        np.multiply(self.YfTFf, c * g.zeta_2, out=self._p1)
        st.b += self._p1

    # ------------------------------------------------------------------ views
    @property
    def y_hat(self):
        """Observer estimate ``y_hat`` at the next sample (the current state)."""
        return self.state.y_hat

    @property
    def theta_hat(self):
        return self.state.theta_hat

    @property
    def sigma(self):
        return self.state.sigma

    @property
    def y_d(self):
        """``y_d`` of the last step."""
        return self.yd3[0]
