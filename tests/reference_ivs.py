"""Independent plain-NumPy reference for servogen's image-based visual servoing.

This module shares **no code** with ``servogen`` (it must never import it).  It
re-implements, by hand, from the paper and ``docs/runtime.md``:

* the two-link planar vertical arm (the paper's sections 1-2) in closed form: ``fk``, ``J``,
  ``Jdot``, ``H``, ``C`` (Christoffel), ``g``, ``D`` and forward dynamics, with the
  physical vector per link ``(m, cx, cy, Izz, fv, fc)``;
* the 6 base parameters of ``a465_planar`` (``cy = 0``)
  ``theta = [ZZ1 + l1^2 M2, MX1 + l1 M2, FV1, ZZ2, MX2, FV2]`` and the joint-space
  regressor ``Y(q, v, a)`` in that order;
* the camera (3) and the image-space model (11)-(16) and regressors ``Y_y``, ``Y_P``,
  ``Y_N``, evaluated *numerically* through the mapping formulas of the paper's section 3;
* :class:`ReferenceController` - the sampled-data controller of docs/runtime.md;
* :class:`ReferencePlant` - RK4 plant with Coulomb friction;
* :func:`initial_configuration` and :func:`simulate_reference`.

Derivation of the closed form (frames as in the paper's section 1: ``q1`` from the robot x-axis,
``q2`` relative, x right, y up, gravity ``(0, -g0)``).  With ``R(a)`` the planar
rotation, the COM of link 1 is ``p1 = R(q1) [cx1, cy1]`` and that of link 2 is
``p2 = l1 [c1, s1] + R(q1+q2) [cx2, cy2]``; angular rates ``w1 = q1'``,
``w2 = q1' + q2'``.  Then ``m2 |p2'|^2 = m2 l1^2 q1'^2 + m2 (cx2^2+cy2^2) w2^2
+ 2 l1 (MX2 c2 - MY2 s2) q1' w2``, so with ``ZZi = Izz_i + m_i (cx_i^2 + cy_i^2)`` and
``A = MX2 c2 - MY2 s2``::

    H11 = ZZ1 + ZZ2 + l1^2 M2 + 2 l1 A,   H12 = ZZ2 + l1 A,   H22 = ZZ2

``H`` depends on ``q2`` only; with ``h = l1 (MX2 s2 + MY2 c2)`` (``dA/dq2 = -h/l1``)
the Christoffel symbols give::

    C = [[-h q2', -h (q1' + q2')], [h q1', 0]]

The potential ``V = g0 (m1 p1_y + m2 p2_y)`` gives::

    g1 = g0 [(MX1 + l1 M2) c1 - MY1 s1 + MX2 c12 - MY2 s12],   g2 = g0 [MX2 c12 - MY2 s12]
"""

from __future__ import annotations

import math

import numpy as np

# --------------------------------------------------------------------------------------
# Scenario constants (the paper's experiment)
# --------------------------------------------------------------------------------------

L1 = 0.305
L2 = 0.330
G0 = 9.81
LENGTHS = (L1, L2)

#: true physical vector of a465_planar, per link (m, cx, cy, Izz, fv, fc)
PI_A465 = np.array(
    [
        [2.0, 0.15, 0.0, 0.020, 0.5, 0.3],
        [1.5, 0.16, 0.0, 0.015, 0.3, 0.2],
    ]
)

#: paper camera, cam = [alpha, lambda, o3, phi, o1, o2, u0, v0]
CAM_PAPER = np.array([72727.0, 0.008, 1.2, 0.0, 0.413, 0.137, 320.0, 240.0])

THETA_NAMES = ("ZZ1R", "MX1R", "FV1", "ZZ2", "MX2", "FV2")

#: the paper's section-10 defaults
DEFAULT_GAINS = dict(
    Lambda_z=20.0,
    Lambda_y=5.0,
    k_d=30.0,
    K_beta=5.0,
    K_gamma=2.0,
    K_p=0.05,
    k=5.0,
    lambda_f=20.0,
    forgetting=1.0,
    zeta_0=1.0,
    zeta_2=1.0,
    alpha_1=2.5,
    alpha_2=1.0,
    eps_1=1000.0,
    eps_2=1.0,
    Gamma=100.0,
    rho=2.0,
)

#: bound factors (L, l, m, M, u, U) times the nominal value (§10)
BOUND_FACTORS = (0.05, 0.1, 0.2, 3.0, 4.0, 5.0)


def _pi(pi):
    p = np.asarray(pi, dtype=float).reshape(2, 6)
    return p


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------


def fk(q, lengths=LENGTHS):
    """Target (tip of link 2) position in the robot frame."""
    l1, l2 = lengths
    q1, q2 = q
    return np.array(
        [l1 * math.cos(q1) + l2 * math.cos(q1 + q2), l1 * math.sin(q1) + l2 * math.sin(q1 + q2)]
    )


def J(q, lengths=LENGTHS):
    """Jacobian d fk / dq."""
    l1, l2 = lengths
    q1, q2 = q
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])


def Jdot(q, qd, lengths=LENGTHS):
    """Time derivative of J along qd."""
    l1, l2 = lengths
    q1, q2 = q
    w1, w12 = qd[0], qd[0] + qd[1]
    s1, c1 = math.sin(q1), math.cos(q1)
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    return np.array(
        [
            [-l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12],
            [-l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12],
        ]
    )


def elbow_point(q, lengths=LENGTHS):
    return np.array([lengths[0] * math.cos(q[0]), lengths[0] * math.sin(q[0])])


# --------------------------------------------------------------------------------------
# Joint-space dynamics, physical parameters (m, cx, cy, Izz, fv, fc) per link
# --------------------------------------------------------------------------------------


def _std(pi):
    """Standard parameters ZZ1, MX1, MY1, ZZ2, MX2, MY2, M2 of the physical vector."""
    p = _pi(pi)
    m1, cx1, cy1, I1 = p[0, :4]
    m2, cx2, cy2, I2 = p[1, :4]
    ZZ1 = I1 + m1 * (cx1 * cx1 + cy1 * cy1)
    ZZ2 = I2 + m2 * (cx2 * cx2 + cy2 * cy2)
    return ZZ1, m1 * cx1, m1 * cy1, ZZ2, m2 * cx2, m2 * cy2, m2


def H(q, pi, lengths=LENGTHS):
    """Inertia matrix (closed form)."""
    l1 = lengths[0]
    ZZ1, _, _, ZZ2, MX2, MY2, M2 = _std(pi)
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    A = MX2 * c2 - MY2 * s2
    H11 = ZZ1 + ZZ2 + l1 * l1 * M2 + 2.0 * l1 * A
    H12 = ZZ2 + l1 * A
    return np.array([[H11, H12], [H12, ZZ2]])


def dH_dq2(q, pi, lengths=LENGTHS):
    """Partial derivative of H with respect to q2 (H does not depend on q1)."""
    l1 = lengths[0]
    _, _, _, _, MX2, MY2, _ = _std(pi)
    h = l1 * (MX2 * math.sin(q[1]) + MY2 * math.cos(q[1]))
    return np.array([[-2.0 * h, -h], [-h, 0.0]])


def Hdot(q, qd, pi, lengths=LENGTHS):
    """dH/dt along qd."""
    return dH_dq2(q, pi, lengths) * qd[1]


def C(q, qd, pi, lengths=LENGTHS):
    """Coriolis/centrifugal matrix from the Christoffel symbols."""
    l1 = lengths[0]
    _, _, _, _, MX2, MY2, _ = _std(pi)
    h = l1 * (MX2 * math.sin(q[1]) + MY2 * math.cos(q[1]))
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def g(q, pi, lengths=LENGTHS, g0=G0):
    """Gravity torque dV/dq."""
    l1 = lengths[0]
    _, MX1, MY1, _, MX2, MY2, M2 = _std(pi)
    q1, q12 = q[0], q[0] + q[1]
    t2 = MX2 * math.cos(q12) - MY2 * math.sin(q12)
    g1 = (MX1 + l1 * M2) * math.cos(q1) - MY1 * math.sin(q1) + t2
    return g0 * np.array([g1, t2])


def D(pi):
    p = _pi(pi)
    return np.diag(p[:, 4])


def coulomb(qd, pi, v_s=0.01):
    p = _pi(pi)
    return p[:, 5] * np.tanh(np.asarray(qd, dtype=float) / v_s)


def inverse_dynamics(q, qd, qdd, pi, lengths=LENGTHS, g0=G0):
    """H qdd + C qd + D qd + g (no Coulomb friction)."""
    qd = np.asarray(qd, float)
    return H(q, pi, lengths) @ qdd + C(q, qd, pi, lengths) @ qd + D(pi) @ qd + g(q, pi, lengths, g0)


def forward_dynamics(q, qd, tau, pi, lengths=LENGTHS, g0=G0):
    """qdd from H qdd + C qd + D qd + g = tau (tau already net of any tau_p)."""
    qd = np.asarray(qd, float)
    rhs = np.asarray(tau, float) - C(q, qd, pi, lengths) @ qd - D(pi) @ qd - g(q, pi, lengths, g0)
    return np.linalg.solve(H(q, pi, lengths), rhs)


# --------------------------------------------------------------------------------------
# Base parameters (cy = 0) and the joint-space regressor
# --------------------------------------------------------------------------------------


def base_parameters(pi, lengths=LENGTHS):
    """theta = [ZZ1 + l1^2 M2, MX1 + l1 M2, FV1, ZZ2, MX2, FV2] (a465_planar, cy = 0)."""
    p = _pi(pi)
    l1 = lengths[0]
    ZZ1, MX1, _, ZZ2, MX2, _, M2 = _std(p)
    return np.array([ZZ1 + l1 * l1 * M2, MX1 + l1 * M2, p[0, 4], ZZ2, MX2, p[1, 4]])


THETA_A465 = base_parameters(PI_A465)


def H_th(q, th, lengths=LENGTHS):
    l1 = lengths[0]
    c2 = math.cos(q[1])
    H12 = th[3] + l1 * th[4] * c2
    return np.array([[th[0] + th[3] + 2.0 * l1 * th[4] * c2, H12], [H12, th[3]]])


def Hdot_th(q, qd, th, lengths=LENGTHS):
    h = lengths[0] * th[4] * math.sin(q[1])
    return np.array([[-2.0 * h, -h], [-h, 0.0]]) * qd[1]


def C_th(q, qd, th, lengths=LENGTHS):
    h = lengths[0] * th[4] * math.sin(q[1])
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def g_th(q, th, lengths=LENGTHS, g0=G0):
    c12 = math.cos(q[0] + q[1])
    return g0 * np.array([th[1] * math.cos(q[0]) + th[4] * c12, th[4] * c12])


def D_th(th):
    return np.diag([th[2], th[5]])


def regressor(q, v, a, lengths=LENGTHS, g0=G0):
    """Y(q, v, a) (2 x 6) with Y theta = H a + C(q, v) v + D v + g, hand-written."""
    l1 = lengths[0]
    c1 = math.cos(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c12 = math.cos(q[0] + q[1])
    v1, v2 = v
    a1, a2 = a
    Y = np.zeros((2, 6))
    Y[0, 0] = a1
    Y[0, 1] = g0 * c1
    Y[0, 2] = v1
    Y[0, 3] = a1 + a2
    Y[0, 4] = l1 * c2 * (2.0 * a1 + a2) - l1 * s2 * (2.0 * v1 * v2 + v2 * v2) + g0 * c12
    Y[1, 3] = a1 + a2
    Y[1, 4] = l1 * c2 * a1 + l1 * s2 * v1 * v1 + g0 * c12
    Y[1, 5] = v2
    return Y


# --------------------------------------------------------------------------------------
# Camera and image-space model (the paper's section 3)
# --------------------------------------------------------------------------------------


def alpha_l(cam):
    alpha, focal, o3 = cam[0], cam[1], cam[2]
    return alpha * focal / (o3 - focal)


def R_phi(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, s], [s, -c]])


def image(q, cam, lengths=LENGTHS):
    """y = alpha_l R_phi (x - [o1, o2]) + [u0, v0]."""
    x = fk(q, lengths)
    return alpha_l(cam) * R_phi(cam[3]) @ (x - np.array([cam[4], cam[5]])) + np.array([cam[6], cam[7]])


def image_to_plane(y, cam):
    """Inverse camera map: image point -> robot-frame point (R_phi^-1 = R_phi)."""
    return R_phi(cam[3]) @ (np.asarray(y, float) - np.array([cam[6], cam[7]])) / alpha_l(cam) + np.array(
        [cam[4], cam[5]]
    )


def image_jacobian(q, cam, lengths=LENGTHS):
    return alpha_l(cam) * R_phi(cam[3]) @ J(q, lengths)


def joint_rates(q, v, a, cam, lengths=LENGTHS):
    """Map image velocity/acceleration to joint rates (64) and its derivative.

    Returns (qd_v, qdd_a, Ji, Jid) with Ji = J^-1 and Jid = d/dt J^-1 along qd_v.
    """
    al = alpha_l(cam)
    R = R_phi(cam[3])
    Ji = np.linalg.inv(J(q, lengths))
    qd = Ji @ R @ np.asarray(v, float) / al
    Jid = -Ji @ Jdot(q, qd, lengths) @ Ji
    if a is None:
        qdd = None
    else:
        qdd = (Ji @ R @ np.asarray(a, float) + Jid @ R @ np.asarray(v, float)) / al
    return qd, qdd, Ji, Jid


# image-space matrices in terms of given joint-space matrices ----------------------------


def _Hy(Hq, Ji, R, al):
    return R @ Ji.T @ Hq @ Ji @ R / al


def _Cy(Hq, Cq, Ji, Jid, R, al):
    return R @ Ji.T @ (Cq @ Ji + Hq @ Jid) @ R / al


def _Hydot(Hq, Hqd, Ji, Jid, R, al):
    return R @ (Jid.T @ Hq @ Ji + Ji.T @ Hqd @ Ji + Ji.T @ Hq @ Jid) @ R / al


# physical-parameter versions (used for the true model and the tests) --------------------


def image_model(q, v, pi, cam, lengths=LENGTHS, g0=G0):
    """(H_y, C_y(q, v), D_y, g_y, H_y'(q, v)) for physical parameters pi."""
    al = alpha_l(cam)
    R = R_phi(cam[3])
    qd, _, Ji, Jid = joint_rates(q, v, None, cam, lengths)
    Hq = H(q, pi, lengths)
    Hy = _Hy(Hq, Ji, R, al)
    Cy = _Cy(Hq, C(q, qd, pi, lengths), Ji, Jid, R, al)
    Dy = R @ Ji.T @ D(pi) @ Ji @ R / al
    gy = R @ Ji.T @ g(q, pi, lengths, g0)
    Hyd = _Hydot(Hq, Hdot(q, qd, pi, lengths), Ji, Jid, R, al)
    return Hy, Cy, Dy, gy, Hyd


def image_model_th(q, v, th, cam, lengths=LENGTHS, g0=G0):
    """Same as image_model, in terms of the base parameters theta."""
    al = alpha_l(cam)
    R = R_phi(cam[3])
    qd, _, Ji, Jid = joint_rates(q, v, None, cam, lengths)
    Hq = H_th(q, th, lengths)
    Hy = _Hy(Hq, Ji, R, al)
    Cy = _Cy(Hq, C_th(q, qd, th, lengths), Ji, Jid, R, al)
    Dy = R @ Ji.T @ D_th(th) @ Ji @ R / al
    gy = R @ Ji.T @ g_th(q, th, lengths, g0)
    Hyd = _Hydot(Hq, Hdot_th(q, qd, th, lengths), Ji, Jid, R, al)
    return Hy, Cy, Dy, gy, Hyd


# image-space regressors --------------------------------------------------------------------


def regressor_y(q, v, a, cam, lengths=LENGTHS, g0=G0):
    """Y_y(q, v, a) = R_phi J^-T Y(q, qd_v, qdd_a)."""
    qd, qdd, Ji, _ = joint_rates(q, v, a, cam, lengths)
    return R_phi(cam[3]) @ Ji.T @ regressor(q, qd, qdd, lengths, g0)


def momentum_regressor_y(q, v, cam, lengths=LENGTHS):
    """Y_P(q, v) with Y_P theta = H_y v; built column by column with unit thetas."""
    al = alpha_l(cam)
    R = R_phi(cam[3])
    Ji = np.linalg.inv(J(q, lengths))
    v = np.asarray(v, float)
    Y = np.zeros((2, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        Y[:, j] = _Hy(H_th(q, e, lengths), Ji, R, al) @ v
    return Y


def regressor_n_y(q, v, cam, lengths=LENGTHS, g0=G0):
    """Y_N(q, v) with Y_N theta = (C_y - H_y') v + D_y v + g_y; column by column."""
    al = alpha_l(cam)
    R = R_phi(cam[3])
    qd, _, Ji, Jid = joint_rates(q, v, None, cam, lengths)
    v = np.asarray(v, float)
    Y = np.zeros((2, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        Hq = H_th(q, e, lengths)
        Cy = _Cy(Hq, C_th(q, qd, e, lengths), Ji, Jid, R, al)
        Hyd = _Hydot(Hq, Hdot_th(q, qd, e, lengths), Ji, Jid, R, al)
        Dy = R @ Ji.T @ D_th(e) @ Ji @ R / al
        gy = R @ Ji.T @ g_th(q, e, lengths, g0)
        Y[:, j] = (Cy - Hyd) @ v + Dy @ v + gy
    return Y


# --------------------------------------------------------------------------------------
# Trajectory, bounds, inverse kinematics
# --------------------------------------------------------------------------------------


def circle_trajectory(t, center=(265.0, 185.0), radius=60.0, rate=0.2):
    """Circle (52): y_d = [r sin(w t) + cx, -r cos(w t) + cy] and its two derivatives."""
    s, c = math.sin(rate * t), math.cos(rate * t)
    yd = np.array([radius * s + center[0], -radius * c + center[1]])
    yd_d = np.array([radius * rate * c, radius * rate * s])
    yd_dd = np.array([-radius * rate * rate * s, radius * rate * rate * c])
    return yd, yd_d, yd_dd


def parameter_bounds(theta_nominal, factors=BOUND_FACTORS):
    """Bounds L < l < m <= theta <= M < u < U from the nominal theta (mirrored if < 0)."""
    th = np.asarray(theta_nominal, float)
    fL, fl, fm, fM, fu, fU = factors
    pos = th >= 0
    out = {}
    for name, fpos, fneg in (
        ("L", fL, fU),
        ("l", fl, fu),
        ("m", fm, fM),
        ("M", fM, fm),
        ("u", fu, fl),
        ("U", fU, fL),
    ):
        out[name] = np.where(pos, fpos * th, fneg * th)
    return out


def initial_configuration(y_d0, cam, elbow="up", lengths=LENGTHS):
    """Joint angles whose image is y_d0: camera inverse, then 2R inverse kinematics.

    ``elbow="up"`` picks the solution whose elbow point has the larger vertical
    coordinate; ``"down"`` the other.
    """
    l1, l2 = lengths
    x, y = image_to_plane(y_d0, cam)
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if abs(c2) > 1.0:
        raise ValueError("image point out of reach")
    sols = []
    for sgn in (1.0, -1.0):
        q2 = sgn * math.acos(c2)
        q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        q1 = math.atan2(math.sin(q1), math.cos(q1))
        sols.append(np.array([q1, q2]))
    sols.sort(key=lambda qq: elbow_point(qq, lengths)[1], reverse=True)
    if elbow == "up":
        return sols[0]
    if elbow == "down":
        return sols[1]
    raise ValueError("elbow must be 'up' or 'down'")


# --------------------------------------------------------------------------------------
# Controller (docs/runtime.md)
# --------------------------------------------------------------------------------------


def _diag(x, n):
    x = np.asarray(x, float)
    if x.ndim == 0:
        return float(x) * np.eye(n)
    if x.ndim == 1:
        return np.diag(x)
    return x


class ReferenceController:
    """The sampled-data controller of docs/runtime.md, line by line.

    Parameters
    ----------
    cam : nominal camera vector ``[alpha, lambda, o3, phi', o1, o2, u0, v0]``.
    theta_nominal : nominal base parameters (used for the bounds, and ``theta_hat0``
        defaults to ``0.5 * theta_nominal``).
    gains : dict overriding :data:`DEFAULT_GAINS` (``forgetting`` or ``lambda`` for the
        memory rate; matrix gains scalar, vector or matrix; ``Gamma`` scalar, vector or matrix;
        ``rho`` scalar or vector).
    bounds : dict of arrays ``L, l, m, M, u, U``; default :func:`parameter_bounds`.
    law : ``"adaptive"`` or ``"nonadaptive"``.
    trajectory : callable ``t -> (y_d, y_d', y_d'')``; default the circle (52).

    After each :meth:`step` these attributes hold the values **used** at that sample
    (i.e. the states at ``t_k``, before the advance): ``y_hat``, ``theta_hat``,
    ``sigma``, ``w``, and the quantities **computed** at that sample: ``zeta_1``, ``z``,
    ``s_o``, ``yhat_d``, ``F_c``, ``Y_f``, ``P``, ``G``, ``f_b``, ``tau``.  The advanced
    states (at ``t_{k+1}``) are in :attr:`state` (a dict of copies) and are what the
    next step uses; ``theta_hat_next`` / ``y_hat_next`` are shortcuts.
    """

    def __init__(
        self,
        cam,
        theta_nominal=THETA_A465,
        gains=None,
        theta_hat0=None,
        T=1e-3,
        law="adaptive",
        trajectory=circle_trajectory,
        bounds=None,
        lengths=LENGTHS,
        g0=G0,
    ):
        if law not in ("adaptive", "nonadaptive"):
            raise ValueError(law)
        gg = dict(DEFAULT_GAINS)
        if gains:
            gains = dict(gains)
            if "lambda" in gains:
                gains["forgetting"] = gains.pop("lambda")
            gg.update(gains)
        self.gains = gg
        self.cam = np.asarray(cam, float)
        self.theta_nominal = np.asarray(theta_nominal, float)
        p = self.theta_nominal.size
        self.p = p
        self.theta_hat0 = 0.5 * self.theta_nominal if theta_hat0 is None else np.asarray(theta_hat0, float)
        self.T = float(T)
        self.law = law
        self.trajectory = trajectory
        self.bounds = parameter_bounds(self.theta_nominal) if bounds is None else {
            k: np.asarray(v, float) for k, v in bounds.items()
        }
        self.lengths = lengths
        self.g0 = g0

        self.Lz = _diag(gg["Lambda_z"], 2)
        self.Ly = _diag(gg["Lambda_y"], 2)
        self.Kb = _diag(gg["K_beta"], 2)
        self.Kg = _diag(gg["K_gamma"], 2)
        self.Kp = _diag(gg["K_p"], 2)
        self.kd = float(gg["k_d"])
        self.k = float(gg["k"])
        self.lf = float(gg["lambda_f"])
        self.forgetting = float(gg["forgetting"])
        self.zeta_0 = float(gg["zeta_0"])
        self.zeta_2 = float(gg["zeta_2"])
        self.alpha_1 = float(gg["alpha_1"])
        self.alpha_2 = float(gg["alpha_2"])
        self.eps_1 = float(gg["eps_1"])
        self.eps_2 = float(gg["eps_2"])
        self.Gamma = _diag(gg["Gamma"], p)
        self.rho = np.broadcast_to(np.asarray(gg["rho"], float), (p,)).copy()
        self.R = R_phi(self.cam[3])
        self.a_f = math.exp(-self.lf * self.T)
        self.a_m = math.exp(-self.forgetting * self.T)
        self.c_m = (1.0 - self.a_m) / self.forgetting

    # -- state ---------------------------------------------------------------------
    def reset(self, t0, q0, y0):
        p = self.p
        self.t0 = float(t0)
        y0 = np.asarray(y0, float)
        _, yd_d, _ = self.trajectory(self.t0)
        yd, _, _ = self.trajectory(self.t0)
        self.s0 = -yd_d + self.Ly @ (y0 - yd)
        self.state = dict(
            y_hat=y0.copy(),
            w=np.zeros(2),
            sigma=np.zeros(2),
            F_f=np.zeros(2),
            P_f=np.zeros((2, p)),
            N_f=np.zeros((2, p)),
            Z=np.zeros((p, p)),
            b=np.zeros(p),
            theta_hat=self.theta_hat0.copy(),
        )

    @property
    def theta_hat_next(self):
        return self.state["theta_hat"]

    @property
    def y_hat_next(self):
        return self.state["y_hat"]

    def bounding_term(self, th, G):
        b = self.bounds
        sgn = np.where(th > b["M"], 1.0, np.where(th < b["m"], -1.0, 0.0))
        delta = np.where(
            th >= b["u"],
            (th - b["u"]) / (b["U"] - b["u"]),
            np.where(th <= b["l"], (b["l"] - th) / (b["l"] - b["L"]), 0.0),
        )
        return -sgn * self.rho * delta * np.abs(G)

    def step(self, t, q, y):
        st = self.state
        T = self.T
        q = np.asarray(q, float)
        y = np.asarray(y, float)
        y_hat, w, sigma = st["y_hat"], st["w"], st["sigma"]
        th = st["theta_hat"]
        yd, yd_d, yd_dd = self.trajectory(t)

        z = y - y_hat  # (17)
        s_d = self.s0 * math.exp(-self.k * (t - self.t0))  # (26)
        ebar = y_hat - yd
        yhat_d = yd_d - self.Ly @ ebar + s_d + self.kd * (self.Lz @ w) + (self.Lz + self.kd * np.eye(2)) @ z
        yo_d = yhat_d - self.Lz @ z  # (18)
        s = yhat_d - yd_d + self.Ly @ ebar  # (24)
        s_1 = s - s_d  # (25)
        sigma_d = self.Kb @ s_1 + np.sign(s_1)  # (29)
        yr_d = yd_d - self.Ly @ ebar + s_d - self.Kg @ sigma  # (22)
        yr_dd = yd_dd - self.Ly @ (yhat_d - yd_d) - self.k * s_d - self.Kg @ sigma_d  # (23)
        s_o = yo_d - yr_d  # (31)
        Jq = J(q, self.lengths)

        # record values used at this sample
        self.y_hat = y_hat.copy()
        self.w = w.copy()
        self.sigma = sigma.copy()
        self.theta_hat = th.copy()
        self.z = z
        self.s_o = s_o
        self.yhat_d = yhat_d
        self.yr_d, self.yr_dd = yr_d, yr_dd

        if self.law == "nonadaptive":
            tau = -Jq.T @ self.R @ (self.Kp @ s_o)  # (30)
            self.zeta_1 = float("nan")
            self.F_c = -self.Kp @ s_o
        else:
            cam = self.cam
            Y_a = regressor_y(q, yr_d, yr_dd, cam, self.lengths, self.g0)  # (33)
            Y_P = momentum_regressor_y(q, yhat_d, cam, self.lengths)
            Y_N = regressor_n_y(q, yhat_d, cam, self.lengths, self.g0)
            Y_f = self.lf * (Y_P - st["P_f"]) + st["N_f"]
            F_f, Z, b = st["F_f"], st["Z"], st["b"]
            YtY = Y_f.T @ Y_f
            YtF = Y_f.T @ F_f
            P = Z + self.zeta_0 * YtY
            absP = np.abs(P)
            lmin = max(0.0, float(np.min(np.diag(P) - (absP.sum(axis=1) - np.diag(absP)))))
            Yso = Y_a.T @ s_o
            zeta_1 = self.alpha_1 * float(np.linalg.norm(Yso)) / ((lmin + self.eps_2) * self.eps_1) + self.alpha_2
            G = Yso + zeta_1 * (P @ th - b - self.zeta_0 * YtF)
            f_b = self.bounding_term(th, G)
            F_c = Y_a @ th - self.Kp @ s_o  # (33)
            tau = Jq.T @ self.R @ F_c  # (36)

            # advance the adaptive states
            th_new = np.linalg.solve(
                self.Gamma + T * zeta_1 * P,
                self.Gamma @ th - T * (Yso - zeta_1 * (b + self.zeta_0 * YtF) - f_b),
            )
            st["F_f"] = self.a_f * F_f + (1.0 - self.a_f) * F_c
            st["P_f"] = self.a_f * st["P_f"] + (1.0 - self.a_f) * Y_P
            st["N_f"] = self.a_f * st["N_f"] + (1.0 - self.a_f) * Y_N
            st["Z"] = self.a_m * Z + self.c_m * self.zeta_2 * YtY
            st["b"] = self.a_m * b + self.c_m * self.zeta_2 * YtF
            st["theta_hat"] = th_new

            self.zeta_1 = zeta_1
            self.Y_a, self.Y_P, self.Y_N, self.Y_f = Y_a, Y_P, Y_N, Y_f
            self.P, self.G, self.f_b, self.F_c = P, G, f_b, F_c
            self.lmin = lmin

        # observer and sliding states: explicit Euler
        st["y_hat"] = y_hat + T * yhat_d
        st["w"] = w + T * z
        st["sigma"] = sigma + T * sigma_d
        self.tau = tau
        return tau


# --------------------------------------------------------------------------------------
# Plant
# --------------------------------------------------------------------------------------


class ReferencePlant:
    """True arm with Coulomb friction ``fc * tanh(qd / v_s)``; RK4 with a fine substep.

    ``advance(tau, T)`` holds ``tau`` constant over ``T`` and integrates with
    ``round(T / dt)`` RK4 substeps.  ``measure()`` is the image of the target through
    the true camera.
    """

    def __init__(self, pi=PI_A465, cam=CAM_PAPER, q0=(0.0, 0.0), qd0=(0.0, 0.0), dt=1e-4,
                 v_s=0.01, lengths=LENGTHS, g0=G0):
        self.pi = _pi(pi).copy()
        self.cam = np.asarray(cam, float)
        self.dt = float(dt)
        self.v_s = float(v_s)
        self.lengths = lengths
        self.g0 = g0
        self.q = np.array(q0, float)
        self.qd = np.array(qd0, float)
        # scalar constants for the fast derivative
        ZZ1, MX1, MY1, ZZ2, MX2, MY2, M2 = _std(self.pi)
        self._c = (ZZ1, MX1, MY1, ZZ2, MX2, MY2, M2, self.pi[0, 4], self.pi[1, 4],
                   self.pi[0, 5], self.pi[1, 5])

    def accel(self, q1, q2, w1, w2, t1, t2):
        """Forward dynamics in scalars (same closed form as H, C, g above)."""
        ZZ1, MX1, MY1, ZZ2, MX2, MY2, M2, fv1, fv2, fc1, fc2 = self._c
        l1 = self.lengths[0]
        g0 = self.g0
        c1, s1 = math.cos(q1), math.sin(q1)
        c2, s2 = math.cos(q2), math.sin(q2)
        c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
        A = MX2 * c2 - MY2 * s2
        h = l1 * (MX2 * s2 + MY2 * c2)
        H11 = ZZ1 + ZZ2 + l1 * l1 * M2 + 2.0 * l1 * A
        H12 = ZZ2 + l1 * A
        H22 = ZZ2
        gg2 = g0 * (MX2 * c12 - MY2 * s12)
        gg1 = g0 * ((MX1 + l1 * M2) * c1 - MY1 * s1) + gg2
        r1 = t1 - fc1 * math.tanh(w1 / self.v_s) - (-h * w2 * w1 - h * (w1 + w2) * w2) - fv1 * w1 - gg1
        r2 = t2 - fc2 * math.tanh(w2 / self.v_s) - h * w1 * w1 - fv2 * w2 - gg2
        det = H11 * H22 - H12 * H12
        return (H22 * r1 - H12 * r2) / det, (H11 * r2 - H12 * r1) / det

    def advance(self, tau, T=1e-3):
        n = max(1, int(round(T / self.dt)))
        h = T / n
        t1, t2 = float(tau[0]), float(tau[1])
        q1, q2 = float(self.q[0]), float(self.q[1])
        w1, w2 = float(self.qd[0]), float(self.qd[1])
        f = self.accel
        for _ in range(n):
            a1, a2 = f(q1, q2, w1, w2, t1, t2)
            k1 = (w1, w2, a1, a2)
            b1, b2 = f(q1 + 0.5 * h * k1[0], q2 + 0.5 * h * k1[1], w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, t1, t2)
            k2 = (w1 + 0.5 * h * a1, w2 + 0.5 * h * a2, b1, b2)
            c1_, c2_ = f(q1 + 0.5 * h * k2[0], q2 + 0.5 * h * k2[1], w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, t1, t2)
            k3 = (w1 + 0.5 * h * b1, w2 + 0.5 * h * b2, c1_, c2_)
            d1, d2 = f(q1 + h * k3[0], q2 + h * k3[1], w1 + h * c1_, w2 + h * c2_, t1, t2)
            k4 = (w1 + h * c1_, w2 + h * c2_, d1, d2)
            q1 += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            q2 += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            w1 += h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            w2 += h / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        self.q = np.array([q1, q2])
        self.qd = np.array([w1, w2])

    def measure(self):
        return image(self.q, self.cam, self.lengths)


# --------------------------------------------------------------------------------------
# Closed-loop simulation
# --------------------------------------------------------------------------------------


def simulate_reference(duration, phi, phi_nominal=None, law="adaptive", T=1e-3, dt=1e-4,
                       gains=None, theta_hat0=None, pi_true=PI_A465, cam_base=CAM_PAPER,
                       trajectory=circle_trajectory):
    """Scenario paper-circle with the reference plant and controller.

    Returns a dict of arrays, one row per sample ``t_k = k T`` (k = 0 .. N-1):
    ``t, q, y`` (measured), ``y_d``, ``y_hat`` (observer state used at t_k, so
    ``y - y_hat`` is the z of that sample), ``tau`` and ``theta_hat`` (estimate used at
    t_k).  ``zeta_1`` is included too.
    """
    if phi_nominal is None:
        phi_nominal = phi
    cam_true = np.array(cam_base, float)
    cam_true[3] = phi
    cam_nom = np.array(cam_base, float)
    cam_nom[3] = phi_nominal
    theta_nom = base_parameters(pi_true)  # the scenario's nominal values are the description's
    yd0, _, _ = trajectory(0.0)
    q0 = initial_configuration(yd0, cam_true, "up")
    plant = ReferencePlant(pi_true, cam_true, q0=q0, dt=dt)
    ctrl = ReferenceController(cam_nom, theta_nom, gains=gains, theta_hat0=theta_hat0, T=T,
                               law=law, trajectory=trajectory)
    N = int(round(duration / T))
    out = {k: [] for k in ("t", "q", "y", "y_d", "y_hat", "tau", "theta_hat", "zeta_1")}
    y0 = plant.measure()
    ctrl.reset(0.0, plant.q.copy(), y0)
    for k in range(N):
        t = k * T
        y = plant.measure()
        tau = ctrl.step(t, plant.q, y)
        out["t"].append(t)
        out["q"].append(plant.q.copy())
        out["y"].append(y)
        out["y_d"].append(trajectory(t)[0])
        out["y_hat"].append(ctrl.y_hat)
        out["tau"].append(tau)
        out["theta_hat"].append(ctrl.theta_hat)
        out["zeta_1"].append(ctrl.zeta_1)
        if not np.all(np.isfinite(tau)):
            break
        plant.advance(tau, T)
    return {k: np.asarray(v) for k, v in out.items()}


if __name__ == "__main__":  # pragma: no cover - the measurement of the brief
    import sys
    import time

    dur = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
    for ph in [float(a) for a in sys.argv[2:]] or [0.0, math.pi / 4]:
        t0 = time.time()
        r = simulate_reference(dur, ph)
        sel = r["t"] >= 15.0
        e = np.max(np.abs(r["y"][sel] - r["y_d"][sel]), axis=0)
        z = np.max(np.abs(r["y"][sel] - r["y_hat"][sel]), axis=0)
        print(f"phi={ph:.4f}: |y-y_d| max {e}, |y-y_hat| max {z}, theta_hat(end) {r['theta_hat'][-1]}, "
              f"{time.time() - t0:.1f}s", flush=True)
