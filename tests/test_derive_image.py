"""The image-space model (docs/algorithm.md §3, (3)–(16), (64)) against the joint-space model.

Joint rates are recovered from image rates by (64) here in plain NumPy (``J^-1``,
``d/dt J^-1 = -J^-1 J' J^-1``) from the joint-space J and J', never from the image module.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
import sympy as sp

from servogen.derive.image import ImageModel, NotImagePlanar
from servogen.derive.model import derive
from servogen.robots import PlanarArm, PlanarLink, preset

REL = 1e-9
N_STATES = 40
PAPER_CAM = np.array([72727.0, 0.008, 1.2, 0.0, 0.413, 0.137, 320.0, 240.0])


def R_phi(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, s], [s, -c]])


def alpha_l(cam):
    return cam[0] * cam[1] / (cam[2] - cam[1])


class Num:
    def __init__(self, m, lambdify):
        im = ImageModel(m)
        s = m.sym
        q, qd, pi, cam, v, a = s.q, s.qd, s.pi, im.cam, im.v, im.a
        self.m, self.im = m, im
        # joint space
        self.H = lambdify([q, pi], m.in_pi(m.H))
        self.C = lambdify([q, qd, pi], m.in_pi(m.C))
        self.D = lambdify([pi], m.in_pi(m.D))
        self.g = lambdify([q, pi], m.in_pi(m.g))
        self.J = lambdify([q], m.numeric(m.J))
        self.Jd = lambdify([q, qd], m.numeric(m.Jd))
        self.x = lambdify([q], m.numeric(m.x))
        self.beta = lambdify([pi], m.beta)
        # image space
        self.y = lambdify([q, cam], m.numeric(im.y))
        self.Jimg = lambdify([q, cam], m.numeric(im.image_jacobian))
        self.H_y = lambdify([q, cam, pi], m.in_pi(im.H_y))
        self.C_y = lambdify([q, v, cam, pi], m.in_pi(im.C_y))
        self.D_y = lambdify([q, cam, pi], m.in_pi(im.D_y))
        self.g_y = lambdify([q, cam, pi], m.in_pi(im.g_y))
        self.Y_y = lambdify([q, v, a, cam], m.numeric(im.Y_y))
        self.Y_P = lambdify([q, v, cam], m.numeric(im.Y_P))
        self.Y_N = lambdify([q, v, cam], m.numeric(im.Y_N))
        qd_v = im.joint_rate(v)
        Hy_dot = sum((im.H_y.diff(qi) * qdi for qi, qdi in zip(q, qd_v)), sp.zeros(2, 2))
        self.H_y_dot = lambdify([q, v, cam, pi], m.in_pi(Hy_dot))

    # (64), by hand
    def joint_rates(self, q, v, a, cam):
        J = self.J(q)
        Ji = np.linalg.inv(J)
        R, al = R_phi(cam[3]), alpha_l(cam)
        qd = Ji @ R @ v / al
        Ji_dot = -Ji @ self.Jd(q, qd) @ Ji
        qdd = (Ji @ R @ a + Ji_dot @ R @ v) / al
        return qd, qdd

    def tau(self, q, qd, qdd, pi):
        return self.H(q, pi) @ qdd + self.C(q, qd, pi) @ qd + self.D(pi) @ qd + self.g(q, pi).ravel()


@pytest.fixture(scope="module")
def num(derived_a465, lambdify):
    return Num(derived_a465, lambdify)


def random_cam(rng):
    return np.array([rng.uniform(5e4, 1e5), rng.uniform(0.005, 0.012), rng.uniform(0.8, 1.6),
                     rng.uniform(-np.pi, np.pi), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5),
                     rng.uniform(200, 400), rng.uniform(150, 300)])


def random_pi(rng):
    """a465 layout (m, cx, cy, Izz, fv, fc) x 2 with cy a structural zero."""
    return np.array([x for _ in range(2) for x in
                     (rng.uniform(0.5, 3), rng.uniform(-0.1, 0.3), 0.0, rng.uniform(0.005, 0.05),
                      rng.uniform(0.05, 1), rng.uniform(0, 0.5))])


def image_states(rng, count=N_STATES):
    """Away from the singular q2 = 0, pi: |sin q2| >= sin 0.3."""
    for _ in range(count):
        q2 = rng.uniform(0.3, np.pi - 0.3) * rng.choice([-1, 1])
        q = np.array([rng.uniform(-np.pi, np.pi), q2])
        yield q, rng.normal(size=2) * 50, rng.normal(size=2) * 100, random_cam(rng), random_pi(rng)


def test_image_model_is_the_joint_model_mapped(num):
    """With (64): H_y y'' + C_y y' + D_y y' + g_y = R_phi J^-T tau; and Y_y theta equals it."""
    rng = np.random.default_rng(21)
    worst = 0.0
    for q, v, a, cam, pi in image_states(rng):
        qd, qdd = num.joint_rates(q, v, a, cam)
        # (6) and its derivative reproduce y' and y'' (checks the hand (64))
        al, R, J = alpha_l(cam), R_phi(cam[3]), num.J(q)
        np.testing.assert_allclose(al * R @ J @ qd, v, rtol=1e-11, atol=1e-11 * np.abs(v).max())
        np.testing.assert_allclose(al * R @ (J @ qdd + num.Jd(q, qd) @ qd), a, rtol=1e-10,
                                   atol=1e-10 * np.abs(a).max())
        np.testing.assert_allclose(num.Jimg(q, cam), al * R @ J, rtol=1e-13)
        rhs = R @ np.linalg.inv(J).T @ num.tau(q, qd, qdd, pi)
        parts = [num.H_y(q, cam, pi) @ a, num.C_y(q, v, cam, pi) @ v, num.D_y(q, cam, pi) @ v,
                 num.g_y(q, cam, pi).ravel()]
        scale = sum(np.linalg.norm(p) for p in parts)
        worst = max(worst, np.linalg.norm(sum(parts) - rhs) / scale)
        Yy = num.Y_y(q, v, a, cam) @ num.beta(pi).ravel()
        worst = max(worst, np.linalg.norm(Yy - rhs) / scale)
        # (12), (14), (15) one by one
        Ji = np.linalg.inv(J)
        np.testing.assert_allclose(num.H_y(q, cam, pi), R @ Ji.T @ num.H(q, pi) @ Ji @ R / al, rtol=1e-10)
        np.testing.assert_allclose(num.D_y(q, cam, pi), R @ Ji.T @ num.D(pi) @ Ji @ R / al, rtol=1e-10)
        np.testing.assert_allclose(num.g_y(q, cam, pi).ravel(), R @ Ji.T @ num.g(q, pi).ravel(), rtol=1e-10,
                                   atol=1e-12 * np.linalg.norm(num.g(q, pi)))
    assert worst < REL


def test_image_inertia_spd_and_skew_and_symmetric_coriolis(num):
    rng = np.random.default_rng(22)
    for q, v, w, cam, pi in image_states(rng):
        Hy = num.H_y(q, cam, pi)
        assert np.linalg.norm(Hy - Hy.T) < 1e-13 * np.linalg.norm(Hy)
        assert np.linalg.eigvalsh((Hy + Hy.T) / 2).min() > 0
        Hd, Cy = num.H_y_dot(q, v, cam, pi), num.C_y(q, v, cam, pi)
        N = Hd - 2 * Cy
        scale = np.linalg.norm(Hd) + np.linalg.norm(Cy)
        assert np.linalg.norm(N + N.T) < REL * scale
        a, b = num.C_y(q, v, cam, pi) @ w, num.C_y(q, w, cam, pi) @ v
        scale = np.linalg.norm(num.C_y(q, v, cam, pi)) * np.linalg.norm(w) + np.linalg.norm(
            num.C_y(q, w, cam, pi)) * np.linalg.norm(v)
        assert np.linalg.norm(a - b) < REL * scale


def test_image_momentum_regressor(num):
    """Y_P(q, v) theta = H_y v."""
    rng = np.random.default_rng(23)
    for q, v, _, cam, pi in image_states(rng):
        ref = num.H_y(q, cam, pi) @ v
        assert np.linalg.norm(num.Y_P(q, v, cam) @ num.beta(pi).ravel() - ref) < REL * np.linalg.norm(ref)


def test_force_is_momentum_rate_plus_Y_N_along_a_motion(num):
    """F = d/dt(H_y y') + Y_N(q, y') theta along an integrated motion; d/dt by 4th-order
    central differences in time of H_y y' from the integrator's dense output."""
    from scipy.integrate import solve_ivp

    pi = num.m.robot.physical_vector()
    theta = num.beta(pi).ravel()
    cam = PAPER_CAM.copy()
    cam[3] = 0.6
    R, al = R_phi(cam[3]), alpha_l(cam)

    def torque(t, q, qd):
        return num.g(q, pi).ravel() + np.array([0.8 * np.sin(2 * t), 0.4 * np.cos(3 * t)]) - 0.5 * qd

    def f(t, s):
        q, qd = s[:2], s[2:]
        H = num.H(q, pi)
        rest = num.C(q, qd, pi) @ qd + num.D(pi) @ qd + num.g(q, pi).ravel()
        return np.concatenate([qd, np.linalg.solve(H, torque(t, q, qd) - rest)])

    sol = solve_ivp(f, (0, 1.6), [0.3, 1.2, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    assert sol.success

    def y_rate(t):
        s = sol.sol(t)
        return s[:2], s[2:], al * R @ num.J(s[:2]) @ s[2:]

    def momentum(t):
        q, _, yd = y_rate(t)
        return num.H_y(q, cam, pi) @ yd

    h = 1e-3
    worst = worst_wrong = 0.0
    for t in np.linspace(0.2, 1.4, 13):
        q, qd, yd = y_rate(t)
        assert abs(np.sin(q[1])) > 0.3, "the test motion came near the singularity"
        dP = (-momentum(t + 2 * h) + 8 * momentum(t + h) - 8 * momentum(t - h) + momentum(t - 2 * h)) / (12 * h)
        F = R @ np.linalg.inv(num.J(q)).T @ torque(t, q, qd)
        YN = num.Y_N(q, yd, cam) @ theta
        scale = np.linalg.norm(F) + np.linalg.norm(dP)
        worst = max(worst, np.linalg.norm(dP + YN - F) / scale)
        # negative control: without the -H_y' y' term of Y_N the identity fails clearly
        wrong = num.Y_y(q, yd, np.zeros(2), cam) @ theta
        worst_wrong = max(worst_wrong, np.linalg.norm(dP + wrong - F) / scale)
    assert worst < 1e-6
    assert worst_wrong > 1e-3


def test_camera_projection_by_hand(num):
    l1, l2 = 0.305, 0.330
    for phi in (0.0, np.pi / 4, -1.0):
        cam = PAPER_CAM.copy()
        cam[3] = phi
        al = 72727.0 * 0.008 / (1.2 - 0.008)
        assert abs(al - 488.1) < 0.05  # docs/scenarios.md
        for q in ([0.5, 1.0], [-0.3, -2.0], [2.0, 0.7]):
            q = np.array(q)
            x = np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]),
                          l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])
            d = x - [0.413, 0.137]
            c, s = np.cos(phi), np.sin(phi)
            y_hand = [al * (c * d[0] + s * d[1]) + 320.0, al * (s * d[0] - c * d[1]) + 240.0]
            np.testing.assert_allclose(num.x(q).ravel(), x, rtol=1e-14)
            np.testing.assert_allclose(num.y(q, cam).ravel(), y_hand, rtol=1e-13)
            # (6) against central differences of (3)
            hh = 1e-6
            Jfd = np.column_stack([(num.y(q + hh * e, cam) - num.y(q - hh * e, cam)).ravel() / (2 * hh)
                                   for e in np.eye(2)])
            np.testing.assert_allclose(num.Jimg(q, cam), Jfd, rtol=1e-7, atol=1e-7 * np.abs(Jfd).max())


def test_paper_scenario_circle_centre_is_reachable(num):
    """docs/scenarios.md: with phi = 0 the image point (265, 185) px is about (0.30, 0.25) m."""
    al = alpha_l(PAPER_CAM)
    x = np.array([(265 - 320) / al + 0.413, -(185 - 240) / al + 0.137])
    np.testing.assert_allclose(x, [0.30, 0.25], atol=0.01)


def test_not_image_planar():
    # the check reads only the model's description: a stand-in spares deriving the PUMA here
    puma_model = types.SimpleNamespace(robot=preset("puma560"))
    with pytest.raises(NotImagePlanar, match=r"puma560.*6-joint spatial.*two-joint planar"):
        ImageModel(puma_model)
    arm3 = PlanarArm(name="three", links=tuple(PlanarLink(length=0.3, m=1, cx=0.1, Izz=0.01) for _ in range(3)))
    with pytest.raises(NotImagePlanar, match=r"'three' is a 3-joint planar arm.*two-joint planar arms only"):
        ImageModel(derive(arm3))
    assert issubclass(NotImagePlanar, ValueError)
