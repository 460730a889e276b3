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
from servogen.errors import (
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
        """A zero state whose arrays are views into one packed vector ``packed``."""
        sizes = cls.sizes(p)
        x = np.zeros(sum(sizes.values()))
        shapes = {"P_f": (2, p), "N_f": (2, p), "Z": (p, p)}
        parts, i = {}, 0
        for name, n in sizes.items():
            v = x[i:i + n]
            parts[name] = v.reshape(shapes[name], order="F") if name in shapes else v
            i += n
        parts["t0"] = 0.0
        st = cls(**parts)
        st.packed = x
        return st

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
    core : {"numpy", "generated"}
        How the p-dimensional adaptive algebra (44)–(49) is evaluated: in-place numpy
        (every intermediate inspectable: ``P``, ``Y_f``, ``G``, ``f_b``...) or one generated
        CasADi function through its buffer (faster; intermediates not kept; compiled to C,
        cached in the model's build folder, when the model's backend is "compiled").
    """

    def __init__(self, model, camera, trajectory, gains=None, bounds=None, T=1e-3,
                 theta_hat0=None, theta_hat0_factor=0.5, adaptive=True,
                 theta_update="implicit", singular_tol=0.02, core="numpy"):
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
        if core not in ("numpy", "generated"):
            raise ValueError(f"core must be 'numpy' or 'generated', got {core!r}")
        self.core = core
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
        self.tau = np.zeros(2)
        self._so = np.zeros(2)
        self._F2 = np.zeros(2)
        self._last = (0.0,) * 20
        self._Fc = (0.0, 0.0)
        self._Lz, self._Ly = tuple(self.Lz.tolist()), tuple(self.Ly.tolist())
        self._Kb, self._Kg, self._Kp = (tuple(v.tolist()) for v in (self.Kb, self.Kg, self.Kp))
        self._R = tuple(tuple(r) for r in self.R_nom.tolist())
        b = self.bounds
        self._u, self._l = b.u.tolist(), b.l.tolist()
        self._Uu, self._lL = (b.U - b.u).tolist(), (b.l - b.L).tolist()
        self._rho = self.rho.tolist()
        self._fb_set = False
        self._b1 = 1.0 - self.a_f
        self._cz = self.c_m * self.gains.zeta_2
        self.yd3 = np.zeros((3, 2))
        self.Y_f = np.zeros((2, p))
        self.YfTYf = np.zeros((p, p))
        self.P = np.zeros((p, p))
        self._App = np.zeros((p, p))
        self._Wpp = np.zeros((p, p))
        self.YaTso, self.YfTFf, self.G, self.f_b = (np.zeros(p) for _ in range(4))
        self._p1, self._p2, self._rhs, self._cv = (np.zeros(p) for _ in range(4))
        self._T2p = np.zeros((2, p))
        self._Pdiag2 = np.zeros(p)
        self._Pdiag_view = np.einsum("ii->i", self.P)
        self._Adiag = np.einsum("ii->i", self._App)
        self._make_solver()
        if self.core == "generated" and self.adaptive:
            self._make_core()
        self.zeta_1 = 0.0
        self.k = 0
        self._reset_done = False

    def _make_solver(self):
        """A generated ``p x p`` linear solve bound to ``_App``, ``_rhs`` -> ``theta_hat``."""
        import casadi as ca

        p = self.p
        A = ca.SX.sym("A", p, p)
        r = ca.SX.sym("r", p)
        f = ca.Function("theta_solve", [A, r], [ca.densify(ca.solve(A, r))])
        self._solve_fn = f
        self._solve_buf, self._solve_trigger = f.buffer()
        # A is symmetric: row- and column-major layouts coincide
        self._solve_buf.set_arg(0, memoryview(self._App.reshape(-1)))
        self._solve_buf.set_arg(1, memoryview(self._rhs))
        self._solve_buf.set_res(0, memoryview(self.state.theta_hat))

    def _make_core(self):
        from servogen.runtime.whole_step import adaptive_core_function

        p = self.p
        f = self._core_fn = adaptive_core_function(self)
        if getattr(self.model, "backend", None) == "compiled":
            # the model is compiled C: compile the core too (cached by its source's hash,
            # into the model's build folder), the SX interpreter costs ~10x more per sample
            from servogen.export.loader import build_root
            from servogen.runtime.whole_step import compile_function

            f = self._core_fn = compile_function(
                f, build_root(self.model.path) / "adaptive_core",
                name=f"adaptive_core_{self.model.name}")
        self._core_q, self._core_v = np.zeros(2), np.zeros(8)
        self._core_out = np.zeros(3)
        i0 = 6
        na = 2 + 4 * p + p * p + 2 * p
        self._xa = self.state.packed[i0:i0 + na]
        self._xa_next = np.zeros(na)
        self._core_buf, self._core_trigger = f.buffer()
        for i, a in enumerate((self._core_q, self._core_v, self._xa)):
            self._core_buf.set_arg(i, memoryview(a))
        self._core_buf.set_res(0, memoryview(self._core_out))
        self._core_buf.set_res(1, memoryview(self._xa_next))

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

        Returns the internal ``tau`` array (copy it to keep it). The two-vector algebra
        of (17)–(31) runs on Python floats (cheaper than numpy calls on 2 elements); the
        p-dimensional algebra of (44)–(49) on preallocated arrays.
        """
        if not self._reset_done:
            raise RuntimeError("Controller.step called before reset(t0, q0, y0)")
        k = self.k
        q0_, q1_ = float(q[0]), float(q[1])
        y0_, y1_ = float(y[0]), float(y[1])
        if not (math.isfinite(q0_) and math.isfinite(q1_)):
            self._check_finite(q, "q", k, t)
        if not (math.isfinite(y0_) and math.isfinite(y1_)):
            self._check_finite(y, "y", k, t)
        if abs(math.sin(q1_)) < self.singular_tol:
            self._check_singular(q, k, t)
        g, st, T = self.gains, self.state, self.T
        self.trajectory.evaluate(t, self.yd3)
        (yd0, yd1), (v0, v1), (a0, a1) = self.yd3.tolist()
        yh0, yh1 = st.y_hat.tolist()
        w0, w1 = st.w.tolist()
        sg0, sg1 = st.sigma.tolist()
        e = math.exp(-g.k * (t - st.t0))
        sd0, sd1 = st.s0.tolist()
        sd0 *= e  # (26)
        sd1 *= e
        (Lz0, Lz1), (Ly0, Ly1), kd = self._Lz, self._Ly, g.k_d
        (Kb0, Kb1), (Kg0, Kg1) = self._Kb, self._Kg
        z0 = y0_ - yh0  # (17)
        z1 = y1_ - yh1
        ey0 = Ly0 * (yh0 - yd0)
        ey1 = Ly1 * (yh1 - yd1)
        yhd0 = v0 - ey0 + sd0 + kd * Lz0 * w0 + (Lz0 + kd) * z0  # (19)-(20)
        yhd1 = v1 - ey1 + sd1 + kd * Lz1 * w1 + (Lz1 + kd) * z1
        yod0 = yhd0 - Lz0 * z0  # (18)
        yod1 = yhd1 - Lz1 * z1
        s0 = yhd0 - v0 + ey0  # (24), with y_hat'
        s1 = yhd1 - v1 + ey1
        s10 = s0 - sd0  # (25)
        s11 = s1 - sd1
        sgd0 = Kb0 * s10 + ((s10 > 0) - (s10 < 0))  # (29)
        sgd1 = Kb1 * s11 + ((s11 > 0) - (s11 < 0))
        yrd0 = v0 - ey0 + sd0 - Kg0 * sg0  # (22)
        yrd1 = v1 - ey1 + sd1 - Kg1 * sg1
        yrdd0 = a0 - Ly0 * (yhd0 - v0) - g.k * sd0 - Kg0 * sgd0  # (23), with y_hat'
        yrdd1 = a1 - Ly1 * (yhd1 - v1) - g.k * sd1 - Kg1 * sgd1
        so0 = yod0 - yrd0  # (31)
        so1 = yod1 - yrd1
        self._last = (z0, z1, sd0, sd1, yhd0, yhd1, yod0, yod1, s0, s1, s10, s11, sgd0, sgd1,
                      yrd0, yrd1, yrdd0, yrdd1, so0, so1)
        jac = self._jac
        jin = jac.inputs[0]
        jin[0] = q0_
        jin[1] = q1_
        jac()
        (J00, J01), (J10, J11) = jac.outputs[0].tolist()
        Kp0, Kp1 = self._Kp
        if self.adaptive and self.core == "generated":
            cq, cv = self._core_q, self._core_v
            cq[0], cq[1] = q0_, q1_
            cv[:] = (yhd0, yhd1, yrd0, yrd1, yrdd0, yrdd1, so0, so1)
            self._core_trigger()  # (33), (44)-(49) and the filters, generated
            Fc0, Fc1, self.zeta_1 = self._core_out.tolist()
        elif self.adaptive:
            Fc0, Fc1 = self._adaptive(q0_, q1_, yhd0, yhd1, yrd0, yrd1, yrdd0, yrdd1, so0, so1)
            Fc0 -= Kp0 * so0  # (33)
            Fc1 -= Kp1 * so1
        else:
            Fc0 = -Kp0 * so0  # (30) = (33) with theta_hat = 0
            Fc1 = -Kp1 * so1
        self._Fc = (Fc0, Fc1)
        (R00, R01), (R10, R11) = self._R
        RF0 = R00 * Fc0 + R01 * Fc1
        RF1 = R10 * Fc0 + R11 * Fc1
        tau = self.tau
        tau[0] = J00 * RF0 + J10 * RF1  # (36): tau = J^T R_phi' F_c
        tau[1] = J01 * RF0 + J11 * RF1
        # ---- advance to t_{k+1}
        self.trajectory.advance(t, T)
        yh = st.y_hat
        yh[0] = yh0 + T * yhd0
        yh[1] = yh1 + T * yhd1
        ww = st.w
        ww[0] = w0 + T * z0
        ww[1] = w1 + T * z1
        sg = st.sigma
        sg[0] = sg0 + T * sgd0
        sg[1] = sg1 + T * sgd1
        if self.adaptive and self.core == "generated":
            self._xa[:] = self._xa_next
        elif self.adaptive:
            self._advance_adaptive(Fc0, Fc1)
        self.k = k + 1
        return tau

    def _adaptive(self, q0, q1, yhd0, yhd1, yrd0, yrd1, yrdd0, yrdd1, so0, so1):
        """Regressors, filtered regressor, P, zeta_1, G, f_b; returns ``Y_a theta_hat``."""
        g, st = self.gains, self.state
        fa, fp, fn = self._Ya, self._YP, self._YN
        ia, ip, iN = fa.inputs, fp.inputs, fn.inputs
        ia[0][0] = ip[0][0] = iN[0][0] = q0
        ia[0][1] = ip[0][1] = iN[0][1] = q1
        ia[1][0], ia[1][1], ia[2][0], ia[2][1] = yrd0, yrd1, yrdd0, yrdd1
        ip[1][0] = iN[1][0] = yhd0
        ip[1][1] = iN[1][1] = yhd1
        fa()
        fp()
        fn()
        Y_a, Y_P, Y_N = fa.outputs[0], fp.outputs[0], fn.outputs[0]
        so = self._so
        so[0], so[1] = so0, so1
        Y_f = self.Y_f
        np.subtract(Y_P, st.P_f, out=Y_f)
        Y_f *= g.lambda_f
        Y_f += st.N_f  # Y_f = lambda_f (Y_P - W Y_P) + W Y_N
        np.dot(Y_f.T, Y_f, out=self.YfTYf)
        P = self.P
        np.multiply(self.YfTYf, g.zeta_0, out=P)
        P += st.Z  # (48): P = Z + zeta_0 Y_f^T Y_f
        W, r = self._Wpp, self._p1
        np.abs(P, out=W)
        W.sum(axis=1, out=r)
        np.multiply(self._Pdiag_view, 2.0, out=self._Pdiag2)
        np.subtract(self._Pdiag2, r, out=r)  # 2 P_ii - sum_j |P_ij| (P_ii >= 0)
        lmin = float(r.min())
        if lmin < 0.0:
            lmin = 0.0
        np.dot(Y_a.T, so, out=self.YaTso)
        nrm = math.sqrt(float(np.dot(self.YaTso, self.YaTso)))
        self.zeta_1 = z1 = g.alpha_1 * nrm / ((lmin + g.eps_2) * g.eps_1) + g.alpha_2  # (48)
        np.dot(Y_f.T, st.F_f, out=self.YfTFf)
        cv = self._cv
        np.multiply(self.YfTFf, g.zeta_0, out=cv)
        cv += st.b  # b + zeta_0 Y_f^T F_f
        G = self.G
        np.dot(P, st.theta_hat, out=G)
        G -= cv
        G *= z1
        G += self.YaTso  # G = Y_a^T s_o + zeta_1 (P theta_hat - b - zeta_0 Y_f^T F_f)
        # (49), only where theta_hat is outside [l, u]
        th = st.theta_hat.tolist()
        fb = self.f_b
        if self._fb_set:
            fb.fill(0.0)
            self._fb_set = False
        for i in range(self.p):
            ti = th[i]
            if ti >= self._u[i]:
                fb[i] = -self._rho[i] * (ti - self._u[i]) / self._Uu[i] * abs(G[i])
                self._fb_set = True
            elif ti <= self._l[i]:
                fb[i] = self._rho[i] * (self._l[i] - ti) / self._lL[i] * abs(G[i])
                self._fb_set = True
        np.dot(Y_a, st.theta_hat, out=self._F2)
        return self._F2.tolist()

    def _advance_adaptive(self, Fc0, Fc1):
        g, st, T = self.gains, self.state, self.T
        if self.theta_update == "implicit":
            # (Gamma + T zeta_1 P) theta+ = Gamma theta - T (Y_a^T s_o - zeta_1 cv - f_b)
            A, rhs = self._App, self._rhs
            np.multiply(self.P, T * self.zeta_1, out=A)
            self._Adiag += self.Gamma
            np.multiply(self._cv, self.zeta_1, out=rhs)
            rhs -= self.YaTso
            if self._fb_set:
                rhs += self.f_b
            rhs *= T
            np.multiply(self.Gamma, st.theta_hat, out=self._p2)
            rhs += self._p2
            self._solve_trigger()  # theta_hat <- A^-1 rhs (generated linear solve)
        else:
            st.theta_hat -= T * (self.G - self.f_b) / self.Gamma
        a_f, b1, a, cz = self.a_f, self._b1, self.a_m, self._cz
        F = st.F_f
        f0, f1 = F.tolist()
        F[0] = a_f * f0 + b1 * Fc0
        F[1] = a_f * f1 + b1 * Fc1
        tmp = self._T2p
        st.P_f *= a_f
        np.multiply(self._YP.outputs[0], b1, out=tmp)
        st.P_f += tmp
        st.N_f *= a_f
        np.multiply(self._YN.outputs[0], b1, out=tmp)
        st.N_f += tmp
        st.Z *= a
        np.multiply(self.YfTYf, cz, out=self._Wpp)
        st.Z += self._Wpp
        st.b *= a
        np.multiply(self.YfTFf, cz, out=self._p1)
        st.b += self._p1

    # ------------------------------------------------------------------ last-sample signals
    def _sig(i):  # noqa: N805
        return property(lambda self: np.array(self._last[i:i + 2]),
                        doc="value at the last step (a new array)")

    z = _sig(0)
    s_d = _sig(2)
    yhat_d = _sig(4)
    yo_d = _sig(6)
    s = _sig(8)
    s1 = _sig(10)
    sigma_d = _sig(12)
    yr_d = _sig(14)
    yr_dd = _sig(16)
    s_o = _sig(18)
    del _sig

    @property
    def F_c(self):
        return np.array(self._Fc)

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
