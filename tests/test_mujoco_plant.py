"""The MuJoCo plant against servogen's plant: same torque sequence, open loop, 2 s.

With the same friction law (``tanh``, evaluated at every integrator stage) and the same
integrator (RK4 at 0.1 ms) the two trajectories agree to rounding; the differences that
remain with other choices are the integrator's order and the friction model.
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import servogen
from servogen.robots import preset
from servogen.sim.camera import Camera
from servogen.sim.mujoco_plant import MujocoPlant, run_open_loop
from servogen.sim.rk4_plant import Plant

T, N = 1e-3, 2000
Q0 = np.array([0.14, 1.436])


def torques():
    """A torque sequence that swings the arm through large motions (q2 turns over)."""
    t = np.arange(N) * T
    return np.c_[4.0 + 2.0 * np.sin(2 * np.pi * 0.7 * t), 1.0 + 0.8 * np.sin(2 * np.pi * 1.3 * t + 0.5)]


@pytest.fixture(scope="module")
def model():
    return servogen.load("a465_planar", backend="casadi")


@pytest.fixture(scope="module")
def servogen_run(model):
    return run_open_loop(Plant(model, Camera(), T=T, substeps=10), Q0, torques())


def test_same_friction_same_integrator_agree(model, servogen_run):
    mp = MujocoPlant(model, Camera(), T=T, substeps=10, friction="tanh", integrator="RK4")
    X = run_open_loop(mp, Q0, torques())
    assert np.ptp(servogen_run[:, 1]) > 3.0  # a large motion, not a rest state
    np.testing.assert_allclose(X, servogen_run, rtol=0, atol=1e-9)


def test_description_only_plant(model, servogen_run):
    """Built from the description alone (no generated model at all), same trajectory."""
    mp = MujocoPlant(preset("a465_planar"), Camera(), T=T, substeps=10, friction="tanh")
    np.testing.assert_allclose(run_open_loop(mp, Q0, torques()), servogen_run, atol=1e-9, rtol=0)


def test_without_coulomb_integrators(model):
    pi = np.array(model.pi_nominal)
    pi[[5, 11]] = 0.0
    ref = run_open_loop(Plant(model, Camera(), pi_true=pi, T=T, substeps=10), Q0, torques())
    rk4 = run_open_loop(MujocoPlant(model, Camera(), pi_true=pi, T=T, friction="none"), Q0,
                        torques())
    np.testing.assert_allclose(rk4, ref, rtol=0, atol=1e-9)
    # semi-implicit Euler is first order: its error halves with the step
    e = [np.abs(run_open_loop(MujocoPlant(model, Camera(), pi_true=pi, T=T, substeps=s,
                                          friction="none", integrator="Euler"), Q0, torques())
                - ref)[:, :2].max() for s in (10, 20)]
    assert 1e-5 < e[0] < 1e-2 and 1.7 < e[0] / e[1] < 2.3


def test_friction_models_differ_but_stay_close(model, servogen_run):
    held = run_open_loop(MujocoPlant(model, Camera(), T=T, friction="tanh-held"), Q0, torques())
    floss = run_open_loop(MujocoPlant(model, Camera(), T=T, friction="frictionloss"), Q0,
                          torques())
    free = run_open_loop(MujocoPlant(model, Camera(), T=T, friction="none"), Q0, torques())
    d_held = np.abs(held - servogen_run)[:, :2].max()
    d_floss = np.abs(floss - servogen_run)[:, :2].max()
    d_free = np.abs(free - servogen_run)[:, :2].max()
    assert d_held < 1e-3 and d_floss < 1e-2  # same friction, differently applied or modelled
    assert d_free > 10 * d_floss  # leaving Coulomb friction out is a much larger change


def test_image_and_model_file(model, tmp_path):
    cam = Camera(phi=0.3, o1=0.4, o2=0.15)
    mp = MujocoPlant(model, cam, T=T)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 2)
        mp.reset(q)
        np.testing.assert_allclose(mp.image(), np.asarray(model.image(q, cam.vector())).ravel(),
                                   rtol=0, atol=1e-9)
        out = np.zeros(2)
        assert mp.image(out) is out
        mp.step(0.0, [0.1, 0.0])  # the image follows the state after a step
        np.testing.assert_allclose(mp.image(), np.asarray(model.image(mp.q, cam.vector())).ravel(),
                                   rtol=0, atol=1e-9)
    p = mp.write_model(tmp_path / "model.xml")
    m = mujoco.MjModel.from_xml_path(str(p))
    assert m.ncam == 1 and m.nu == 2


def test_callback_restored(model):
    prev = mujoco.get_mjcb_passive()
    mp = MujocoPlant(model, Camera(), friction="tanh")
    mp.reset(Q0)
    mp.step(0.0, [1.0, 0.5])
    assert mujoco.get_mjcb_passive() is prev


def test_bad_friction(model):
    with pytest.raises(ValueError, match="friction"):
        MujocoPlant(model, Camera(), friction="sticky")
