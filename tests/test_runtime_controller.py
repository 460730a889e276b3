"""The sampled-data controller (docs/runtime.md): §9 corrections pinned, bad input,
implicit vs explicit theta_hat update, the per-sample and the fused loops agree."""

import math

import numpy as np
import pytest
from runtime_model import get_model

from servogen.errors import (
    CameraMisalignmentError,
    GainsError,
    NonFiniteMeasurementError,
    SingularConfigurationError,
)
from servogen.control import law
from servogen.control.controller import Controller
from servogen.control.gains import Gains
from servogen.control.law import rotation_phi
from servogen.control.trajectories import Circle
from servogen.sim.camera import Camera, Measurement
from servogen.sim.loop import run_closed_loop
from servogen.sim.run import make_run
from servogen.sim.simulation import simulate


@pytest.fixture(scope="module")
def model():
    return get_model()


def _loop(b, measurement=None, duration=None):
    return run_closed_loop(b.controller, b.plant, measurement or b.measurement, b.q0,
                           duration or b.duration, b.T, meta=b.meta, progress=False)


def _run(model, duration, **kw):
    b = make_run("paper-circle", model=model, duration=duration, **kw)
    return b, _loop(b)


def _setup(model, phi=0.0, **kw):
    cam = Camera(phi=phi)
    b = make_run("paper-circle", model=model, duration=1.0, compile=False)
    c = Controller(model, cam, Circle(), inspect=True, **kw)
    return c, b.q0, model.image(b.q0, cam.vector())


def test_reset_fixes_s0_robot_at_rest(model):
    """(26): s_d = s(0) exp(-k t), s(0) = -y_d'(0) + Lambda_y (y(0) - y_d(0)); y_hat'(0) = 0."""
    c, q0, y0 = _setup(model)
    y0 = y0 + [2.0, -1.0]  # start off the trajectory
    c.reset(0.0, q0, y0)
    yd = Circle()(0.0)
    np.testing.assert_allclose(c.state.s0, -yd[1] + 5.0 * (y0 - yd[0]))
    c.step(0.0, q0, y0)
    np.testing.assert_allclose(c.last["yhat_d"], 0.0, atol=1e-12)  # robot at rest
    np.testing.assert_allclose(c.last["s_d"], c.state.s0)
    c2, *_ = _setup(model)
    c2.reset(0.0, q0, y0)
    c2.step(0.0, q0, y0)
    c2.step(0.3, q0, y0)
    np.testing.assert_allclose(c2.last["s_d"], c2.state.s0 * math.exp(-5.0 * 0.3))


def test_sliding_terms_use_observer_velocity(model):
    """(23), (24) with y_hat' (§9), not the unmeasured y'."""
    c, q0, y0 = _setup(model)
    c.reset(0.0, q0, y0)
    for k in range(50):
        c.step(k * 1e-3, q0, y0 + [0.01 * k, -0.02 * k])
    y_hat = c.y_hat.copy()
    sigma = c.sigma.copy()
    t = 50e-3
    y = y0 + [0.6, -1.1]
    c.step(t, q0, y)
    yd, yd_d, yd_dd = Circle()(t)
    Ly, k, Kg = 5.0, 5.0, 2.0
    np.testing.assert_allclose(c.last["s"], c.last["yhat_d"] - yd_d + Ly * (y_hat - yd))  # (24)
    sd = c.last["s_d"]
    sig_d = 5.0 * (c.last["s"] - sd) + np.sign(c.last["s"] - sd)  # (29)
    np.testing.assert_allclose(c.last["sigma_d"], sig_d)
    np.testing.assert_allclose(c.last["yr_d"], yd_d - Ly * (y_hat - yd) + sd
                               - Kg * sigma)  # (22)
    last = c.last
    np.testing.assert_allclose(last["yr_dd"], yd_dd - Ly * (last["yhat_d"] - yd_d) - k * sd
                               - Kg * sig_d)  # (23)
    np.testing.assert_allclose(last["s_o"], last["yhat_d"] - 20.0 * (y - y_hat)
                               - last["yr_d"])  # (18), (31)


def test_P_uses_zeta_0_and_zeta_1_rule(model):
    """(48): P = Z + zeta_0 Y_f^T Y_f (not zeta_1)."""
    g = Gains(zeta_0=3.0, Gamma=1000.0)
    c, q0, y0 = _setup(model, gains=g)
    c.reset(0.0, q0, y0)
    for k in range(30):
        Z_old = c.state.Z.copy()
        c.step(k * 1e-3, q0, y0 + [0.05 * k, 0.02 * k])
    last = c.last
    np.testing.assert_allclose(last["P"], Z_old + 3.0 * last["Y_f"].T @ last["Y_f"], rtol=1e-12,
                               atol=1e-15)
    P = c.last["P"]
    lmin = max(0.0, min(P[i, i] - sum(abs(P[i, j]) for j in range(6) if j != i)
                        for i in range(6)))
    z1 = 2.5 * np.linalg.norm(c.last["YaTso"]) / ((lmin + 1.0) * 1000.0) + 1.0
    assert c.zeta_1 == pytest.approx(z1, rel=1e-12)
    assert c.zeta_1 != 1.0


def test_nonadaptive_torque_is_JT_R_nominal(model):
    """(30) and (36): tau = -J^T R_phi' K_p s_o, with the nominal phi'."""
    c, q0, y0 = _setup(model, phi=0.4, adaptive=False)
    c.reset(0.0, q0, y0)
    tau = c.step(0.0, q0, y0 + [0.3, 0.2]).copy()
    J = model.jacobian(q0)
    np.testing.assert_allclose(tau, -J.T @ rotation_phi(0.4) @ (0.05 * c.last["s_o"]), rtol=1e-12)


@pytest.mark.slow
def test_literal_JT_F_diverges(model):
    """(36) printed as tau = J^T F (no R_phi'): the loop does not track (§9)."""
    # from the elbow-up start (the non-adaptive transient from elbow down peaks at ~33 px)
    _, good = _run(model, 4.0, law="nonadaptive", path="per-sample", compile=False, elbow="up")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(law, "rotation_phi", lambda phi: np.eye(2))  # literal tau = J^T F_c
        b2 = make_run("paper-circle", model=model, duration=4.0, law="nonadaptive",
                      path="per-sample", compile=False, elbow="up")
    bad = _loop(b2)
    e_bad = np.max(np.abs(bad.y - bad.y_d))
    assert np.max(np.abs(good.y - good.y_d)) < 10.0
    assert bad.status in ("diverged", "non-finite", "singular") or e_bad > 50.0


def test_explicit_theta_update_unstable_implicit_not(model):
    """§8: with a stiff zeta_1 P the explicit Euler step of (44) diverges within ~0.1 s."""
    gains = dict(alpha_2=500.0, zeta_0=10.0, zeta_2=10.0, Gamma=1000.0)
    out = {}
    for upd in ("explicit", "implicit"):
        b = make_run("paper-circle", model=model, duration=0.5, gains=gains, theta_update=upd,
                     path="per-sample", compile=False)
        out[upd] = _loop(b)
    assert out["explicit"].status in ("diverged", "non-finite")
    assert out["explicit"].t[-1] < 0.2
    assert out["implicit"].status == "ok"
    assert np.max(np.abs(out["implicit"].y - out["implicit"].y_d)) < 20.0


def test_camera_misalignment_is_refused(model):
    with pytest.raises(CameraMisalignmentError, match="pi/2"):
        simulate("paper-circle", model=model, duration=0.01, phi=45.0, phi_nominal=-50.0)


def test_singular_start_is_refused(model):
    c, q0, y0 = _setup(model)
    with pytest.raises(SingularConfigurationError, match="sin q2"):
        c.reset(0.0, [0.4, 1e-3], y0)
    c.reset(0.0, q0, y0)
    with pytest.raises(SingularConfigurationError, match="sample 1"):
        c.step(0.0, q0, y0)
        c.step(1e-3, [0.4, math.pi - 1e-3], y0)


def test_nonfinite_measurement_names_sample_time_signal(model):
    c, q0, y0 = _setup(model)
    c.reset(0.0, q0, y0)
    for k in range(3):
        c.step(k * 1e-3, q0, y0)
    with pytest.raises(NonFiniteMeasurementError, match=r"measurement y .* sample 3 \(t = 0.003"):
        c.step(3e-3, q0, [np.nan, y0[1]])
    with pytest.raises(NonFiniteMeasurementError) as e:
        c.step(3e-3, [np.inf, q0[1]], y0)
    assert (e.value.index, e.value.signal) == (3, "q")


def test_nonfinite_measurement_in_run_keeps_results(model):
    class Broken(Measurement):
        def measure(self, k, y_true):
            out = super().measure(k, y_true)
            if k == 7:
                out[0] = np.nan
            return out

    b = make_run("paper-circle", model=model, duration=0.05, compile=False)
    r = _loop(b, measurement=Broken())  # mid-run: the run stops, its samples kept
    assert r.status == "non-finite" and "sample 7" in r.message and len(r.t) == 7
    assert np.all(np.isfinite(r.tau))


def test_nonfinite_first_measurement_is_an_error(model):
    class Broken(Measurement):
        def measure(self, k, y_true):
            out = super().measure(k, y_true)
            out[1] = np.inf
            return out

    b = make_run("paper-circle", model=model, duration=0.05, compile=False)
    with pytest.raises(NonFiniteMeasurementError, match="sample 0"):
        _loop(b, measurement=Broken())


def test_diverging_run_stops_and_keeps_results(model):
    b = make_run("paper-circle", model=model, duration=1.0, theta_update="explicit",
                 compile=False, gains=dict(alpha_2=500.0, zeta_0=10.0, zeta_2=10.0, Gamma=1000.0))
    r = _loop(b)
    assert r.status in ("diverged", "non-finite") and f"{r.status} at sample" in r.message
    assert 10 < len(r.t) < 1000 and np.all(np.isfinite(r.tau))


def test_bad_gains_in_scenario_override(model):
    with pytest.raises(GainsError, match="K_p"):
        simulate("paper-circle", model=model, duration=0.01, gains={"K_p": -1.0})


@pytest.mark.parametrize("law_", ["adaptive", "nonadaptive"])
def test_fused_agrees_with_runtime(model, law_):
    """The fused loop and the per-sample loop agree to 1e-10 over a run."""
    res = {}
    for path in ("per-sample", "fused"):
        res[path] = simulate("paper-circle", model=model, duration=5.0, law=law_,
                             path=path, progress=False, compile=False)
        assert res[path].status == "ok" and res[path].meta["path"] == path
    for key in ("tau", "theta_hat", "y_hat", "y", "sigma", "zeta_1", "y_d", "q"):
        np.testing.assert_allclose(res["fused"].signals[key], res["per-sample"].signals[key],
                                   rtol=0, atol=1e-10, err_msg=key)


def test_compiled_law_agrees_with_interpreted(model, tmp_path):
    ctrl = Controller(model, Camera(), Circle(), compile=True, build_dir=tmp_path,
                      gains=Gains(Gamma=1000.0))
    ref = Controller(model, Camera(), Circle(), gains=Gains(Gamma=1000.0), inspect=True)
    b = make_run("paper-circle", model=model, duration=0.2, compile=False)
    q0, y0 = b.q0, model.image(b.q0, Camera().vector())
    ctrl.reset(0.0, q0, y0)
    ref.reset(0.0, q0, y0)
    for k in range(50):
        y = y0 + [0.1 * k, -0.05 * k]
        np.testing.assert_allclose(ctrl.step(k * 1e-3, q0, y), ref.step(k * 1e-3, q0, y),
                                   rtol=0, atol=1e-10)
    assert (tmp_path / "liblaw_a465_planar.so").exists()


@pytest.mark.parametrize("traj", [
    {"kind": "velocity_field", "y_f": [300.0, 160.0], "k0": 5.0, "k1": 0.5, "eps": 5.0},
    {"kind": "quintic", "y_f": [300.0, 160.0], "t_f": 1.5}])
def test_fused_agrees_with_stateful_and_quintic_trajectories(model, traj):
    from servogen.control.trajectories import make_trajectory
    res = {}
    for ws in (False, True):
        t = make_trajectory(traj)
        sc = {"name": "p2p", "y0": [265.0, 125.0], "gains": {"Gamma": 1000.0}}
        res[ws] = simulate(sc, model=model, duration=2.0, path="fused" if ws else "per-sample",
                           trajectory=t, progress=False, compile=False)
        assert res[ws].status == "ok"
    for key in ("tau", "theta_hat", "y_hat", "y_d"):
        np.testing.assert_allclose(res[True].signals[key], res[False].signals[key],
                                   rtol=0, atol=1e-10, err_msg=key)
    assert np.linalg.norm(res[True].y_d[-1] - [300.0, 160.0]) < 25.0


def test_scaled_gamma_follows_column_sizes(model):
    from servogen.control.gains import scaled_gamma
    from servogen.sim.ik import ik_image
    cam = Camera()
    traj = Circle()
    ts = np.linspace(0, 31.4, 40)
    qs, vs, as_ = [], [], []
    for t in ts:
        yd = traj(t)
        qs.append(ik_image(model, cam, yd[0]))
        vs.append(yd[1])
        as_.append(yd[2])
    G = scaled_gamma(model, cam.vector(), qs, vs, as_, gamma=100.0)
    assert len(G) == model.n_theta and all(g > 0 for g in G)
    i_mx2 = list(model.theta_names).index("MX2")
    i_zz2 = list(model.theta_names).index("ZZ2")
    assert G[i_mx2] > 100 * G[i_zz2]  # gravity columns ~ g0 times larger
    assert np.median(np.sqrt(G)) == pytest.approx(10.0)  # gamma * (c_i / median c)^2
    Gains(Gamma=G)  # a valid per-parameter Gamma
