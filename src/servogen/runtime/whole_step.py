"""The whole controller sample as one generated CasADi function.

``whole_step(t, q, y, x) -> (tau, x_next, aux)`` composes the observer (17)–(20), the
controller (21)–(36) and the adaptive law (44)–(49) of docs/runtime.md from the generated
model functions (``m.casadi(name)``); ``x`` packs :class:`ControllerState` (layout of
:meth:`ControllerState.pack`) followed by the trajectory's own state; ``aux = [y_d,
zeta_1]``. :class:`WholeStepController` offers it through the same ``reset``/``step``
interface as :class:`~servogen.runtime.controller.Controller`, evaluated through the
CasADi buffer interface, optionally compiled to C (``compile=True``).

Imports numpy and casadi only.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from servogen.runtime.controller import Controller, ControllerState


def _diag(v):
    """A numeric configuration value as a DM; a symbolic one (SX/MX) as it is."""
    return v if isinstance(v, (ca.SX, ca.MX)) else ca.DM(np.asarray(v, float))


def adaptive_graph(ctrl, q, yhat_d, yr_d, yr_dd, s_o, F_f, P_f, N_f, Z, b, th):
    """The adaptive law (33), (44)–(49) of one sample as a CasADi graph.

    Returns ``F_c, zeta_1, (F_f+, P_f+, N_f+, Z+, b+, theta_hat+)``.
    """
    m, g, p, T = ctrl.model, ctrl.gains, ctrl.p, ctrl.T
    cam = _diag(ctrl.cam)
    Kp = _diag(ctrl.Kp)
    Y_a = m.casadi("regressor_y")(q, yr_d, yr_dd, cam)  # (33)
    Y_P = m.casadi("momentum_regressor_y")(q, yhat_d, cam)
    Y_N = m.casadi("regressor_n_y")(q, yhat_d, cam)
    Y_f = g.lambda_f * (Y_P - P_f) + N_f
    YfTYf = ca.mtimes(Y_f.T, Y_f)
    P = Z + g.zeta_0 * YfTYf
    rows = [P[i, i] - sum(ca.fabs(P[i, j]) for j in range(p) if j != i) for i in range(p)]
    lmin = ca.fmax(0, ca.mmin(ca.vertcat(*rows)))  # Gershgorin
    YaTso = ca.mtimes(Y_a.T, s_o)
    zeta_1 = g.alpha_1 * ca.norm_2(YaTso) / ((lmin + g.eps_2) * g.eps_1) + g.alpha_2  # (48)
    YfTFf = ca.mtimes(Y_f.T, F_f)
    G = YaTso + zeta_1 * (ca.mtimes(P, th) - b - g.zeta_0 * YfTFf)
    bd = ctrl.bounds
    fb = []
    for i in range(p):
        up = -ctrl.rho[i] * (th[i] - bd.u[i]) / (bd.U[i] - bd.u[i]) * ca.fabs(G[i])
        lo = ctrl.rho[i] * (bd.l[i] - th[i]) / (bd.l[i] - bd.L[i]) * ca.fabs(G[i])
        fb.append(ca.if_else(th[i] >= bd.u[i], up, ca.if_else(th[i] <= bd.l[i], lo, 0)))
    f_b = ca.vertcat(*fb)  # (49)
    F_c = ca.mtimes(Y_a, th) - Kp * s_o  # (33)
    Gam = _diag(ctrl.Gamma)
    if ctrl.theta_update == "implicit":
        A = ca.diag(Gam) + T * zeta_1 * P
        rhs = Gam * th - T * (YaTso - zeta_1 * (b + g.zeta_0 * YfTFf) - f_b)
        th_next = ca.solve(A, rhs)
    else:
        th_next = th - T * (G - f_b) / Gam
    a_f, a, c = ctrl.a_f, ctrl.a_m, ctrl.c_m
    F_f_n = a_f * F_f + (1 - a_f) * F_c
    P_f_n = a_f * P_f + (1 - a_f) * Y_P
    N_f_n = a_f * N_f + (1 - a_f) * Y_N
    Z_n = a * Z + c * g.zeta_2 * YfTYf
    b_n = a * b + c * g.zeta_2 * YfTFf
    return F_c, zeta_1, (F_f_n, P_f_n, N_f_n, Z_n, b_n, th_next)


def adaptive_core_function(ctrl):
    """``adaptive_core(q, v, xa) -> (out, xa_next)`` for the runtime's generated core.

    ``v = [y_hat', y_r', y_r'', s_o]``; ``xa = [F_f, vec P_f, vec N_f, vec Z, b,
    theta_hat]`` (contiguous in :meth:`ControllerState.pack`); ``out = [F_c, zeta_1]``.
    """
    p = ctrl.p
    q = ca.SX.sym("q", 2)
    v = ca.SX.sym("v", 8)
    xa = ca.SX.sym("xa", 2 + 4 * p + p * p + 2 * p)
    o = [0]

    def take(n):
        r = xa[o[0]:o[0] + n]
        o[0] += n
        return r

    F_f = take(2)
    P_f = ca.reshape(take(2 * p), 2, p)
    N_f = ca.reshape(take(2 * p), 2, p)
    Z = ca.reshape(take(p * p), p, p)
    b = take(p)
    th = take(p)
    F_c, zeta_1, nxt = adaptive_graph(ctrl, q, v[0:2], v[2:4], v[4:6], v[6:8], F_f, P_f, N_f,
                                      Z, b, th)
    xa_n = ca.vertcat(nxt[0], ca.vec(nxt[1]), ca.vec(nxt[2]), ca.vec(nxt[3]), nxt[4], nxt[5])
    return ca.Function("adaptive_core", [q, v, xa],
                       [ca.densify(ca.vertcat(F_c, zeta_1)), ca.densify(xa_n)])


def build_whole_step(ctrl, sym=ca.SX, extra_inputs=None):
    """Build ``whole_step`` for the configuration of a :class:`Controller`.

    The configuration's values may be symbols (SX), given in ``extra_inputs`` (a dict
    name -> symbol): they become further inputs after ``x`` (the exported C controller
    takes its parameters this way).
    """
    m, g, p, T = ctrl.model, ctrl.gains, ctrl.p, ctrl.T
    traj = ctrl.trajectory
    nx = sum(ControllerState.sizes(p).values())
    ns = traj.n_state
    t = sym.sym("t")
    q = sym.sym("q", 2)
    y = sym.sym("y", 2)
    x = sym.sym("x", nx + ns)
    # unpack
    idx, parts = 0, {}
    for name, n in ControllerState.sizes(p).items():
        parts[name] = x[idx:idx + n]
        idx += n
    xs = x[idx:idx + ns] if ns else sym(0, 1)
    y_hat, w, sigma, F_f = parts["y_hat"], parts["w"], parts["sigma"], parts["F_f"]
    P_f = ca.reshape(parts["P_f"], 2, p)
    N_f = ca.reshape(parts["N_f"], 2, p)
    Z = ca.reshape(parts["Z"], p, p)
    b, th, s0, t0 = parts["b"], parts["theta_hat"], parts["s0"], parts["t0"]
    Lz, Ly = _diag(ctrl.Lz), _diag(ctrl.Ly)
    Kb, Kg, Kp = _diag(ctrl.Kb), _diag(ctrl.Kg), _diag(ctrl.Kp)
    cam = _diag(ctrl.cam)
    yd, yd_d, yd_dd, xs_next = traj.symbolic(t, xs, T)
    s_d = s0 * ca.exp(-g.k * (t - t0))  # (26)
    z = y - y_hat  # (17)
    yhat_d = yd_d - Ly * (y_hat - yd) + s_d + g.k_d * Lz * w + (Lz + g.k_d) * z  # (19)-(20)
    yo_d = yhat_d - Lz * z  # (18)
    s = yhat_d - yd_d + Ly * (y_hat - yd)  # (24)
    s1 = s - s_d  # (25)
    sigma_d = Kb * s1 + ca.sign(s1)  # (29)
    yr_d = yd_d - Ly * (y_hat - yd) + s_d - Kg * sigma  # (22)
    yr_dd = yd_dd - Ly * (yhat_d - yd_d) - g.k * s_d - Kg * sigma_d  # (23)
    s_o = yo_d - yr_d  # (31)
    J = m.casadi("jacobian")(q)
    R = _diag(ctrl.R_nom)
    if ctrl.adaptive:
        F_c, zeta_1, (F_f_n, P_f_n, N_f_n, Z_n, b_n, th_next) = adaptive_graph(
            ctrl, q, yhat_d, yr_d, yr_dd, s_o, F_f, P_f, N_f, Z, b, th)
    else:
        zeta_1 = sym(0)
        F_c = -Kp * s_o  # (30)
        th_next, F_f_n, P_f_n, N_f_n, Z_n, b_n = th, F_f, P_f, N_f, Z, b
    tau = ca.mtimes(J.T, ca.mtimes(R, F_c))  # (36)
    x_next = ca.vertcat(y_hat + T * yhat_d, w + T * z, sigma + T * sigma_d, F_f_n,
                        ca.vec(P_f_n), ca.vec(N_f_n), ca.vec(Z_n), b_n, th_next, s0, t0, xs_next)
    aux = ca.vertcat(yd, zeta_1)
    extra = dict(extra_inputs or {})
    return ca.Function("whole_step", [t, q, y, x, *extra.values()],
                       [ca.densify(tau), ca.densify(x_next), ca.densify(aux)],
                       ["t", "q", "y", "x", *extra], ["tau", "x_next", "aux"])


def compile_function(f, build_dir, name=None, flags=("-O3",), functions=()):
    """Generate C for ``f`` (and ``functions``) and compile it into ``build_dir``; return
    ``casadi.external`` of ``f`` (and of each of ``functions``, as a tuple, if given).

    The compiled library is cached by the hash of its C source and flags
    (``build_dir/<name>-<hash>/lib<name>.so``, copied to ``build_dir/lib<name>.so``): the
    same function is compiled once, and a changed one never loads a stale library.
    The compiler's output is shown in the error if it fails.
    """
    from servogen.export.c_code import CompilerError, compile_shared

    import tempfile

    build_dir = Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    name = name or f.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(f)
    for g in functions:
        cg.add(g)
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        raise RuntimeError("no C compiler (gcc/cc) found for compile=True")
    # generate in a private folder: concurrent processes never compile each other's source
    with tempfile.TemporaryDirectory(dir=build_dir, prefix=f".{name}-") as tmpd:
        cg.generate(str(Path(tmpd)) + os.sep)
        src_tmp = Path(tmpd) / f"{name}.c"
        try:
            lib = compile_shared(src_tmp, build_dir, flags=tuple(flags))
        except CompilerError as e:
            raise RuntimeError(f"compiling {name}.c failed:\n{e}") from None
        src = build_dir / f"{name}.c"
        os.replace(src_tmp, src)
    plain = build_dir / f"lib{name}.so"
    tmp = plain.with_suffix(f".so.tmp{os.getpid()}")
    shutil.copyfile(lib, tmp)
    os.replace(tmp, plain)
    lib = str(lib.resolve())
    ext = ca.external(f.name(), lib)
    if functions:
        return (ext,) + tuple(ca.external(g.name(), lib) for g in functions)
    return ext


class WholeStepController:
    """The controller as one CasADi function per sample; same interface as :class:`Controller`.

    Parameters are those of :class:`Controller`, plus
    compile : bool, generate C and compile it (gcc -O3) into ``build_dir``
    build_dir : folder for the generated C and the shared library
    """

    def __init__(self, model, camera, trajectory, compile=False, build_dir="build/whole_step",
                 **kwargs):
        self.ref = Controller(model, camera, trajectory, **kwargs)  # configuration + checks
        r = self.ref
        self.p, self.T, self.bounds, self.gains = r.p, r.T, r.bounds, r.gains
        self.trajectory = trajectory
        self.function = self.sx_function = build_whole_step(r)
        self.compile, self.build_dir = bool(compile), build_dir
        if compile:
            self.function = compile_function(self.function, build_dir,
                                             name=f"whole_step_{model.name}")
        f = self.function
        self._t = np.zeros(1)
        self._q = np.zeros(2)
        self._y = np.zeros(2)
        self.x = np.zeros(f.nnz_in(3))
        self._xn = np.zeros(f.nnz_out(1))
        self.tau = np.zeros(2)
        self._aux = np.zeros(3)
        self._buf, self._trig = f.buffer()
        for i, a in enumerate((self._t, self._q, self._y, self.x)):
            self._buf.set_arg(i, memoryview(a))
        for j, a in enumerate((self.tau, self._xn, self._aux)):
            self._buf.set_res(j, memoryview(a))
        nxc = sum(ControllerState.sizes(self.p).values())
        self._nxc = nxc
        off = 0
        sl = {}
        for name, n in ControllerState.sizes(self.p).items():
            sl[name] = slice(off, off + n)
            off += n
        self._sl = sl
        self.k = 0

    def reset(self, t0, q0, y0):
        """As :meth:`Controller.reset`; packs the initial state into ``x``."""
        self.ref.reset(t0, q0, y0)
        self.x[: self._nxc] = self.ref.state.pack()
        if self.trajectory.n_state:
            self.x[self._nxc:] = self.trajectory.state()
        self.k = 0

    def step(self, t, q, y):
        """Controller output for the sample ``(t, q, y)``; advances the packed state."""
        k = self.k
        r = self.ref
        if not (math.isfinite(q[0]) and math.isfinite(q[1])):
            r._check_finite(q, "q", k, t)
        if not (math.isfinite(y[0]) and math.isfinite(y[1])):
            r._check_finite(y, "y", k, t)
        if abs(math.sin(q[1])) < r.singular_tol:
            r._check_singular(q, k, t)
        self._t[0] = t
        self._q[:] = q
        self._y[:] = y
        self._trig()
        self.x[:] = self._xn
        self.k = k + 1
        return self.tau

    @property
    def state(self):
        """The current state as a :class:`ControllerState` (a copy)."""
        return ControllerState.unpack(self.x[: self._nxc], self.p)

    @property
    def y_hat(self):
        return self.x[self._sl["y_hat"]]

    @property
    def theta_hat(self):
        return self.x[self._sl["theta_hat"]]

    @property
    def sigma(self):
        return self.x[self._sl["sigma"]]

    @property
    def y_d(self):
        return self._aux[:2]

    @property
    def zeta_1(self):
        return float(self._aux[2])
