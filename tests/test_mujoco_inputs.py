"""MJCF export of the other input forms, against their generated models: prismatic joints
in TOML descriptions (planar slider, standard and modified DH) and a URDF chain with a
prismatic joint along a skew axis, each rebuilt from its generated manifest as the MuJoCo
plant does."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from arms import DH_PRISMATIC, PLANAR_SLIDER

import servogen
from servogen.model.generate import generate
from servogen.robots import from_toml_text
from servogen.sim.mjcf import compile_model, mass_matrix
from servogen.sim.mujoco_plant import MujocoPlant, description_of

PLANAR = PLANAR_SLIDER.replace('kind = "planar"\n', 'kind = "planar"\ntarget = [0.03, -0.01]\n')

SPATIAL = DH_PRISMATIC.replace('convention = "{convention}"\n',
                               'convention = "{convention}"\ntarget = [0.02, 0.0, 0.05]\n')


def _urdf_chain(tmp):
    from test_urdf import PRISMATIC_URDF

    from servogen.robots.urdf import load_urdf

    p = tmp / "slider.urdf"
    p.write_text(PRISMATIC_URDF)
    return load_urdf(p, base="base", tip="tool", name="slider_arm")


CASES = ("planar", "standard", "modified", "urdf")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("mj_inputs")
    cache = {}

    def get(case):
        if case not in cache:
            if case == "planar":
                desc = from_toml_text(PLANAR)
            elif case == "urdf":
                desc = _urdf_chain(root)
            else:
                desc = from_toml_text(SPATIAL.format(name=f"rpr_{case}", convention=case))
            generate(desc, root / case)
            cache[case] = servogen.load(root / case, backend="casadi")
        return cache[case]

    return get


@pytest.mark.parametrize("case", CASES)
def test_mjcf_matches_generated_model(models, case):
    M = models(case)
    rob = description_of(M)  # rebuilt from the manifest, as the MuJoCo plant does
    m, xml = compile_model(rob, M.pi_nominal)
    assert 'type="slide"' in xml
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    pi = np.asarray(M.pi_nominal, float)
    for _ in range(6):
        q, qd = rng.uniform(-1.0, 1.0, M.n), rng.uniform(-2.0, 2.0, M.n)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        Hm = mass_matrix(m, d)
        np.testing.assert_allclose(Hm, np.asarray(M.inertia(q, pi)), rtol=0, atol=1e-9)
        bias = np.asarray(M.coriolis(q, qd, pi)) @ qd + np.asarray(M.gravity(q, pi)).ravel()
        np.testing.assert_allclose(d.qfrc_bias, bias, rtol=0, atol=1e-9 * max(1, abs(bias).max()))
        x = np.asarray(M.fk(q)).ravel()
        np.testing.assert_allclose(d.site_xpos[0][: x.size], x, rtol=0, atol=1e-12)


def test_mujoco_plant_of_a_urdf_chain_runs(models):
    """The plant builds from a URDF model's manifest and follows its forward dynamics."""
    from servogen.sim.camera import Camera

    M = models("urdf")
    mp = MujocoPlant(M, Camera(), friction="none", T=1e-3, substeps=10)
    q0 = np.array([0.2, 0.05, -0.3])
    mp.reset(q0)
    tau = np.array([0.5, 2.0, 0.1])
    mp.step(0.0, tau)
    # one 1 ms sample from rest: q ~ q0 + qdd T^2 / 2 with qdd from the generated model
    qdd = np.asarray(M.forward_dynamics(q0, np.zeros(3), tau, M.pi_nominal)).ravel()
    np.testing.assert_allclose(mp.q, q0 + 0.5e-6 * qdd, rtol=0, atol=1e-6 * abs(qdd).max() * 1e-2)
