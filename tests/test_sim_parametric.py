"""One compiled library serves every run of a configuration (control/parametric.py): runs
with different Gamma, phi, phi' and pi_scale share the fused, the law and the plant-step
libraries, and give the per-sample runtime's numbers; the parametric law equals the
Controller's on a short run with non-default gains."""

import numpy as np
import pytest
from runtime_model import get_model

from servogen.codegen.compile import have_compiler
from servogen.control import parametric
from servogen.control.controller import Controller
from servogen.control.gains import Gains
from servogen.control.trajectories import Circle
from servogen.sim import fused
from servogen.sim.camera import Camera
from servogen.sim.run import make_run
from servogen.sim.simulation import simulate

needs_cc = pytest.mark.skipif(not have_compiler(), reason="no C compiler")

POINTS = [{"gains": {"Gamma": 300.0}, "phi": 0.0, "phi_nominal": 10.0},
          {"gains": {"Gamma": 1000.0, "K_p": 0.1}, "phi": 45.0, "phi_nominal": 50.0}]


@pytest.fixture(scope="module")
def model():
    return get_model()


def _libraries(folder, prefix):
    return sorted(p.name for p in folder.glob(f"{prefix}-*") if p.is_dir())


@needs_cc
def test_runs_with_different_values_share_one_library(model, tmp_path, monkeypatch):
    """Two fused, compiled runs with different Gamma, K_p, phi, phi' and true parameters:
    one fused library in the build folder, and each run equals the per-sample runtime
    (interpreted, values baked in) at the agreement tests' 1e-10. The C calls libm here,
    as the interpreter does (``SERVOGEN_C_MATH=libm``): what is tested is that every value
    reaches the library, not the inline math (``tests/test_c_math.py``), whose ulps the
    closed loop's switching term amplifies past 1e-10 within a second."""
    monkeypatch.setenv("SERVOGEN_C_MATH", "libm")
    pi2 = [1.3 * v for v in model.pi_nominal]
    points = [dict(POINTS[0]), dict(POINTS[1], pi_true=pi2)]
    fused._GRAPHS.clear()
    for pt in points:
        ref = simulate("paper-circle", model=model, duration=1.0, path="per-sample",
                       compile=False, progress=False, **pt)
        got = simulate("paper-circle", model=model, duration=1.0, path="fused", compile=True,
                       build_dir=tmp_path, progress=False, **pt)
        assert got.meta["path"] == "fused" and got.status == ref.status == "ok"
        for key in ("tau", "theta_hat", "y_hat", "y", "sigma", "zeta_1", "y_d", "q"):
            np.testing.assert_allclose(got.signals[key], ref.signals[key], rtol=0,
                                       atol=1e-10, err_msg=key)
    assert len(_libraries(tmp_path / "fused", "fused_a465_planar")) == 1
    assert len(fused._GRAPHS) == 1  # the graph was built once
    # the two runs differ: the values did reach the library
    a, b = (simulate("paper-circle", model=model, duration=0.3, path="fused", compile=True,
                     build_dir=tmp_path, progress=False, **pt) for pt in points)
    assert np.max(np.abs(a.tau - b.tau)) > 1e-3


@needs_cc
def test_compiled_runtime_path_shares_one_law_and_plant_library(model, tmp_path):
    """The per-sample loop, compiled: one law and one plant-step library for two
    configurations, and the interpreted loop's numbers."""
    for pt in POINTS:
        got = simulate("paper-circle", model=model, duration=0.5, path="per-sample",
                       compile=True, build_dir=tmp_path, progress=False, **pt)
        ref = simulate("paper-circle", model=model, duration=0.5, path="per-sample",
                       compile=False, progress=False, **pt)
        for key in ("tau", "theta_hat", "y_hat", "q"):
            np.testing.assert_allclose(got.signals[key], ref.signals[key], rtol=0,
                                       atol=1e-10, err_msg=key)
    assert len(_libraries(tmp_path / "law", "law_a465_planar")) == 1
    assert len(_libraries(tmp_path / "plant", "plant_step_a465_planar")) <= 1


def test_a_library_is_found_again_without_building_the_graph(model, tmp_path, monkeypatch):
    """A second process (simulated: the in-process caches emptied) loads the library
    through its index, without building the graph or generating C."""
    if not have_compiler():
        pytest.skip("no C compiler")
    from servogen.codegen import compile as comp

    simulate("paper-circle", model=model, duration=0.05, path="fused", compile=True,
             build_dir=tmp_path, progress=False)
    fused._GRAPHS.clear()
    comp._LOADED.clear()

    def no_build(*a, **k):
        raise AssertionError("graph rebuilt")

    monkeypatch.setattr(fused, "_build_fused", no_build)
    monkeypatch.setattr(comp, "compile_library", no_build)
    r = simulate("paper-circle", model=model, duration=0.05, path="fused", compile=True,
                 build_dir=tmp_path, progress=False, gains={"Gamma": 1000.0})
    assert r.status == "ok"


def test_parametric_law_equals_the_controller_with_non_default_gains(model):
    """``parametric_law`` with ``law_parameters`` (interpreted) gives the Controller's
    torque and state, sample by sample, with non-default gains, a rotated nominal camera
    and another circle."""
    gains = Gains(Gamma=[50.0, 200.0, 70.0, 900.0, 30.0, 400.0, 80.0, 20.0][: model.n_theta],
                  K_p=0.1, Lambda_z=25.0, k_d=3.0, lambda_f=30.0, zeta_0=0.5, alpha_1=3.0)
    cam = Camera().replace(phi=0.3, focal=1.1 * Camera().focal)
    traj = Circle(center=(250.0, 190.0), radius=45.0, omega=0.5)
    ctrl = Controller(model, cam, traj, gains=gains, T=2e-3, theta_hat0_factor=0.8)
    f, n_prm = parametric.parametric_law(model, ctrl.config, traj)
    prm = parametric.law_parameters(ctrl.config, traj)
    assert prm.size == n_prm
    b = make_run("paper-circle", model=model, duration=0.2, compile=False)
    q, y0 = b.q0.copy(), model.image(b.q0, cam.vector())
    ctrl.reset(0.0, q, y0)
    x = ctrl.x.copy()
    rng = np.random.default_rng(3)
    for k in range(60):
        t = k * 2e-3
        y = y0 + rng.normal(0, 2.0, 2)
        qk = q + rng.normal(0, 0.01, 2)
        tau_p, x_p, aux_p = (np.asarray(v).ravel() for v in f(t, qk, y, x, prm))
        tau = ctrl.step(t, qk, y).copy()
        np.testing.assert_allclose(tau_p, tau, rtol=0, atol=1e-10)
        np.testing.assert_allclose(x_p, ctrl.x, rtol=0, atol=1e-10)
        np.testing.assert_allclose(aux_p[2], ctrl.zeta_1, rtol=0, atol=1e-10)
        x = x_p
    assert np.max(np.abs(tau)) > 0


def test_fused_parameters_follow_the_run(model):
    """``fused_parameters`` carries each run's values (Gamma, phi', pi, the true camera)."""
    a = make_run("paper-circle", model=model, duration=0.1, compile=False,
                 gains={"Gamma": 300.0}, phi=10.0)
    b = make_run("paper-circle", model=model, duration=0.1, compile=False,
                 gains={"Gamma": 30.0}, phi=45.0,
                 pi_true=[2.0 * v for v in model.pi_nominal])
    pa, qa = fused.fused_parameters(a.controller, a.plant)
    pb, qb = fused.fused_parameters(b.controller, b.plant)
    assert fused.structure_key(a.controller, a.plant, 1000) == \
        fused.structure_key(b.controller, b.plant, 1000)
    assert 300.0 in pa and 30.0 in pb and 300.0 not in pb
    np.testing.assert_allclose(qb[:model.n_pi], 2.0 * np.asarray(model.pi_nominal))
    assert qa[-8:].tolist() == a.camera.vector().tolist() != qb[-8:].tolist()


@pytest.mark.parametrize("meas", [
    {"frame_rate": 500.0, "latency": 0.002, "noise_px": 0.5, "seed": 3},
    {"latency": 0.003},
    {"frame_rate": 250.0, "noise_px": 0.2},
    {"frame_rate": 30.0}])  # diverges: both loops end at the same sample
def test_frame_rate_and_latency_run_fused_with_the_per_sample_numbers(model, meas):
    """A held (frame rate) and delayed (latency) camera runs in the fused loop and gives
    the per-sample loop's samples, status and message."""
    ref = simulate("paper-circle", model=model, duration=1.5, path="per-sample", compile=False,
                   progress=False, measurement=meas)
    got = simulate("paper-circle", model=model, duration=1.5, path="fused", compile=False,
                   progress=False, measurement=meas)
    assert got.meta["path"] == "fused" and ref.meta["path"] == "per-sample"
    assert (got.status, got.message) == (ref.status, ref.message)
    assert len(got.t) == len(ref.t)
    for key in ("tau", "y_meas", "theta_hat", "y_hat", "q", "y"):
        np.testing.assert_allclose(got.signals[key], ref.signals[key], rtol=0, atol=1e-10,
                                   err_msg=key)
    if "frame_rate" in meas:  # the measurement is held between frames
        assert np.any(np.all(np.diff(got.y_meas[:50], axis=0) == 0, axis=1))


def test_rounded_measurement_stays_on_the_per_sample_loop(model):
    r = make_run("paper-circle", model=model, duration=0.1, compile=False,
                 measurement={"quantize": True, "frame_rate": 100.0})
    assert r.path == "per-sample"


def test_ring_sizes_are_shared():
    assert [fused.ring_size(e, d) for e, d in ((1, 0), (1, 1), (1, 2), (2, 7), (33, 20))] == \
        [2, 4, 4, 8, 2]
