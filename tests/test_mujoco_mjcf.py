"""The exported MJCF against servogen's model: MuJoCo's mass matrix (``mj_fullM``), bias
forces (``qfrc_bias = C q' + g``), damping and target site equal the generated ``inertia``,
``coriolis``, ``gravity`` and ``fk`` at random states, for every preset (spatial arms
included) and a modified-DH arm with a target offset and full inertia tensors."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import servogen
from servogen.robots import from_dict
from servogen.sim.mjcf import compile_model, mass_matrix, to_mjcf, write_mjcf

MDH3 = {
    "name": "mdh3", "kind": "spatial", "convention": "modified", "gravity": True, "g0": 9.81,
    "target": [0.05, 0.02, 0.1],
    "links": [
        {"a": 0.0, "alpha": 0.0, "d": 0.1, "offset": 0.3, "m": 1.2, "cx": 0.01, "cy": 0.02,
         "cz": 0.05, "Ixx": 0.02, "Ixy": 0.001, "Ixz": -0.002, "Iyy": 0.025, "Iyz": 0.003,
         "Izz": 0.015, "fv": 0.1, "fc": 0.05},
        {"a": 0.2, "alpha": 1.2, "d": 0.05, "offset": -0.4, "m": 0.9, "cx": 0.1, "cy": -0.01,
         "cz": 0.02, "Ixx": 0.01, "Ixy": -0.001, "Ixz": 0.001, "Iyy": 0.012, "Iyz": 0.0005,
         "Izz": 0.008, "fv": 0.2, "fc": 0.05},
        {"a": 0.15, "alpha": -0.7, "d": -0.03, "offset": 0.2, "m": 0.5, "cx": 0.05, "cy": 0.01,
         "cz": -0.01, "Ixx": 0.004, "Ixy": 0.0002, "Ixz": 0.0001, "Iyy": 0.005, "Iyz": -0.0003,
         "Izz": 0.003, "fv": 0.3, "fc": 0.05},
    ],
}


@pytest.fixture(scope="module")
def mdh3_model(tmp_path_factory):
    from servogen.model.generate import generate

    out = tmp_path_factory.mktemp("gen") / "mdh3"
    generate(from_dict(MDH3), out)
    return servogen.load(out, backend="casadi")


def _compare(M, pi, seed=0, n_states=8):
    rob = from_dict(M.manifest["description"])
    m, _ = compile_model(rob, pi)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    for _ in range(n_states):
        q = rng.uniform(-np.pi, np.pi, M.n)
        qd = rng.uniform(-3.0, 3.0, M.n)
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        Hm = mass_matrix(m, d)
        H = np.asarray(M.inertia(q, pi))
        C = np.asarray(M.coriolis(q, qd, pi))
        g = np.asarray(M.gravity(q, pi)).ravel()
        scale = max(1.0, np.abs(H).max())
        np.testing.assert_allclose(Hm, H, rtol=0, atol=1e-9 * scale)
        bias = C @ qd + g
        np.testing.assert_allclose(d.qfrc_bias, bias, rtol=0,
                                   atol=1e-9 * max(1.0, np.abs(bias).max()))
        # damping D q' (MuJoCo's passive force is -D q')
        D = pi[[i for i, s in enumerate(M.pi_names) if s.lower().startswith("fv")]]
        np.testing.assert_allclose(-d.qfrc_passive, D * qd, rtol=0, atol=1e-12)
        x = np.asarray(M.fk(q)).ravel()
        np.testing.assert_allclose(d.site_xpos[0][: x.size], x, rtol=0, atol=1e-12)
        assert np.abs(H).max() > 1e-3 and np.abs(bias).max() > 1e-3  # not a vacuous check


@pytest.mark.parametrize("preset", ["a465_planar", "pelican", "puma560"])
def test_mjcf_matches_model_nominal(preset):
    M = servogen.load(preset, backend="casadi")
    _compare(M, np.array(M.pi_nominal, float))


@pytest.mark.parametrize("preset", ["a465_planar", "puma560"])
def test_mjcf_matches_model_other_parameters(preset):
    """A true ``pi`` different from the description's (the plant's ``pi_true``)."""
    M = servogen.load(preset, backend="casadi")
    rng = np.random.default_rng(3)
    pi = np.array(M.pi_nominal, float)
    # scale masses, COMs and inertias together (keeps tensors positive definite)
    pi = pi * rng.uniform(0.7, 1.3)
    pi[[i for i, s in enumerate(M.pi_names) if s.lower().startswith("fv")]] = 0.4
    _compare(M, pi, seed=1)


def test_mjcf_matches_model_modified_dh(mdh3_model):
    _compare(mdh3_model, np.array(mdh3_model.pi_nominal, float), seed=2)


def test_mjcf_frictionloss_and_file(tmp_path):
    rob = servogen.robots.preset("a465_planar")
    xml = to_mjcf(rob, friction="frictionloss")
    m = mujoco.MjModel.from_xml_string(xml)
    np.testing.assert_allclose(m.dof_frictionloss, [0.3, 0.2])
    np.testing.assert_allclose(m.dof_damping, [0.5, 0.3])
    assert m.nu == 2 and not m.actuator_ctrllimited.any() and not m.actuator_forcelimited.any()
    m2 = mujoco.MjModel.from_xml_string(to_mjcf(rob, friction="tanh"))
    assert not m2.dof_frictionloss.any()
    p = write_mjcf(tmp_path / "model.xml", rob)
    assert mujoco.MjModel.from_xml_path(str(p)).nbody == 3
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.opt.timestep == 1e-4
    np.testing.assert_allclose(m.opt.gravity, [0, -9.81, 0])


def test_mjcf_bad_input():
    rob = servogen.robots.preset("a465_planar")
    with pytest.raises(ValueError, match="friction"):
        to_mjcf(rob, friction="stick")
    with pytest.raises(ValueError, match="pi has 3 values"):
        to_mjcf(rob, [1.0, 2.0, 3.0])


# ------------------------------------------------------------------ prismatic joints
# Descriptions whose links carry ``joint`` (and, spatial, ``theta``) fields, as the
# robot descriptions define them: a planar prismatic link keeps the previous link's
# direction and slides along it; a spatial one has d = q + offset and the angle theta.
from servogen.robots.description import PlanarArm, SpatialArm
from servogen.robots.description import PlanarLink as _PLink
from servogen.robots.description import SpatialLink as _SLink


def _u(a):
    return np.array([np.cos(a), np.sin(a), 0.0])


def _num_H(com_fns, masses, inertias_z, q, h=1e-6):
    """H = sum m Jv^T Jv + Izz Jw^T Jw from finite-difference Jacobians (planar)."""
    n = q.size
    H = np.zeros((n, n))
    for f, m, (Izz, jw) in zip(com_fns, masses, inertias_z):
        J = np.column_stack([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(n)])
        H += m * J.T @ J + Izz * np.outer(jw, jw)
    return H


def test_mjcf_planar_prismatic_joint():
    l1, l2 = 0.3, 0.25
    rob = PlanarArm("rp", (
        _PLink(length=l1, m=1.3, cx=0.12, cy=0.01, Izz=0.02, fv=0.1),
        _PLink(length=l2, m=0.8, cx=0.1, cy=-0.02, Izz=0.01, fv=0.2, joint="prismatic")),
        gravity=True)
    m, xml = compile_model(rob)
    assert 'type="slide" axis="1.0 0.0 0.0"' in xml
    d = mujoco.MjData(m)
    rng = np.random.default_rng(4)
    com1 = lambda q: 0.12 * _u(q[0]) + 0.01 * _u(q[0] + np.pi / 2)
    com2 = lambda q: (l1 + q[1] + 0.1) * _u(q[0]) - 0.02 * _u(q[0] + np.pi / 2)
    for _ in range(5):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-0.1, 0.2)])
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.site_xpos[0], (l1 + q[1] + l2) * _u(q[0]), atol=1e-12)
        Hm = mass_matrix(m, d)
        H = _num_H([com1, com2], [1.3, 0.8], [(0.02, [1, 0]), (0.01, [1, 0])], q)
        np.testing.assert_allclose(Hm, H, atol=1e-8)
        # gravity (0, -g0): g = dV/dq, V = g0 sum m y_com
        V = lambda qq: 9.81 * (1.3 * com1(qq)[1] + 0.8 * com2(qq)[1])
        g = np.array([(V(q + 1e-6 * e) - V(q - 1e-6 * e)) / 2e-6 for e in np.eye(2)])
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_bias, g, atol=1e-7)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_mjcf_spatial_prismatic_kinematics(convention):
    links = (
        _SLink(a=0.1, alpha=np.pi / 2, d=0.2, offset=0.3, m=1.0, Ixx=0.01, Iyy=0.01, Izz=0.01),
        _SLink(a=0.05, alpha=-0.4, d=0.0, offset=0.15, theta=0.7, m=0.5, Ixx=0.005,
               Iyy=0.005, Izz=0.005, joint="prismatic"),
        _SLink(a=0.2, alpha=0.0, d=0.03, offset=-0.2, m=0.3, Ixx=0.002, Iyy=0.002, Izz=0.002),
    )
    rob = SpatialArm("rpr", links, convention=convention, target=(0.05, 0.0, 0.02))
    m, xml = compile_model(rob)
    assert xml.count('type="slide"') == 1
    d = mujoco.MjData(m)

    def rz(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def rx(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def tr(x, z):
        T = np.eye(4)
        T[0, 3], T[2, 3] = x, z
        return T

    rng = np.random.default_rng(6)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 3)
        T = np.eye(4)
        for L, qi in zip(links, q):
            th, dd = (L.theta, qi + L.offset) if L.joint == "prismatic" else (qi + L.offset, L.d)
            if convention == "standard":
                T = T @ rz(th) @ tr(0, dd) @ tr(L.a, 0) @ rx(L.alpha)
            else:
                T = T @ rx(L.alpha) @ tr(L.a, 0) @ rz(th) @ tr(0, dd)
        x = T @ np.array([0.05, 0.0, 0.02, 1.0])
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.site_xpos[0], x[:3], atol=1e-12)


@pytest.mark.parametrize("preset", ["a465_planar", "pelican", "puma560"])
def test_mjcf_of_a_chain_matches_model(preset):
    """The kinematic-chain form (what URDF files become) exports the same physics."""
    from servogen.robots.description import chain_from_description

    M = servogen.load(preset, backend="casadi")
    chain = chain_from_description(from_dict(M.manifest["description"]))
    rng = np.random.default_rng(8)
    pi = np.array(M.pi_nominal, float) * rng.uniform(0.8, 1.2)
    m, _ = compile_model(chain, pi)
    d = mujoco.MjData(m)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, M.n), rng.uniform(-3.0, 3.0, M.n)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        Hm = mass_matrix(m, d)
        np.testing.assert_allclose(Hm, np.asarray(M.inertia(q, pi)), rtol=0, atol=1e-9)
        bias = np.asarray(M.coriolis(q, qd, pi)) @ qd + np.asarray(M.gravity(q, pi)).ravel()
        np.testing.assert_allclose(d.qfrc_bias, bias, rtol=0, atol=1e-9 * max(1, abs(bias).max()))
        x = np.asarray(M.fk(q)).ravel()
        np.testing.assert_allclose(d.site_xpos[0][: x.size], x, rtol=0, atol=1e-12)
