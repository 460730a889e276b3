"""Simulator parts: camera measurement effects, inverse kinematics, plant integrators,
results save/load, figures, scenarios."""

import json
import math

import numpy as np
import pytest
from runtime_model import get_model

from servogen.errors import ScenarioError, SingularConfigurationError, UnreachableError
from servogen.errors import WorkspaceError
from servogen.control.trajectories import Circle
from servogen.sim.camera import Camera, Measurement
from servogen.sim.ik import check_trajectory_workspace, ik_image, ik_plane, link_lengths
from servogen.sim.rk4_plant import Plant
from servogen.sim.result import Result, settle_time
from servogen.sim.scenarios import list_scenarios, load_scenario
from servogen.sim.simulation import simulate


@pytest.fixture(scope="module")
def model():
    return get_model()


# ---------------------------------------------------------------- camera
def test_camera_plane_image_roundtrip():
    cam = Camera(phi=0.7)
    x = np.array([0.31, 0.22])
    np.testing.assert_allclose(cam.to_plane(cam.to_image(x)), x)
    assert cam.alpha_l == pytest.approx(488.1, abs=0.1)


def test_measurement_noise_seeded_quantised_framerate_latency():
    T, N = 1e-3, 100
    truth = np.stack([np.arange(N + 1) * 0.37, 100 + np.arange(N + 1) * 0.1], axis=1)

    def run(m):
        m.reset(T, N)
        return np.array([m.measure(k, truth[k]).copy() for k in range(N + 1)])

    np.testing.assert_array_equal(run(Measurement()), truth)
    a, b = run(Measurement(noise_px=0.5, seed=3)), run(Measurement(noise_px=0.5, seed=3))
    np.testing.assert_array_equal(a, b)
    assert 0.3 < np.std(a - truth) < 0.7
    q = run(Measurement(quantize=True))
    np.testing.assert_array_equal(q, np.round(truth))
    f = run(Measurement(frame_rate=100.0))  # a frame every 10 samples, held
    np.testing.assert_array_equal(f[13], truth[10])
    np.testing.assert_array_equal(f[20], truth[20])
    d = run(Measurement(latency=0.004))
    np.testing.assert_array_equal(d[10], truth[6])
    np.testing.assert_array_equal(d[2], truth[0])
    fd = run(Measurement(frame_rate=100.0, latency=0.004))
    np.testing.assert_array_equal(fd[15], truth[10])
    np.testing.assert_array_equal(fd[13], truth[0])


# ---------------------------------------------------------------- inverse kinematics
def test_ik_elbow_up_and_down(model):
    cam = Camera()
    y = Circle().initial(0.0)
    l1, l2 = link_lengths(model)
    assert (l1, l2) == pytest.approx((0.305, 0.330))
    for elbow in ("up", "down"):
        q = ik_image(model, cam, y, elbow=elbow)
        np.testing.assert_allclose(model.image(q, cam.vector()), y, atol=1e-9)
    qu, qd = ik_image(model, cam, y, "up"), ik_image(model, cam, y, "down")
    assert l1 * math.sin(qu[0]) > l1 * math.sin(qd[0])


def test_ik_unreachable_and_singular(model):
    with pytest.raises(UnreachableError, match="outside the reach"):
        ik_plane(model, [0.8, 0.0])
    with pytest.raises(SingularConfigurationError, match="singularity"):
        ik_plane(model, [0.635 - 1e-6, 0.0])


def test_trajectory_leaving_workspace_named_time(model):
    big = Circle(center=(265.0, 185.0), radius=140.0)
    with pytest.raises(WorkspaceError, match=r"at t = \d") as e:
        check_trajectory_workspace(model, Camera(), big, 0.0, 40.0, big.initial(0.0))
    assert 0.0 < e.value.t < 40.0
    check_trajectory_workspace(model, Camera(), Circle(), 0.0, 40.0, Circle().initial(0.0))


def test_simulate_refuses_singular_start_and_leaving_trajectory(model):
    with pytest.raises(WorkspaceError):
        simulate("paper-circle", model=model, duration=40.0,
                 trajectory=Circle(center=(265.0, 185.0), radius=140.0))
    # y_d(0) at the stretched arm: ik refuses before starting
    cam = Camera()
    y_str = cam.to_image([0.634995, 0.0])
    with pytest.raises((SingularConfigurationError, UnreachableError)):
        simulate("paper-circle", model=model, duration=1.0, check_workspace=False,
                 trajectory=Circle(center=(y_str[0], y_str[1] + 1e-4), radius=1e-4))


# ---------------------------------------------------------------- plant
def test_plant_casadi_rk4_matches_python_rk4_and_solve_ivp(model):
    cam = Camera()
    q0 = ik_image(model, cam, Circle().initial(0.0))
    zero = lambda t, q, qd: np.zeros(2)  # noqa: E731  (forces the Python RK4 path)
    plants = [Plant(model, cam), Plant(model, cam, disturbance=zero),
              Plant(model, cam, integrator="solve_ivp")]
    assert plants[0].plant_step is not None and plants[1].plant_step is None
    for p in plants:
        p.reset(q0)
    for k in range(200):
        tau = np.array([2.0 + math.sin(k * 0.01), 1.0])
        for p in plants:
            p.step(k * 1e-3, tau)
    np.testing.assert_allclose(plants[0].x, plants[1].x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plants[0].x, plants[2].x, rtol=0, atol=1e-6)


def test_plant_friction_and_disturbance(model):
    cam = Camera()
    p = Plant(model, cam, disturbance=lambda t, q, qd: np.array([0.1, -0.1]))
    tp = p.tau_p(0.0, np.zeros(2), np.array([1.0, -1.0]))
    np.testing.assert_allclose(tp, [0.3 * math.tanh(100) + 0.1, -0.2 * math.tanh(100) - 0.1])


# ---------------------------------------------------------------- results, figures
def _synthetic(n=2001, T=0.01):
    t = np.arange(n) * T
    yd = np.stack([265 + 60 * np.sin(0.2 * t), 185 - 60 * np.cos(0.2 * t)], axis=1)
    err = np.exp(-t)[:, None] * [5.0, -3.0] + 0.1 * np.sin(t)[:, None]
    sig = {"t": t, "q": np.zeros((n, 2)), "qd": np.zeros((n, 2)), "y": yd + err, "y_d": yd,
           "y_hat": yd + err * 0.5, "tau": np.ones((n, 2)) * [1.0, -2.0],
           "theta_hat": np.ones((n, 6)), "sigma": np.zeros((n, 2)), "zeta_1": np.ones(n)}
    meta = {"duration": t[-1], "bounds": {k: [v] * 6 for k, v in
                                          zip("LlmMuU", (0.05, .1, .2, 3, 4, 5))},
            "scenario": {"name": "synthetic"}, "law": "adaptive", "phi_deg": 0.0,
            "theta_nominal": [1.0] * 6, "theta_names": [f"p{i}" for i in range(6)]}
    return Result(sig, meta)


def test_result_metrics_save_load(tmp_path):
    r = _synthetic()
    m = r.metrics()
    assert m["settle_time"] == pytest.approx(10.0)  # second half of a 20 s run
    sel = r.t >= 10.0
    e = np.abs(r.y - r.y_d)[sel]
    np.testing.assert_allclose(m["tracking_max_px"], e.max(axis=0))
    np.testing.assert_allclose(m["peak_torque_Nm"], [1.0, 2.0])
    assert m["theta_hat_in_bounds"] is True
    r.save(tmp_path)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["status"] == "ok" and "tracking_rms_px" in doc["metrics"]
    r2 = Result.load(tmp_path)
    for k in ("t", "q", "qd", "y", "y_d", "y_hat", "tau", "theta_hat", "sigma", "zeta_1"):
        np.testing.assert_array_equal(r2.signals[k], r.signals[k])
    assert r2.metrics()["tracking_max_px"] == m["tracking_max_px"]
    assert settle_time(40.0) == 15.0


def test_figures_png_pdf(tmp_path):
    paths = _synthetic().plot(tmp_path)
    assert set(paths) == {"image", "tracking", "observation", "path", "torques", "theta_hat"}
    for name, files in paths.items():
        assert [f.suffix for f in files] == [".png", ".pdf"]
        assert all(f.stat().st_size > 1000 for f in files)


# ---------------------------------------------------------------- scenarios
def test_packaged_scenarios_load():
    names = list_scenarios()
    assert {"paper-circle", "paper-circle-45", "paper-circle-misaligned"} <= set(names)
    s = load_scenario("paper-circle-misaligned")
    assert s.section("camera")["phi_deg"] == 45.0
    assert s.section("camera_nominal")["phi_offset"] == -0.5
    assert s.get("theta_hat0_factor") == 0.5 and s.get("elbow") == "down"


def test_scenario_unknown_key_names_key_and_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "bad"\n[gains]\nK_p = 0.1\nKd = 3.0\n')
    with pytest.raises(ScenarioError, match=r"bad.toml.*'Kd'.*\[gains\]"):
        load_scenario(f)
    f.write_text('name = "bad"\nduraton = 3.0\n')
    with pytest.raises(ScenarioError, match=r"bad.toml.*'duraton'"):
        load_scenario(f)
    f.write_text('law = "pid"\n')
    with pytest.raises(ScenarioError, match="law"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="no scenario"):
        load_scenario("no-such-scenario")


def test_simulate_unknown_override(model):
    with pytest.raises(TypeError, match="phii"):
        simulate("paper-circle", model=model, phii=3)


def test_runtime_imports_neither_sympy_nor_derive():
    import subprocess
    import sys

    code = ("import sys; import servogen.control.controller, servogen.control.law, "
            "servogen.control.state, servogen.control.trajectories, servogen.control.gains, "
            "servogen.control.bounds, servogen.errors, servogen.codegen.compile; "
            "bad = [m for m in sys.modules if m == 'sympy' or m.startswith('servogen.derive')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
