"""Prismatic joints in TOML descriptions, through the whole pipeline (description ->
derive -> export -> load): spatial DH arms (standard and modified; ``d = q + offset``,
``theta`` constant) against a Pinocchio model built directly from the DH table, and a
planar slider arm against the NumPy Newton–Euler of the planar chain."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from arms import DH_PRISMATIC, PLANAR_SLIDER
from robots_reference import planar_chain, rnea

import servogen
from servogen.model.generate import generate
from servogen.robots import from_toml_text

SPATIAL = DH_PRISMATIC

PLANAR = PLANAR_SLIDER


def _se3(R=None, p=(0, 0, 0)) -> pin.SE3:
    return pin.SE3(np.eye(3) if R is None else np.asarray(R, float), np.asarray(p, float))


def _rx(a):
    return pin.utils.rotate("x", a)


def _rz(a):
    return pin.utils.rotate("z", a)


def dh_pinocchio(robot):
    """Pinocchio model of a DH table, built independently of servogen's chain: joint ``i``
    placed in body ``i-1``, joint values shifted by the offsets (``q_pin = q + offset``)."""
    model = pin.Model()
    std = robot.convention == "standard"
    parent, after = 0, _se3()
    for i, L in enumerate(robot.links):
        prism = L.joint == "prismatic"
        if std:   # F_i = F_{i-1} Rz(theta) Tz(d) Tx(a) Rx(alpha)
            place = after * (_se3(_rz(L.theta)) if prism else _se3())
            tail = _se3(_rx(L.alpha), (L.a, 0, 0)) if prism else _se3(_rx(L.alpha), (L.a, 0, L.d))
            body = tail      # F_i in the body frame
            after = tail
        else:     # F_i = F_{i-1} Rx(alpha) Tx(a) Rz(theta) Tz(d)
            place = after * _se3(_rx(L.alpha), (L.a, 0, 0)) * (_se3(_rz(L.theta)) if prism else _se3())
            body = _se3() if prism else _se3(p=(0, 0, L.d))
            after = body     # the next joint is placed from F_i
        jm = pin.JointModelPZ() if prism else pin.JointModelRZ()
        jid = model.addJoint(parent, jm, place, f"j{i + 1}")
        I = np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]])
        inertia_in_F = pin.Inertia(L.m, np.array([L.cx, L.cy, L.cz]), I)
        model.appendBodyToJoint(jid, body.act(inertia_in_F), pin.SE3.Identity())
        parent = jid
    model.gravity.linear = np.array([0, 0, -robot.g0])
    return model


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_spatial_prismatic_dh_matches_pinocchio(convention, tmp_path):
    robot = from_toml_text(SPATIAL.format(name=f"rpr_{convention}", convention=convention))
    generate(robot, tmp_path / robot.name)
    m = servogen.load(tmp_path / robot.name, backend="casadi")
    model = dh_pinocchio(robot)
    data = model.createData()
    offsets = np.array([L.offset for L in robot.links])
    fv = np.array([L.fv for L in robot.links])
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-1.5, 1.5, 3), rng.normal(size=3), rng.normal(size=3)
        tau = pin.rnea(model, data, q + offsets, qd, qdd) + fv * qd
        tol = 1e-9 * (1 + np.abs(tau).max())
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, m.pi_nominal), tau, rtol=0, atol=tol)
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ m.theta_nominal, tau, rtol=0, atol=tol)
        M = pin.crba(model, data, q + offsets)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(m.inertia(q, m.pi_nominal), M, rtol=0, atol=1e-9 * (1 + np.abs(M).max()))
        # the target (last DH frame origin) is where Pinocchio puts it
        pin.forwardKinematics(model, data, q + offsets)
        tip = data.oMi[3] * (pin.SE3(_rx(robot.links[2].alpha), np.array([robot.links[2].a, 0, robot.links[2].d]))
                             if convention == "standard" else pin.SE3(np.eye(3), np.array([0, 0, robot.links[2].d])))
        np.testing.assert_allclose(m.fk(q), tip.translation, rtol=0, atol=1e-12)


def test_planar_slider_arm(tmp_path):
    robot = from_toml_text(PLANAR)
    assert robot.joint_types == ("revolute", "prismatic")
    generate(robot, tmp_path / robot.name)
    m = servogen.load(tmp_path / robot.name, backend="casadi")
    chain, g = planar_chain(robot)
    rng = np.random.default_rng(2)
    assert "image" in m.function_names   # two-joint planar arms keep the image-space functions
    for _ in range(5):
        q = np.array([rng.uniform(-3, 3), rng.uniform(-0.2, 0.2)])
        qd, qdd = rng.normal(size=2), rng.normal(size=2)
        tau = rnea(chain, q, qd, qdd, gravity=g)
        tol = 1e-9 * (1 + np.abs(tau).max())
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, m.pi_nominal), tau, rtol=0, atol=tol)
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ m.theta_nominal, tau, rtol=0, atol=tol)
        # the tip: the slider's origin is q2 beyond link 1's tip along link 1, then length 2
        u = np.array([np.cos(q[0]), np.sin(q[0])])
        np.testing.assert_allclose(m.fk(q), (0.4 + q[1] + 0.3) * u, rtol=0, atol=1e-12)
