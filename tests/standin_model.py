"""Throwaway stand-in for ``servogen.load("a465_planar")`` (docs/model-api.md contract).

Used only while the real loader does not exist; the final tests use ``servogen.load``.
Closed-form two-link planar arm with ``cy = 0``, built in CasADi SX.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

L1, L2, G0 = 0.305, 0.330, 9.81
PI_NOMINAL = np.array([2.0, 0.15, 0.0, 0.020, 0.5, 0.3, 1.5, 0.16, 0.0, 0.015, 0.3, 0.2])


class FastFunction:
    def __init__(self, f):
        self.f = f
        self.inputs = tuple(np.zeros(f.nnz_in(i)) for i in range(f.n_in()))
        outs = []
        self._flat = []
        for j in range(f.n_out()):
            r, c = f.size_out(j)
            flat = np.zeros(r * c)
            self._flat.append(flat)
            outs.append(flat if c == 1 else flat.reshape((c, r)).T)
        self.outputs = tuple(outs)
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        for j, a in enumerate(self._flat):
            self._buf.set_res(j, memoryview(a))

    def __call__(self, *args):
        for a, v in zip(self.inputs, args):
            a[:] = np.ravel(v)
        self._trigger()
        return self.outputs[0]


def _build():
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    qdd = ca.SX.sym("qdd", 2)
    th = ca.SX.sym("theta", 6)
    pi = ca.SX.sym("pi", 12)
    cam = ca.SX.sym("cam", 8)
    v = ca.SX.sym("v", 2)
    a = ca.SX.sym("a", 2)
    tau = ca.SX.sym("tau", 2)
    c1, s1 = ca.cos(q[0]), ca.sin(q[0])
    c12, s12 = ca.cos(q[0] + q[1]), ca.sin(q[0] + q[1])
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    x = ca.vertcat(L1 * c1 + L2 * c12, L1 * s1 + L2 * s12)
    J = ca.jacobian(x, q)
    Jd = ca.jtimes(J, q, qd)

    def HCDg(theta, qd_):
        H = ca.vertcat(
            ca.horzcat(theta[0] + theta[3] + 2 * L1 * theta[4] * c2, theta[3] + L1 * theta[4] * c2),
            ca.horzcat(theta[3] + L1 * theta[4] * c2, theta[3]),
        )
        h = -L1 * theta[4] * s2
        C = ca.vertcat(ca.horzcat(h * qd_[1], h * (qd_[0] + qd_[1])), ca.horzcat(-h * qd_[0], 0))
        D = ca.diag(ca.vertcat(theta[2], theta[5]))
        g = G0 * ca.vertcat(theta[1] * c1 + theta[4] * c12, theta[4] * c12)
        return H, C, D, g

    def beta(p):
        m1, cx1, cy1, I1, fv1 = p[0], p[1], p[2], p[3], p[4]
        m2, cx2, cy2, I2, fv2 = p[6], p[7], p[8], p[9], p[10]
        zz1 = I1 + m1 * (cx1**2 + cy1**2)
        zz2 = I2 + m2 * (cx2**2 + cy2**2)
        return ca.vertcat(zz1 + L1**2 * m2, m1 * cx1 + L1 * m2, fv1, zz2, m2 * cx2, fv2)

    H, C, D, g = HCDg(th, qd)
    tau_th = H @ qdd + C @ qd + D @ qd + g
    Y = ca.jacobian(tau_th, th)
    thp = beta(pi)
    Hp, Cp, Dp, gp = HCDg(thp, qd)
    qdd_fd = ca.solve(Hp, tau - Cp @ qd - Dp @ qd - gp)
    alpha, lam, o3, phi, o1, o2, u0, v0 = [cam[i] for i in range(8)]
    al = alpha * lam / (o3 - lam)
    R = ca.vertcat(ca.horzcat(ca.cos(phi), ca.sin(phi)), ca.horzcat(ca.sin(phi), -ca.cos(phi)))
    y = al * R @ (x - ca.vertcat(o1, o2)) + ca.vertcat(u0, v0)
    Jinv = ca.inv(J)
    qd_v = Jinv @ R @ v / al
    Jd_v = ca.substitute(Jd, qd, qd_v)
    Jinvd = -Jinv @ Jd_v @ Jinv
    qdd_a = (Jinv @ R @ a + Jinvd @ R @ v) / al
    Yy = R @ Jinv.T @ ca.substitute(ca.substitute(Y, qd, qd_v), qdd, qdd_a)
    Hv, Cv, Dv, gv = HCDg(th, qd_v)
    Hy = R @ Jinv.T @ Hv @ Jinv @ R / al
    Cy = R @ Jinv.T @ (Cv @ Jinv + Hv @ Jinvd) @ R / al
    Dy = R @ Jinv.T @ Dv @ Jinv @ R / al
    gy = R @ Jinv.T @ gv
    YP = ca.jacobian(Hy @ v, th)
    Hyd = ca.jtimes(Hy, q, qd_v)
    YN = ca.jacobian((Cy - Hyd) @ v + Dy @ v + gy, th)
    sub = lambda e: ca.substitute(e, th, thp)  # noqa: E731
    F = {
        "fk": ca.Function("fk", [q], [x]),
        "jacobian": ca.Function("jacobian", [q], [J]),
        "jacobian_dot": ca.Function("jacobian_dot", [q, qd], [Jd]),
        "inverse_dynamics": ca.Function("inverse_dynamics", [q, qd, qdd, pi], [sub(tau_th)]),
        "forward_dynamics": ca.Function("forward_dynamics", [q, qd, tau, pi], [qdd_fd]),
        "regressor": ca.Function("regressor", [q, qd, qdd], [Y]),
        "base_parameters": ca.Function("base_parameters", [pi], [thp]),
        "image": ca.Function("image", [q, cam], [y]),
        "image_jacobian": ca.Function("image_jacobian", [q, cam], [al * R @ J]),
        "regressor_y": ca.Function("regressor_y", [q, v, a, cam], [ca.cse(Yy)]),
        "momentum_regressor_y": ca.Function("momentum_regressor_y", [q, v, cam], [ca.cse(YP)]),
        "regressor_n_y": ca.Function("regressor_n_y", [q, v, cam], [ca.cse(YN)]),
        "inertia_y": ca.Function("inertia_y", [q, pi, cam], [ca.substitute(sub(Hy), v, v)]),
    }
    out = {}
    for k, f in F.items():
        ins = f.sx_in()
        out[k] = ca.Function(k, ins, [ca.densify(o) for o in f.call(ins)])
    return out


class StandinModel:
    name = "a465_planar"
    n = 2
    planar = True
    n_pi = 12
    pi_names = ("m1", "cx1", "cy1", "Izz1", "fv1", "fc1", "m2", "cx2", "cy2", "Izz2", "fv2", "fc2")
    n_theta = 6
    theta_names = ("ZZ1R", "MX1R", "FV1", "ZZ2", "MX2", "FV2")

    def __init__(self):
        self._f = _build()
        self.pi_nominal = PI_NOMINAL.copy()
        self.theta_nominal = np.array(self._f["base_parameters"](PI_NOMINAL)).ravel()
        self.function_names = tuple(self._f)

    def casadi(self, name):
        return self._f[name]

    def fast(self, name):
        return FastFunction(self._f[name])

    def __getattr__(self, name):
        f = self.__dict__.get("_f", {}).get(name)
        if f is None:
            raise AttributeError(name)

        def call(*args):
            out = [np.array(o) for o in f(*args)] if f.n_out() > 1 else [np.array(f(*args))]
            out = [o.ravel() if o.shape[1] == 1 else o for o in out]
            return out[0] if len(out) == 1 else tuple(out)

        return call
