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
from servogen.sim.mjcf import compile_model, to_mjcf, write_mjcf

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
    from servogen.export.generate import generate

    out = tmp_path_factory.mktemp("gen") / "mdh3"
    generate(from_dict(MDH3), out)
    return servogen.load(out, backend="casadi")


def _compare(M, pi, seed=0, n_states=8):
    rob = from_dict(M.manifest["description"])
    m, _ = compile_model(rob, pi)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    Hm = np.zeros((M.n, M.n))
    for _ in range(n_states):
        q = rng.uniform(-np.pi, np.pi, M.n)
        qd = rng.uniform(-3.0, 3.0, M.n)
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, Hm)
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
