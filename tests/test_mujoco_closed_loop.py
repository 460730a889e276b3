"""Closed loops with the MuJoCo plant and the rendered camera, through ``simulate`` and the
CLI: the model-camera run matches servogen's plant, the rendered run converges, and bad
input (a target the camera does not see at the start, no rendering) is one clear line,
exit 2."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("cv2")

from servogen.sim import simulate
from servogen.sim.scenarios import load_scenario


def scenario(engine="mujoco", camera="model", duration=2.0, **plant):
    sc = load_scenario("paper-circle")
    data = sc.data
    data["duration"] = duration
    data.setdefault("plant", {}).update({"engine": engine, **plant})
    data.setdefault("measurement", {})["camera"] = camera
    if camera == "rendered":  # 60 Hz frames: Gamma = 100 I diverges (paper-circle-rendered)
        data.setdefault("gains", {})["Gamma"] = 1000.0
    return data


def _rendering_available():
    from servogen.errors import RenderingError
    from servogen.sim.rendered_camera import gl_context

    try:
        ctx, _ = gl_context(64, 48)
        ctx.free()
    except RenderingError as e:
        return str(e)
    return None


def test_mujoco_plant_tanh_matches_servogen_plant():
    """Same friction law, same integrator: the closed loops agree to rounding."""
    ref = simulate(scenario(engine="servogen"), path="per-sample")
    mj = simulate(scenario(friction="tanh"), path="per-sample")
    assert mj.status == "ok" and ref.status == "ok"
    np.testing.assert_allclose(mj.signals["y"], ref.signals["y"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(mj.signals["q"], ref.signals["q"], rtol=0, atol=1e-10)
    assert np.ptp(ref.signals["y"][:, 0]) > 10.0  # the arm moved


def test_mujoco_plant_frictionloss_close_to_servogen_plant():
    ref = simulate(scenario(engine="servogen"), path="per-sample")
    mj = simulate(scenario(), path="per-sample")
    d = np.abs(mj.signals["y"] - ref.signals["y"]).max()
    assert 1e-6 < d < 0.5  # a different friction model, same dynamics


def test_rendered_short_run_centroid():
    why = _rendering_available()
    if why:
        pytest.skip(f"offscreen rendering impossible here: {why}")
    r = simulate(scenario(camera="rendered", duration=0.5), path="per-sample")
    assert r.status == "ok"
    every = round(1 / (60.0 * 1e-3))
    k = np.arange(0, len(r.signals["t"]), every)
    e = np.linalg.norm(r.signals["y_meas"][k] - r.signals["y"][k], axis=1)
    assert e.max() <= 0.5 and len(k) == 30


@pytest.mark.slow
def test_rendered_closed_loop_converges():
    """MuJoCo plant, rendered camera at 60 Hz: max tracking error after 15 s <= 2 px."""
    why = _rendering_available()
    if why:
        pytest.skip(f"offscreen rendering impossible here: {why}")
    r = simulate(scenario(camera="rendered", duration=20.0), path="per-sample")
    assert r.status == "ok", r.message
    m = r.metrics(settle=15.0)
    assert max(m["tracking_max_px"]) <= 2.0, m
    assert m["theta_hat_in_bounds"]


def _cli(args, env=None, cwd=None):
    e = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "servogen.cli", *args], check=False, capture_output=True,
                          text=True, env=e, cwd=cwd, timeout=300)


def test_cli_target_not_visible_at_start(tmp_path):
    why = _rendering_available()
    if why:
        pytest.skip(f"offscreen rendering impossible here: {why}")
    # a 200 x 150 image: the principal point (320, 240), and the target, lie outside it
    (tmp_path / "s.toml").write_text(
        'robot = "a465_planar"\nduration = 0.1\n[camera]\nwidth = 200.0\nheight = 150.0\n'
        '[gains]\nGamma = 1000.0\n')
    p = _cli(["simulate", str(tmp_path / "s.toml"), "--plant", "mujoco", "--camera", "rendered",
              "--out", str(tmp_path / "out"), "--no-figures"], cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "does not see the target at the start" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_cli_rendering_unavailable(tmp_path):
    env = {"MUJOCO_GL": "glfw", "DISPLAY": "", "WAYLAND_DISPLAY": ""}
    p = _cli(["simulate", "paper-circle", "--duration", "0.1", "--plant", "mujoco", "--camera",
              "rendered", "--out", str(tmp_path / "out"), "--no-figures"], env=env, cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "libegl1 libopengl0 libgl1-mesa-dri" in p.stderr and "libosmesa6" in p.stderr
    assert "Traceback" not in p.stderr


def test_cli_mujoco_writes_model_and_video(tmp_path):
    why = _rendering_available()
    if why:
        pytest.skip(f"offscreen rendering impossible here: {why}")
    out = tmp_path / "out"
    p = _cli(["simulate", "paper-circle-rendered", "--duration", "0.4", "--plant", "mujoco",
              "--camera", "rendered", "--video", "--out", str(out), "--no-figures"], cwd=tmp_path)
    assert p.returncode == 0, (p.stdout, p.stderr)
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    assert m.nu == 2 and m.ncam == 1
    video = out / "video.mp4" if (out / "video.mp4").exists() else out / "video.gif"
    assert video.stat().st_size > 1000
    import cv2

    if video.suffix == ".mp4":
        cap = cv2.VideoCapture(str(video))
        assert cap.get(cv2.CAP_PROP_FRAME_COUNT) >= 9  # 0.4 s at 25 frames/s


def test_marker_leaving_the_frame_ends_the_run_lost():
    """A 290 px wide image: the circle (starting at u = 265, moving right) leaves it."""
    why = _rendering_available()
    if why:
        pytest.skip(f"offscreen rendering impossible here: {why}")
    sc = scenario(camera="rendered", duration=5.0)
    sc["camera"]["width"] = 290.0
    r = simulate(sc, path="per-sample")
    assert r.status == "lost", (r.status, r.message)
    assert "marker lost at sample" in r.message
    t_end = r.signals["t"][-1]
    assert 2.0 < t_end < 5.0  # the samples before the loss are kept
    assert r.signals["y"][-1, 0] > 290.0  # the target has left the image


def test_mujoco_keys_refused_by_the_servogen_engine():
    from servogen.errors import ScenarioError

    with pytest.raises(ScenarioError, match="only for engine = 'mujoco'"):
        simulate(scenario(engine="servogen", friction="tanh"))
