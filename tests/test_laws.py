"""The control laws as declared objects (servogen.control.laws): the registry, the robot
check, and each joint-space law's graph against a NumPy transcription of its equations at
random states; the Slotine-Li regressor against H a + C v + D v + g."""

from __future__ import annotations

import numpy as np
import pytest

import servogen
from servogen.control.laws import available_laws, get_law
from servogen.control.trajectories import JointSines
from servogen.errors import ScenarioError, UnsupportedRobotError

PRESETS = ("a465_planar", "pelican", "puma560")


@pytest.fixture(scope="module", params=PRESETS)
def model(request):
    return servogen.load(request.param, backend="casadi")


def _state(model, rng):
    n = model.n
    return rng.uniform(-1.5, 1.5, n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)


def test_every_shipped_law_is_registered():
    assert set(available_laws()) >= {"arteaga-adaptive", "arteaga-nonadaptive", "kelly-1996",
                                      "slotine-li", "computed-torque", "pd-gravity"}
    for name in available_laws():
        law = get_law(name)
        assert law.name == name and law.reference and law.description


def test_unknown_law_names_the_installed_ones():
    with pytest.raises(ScenarioError, match=r"unknown law 'pd'; installed: .*pd-gravity"):
        get_law("pd")


def test_law_robot_mismatch_is_one_line_before_anything_is_built():
    puma = servogen.load("puma560", backend="casadi")
    for name in ("arteaga-adaptive", "kelly-1996"):
        with pytest.raises(UnsupportedRobotError) as e:
            get_law(name).step_function(puma, None, None)  # fails before using params
        msg = str(e.value)
        assert "\n" not in msg and name in msg and "puma560" in msg
        assert "two-joint planar arm" in msg and "is a 6-joint spatial arm" in msg


def test_slotine_li_regressor_is_H_a_plus_C_v_plus_D_v_plus_g(model):
    rng = np.random.default_rng(7)
    Ysl = model.casadi("regressor_sl")
    pi = np.asarray(model.pi_nominal, float)
    theta = np.asarray(model.base_parameters(pi), float)
    for _ in range(5):
        q, qd, v, a = _state(model, rng)
        lhs = np.asarray(Ysl(q, qd, v, a), float) @ theta
        H = model.inertia(q, pi)
        C = model.coriolis(q, qd, pi)   # Christoffel form, from H (model/functions.py)
        g = model.gravity(q, pi)
        Dv = model.inverse_dynamics(q, v, np.zeros(model.n), pi) - g - model.coriolis(q, v, pi) @ v
        rhs = H @ a + C @ v + Dv + g
        np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-10 * (1 + np.abs(rhs).max()))
        # with v = q', a = q'' it is the base regressor
        np.testing.assert_allclose(np.asarray(Ysl(q, qd, qd, a), float),
                                   model.regressor(q, qd, a), rtol=1e-11, atol=1e-11)


def _step(law, model, params, ref, t, m, x):
    f = law.step_function(model, params, ref)
    prm = law.prm(model, params, ref)
    tau, xn, aux = f(t, m, x, prm)
    return np.ravel(np.asarray(tau)), np.ravel(np.asarray(xn)), np.ravel(np.asarray(aux))


def _ref(model, rng):
    n = model.n
    return JointSines(offset=rng.uniform(-1, 1, n).tolist(), amplitude=rng.uniform(0, .5, n).tolist(),
                      frequency=rng.uniform(0.1, 1, n).tolist())


def _qd(ref, t, n):
    out = np.empty((3, n))
    return ref.evaluate(t, out)


def test_pd_gravity_against_numpy(model):
    rng = np.random.default_rng(1)
    law = get_law("pd-gravity")
    params = law.parameters(model, K_p=rng.uniform(10, 100, model.n).tolist(), K_d=7.0)
    ref = _ref(model, rng)
    th = np.asarray(model.theta_nominal, float)
    for t in (0.0, 0.37, 2.9):
        q, qd, _, _ = _state(model, rng)
        tau, xn, aux = _step(law, model, params, ref, t, np.r_[q, qd], np.zeros(0))
        d = _qd(ref, t, model.n)
        g = model.inverse_dynamics_theta(q, np.zeros(model.n), np.zeros(model.n), th)
        want = -np.asarray(params.K_p) * (q - d[0]) - 7.0 * (qd - d[1]) + g
        np.testing.assert_allclose(tau, want, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(aux, d[0], rtol=1e-13, atol=1e-13)
        assert xn.size == 0


def test_computed_torque_against_numpy(model):
    rng = np.random.default_rng(2)
    law = get_law("computed-torque")
    params = law.parameters(model)
    ref = _ref(model, rng)
    pi = np.asarray(model.pi_nominal, float)
    for t in (0.0, 1.3):
        q, qd, _, _ = _state(model, rng)
        tau, _, _ = _step(law, model, params, ref, t, np.r_[q, qd], np.zeros(0))
        d = _qd(ref, t, model.n)
        a = d[2] - 40.0 * (qd - d[1]) - 400.0 * (q - d[0])
        want = (model.inertia(q, pi) @ a + model.coriolis(q, qd, pi) @ qd
                + model.inverse_dynamics(q, qd, np.zeros(model.n), pi) - model.gravity(q, pi)
                - model.coriolis(q, qd, pi) @ qd + model.gravity(q, pi))
        np.testing.assert_allclose(tau, want, rtol=1e-9, atol=1e-8)


def test_slotine_li_against_numpy(model):
    rng = np.random.default_rng(3)
    law = get_law("slotine-li")
    n, p = model.n, model.n_theta
    params = law.parameters(model, Lambda=5.0, K_D=rng.uniform(10, 50, n).tolist(), Gamma=2.0,
                            T=2e-3)
    ref = _ref(model, rng)
    th = law.init_state(model, params, ref, 0.0, None)
    np.testing.assert_allclose(th, 0.5 * np.asarray(model.theta_nominal))
    th = th + rng.normal(scale=0.1, size=p)
    for t in (0.0, 0.8):
        q, qd, _, _ = _state(model, rng)
        tau, th_next, _ = _step(law, model, params, ref, t, np.r_[q, qd], th)
        d = _qd(ref, t, n)
        e, ed = q - d[0], qd - d[1]
        s = ed + 5.0 * e
        qr_d, qr_dd = d[1] - 5.0 * e, d[2] - 5.0 * ed
        # Y(q, q', q_r', q_r'') theta, transcribed: H q_r'' + C(q, q') q_r' + D q_r' + g
        Y = _sl_matrix(model, q, qd, qr_d, qr_dd)
        want_tau = Y @ th - np.asarray(params.K_D) * s
        np.testing.assert_allclose(tau, want_tau, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(th_next, th - 2e-3 * 2.0 * Y.T @ s, rtol=1e-10, atol=1e-12)


def _sl_matrix(model, q, qd, v, a):
    """The Slotine-Li regressor in NumPy from the base regressor by polarisation (the
    identity itself is checked against H, C, D, g above)."""
    R, z = model.regressor, np.zeros(model.n)
    return R(q, z, a) + (R(q, qd + v, z) - R(q, qd - v, z)) / 4 + (R(q, v, z) - R(q, -v, z)) / 4


def test_slotine_li_bounds_clip_theta_hat():
    model = servogen.load("pelican", backend="casadi")
    law = get_law("slotine-li")
    p = model.n_theta
    params = law.parameters(model, Gamma=1e6, theta_L=-0.01, theta_U=0.01)
    ref = JointSines()
    _, th_next, _ = _step(law, model, params, ref, 0.1, np.r_[0.3, 0.2, 1.0, -1.0], np.zeros(p))
    assert np.all(np.abs(th_next) <= 0.01 + 1e-15) and np.any(np.abs(th_next) == 0.01)


def test_slotine_li_refuses_a_lower_bound_above_the_upper_one():
    """fmin(fmax(theta, L), U) with L > U would pin theta_hat at U: one line instead."""
    from servogen.errors import GainsError

    model = servogen.load("pelican", backend="casadi")
    law = get_law("slotine-li")
    L = [-1.0] * model.n_theta
    L[3] = 0.5
    params = law.parameters(model, theta_L=L, theta_U=0.2)
    with pytest.raises(GainsError, match=r"theta_L\[3\] = 0.5 is above theta_U\[3\] = 0.2"):
        law.prm(model, params, JointSines())
    law.prm(model, law.parameters(model, theta_L=0.2, theta_U=0.2), JointSines())   # equal: a fixed value


def test_kelly_against_numpy():
    model = servogen.load("a465_planar", backend="casadi")
    law = get_law("kelly-1996")
    rng = np.random.default_rng(4)
    params = law.parameters(model, K_p=[0.4, 0.6], K_v=3.0, phi_nominal=0.3, y_d=(250, 200))
    th = np.asarray(model.theta_nominal, float)
    for _ in range(3):
        q, qd, _, _ = _state(model, rng)
        y = rng.uniform(100, 400, 2)
        tau, _, aux = _step(law, model, params, None, 0.0, np.r_[q, qd, y], np.zeros(0))
        c, s = np.cos(0.3), np.sin(0.3)
        R = np.array([[c, s], [s, -c]])
        g = model.inverse_dynamics_theta(q, np.zeros(2), np.zeros(2), th)
        want = model.jacobian(q).T @ R.T @ (np.array([0.4, 0.6]) * (np.array([250, 200]) - y)) \
            - 3.0 * qd + g
        np.testing.assert_allclose(tau, want, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(aux, [250, 200])


def test_arteaga_graph_is_the_parametric_law():
    from servogen.control.parametric import law_parameters, parametric_law
    from servogen.sim.run import make_run

    run = make_run("paper-circle", duration=0.01, compile=False)
    law = get_law("arteaga-adaptive")
    params = law.parameters(run.model, config=run.controller.config)
    f = law.step_function(run.model, params, run.trajectory)
    g, _ = parametric_law(run.model, run.controller.config, run.trajectory)
    prm = law.prm(run.model, params, run.trajectory)
    np.testing.assert_array_equal(prm, law_parameters(run.controller.config, run.trajectory))
    x0 = law.init_state(run.model, params, run.trajectory, 0.0,
                        np.r_[run.q0, run.model.image(run.q0, run.camera.vector())])
    rng = np.random.default_rng(5)
    q, y = run.q0 + rng.normal(scale=0.01, size=2), rng.uniform(200, 300, 2)
    a = f(0.001, np.r_[q, y], x0, prm)
    b = g(0.001, q, y, x0, prm)
    for u, v in zip(a, b):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))


def test_a_scenario_on_a_robot_its_law_cannot_drive_is_one_line_exit_2(tmp_path, capsys):
    from servogen.cli import main

    sc = tmp_path / "puma.toml"
    from servogen.sim.scenarios import scenario_dir

    text = (scenario_dir() / "paper-circle.toml").read_text()
    sc.write_text(text.replace('robot = "a465_planar"', 'robot = "puma560"'))
    assert main(["simulate", str(sc), "--duration", "0.01", "--no-figures",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "law 'arteaga-adaptive' needs a two-joint planar arm" in err and "puma560" in err
