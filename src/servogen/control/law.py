"""The control law of one sample as a CasADi graph — written once, evaluated everywhere.

:func:`law_function` returns ``law(t, q, y, x) -> (tau, x_next, aux)``: the observer
(17)–(20), the controller (21)–(36) and the adaptive law (44)–(49) of docs/runtime.md at
the sample ``(t_k, q_k, y_k)``. ``x`` packs :class:`~servogen.control.state.ControllerState`
(:func:`~servogen.control.state.state_layout`) followed by the trajectory's own
state; ``aux = [y_d, zeta_1]``. With ``inspect=True`` a fourth output ``info`` holds the
intermediates users look at (layout :func:`inspect_slices`: ``z, s_d, yhat_d, ..., P,
Y_f, G, f_b, lmin, zeta_1``); it is built only on request, never on the fast path.

The per-sample :class:`~servogen.control.controller.Controller` and the fused simulation
loop both evaluate this graph (interpreted, or compiled by :mod:`servogen.codegen.compile`).
The small pieces (:func:`gershgorin_lower`, :func:`bounding_term`,
:func:`implicit_theta_update`, :func:`filter_coefficients`) are pure functions of CasADi
(or NumPy, for the coefficients) values.

Knows the robot only through the model's CasADi functions (``model.casadi(name)``);
knows nothing of plants, measurements, simulation, compiling or evaluation buffers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.camera_layout import CAMERA_INDEX
from servogen.codegen.linalg import ldl_solve
from servogen.codegen.reciprocals import shared_reciprocals
from servogen.control.state import state_layout
from servogen.layout import Layout

if TYPE_CHECKING:
    from servogen.control.state import ControllerConfig
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model


class LawGains(Protocol):
    """What the law reads of its gains: :class:`~servogen.control.gains.Gains`, or a
    stand-in whose values are CasADi symbols (:mod:`servogen.control.parametric`)."""

    # the scalar gains (floats, or symbols)
    @property
    def k(self) -> Any: ...
    @property
    def k_d(self) -> Any: ...
    @property
    def lambda_f(self) -> Any: ...
    @property
    def forgetting(self) -> Any: ...
    @property
    def zeta_0(self) -> Any: ...
    @property
    def zeta_2(self) -> Any: ...
    @property
    def alpha_1(self) -> Any: ...
    @property
    def alpha_2(self) -> Any: ...
    @property
    def eps_1(self) -> Any: ...
    @property
    def eps_2(self) -> Any: ...

    def diag(self, name: str, n: int = 2) -> Any:
        """Gain ``name`` as a length-``n`` vector.

        Parameters
        ----------
        name : str
            The gain's name.
        n : int
            The length.

        Returns
        -------
        numpy.ndarray or casadi.SX
            ``n`` values.
        """
        ...


class LawBounds(Protocol):
    """What the bounding term (49) reads: :class:`~servogen.control.bounds.Bounds`, or a
    stand-in whose values are CasADi symbols."""

    @property
    def n(self) -> int:
        """Number of parameters."""
        ...

    @property
    def L(self) -> Any:
        """Outer lower bounds."""
        ...

    @property
    def l(self) -> Any:  # noqa: E743 (the paper's name, as in Bounds)
        """Inner lower bounds."""
        ...

    @property
    def u(self) -> Any:
        """Inner upper bounds."""
        ...

    @property
    def U(self) -> Any:
        """Outer upper bounds."""
        ...


class LawConfig(Protocol):
    """What :func:`law_function` reads of its configuration:
    :class:`~servogen.control.state.ControllerConfig`, or a stand-in whose values are CasADi
    symbols (:func:`servogen.control.parametric.symbolic_configuration`)."""

    @property
    def camera(self) -> Any:
        """The nominal camera (8 values)."""
        ...

    @property
    def gains(self) -> LawGains:
        """The gains."""
        ...

    @property
    def bounds(self) -> LawBounds | None:
        """The bounds (None: the non-adaptive law)."""
        ...

    @property
    def T(self) -> Any:
        """The sample time (s)."""
        ...

    @property
    def p(self) -> int:
        """Number of base parameters."""
        ...

    @property
    def adaptive(self) -> bool:
        """False for the non-adaptive law (30)."""
        ...

    @property
    def theta_update(self) -> str:
        """``"implicit"`` or ``"explicit"``."""
        ...

    @property
    def theta_hat0(self) -> Any:
        """``theta_hat(t0)`` (the law's state at reset; a field of the C parameters)."""
        ...

    @property
    def singular_tol(self) -> Any:
        """The singularity tolerance (a field of the C parameters)."""
        ...



def rotation_phi(phi: Any) -> Any:
    """``R_phi = [[cos, sin], [sin, -cos]]`` (3); its own inverse (SX for a symbolic ``phi``).

    Parameters
    ----------
    phi : float or casadi.SX
        The rotation (rad).

    Returns
    -------
    numpy.ndarray or casadi.SX
        ``R_phi``, 2 x 2.
    """
    if isinstance(phi, ca.SX):
        return ca.blockcat([[ca.cos(phi), ca.sin(phi)], [ca.sin(phi), -ca.cos(phi)]])
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, s], [s, -c]])


def filter_coefficients(lambda_f: Any, forgetting: Any, T: Any) -> tuple[Any, Any, Any]:
    """Exact discretisation with the input held over a sample.

    Returns ``(a_f, a, c)``: ``x' = lambda_f (u - x)`` -> ``x+ = a_f x + (1 - a_f) u``;
    ``x' = -forgetting x + u`` -> ``x+ = a x + c u``, ``a = exp(-forgetting T)``,
    ``c = (1 - a) / forgetting`` (46).

    Parameters
    ----------
    lambda_f : float
        The filter pole (1/s).
    forgetting : float
        The forgetting rate (1/s).
    T : float
        The sample time (s).

    Returns
    -------
    tuple of float
        ``(a_f, a, c)``.
    """
    a_f = ca.exp(-lambda_f * T)  # = math.exp for floats; symbols stay symbolic
    a = ca.exp(-forgetting * T)
    return a_f, a, (1.0 - a) / forgetting


def s0_at_rest(y_d: ArrayLike, yd_d: ArrayLike, Lambda_y: ArrayLike, y0: ArrayLike
               ) -> np.ndarray:
    """(26) with the robot at rest: ``s0 = -y_d'(t0) + Lambda_y (y0 - y_d(t0))``.

    Parameters
    ----------
    y_d, yd_d : array_like
        The desired image and its rate at ``t0``.
    Lambda_y : array_like
        The sliding-surface gain (diagonal).
    y0 : array_like
        The measured image at ``t0``.

    Returns
    -------
    numpy.ndarray
        ``s0``.
    """
    return -np.asarray(yd_d) + np.asarray(Lambda_y) * (np.asarray(y0) - np.asarray(y_d))


def initial_state(config: ControllerConfig, trajectory: Trajectory, t0: float,
                  y0: ArrayLike) -> np.ndarray:
    """The packed state ``x`` at ``t0`` from the measured image ``y0``, the robot at rest:
    ``y_hat = y0``, ``theta_hat = theta_hat0``, ``s0`` by (26), the filters and memory
    terms zero, then the trajectory's own state (it is reset at ``(t0, y0)``).

    Parameters
    ----------
    config : servogen.control.state.ControllerConfig
        The controller's configuration.
    trajectory : servogen.control.trajectories.Trajectory
        The desired trajectory (reset here).
    t0 : float
        The start time (s).
    y0 : array_like
        The measured image (px).

    Returns
    -------
    numpy.ndarray
        ``x``.
    """
    from servogen.control.state import ControllerState

    y0 = np.asarray(y0, float)
    trajectory.reset(t0, y0)
    yd = trajectory(t0)
    st = ControllerState.zeros(config.p)
    st.y_hat[:] = y0
    st.theta_hat[:] = config.theta_hat0
    st.s0[:] = s0_at_rest(yd[0], yd[1], config.gains.diag("Lambda_y"), y0)  # (26)
    st.t0 = float(t0)
    return np.concatenate([st.pack(), trajectory.state()])


def gershgorin_lower(P: Any) -> Any:
    """Gershgorin lower bound of ``lambda_min(P)``, clipped at 0 (allowed by (48)).

    Parameters
    ----------
    P : casadi.SX
        A symmetric matrix.

    Returns
    -------
    casadi.SX
        The bound.
    """
    p = P.shape[0]
    rows = [P[i, i] - sum(ca.fabs(P[i, j]) for j in range(p) if j != i) for i in range(p)]
    return ca.fmax(0, ca.mmin(ca.vertcat(*rows)))


def bounding_term(theta_hat: Any, G: Any, bounds: LawBounds, rho: Any) -> Any:
    """Bounding term (49) at ``theta_hat`` (§9), per parameter.

    ``f_b,i = -rho_i (theta_hat_i - u_i)/(U_i - u_i) |G_i|`` at or above ``u_i``,
    ``rho_i (l_i - theta_hat_i)/(l_i - L_i) |G_i|`` at or below ``l_i``, else 0.

    Parameters
    ----------
    theta_hat : casadi.SX
        The estimate.
    G : casadi.SX
        The adaptation's driving term, per parameter.
    bounds : servogen.control.bounds.Bounds
        ``L <= l < u <= U``.
    rho : casadi.SX or float
        The gain (> 1).

    Returns
    -------
    casadi.SX
        ``f_b``.
    """
    fb = []
    for i in range(bounds.n):
        th = theta_hat[i]
        up = -rho[i] * (th - bounds.u[i]) / (bounds.U[i] - bounds.u[i]) * ca.fabs(G[i])
        lo = rho[i] * (bounds.l[i] - th) / (bounds.l[i] - bounds.L[i]) * ca.fabs(G[i])
        fb.append(ca.if_else(th >= bounds.u[i], up, ca.if_else(th <= bounds.l[i], lo, 0)))
    return ca.vertcat(*fb)


def implicit_theta_update(Gamma: Any, T: Any, zeta_1: Any, P: Any, theta_hat: Any, YaTso: Any,
                          b: Any, YfTFf: Any, zeta_0: Any, f_b: Any) -> Any:
    """Linearly implicit step of (44) (§8): solves ``(Gamma + T zeta_1 P) theta_hat+ =
    Gamma theta_hat - T (Y_a^T s_o - zeta_1 (b + zeta_0 Y_f^T F_f) - f_b)``.

    The matrix is symmetric positive definite (``Gamma > 0`` diagonal, ``zeta_1 > 0``,
    ``P = Z + zeta_0 Y_f^T Y_f`` a sum of Gram matrices, (46), (48)), so the solve is an
    LDLᵀ one (:func:`~servogen.codegen.linalg.ldl_solve`, its lower triangle).

    Parameters
    ----------
    Gamma : casadi.SX
        The adaptation gain (diagonal).
    T : float or casadi.SX
        The sample time (s).
    zeta_1 : casadi.SX
        The prediction-error weight (48).
    P : casadi.SX
        ``Z + zeta_0 Y_f^T Y_f``.
    theta_hat : casadi.SX
        The estimate now.
    YaTso : casadi.SX
        ``Y_a^T s_o``.
    b : casadi.SX
        The memory term ``b`` (46).
    YfTFf : casadi.SX
        ``Y_f^T F_f``.
    zeta_0 : casadi.SX or float
        The prediction-error weight (45).
    f_b : casadi.SX
        The bounding term (49).

    Returns
    -------
    casadi.SX
        ``theta_hat`` at the next sample.
    """
    A = ca.diag(Gamma) + T * zeta_1 * P
    rhs = Gamma * theta_hat - T * (YaTso - zeta_1 * (b + zeta_0 * YfTFf) - f_b)
    return ldl_solve(A, rhs)


def inspect_layout(p: int) -> Layout:
    """The inspection output's entries (a :class:`~servogen.layout.Layout`, matrices
    column-major).

    Parameters
    ----------
    p : int
        The number of base parameters.

    Returns
    -------
    servogen.layout.Layout
        The layout.
    """
    two = (2,)
    return Layout.of(("z", two), ("s_d", two), ("yhat_d", two), ("yo_d", two), ("s", two),
                     ("s1", two), ("sigma_d", two), ("yr_d", two), ("yr_dd", two),
                     ("s_o", two), ("F_c", two), ("Y_a", (2, p)), ("Y_f", (2, p)),
                     ("P", (p, p)), ("YaTso", (p,)), ("G", (p,)), ("f_b", (p,)), ("lmin", ()),
                     ("zeta_1", ()))


def inspect_slices(p: int) -> dict[str, tuple[slice, tuple[int, ...]]]:
    """Name -> (slice, shape) of each entry of the inspection output.

    Parameters
    ----------
    p : int
        The number of base parameters.

    Returns
    -------
    dict
        Name -> ``(slice, shape)``.
    """
    lay = inspect_layout(p)
    return {name: (sl, lay.shapes[name]) for name, sl in lay.slices.items()}


def law_function(model: Model, config: LawConfig, trajectory: Trajectory, inspect: bool = False,
                 name: str = "law", parameters: Mapping[str, Any] | None = None) -> Any:
    """The law of one sample as ``casadi.Function`` (SX) ``law(t, q, y, x)``.

    Parameters
    ----------
    model : servogen model; uses ``jacobian``, ``regressor_y``, ``momentum_regressor_y``,
        ``regressor_n_y`` through ``model.casadi(name)``
    config : ControllerConfig or LawConfig
        The controller's configuration.
    trajectory
        Trajectory (its ``symbolic`` form gives ``y_d, y_d', y_d''``).
    inspect : bool
        Add the output ``info`` (layout :func:`inspect_slices`).
    name : str
        The function's name.
    parameters : dict name -> SX, optional; when the configuration's values are symbols
        (the exported C controller's parameters), the symbols, as inputs after ``x``

    Returns
    -------
    casadi.Function with outputs ``tau, x_next, aux`` (``aux = [y_d, zeta_1]``) and, with
    ``inspect``, ``info``.
    """
    g, p, T = config.gains, config.p, config.T
    layout = state_layout(p)
    nx, ns = layout.size, trajectory.n_state
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 2)
    y = ca.SX.sym("y", 2)
    x = ca.SX.sym("x", nx + ns)
    parts = layout.split(x)
    xs = x[nx:nx + ns] if ns else ca.SX(0, 1)
    y_hat, w, sigma, F_f = parts["y_hat"], parts["w"], parts["sigma"], parts["F_f"]
    P_f, N_f, Z = parts["P_f"], parts["N_f"], parts["Z"]
    b, th, s0, t0 = parts["b"], parts["theta_hat"], parts["s0"], parts["t0"]
    dm = lambda v: v if isinstance(v, ca.SX) else ca.DM(np.asarray(v, float))
    Lz, Ly = dm(g.diag("Lambda_z")), dm(g.diag("Lambda_y"))
    Kb, Kg, Kp = dm(g.diag("K_beta")), dm(g.diag("K_gamma")), dm(g.diag("K_p"))
    cam = dm(config.camera)

    # ---- observer and controller, (17)-(31)
    yd, yd_d, yd_dd, xs_next = trajectory.symbolic(t, xs, T)
    s_d = s0 * ca.exp(-g.k * (t - t0))  # (26)
    z = y - y_hat  # (17)
    yhat_d = yd_d - Ly * (y_hat - yd) + s_d + g.k_d * Lz * w + (Lz + g.k_d) * z  # (19)-(20)
    yo_d = yhat_d - Lz * z  # (18)
    s = yhat_d - yd_d + Ly * (y_hat - yd)  # (24), with y_hat' (§9)
    s1 = s - s_d  # (25)
    sigma_d = Kb * s1 + ca.sign(s1)  # (29)
    yr_d = yd_d - Ly * (y_hat - yd) + s_d - Kg * sigma  # (22)
    yr_dd = yd_dd - Ly * (yhat_d - yd_d) - g.k * s_d - Kg * sigma_d  # (23), with y_hat'
    s_o = yo_d - yr_d  # (31)
    J = model.casadi("jacobian")(q)
    R = dm(rotation_phi(config.camera[CAMERA_INDEX["phi"]]))  # the nominal phi'

    # ---- adaptive law, (33), (44)-(49)
    info: dict[str, Any] = {}
    if config.adaptive:
        Y_a = model.casadi("regressor_y")(q, yr_d, yr_dd, cam)  # (33)
        Y_P = model.casadi("momentum_regressor_y")(q, yhat_d, cam)
        Y_N = model.casadi("regressor_n_y")(q, yhat_d, cam)
        Y_f = g.lambda_f * (Y_P - P_f) + N_f  # filter states before this sample's update
        YfTYf = ca.mtimes(Y_f.T, Y_f)
        P = Z + g.zeta_0 * YfTYf  # (48)
        lmin = gershgorin_lower(P)
        YaTso = ca.mtimes(Y_a.T, s_o)
        zeta_1 = g.alpha_1 * ca.norm_2(YaTso) / ((lmin + g.eps_2) * g.eps_1) + g.alpha_2  # (48)
        YfTFf = ca.mtimes(Y_f.T, F_f)
        G = YaTso + zeta_1 * (ca.mtimes(P, th) - b - g.zeta_0 * YfTFf)
        bounds = config.bounds
        assert bounds is not None  # ControllerConfig: the adaptive law has bounds
        f_b = bounding_term(th, G, bounds, g.diag("rho", p))  # (49)
        F_c = ca.mtimes(Y_a, th) - Kp * s_o  # (33)
        Gamma = dm(g.diag("Gamma", p))
        if config.theta_update == "implicit":
            th_next = implicit_theta_update(Gamma, T, zeta_1, P, th, YaTso, b, YfTFf,
                                            g.zeta_0, f_b)
        else:  # explicit Euler of (44): unstable for a stiff zeta_1 P (§8)
            th_next = th - T * (G - f_b) / Gamma
        a_f, a, c = filter_coefficients(g.lambda_f, g.forgetting, T)
        F_f_n = a_f * F_f + (1 - a_f) * F_c
        P_f_n = a_f * P_f + (1 - a_f) * Y_P
        N_f_n = a_f * N_f + (1 - a_f) * Y_N
        Z_n = a * Z + c * g.zeta_2 * YfTYf  # (46)
        b_n = a * b + c * g.zeta_2 * YfTFf
        info.update(Y_a=Y_a, Y_f=Y_f, P=P, YaTso=YaTso, G=G, f_b=f_b, lmin=lmin)
    else:
        zeta_1 = ca.SX(0)
        F_c = -Kp * s_o  # (30): (33) with theta_hat = 0
        th_next, F_f_n, P_f_n, N_f_n, Z_n, b_n = th, F_f, P_f, N_f, Z, b
    tau = ca.mtimes(J.T, ca.mtimes(R, F_c))  # (36): tau = J^T R_phi' F_c

    # ---- the state at t_{k+1}: explicit Euler for observer and sliding states
    x_next = ca.vertcat(layout.join(dict(
        y_hat=y_hat + T * yhat_d, w=w + T * z, sigma=sigma + T * sigma_d, F_f=F_f_n,
        P_f=P_f_n, N_f=N_f_n, Z=Z_n, b=b_n, theta_hat=th_next, s0=s0, t0=t0)), xs_next)
    aux = ca.vertcat(yd, zeta_1)
    outs = [ca.densify(tau), ca.densify(x_next), ca.densify(aux)]
    names_out = ["tau", "x_next", "aux"]
    if inspect:
        info.update(z=z, s_d=s_d, yhat_d=yhat_d, yo_d=yo_d, s=s, s1=s1, sigma_d=sigma_d,
                    yr_d=yr_d, yr_dd=yr_dd, s_o=s_o, F_c=F_c, zeta_1=zeta_1)
        lay = inspect_layout(p)
        outs.append(ca.densify(lay.join(
            {b.name: info.get(b.name, ca.SX.zeros(b.size)) for b in lay})))
        names_out.append("info")
    extra = dict(parameters or {})
    # repeated subexpressions merged (the regressors' calls each build their own sin q,
    # J(q)...: the same values, computed once), then each shared denominator inverted
    # once (codegen/reciprocals.py): every path that evaluates or compiles the law runs
    # this graph
    return shared_reciprocals(ca.Function(name, [t, q, y, x, *extra.values()], ca.cse(outs),
                                          ["t", "q", "y", "x", *extra], names_out))
