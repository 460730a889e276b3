"""Tests of the independent reference (tests/reference_ivs.py) itself.

Every closed-form piece is checked against something computed a different way:
energies built from link COM positions and finite differences, time derivatives by
central differences along smooth motions, an ODE solver for the plant.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import reference_ivs as ref  # noqa: E402

LEN = ref.LENGTHS
G0 = ref.G0


# ---------------------------------------------------------------------------------------
# independent energy-based model: link COM positions and orientations
# ---------------------------------------------------------------------------------------


def _rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def com_positions(q, pi, lengths=LEN):
    p = np.asarray(pi, float).reshape(2, 6)
    l1 = lengths[0]
    p1 = _rot(q[0]) @ p[0, 1:3]
    p2 = l1 * np.array([math.cos(q[0]), math.sin(q[0])]) + _rot(q[0] + q[1]) @ p[1, 1:3]
    return p1, p2


def num_jac(f, x, h=1e-6):
    x = np.asarray(x, float)
    f0 = np.asarray(f(x))
    Jn = np.zeros((f0.size, x.size))
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        Jn[:, i] = (np.asarray(f(x + e)) - np.asarray(f(x - e))).ravel() / (2 * h)
    return Jn


def H_energy(q, pi, lengths=LEN):
    """H = sum m_i Jv_i^T Jv_i + Izz_i Jw_i^T Jw_i, COM Jacobians by central differences."""
    p = np.asarray(pi, float).reshape(2, 6)
    Jv1 = num_jac(lambda qq: com_positions(qq, p, lengths)[0], q)
    Jv2 = num_jac(lambda qq: com_positions(qq, p, lengths)[1], q)
    Jw1 = np.array([[1.0, 0.0]])
    Jw2 = np.array([[1.0, 1.0]])
    return (p[0, 0] * Jv1.T @ Jv1 + p[1, 0] * Jv2.T @ Jv2
            + p[0, 3] * Jw1.T @ Jw1 + p[1, 3] * Jw2.T @ Jw2)


def potential(q, pi, lengths=LEN, g0=G0):
    p = np.asarray(pi, float).reshape(2, 6)
    p1, p2 = com_positions(q, p, lengths)
    return g0 * (p[0, 0] * p1[1] + p[1, 0] * p2[1])


def kinetic(q, qd, pi, lengths=LEN):
    return 0.5 * qd @ H_energy(q, pi, lengths) @ qd


def christoffel_C(q, qd, Hfun, h=1e-5):
    """C_kj = sum_i c_ijk qd_i, c_ijk = 1/2 (dH_kj/dq_i + dH_ki/dq_j - dH_ij/dq_k)."""
    n = len(q)
    dH = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        dH.append((Hfun(q + e) - Hfun(q - e)) / (2 * h))
    Cn = np.zeros((n, n))
    for k in range(n):
        for j in range(n):
            Cn[k, j] = sum(0.5 * (dH[i][k, j] + dH[j][k, i] - dH[k][i, j]) * qd[i]
                           for i in range(n))
    return Cn


def random_pi(rng, cy_zero=False):
    p = np.zeros((2, 6))
    p[:, 0] = rng.uniform(0.5, 3.0, 2)
    p[:, 1] = rng.uniform(-0.2, 0.3, 2)
    p[:, 2] = 0.0 if cy_zero else rng.uniform(-0.05, 0.05, 2)
    p[:, 3] = rng.uniform(0.005, 0.05, 2)
    p[:, 4] = rng.uniform(0.1, 1.0, 2)
    p[:, 5] = rng.uniform(0.0, 0.5, 2)
    return p


def random_q(rng):
    # keep away from the singular q2 = 0 (and q2 = pi)
    return np.array([rng.uniform(-np.pi, np.pi), rng.choice([-1, 1]) * rng.uniform(0.4, 2.6)])


def random_cam(rng):
    cam = ref.CAM_PAPER.copy()
    cam[3] = rng.uniform(-np.pi, np.pi)
    return cam


SEEDS = [0, 1, 2, 3, 4]


# ---------------------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_and_derivative(seed):
    rng = np.random.default_rng(seed)
    q = random_q(rng)
    qd = rng.normal(size=2)
    np.testing.assert_allclose(ref.J(q), num_jac(ref.fk, q), atol=1e-9)
    h = 1e-6
    Jd = (ref.J(q + h * qd) - ref.J(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(ref.Jdot(q, qd), Jd, atol=1e-8)


# ---------------------------------------------------------------------------------------
# joint-space dynamics against energies
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_H_against_com_jacobians(seed):
    rng = np.random.default_rng(seed)
    pi, q = random_pi(rng), random_q(rng)
    np.testing.assert_allclose(ref.H(q, pi), H_energy(q, pi), rtol=1e-8, atol=1e-9)
    # kinetic energy directly: 1/2 sum m |p_i'|^2 + Izz w_i^2, velocities by differences
    qd = rng.normal(size=2)
    h = 1e-6
    Tk = 0.0
    for i, (pa, pb) in enumerate(zip(com_positions(q + h * qd, pi), com_positions(q - h * qd, pi))):
        v = (pa - pb) / (2 * h)
        w = qd[0] if i == 0 else qd[0] + qd[1]
        Tk += 0.5 * pi[i, 0] * v @ v + 0.5 * pi[i, 3] * w * w
    assert abs(0.5 * qd @ ref.H(q, pi) @ qd - Tk) < 1e-8 * max(1.0, Tk)


@pytest.mark.parametrize("seed", SEEDS)
def test_C_against_numeric_christoffel(seed):
    rng = np.random.default_rng(seed)
    pi, q, qd = random_pi(rng), random_q(rng), rng.normal(size=2)
    Cn = christoffel_C(q, qd, lambda qq: H_energy(qq, pi), h=1e-4)
    np.testing.assert_allclose(ref.C(q, qd, pi), Cn, atol=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_g_against_potential(seed):
    rng = np.random.default_rng(seed)
    pi, q = random_pi(rng), random_q(rng)
    gn = num_jac(lambda qq: np.array([potential(qq, pi)]), q).ravel()
    np.testing.assert_allclose(ref.g(q, pi), gn, atol=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
def test_lagrange_equation_directly(seed):
    """tau = d/dt dL/dqd - dL/dq + D qd by finite differences of L = T - V."""
    rng = np.random.default_rng(seed)
    pi, q, qd, qdd = random_pi(rng), random_q(rng), rng.normal(size=2), rng.normal(size=2)
    h = 1e-4

    def p_of(qq, vv):  # generalized momentum dT/dqd = H qd (T is quadratic)
        return num_jac(lambda x: np.array([kinetic(qq, x, pi)]), vv, h=1e-3).ravel()

    dpdt = (p_of(q + h * qd + 0.5 * h * h * qdd, qd + h * qdd)
            - p_of(q - h * qd + 0.5 * h * h * qdd, qd - h * qdd)) / (2 * h)
    dTdq = num_jac(lambda x: np.array([kinetic(x, qd, pi)]), q, h=1e-4).ravel()
    dVdq = num_jac(lambda x: np.array([potential(x, pi)]), q).ravel()
    tau = dpdt - dTdq + dVdq + pi[:, 4] * qd
    np.testing.assert_allclose(ref.inverse_dynamics(q, qd, qdd, pi), tau, atol=1e-5)


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_space_properties(seed):
    rng = np.random.default_rng(seed)
    pi, q = random_pi(rng), random_q(rng)
    x, y = rng.normal(size=2), rng.normal(size=2)
    S = ref.Hdot(q, x, pi) - 2 * ref.C(q, x, pi)
    np.testing.assert_allclose(S, -S.T, atol=1e-12)
    np.testing.assert_allclose(ref.C(q, x, pi) @ y, ref.C(q, y, pi) @ x, atol=1e-12)
    h = 1e-6
    Hd = (ref.H(q + h * x, pi) - ref.H(q - h * x, pi)) / (2 * h)
    np.testing.assert_allclose(ref.Hdot(q, x, pi), Hd, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(ref.H(q, pi)) > 0)


@pytest.mark.parametrize("seed", SEEDS)
def test_forward_dynamics_inverts(seed):
    rng = np.random.default_rng(seed)
    pi, q, qd, qdd = random_pi(rng), random_q(rng), rng.normal(size=2), rng.normal(size=2)
    tau = ref.inverse_dynamics(q, qd, qdd, pi)
    np.testing.assert_allclose(ref.forward_dynamics(q, qd, tau, pi), qdd, atol=1e-10)


def test_energy_conserved_without_friction():
    pi = ref.PI_A465.copy()
    pi[:, 2] = [0.01, -0.02]
    pi[:, 4] = 0.0
    q, qd = np.array([0.3, 1.0]), np.array([1.0, -2.0])

    def E(q, qd):
        return 0.5 * qd @ ref.H(q, pi) @ qd + potential(q, pi)

    E0 = E(q, qd)
    h = 1e-3
    for _ in range(1000):
        def f(x):
            return np.concatenate([x[2:], ref.forward_dynamics(x[:2], x[2:], np.zeros(2), pi)])
        x = np.concatenate([q, qd])
        k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, qd = x[:2], x[2:]
    assert abs(E(q, qd) - E0) < 1e-7 * max(1.0, abs(E0))


# ---------------------------------------------------------------------------------------
# base parameters and regressor
# ---------------------------------------------------------------------------------------


def test_theta_nominal_values():
    th = ref.THETA_A465
    l1 = ref.L1
    ZZ1 = 0.020 + 2.0 * 0.15 ** 2
    ZZ2 = 0.015 + 1.5 * 0.16 ** 2
    np.testing.assert_allclose(th, [ZZ1 + l1 ** 2 * 1.5, 2.0 * 0.15 + l1 * 1.5, 0.5, ZZ2, 1.5 * 0.16, 0.3])


@pytest.mark.parametrize("seed", SEEDS)
def test_regressor_times_theta(seed):
    rng = np.random.default_rng(seed)
    pi = random_pi(rng, cy_zero=True)
    th = ref.base_parameters(pi)
    q, v, a = random_q(rng), rng.normal(size=2), rng.normal(size=2)
    np.testing.assert_allclose(ref.regressor(q, v, a) @ th, ref.inverse_dynamics(q, v, a, pi), atol=1e-12)
    # theta-form matrices agree with the physical ones
    np.testing.assert_allclose(ref.H_th(q, th), ref.H(q, pi), atol=1e-14)
    np.testing.assert_allclose(ref.C_th(q, v, th), ref.C(q, v, pi), atol=1e-14)
    np.testing.assert_allclose(ref.Hdot_th(q, v, th), ref.Hdot(q, v, pi), atol=1e-14)
    np.testing.assert_allclose(ref.g_th(q, th), ref.g(q, pi), atol=1e-13)
    np.testing.assert_allclose(ref.D_th(th), ref.D(pi), atol=1e-15)
    # linearity: columns are the model with unit parameters
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1
        col = ref.H_th(q, e) @ a + ref.C_th(q, v, e) @ v + ref.D_th(e) @ v + ref.g_th(q, e)
        np.testing.assert_allclose(ref.regressor(q, v, a)[:, j], col, atol=1e-13)


# ---------------------------------------------------------------------------------------
# camera and image-space model
# ---------------------------------------------------------------------------------------


def test_alpha_l_value():
    assert abs(ref.alpha_l(ref.CAM_PAPER) - 488.1) < 0.01


@pytest.mark.parametrize("seed", SEEDS)
def test_camera_maps(seed):
    rng = np.random.default_rng(seed)
    cam, q = random_cam(rng), random_q(rng)
    R = ref.R_phi(cam[3])
    np.testing.assert_allclose(R @ R, np.eye(2), atol=1e-15)
    np.testing.assert_allclose(R, R.T)
    y = ref.image(q, cam)
    np.testing.assert_allclose(ref.image_to_plane(y, cam), ref.fk(q), atol=1e-12)
    np.testing.assert_allclose(ref.image_jacobian(q, cam), num_jac(lambda x: ref.image(x, cam), q), rtol=1e-7)


@pytest.mark.parametrize("phi", [0.0, math.pi / 4, 1.0])
def test_initial_configuration(phi):
    cam = ref.CAM_PAPER.copy()
    cam[3] = phi
    y0 = np.array([265.0, 125.0])
    qu = ref.initial_configuration(y0, cam, "up")
    qdn = ref.initial_configuration(y0, cam, "down")
    np.testing.assert_allclose(ref.image(qu, cam), y0, atol=1e-9)
    np.testing.assert_allclose(ref.image(qdn, cam), y0, atol=1e-9)
    assert ref.elbow_point(qu)[1] > ref.elbow_point(qdn)[1]


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_rate_mapping(seed):
    rng = np.random.default_rng(seed)
    cam, q, qd, qdd = random_cam(rng), random_q(rng), rng.normal(size=2), rng.normal(size=2)
    al, R = ref.alpha_l(cam), ref.R_phi(cam[3])
    v = al * R @ ref.J(q) @ qd
    a = al * R @ (ref.J(q) @ qdd + ref.Jdot(q, qd) @ qd)
    qd_v, qdd_a, _, _ = ref.joint_rates(q, v, a, cam)
    np.testing.assert_allclose(qd_v, qd, atol=1e-10)
    np.testing.assert_allclose(qdd_a, qdd, atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_image_space_identity(seed):
    rng = np.random.default_rng(seed)
    pi = random_pi(rng, cy_zero=True)
    th = ref.base_parameters(pi)
    cam, q, v, a = random_cam(rng), random_q(rng), 100 * rng.normal(size=2), 100 * rng.normal(size=2)
    Hy, Cy, Dy, gy, _ = ref.image_model(q, v, pi, cam)
    qd, qdd, Ji, _ = ref.joint_rates(q, v, a, cam)
    R = ref.R_phi(cam[3])
    rhs = R @ Ji.T @ ref.inverse_dynamics(q, qd, qdd, pi)
    lhs = Hy @ a + Cy @ v + Dy @ v + gy
    np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(ref.regressor_y(q, v, a, cam) @ th, rhs, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(ref.momentum_regressor_y(q, v, cam) @ th, Hy @ v, rtol=1e-10, atol=1e-12)
    # theta form of the image model agrees with the physical form
    for A_, B_ in zip(ref.image_model_th(q, v, th, cam), ref.image_model(q, v, pi, cam)):
        np.testing.assert_allclose(A_, B_, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_image_space_properties(seed):
    rng = np.random.default_rng(seed)
    pi = random_pi(rng)
    cam, q = random_cam(rng), random_q(rng)
    v, w = 100 * rng.normal(size=2), 100 * rng.normal(size=2)
    Hy, Cy, _, _, Hyd = ref.image_model(q, v, pi, cam)
    np.testing.assert_allclose(Hy, Hy.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(Hy) > 0)
    S = Hyd - 2 * Cy
    np.testing.assert_allclose(S, -S.T, atol=1e-12 * np.abs(Cy).max())
    Cw = ref.image_model(q, w, pi, cam)[1]
    np.testing.assert_allclose(Cy @ w, Cw @ v, rtol=1e-9, atol=1e-12)
    # H_y' is the time derivative of H_y along qd = qd_v
    qd = ref.joint_rates(q, v, None, cam)[0]
    h = 1e-6
    Hyn = (ref.image_model(q + h * qd, v, pi, cam)[0] - ref.image_model(q - h * qd, v, pi, cam)[0]) / (2 * h)
    np.testing.assert_allclose(Hyd, Hyn, rtol=1e-6, atol=1e-9 * np.abs(Hyd).max())


@pytest.mark.parametrize("phi", [0.0, math.pi / 4, -2.0])
def test_Y_N_along_motion(phi):
    """F = d/dt(H_y y') + Y_N(q, y') theta along a smooth motion, central differences."""
    cam = ref.CAM_PAPER.copy()
    cam[3] = phi
    pi = ref.PI_A465
    th = ref.THETA_A465
    q0 = np.array([1.2, -1.4])

    def traj(t):
        q = q0 + np.array([0.3 * math.sin(2 * t), 0.2 * math.sin(3 * t + 0.5)])
        qd = np.array([0.6 * math.cos(2 * t), 0.6 * math.cos(3 * t + 0.5)])
        qdd = np.array([-1.2 * math.sin(2 * t), -1.8 * math.sin(3 * t + 0.5)])
        return q, qd, qdd

    def momentum(t):
        q, qd, _ = traj(t)
        yd = ref.image_jacobian(q, cam) @ qd
        return ref.momentum_regressor_y(q, yd, cam) @ th

    h = 1e-5
    for t in np.linspace(0.0, 2.0, 7):
        q, qd, qdd = traj(t)
        yd = ref.image_jacobian(q, cam) @ qd
        F = ref.R_phi(phi) @ np.linalg.inv(ref.J(q)).T @ ref.inverse_dynamics(q, qd, qdd, pi)
        dP = (momentum(t + h) - momentum(t - h)) / (2 * h)
        rhs = dP + ref.regressor_n_y(q, yd, cam) @ th
        np.testing.assert_allclose(rhs, F, rtol=1e-7, atol=1e-7 * np.abs(F).max())


# ---------------------------------------------------------------------------------------
# plant
# ---------------------------------------------------------------------------------------


def test_plant_accel_matches_model():
    rng = np.random.default_rng(7)
    pi = random_pi(rng)
    plant = ref.ReferencePlant(pi, ref.CAM_PAPER)
    for _ in range(5):
        q, qd, tau = random_q(rng), rng.normal(size=2), rng.normal(size=2)
        qdd = ref.forward_dynamics(q, qd, tau - ref.coulomb(qd, pi), pi)
        np.testing.assert_allclose(plant.accel(*q, *qd, *tau), qdd, rtol=1e-12, atol=1e-12)


def test_plant_rk4_against_solve_ivp():
    from scipy.integrate import solve_ivp

    pi = ref.PI_A465
    q0 = np.array([1.6, -1.4])
    plant = ref.ReferencePlant(pi, ref.CAM_PAPER, q0=q0)
    tau = np.array([4.0, 1.0])
    for _ in range(50):
        plant.advance(tau, 1e-3)

    def f(t, x):
        return np.concatenate([x[2:], ref.forward_dynamics(x[:2], x[2:], tau - ref.coulomb(x[2:], pi), pi)])

    sol = solve_ivp(f, (0, 0.05), np.concatenate([q0, [0, 0]]), method="Radau", rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(plant.q, sol.y[:2, -1], atol=1e-9)
    np.testing.assert_allclose(plant.qd, sol.y[2:, -1], atol=1e-7)


# ---------------------------------------------------------------------------------------
# controller pieces
# ---------------------------------------------------------------------------------------


def test_bounds_and_mirroring():
    b = ref.parameter_bounds(np.array([2.0, -2.0]))
    for k, (pos, neg) in dict(L=(0.1, -10), l=(0.2, -8), m=(0.4, -6), M=(6, -0.4), u=(8, -0.2),
                              U=(10, -0.1)).items():
        np.testing.assert_allclose(b[k], [pos, neg])
    order = ["L", "l", "m", "M", "u", "U"]
    for a_, b_ in zip(order, order[1:]):
        assert np.all(b[a_] < b[b_])


def test_bounding_term():
    ctrl = ref.ReferenceController(ref.CAM_PAPER, np.ones(6))
    G = np.array([1.0, -2.0, 3.0, 1.0, 1.0, 1.0])
    th = np.array([1.0, 4.5, 0.05 + 0.5 * 0.05, 3.5, 0.15, 6.0])
    fb = ctrl.bounding_term(th, G)
    # inside [m, M]: 0; above u: -rho (th-u)/(U-u)|G|; below l: +rho (l-th)/(l-L)|G|;
    # between M and u (or l and m): delta = 0
    np.testing.assert_allclose(fb, [0, -2 * 0.5 * 2, 2 * 0.5 * 3, 0, 0, -2 * 2 * 1])


def test_circle_derivatives():
    h = 1e-5
    for t in [0.0, 1.3, 7.0]:
        y, yd, ydd = ref.circle_trajectory(t)
        np.testing.assert_allclose(yd, (ref.circle_trajectory(t + h)[0] - ref.circle_trajectory(t - h)[0]) / (2 * h),
                                   rtol=1e-8)
        np.testing.assert_allclose(ydd, (ref.circle_trajectory(t + h)[1] - ref.circle_trajectory(t - h)[1]) / (2 * h),
                                   rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(ref.circle_trajectory(0.0)[0], [265, 125])


def _run_steps(ctrl, n, cam_true):
    q0 = ref.initial_configuration((265.0, 125.0), cam_true)
    plant = ref.ReferencePlant(ref.PI_A465, cam_true, q0=q0)
    ctrl.reset(0.0, plant.q, plant.measure())
    for k in range(n):
        tau = ctrl.step(k * ctrl.T, plant.q, plant.measure())
        plant.advance(tau, ctrl.T)
    return plant


def test_implicit_update_satisfies_continuous_law():
    """Gamma (th+ - th)/T = -(G(th+) - f_b) with G at the new estimate (linearly implicit)."""
    ctrl = ref.ReferenceController(ref.CAM_PAPER, ref.THETA_A465, gains=dict(Gamma=[50, 60, 70, 80, 90, 100.0]))
    _run_steps(ctrl, 300, ref.CAM_PAPER)
    th, thn = ctrl.theta_hat, ctrl.theta_hat_next
    G_new = ctrl.G + ctrl.zeta_1 * ctrl.P @ (thn - th)
    lhs = ctrl.Gamma @ (thn - th) / ctrl.T
    np.testing.assert_allclose(lhs, -(G_new - ctrl.f_b), rtol=1e-9, atol=1e-9 * np.abs(lhs).max())
    assert ctrl.zeta_1 >= ctrl.alpha_2


def test_adaptive_first_step_equals_nonadaptive_at_zero_theta():
    cam = ref.CAM_PAPER.copy()
    cam[3] = 0.4
    a = ref.ReferenceController(cam, ref.THETA_A465, theta_hat0=np.zeros(6), law="adaptive")
    n = ref.ReferenceController(cam, ref.THETA_A465, law="nonadaptive")
    q = ref.initial_configuration((265.0, 125.0), cam)
    y = ref.image(q, cam) + np.array([0.3, -0.2])
    for c in (a, n):
        c.reset(0.0, q, ref.image(q, cam))
    np.testing.assert_allclose(a.step(0.0, q, y), n.step(0.0, q, y), atol=1e-14)


def test_observer_velocity_at_rest_start():
    """At reset (robot at rest, z = 0, w = 0), yhat_d = 0 and s = s_d."""
    ctrl = ref.ReferenceController(ref.CAM_PAPER, ref.THETA_A465)
    q = ref.initial_configuration((275.0, 120.0), ref.CAM_PAPER)
    y = ref.image(q, ref.CAM_PAPER)
    ctrl.reset(0.0, q, y)
    ctrl.step(0.0, q, y)
    np.testing.assert_allclose(ctrl.yhat_d, 0.0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# closed loop
# ---------------------------------------------------------------------------------------


def test_closed_loop_short_run_defaults():
    """docs/algorithm.md §10 defaults (Gamma = 100): bounded (an adaptive oscillation is
    present with these gains in this reference; see the measurement report)."""
    r = ref.simulate_reference(2.0, 0.0)
    assert np.all(np.isfinite(r["tau"])) and len(r["t"]) == 2000
    e = np.abs(r["y"] - r["y_d"])
    z = np.abs(r["y"] - r["y_hat"])
    assert e.max() < 15.0  # bounded transient (px)
    assert z.max() < 10.0
    assert np.abs(r["tau"]).max() < 50.0
    assert np.all(np.abs(r["theta_hat"]) < 2.0)


def test_closed_loop_short_run_converges():
    """Gamma = 1000: the transient of the first second dies out, the observer tracks."""
    r = ref.simulate_reference(2.0, 0.0, gains=dict(Gamma=1000.0))
    assert np.all(np.isfinite(r["tau"]))
    e = np.abs(r["y"] - r["y_d"])
    z = np.abs(r["y"] - r["y_hat"])
    assert e[:1000].max() < 6.0
    assert e[1000:].max() < 0.5
    assert e[1000:].max() < 0.25 * e[:1000].max()
    assert z.max() < 1.5 and z[1000:].max() < 0.3
    b = ref.parameter_bounds(ref.THETA_A465)
    assert np.all(r["theta_hat"] >= b["L"]) and np.all(r["theta_hat"] <= b["U"])


def test_closed_loop_reduces_initial_offset():
    """Start 20 px off the trajectory: the tracking error decays."""
    cam = ref.CAM_PAPER
    yd0 = np.array([265.0, 125.0])

    def traj(t):
        return ref.circle_trajectory(t)

    q0 = ref.initial_configuration(yd0 + np.array([20.0, -15.0]), cam)
    plant = ref.ReferencePlant(ref.PI_A465, cam, q0=q0)
    ctrl = ref.ReferenceController(cam, ref.THETA_A465, trajectory=traj)
    ctrl.reset(0.0, plant.q, plant.measure())
    errs = []
    for k in range(2000):
        t = k * 1e-3
        y = plant.measure()
        errs.append(np.linalg.norm(y - traj(t)[0]))
        plant.advance(ctrl.step(t, plant.q, y), 1e-3)
    errs = np.array(errs)
    assert errs[0] == pytest.approx(25.0, rel=1e-9)
    assert np.all(np.isfinite(errs))
    assert errs[1500:].max() < 0.4 * errs[0]
