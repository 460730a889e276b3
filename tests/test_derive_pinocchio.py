"""Pinocchio (test-only dependency) as an independent reference for the derived inverse
dynamics, inertia matrix and gravity torques of ``pelican`` and ``puma560``."""

from __future__ import annotations

import functools

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

REL = 1e-9
N_STATES = 40


def _se3(R=None, p=(0, 0, 0)):
    return pin.SE3(np.eye(3) if R is None else np.asarray(R, float), np.asarray(p, float))


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def planar_pinocchio(robot) -> pin.Model:
    """Revolute-z joints in a chain; joint i+1 sits at (l_i, 0, 0) of joint i's frame; the
    link frame is the joint frame; gravity (0, -g0, 0)."""
    model = pin.Model()
    parent, placement = 0, _se3()
    for i, L in enumerate(robot.links):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}")
        I = np.diag([L.Izz, L.Izz, L.Izz])  # only Izz acts in the plane
        model.appendBodyToJoint(jid, pin.Inertia(L.m, np.array([L.cx, L.cy, 0.0]), I), _se3())
        parent, placement = jid, _se3(p=(L.length, 0, 0))
    model.gravity.linear = np.array([0, -robot.g0 if robot.gravity else 0.0, 0])
    return model


def dh_pinocchio(robot) -> pin.Model:
    """Standard DH: link frame i = (link frame i-1) Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha).
    Joint i's frame is link frame i-1 turned by the offset; the link's inertia (given in
    link frame i) is placed at Tz(d) Tx(a) Rx(alpha) from the joint frame.
    Modified DH: link frame i = (link frame i-1) Rx(alpha) Tx(a) Rz(q_i + offset) Tz(d);
    joint i's frame is placed at Rx(alpha) Tx(a) Rz(offset) Tz(d) and is the link frame."""
    model = pin.Model()
    parent, after = 0, _se3()
    for i, L in enumerate(robot.links):
        I = np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]])
        inertia = pin.Inertia(L.m, np.array([L.cx, L.cy, L.cz]), I)
        if robot.convention == "standard":
            placement = after * _se3(_rz(L.offset))
            jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}")
            X = _se3(p=(0, 0, L.d)) * _se3(p=(L.a, 0, 0)) * _se3(_rx(L.alpha))
            model.appendBodyToJoint(jid, X.act(inertia), _se3())
            after = X
        else:
            placement = _se3(_rx(L.alpha)) * _se3(p=(L.a, 0, 0)) * _se3(_rz(L.offset)) * _se3(p=(0, 0, L.d))
            jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}")
            model.appendBodyToJoint(jid, inertia, _se3())
        parent = jid
    model.gravity.linear = np.array([0, 0, -robot.g0 if robot.gravity else 0.0])
    return model


class Derived:
    """The derived model at the description's parameters, as NumPy functions (lambdified in
    the standard parameters, evaluated at std(pi) of the description)."""

    def __init__(self, m, lambdify):
        s = m.sym
        if m.robot.kind == "spatial":  # large matrices: no cse, much faster to build
            lambdify = functools.partial(lambdify, cse=False)
        std = lambdify([s.pi], s.std_of_pi)(m.robot.physical_vector()).ravel()
        H = lambdify([s.q, s.std], m.numeric(m.H))
        C = lambdify([s.q, s.qd, s.std], m.numeric(m.C))
        g = lambdify([s.q, s.std], m.numeric(m.g))
        self.H = lambda q: H(q, std)
        self.C = lambda q, qd: C(q, qd, std)
        self.g = lambda q: g(q, std)
        self.D = lambdify([s.std], m.numeric(m.D))(std)
        self.Y = lambdify([s.q, s.qd, s.qdd], m.numeric(m.Y))
        self.theta = lambdify([s.pi], m.beta)(m.robot.physical_vector()).ravel()


@pytest.fixture(scope="module", params=["pelican", "puma560"])
def case(request, lambdify):
    m = request.getfixturevalue({"pelican": "derived_pelican", "puma560": "derived_puma"}[request.param])
    robot = m.robot
    pm = planar_pinocchio(robot) if robot.kind == "planar" else dh_pinocchio(robot)
    return m, Derived(m, lambdify), pm, pm.createData()


def _states(n, seed, count=N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.normal(size=n) * 2, rng.normal(size=n) * 3


def test_inverse_dynamics_agrees_with_rnea(case):
    m, d, pm, data = case
    worst = 0.0
    for q, qd, qdd in _states(m.n, 1):
        ref = pin.rnea(pm, data, q, qd, qdd) + d.D @ qd  # rnea has no damping
        tau = d.H(q) @ qdd + d.C(q, qd) @ qd + d.D @ qd + d.g(q).ravel()
        tau_Y = d.Y(q, qd, qdd) @ d.theta
        scale = np.linalg.norm(ref)
        worst = max(worst, np.linalg.norm(tau - ref) / scale, np.linalg.norm(tau_Y - ref) / scale)
    assert worst < REL


def test_inertia_matrix_agrees_with_crba(case):
    m, d, pm, data = case
    for q, _, _ in _states(m.n, 2):
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        assert np.linalg.norm(d.H(q) - M) < REL * np.linalg.norm(M)


def test_gravity_agrees_with_pinocchio(case):
    m, d, pm, data = case
    for q, _, _ in _states(m.n, 3):
        ref = pin.computeGeneralizedGravity(pm, data, q)
        assert np.linalg.norm(d.g(q).ravel() - ref) < REL * max(np.linalg.norm(ref), 1e-3)


def test_coriolis_agrees_with_pinocchio(case):
    """C(q, qd) qd = rnea(q, qd, 0) - g(q) (the velocity-product torques alone)."""
    m, d, pm, data = case
    for q, qd, _ in _states(m.n, 4):
        ref = pin.rnea(pm, data, q, qd, np.zeros(m.n)) - pin.computeGeneralizedGravity(pm, data, q)
        assert np.linalg.norm(d.C(q, qd) @ qd - ref) < REL * np.linalg.norm(ref)
