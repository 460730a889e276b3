"""The rendered camera: MuJoCo frames through the camera placed from the image model's
parameters, the marker found by OpenCV, against servogen's ``image`` function."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("cv2")

import servogen
from servogen.errors import CameraError, MarkerLostError, RenderingError
from servogen.sim.camera import Camera
from servogen.sim.mujoco_plant import MujocoPlant
from servogen.sim.rendered_camera import PACKAGES, RenderedMeasurement, marker_centroid

CAMERAS = [Camera(), Camera(phi=np.radians(45.0)),
           Camera(phi=0.7, o1=0.35, o2=0.2, u0=300.3, v0=251.7)]


@pytest.fixture(scope="module")
def model():
    return servogen.load("a465_planar", backend="casadi")


@pytest.fixture(scope="module")
def can_render(model):
    mp = MujocoPlant(model, Camera())
    try:
        RenderedMeasurement(plant=mp).reset(1e-3, 1)
    except RenderingError as e:
        pytest.skip(f"offscreen rendering impossible here: {e}")
    return True


def _poses(model, cam, n, seed, margin=15.0):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = rng.uniform(-np.pi, np.pi, 2)
        y = np.asarray(model.image(q, cam.vector())).ravel()
        if margin < y[0] < cam.width - margin and margin < y[1] < cam.height - margin:
            out.append((q, y))
    return out


@pytest.mark.parametrize("icam", range(len(CAMERAS)))
def test_rendered_centroid_matches_image_function(model, can_render, icam):
    cam = CAMERAS[icam]
    mp = MujocoPlant(model, cam)
    rm = RenderedMeasurement(plant=mp)
    rm.reset(1e-3, 1)
    err = []
    for q, y in _poses(model, cam, 20, seed=icam):
        mp.reset(q)
        err.append(np.linalg.norm(rm.capture(1) - y))
    err = np.array(err)
    assert err.max() <= 0.5, err
    assert err.mean() < 0.1, err  # no systematic offset (a half-pixel shift would fail)


def test_frames_held_at_frame_rate(model, can_render):
    mp = MujocoPlant(model, Camera())
    q = _poses(model, Camera(), 1, seed=5)[0][0]
    mp.reset(q)
    rm = RenderedMeasurement(plant=mp, frame_rate=100.0)  # every 10th sample at T = 1 ms
    rm.reset(1e-3, 30)
    ys = [rm.measure(k, np.zeros(2)).copy() for k in range(30)]
    assert rm.frames_rendered == 3
    np.testing.assert_array_equal(ys[0], ys[9])
    assert np.linalg.norm(ys[0] - np.asarray(model.image(q, Camera().vector())).ravel()) < 0.5


def test_marker_lost_and_not_seen_at_start(model, can_render):
    cam = Camera(o1=3.0)  # looks at a patch of the plane the arm cannot reach
    mp = MujocoPlant(model, cam)
    mp.reset(np.array([0.14, 1.436]))
    rm = RenderedMeasurement(plant=mp)
    rm.reset(1e-3, 10)
    with pytest.raises(CameraError, match="does not see the target at the start"):
        rm.measure(0, np.zeros(2))
    with pytest.raises(MarkerLostError, match="marker lost at sample 34"):
        rm.capture(34)


def test_marker_centroid_synthetic():
    import cv2

    img = np.zeros((480, 640, 3), np.uint8)
    assert marker_centroid(img) is None
    # an anti-aliased disc drawn at a sub-pixel centre (cv2 shift = 4 fractional bits)
    c = (200.3125, 150.6875)
    cv2.circle(img, (int(c[0] * 16), int(c[1] * 16)), 6 * 16, (255, 0, 0), -1,
               lineType=cv2.LINE_AA, shift=4)
    cv2.rectangle(img, (400, 300), (460, 340), (150, 150, 150), -1)  # grey clutter
    y = marker_centroid(img)
    assert np.linalg.norm(y - c) < 0.1


def test_rendering_unavailable_names_packages(model, monkeypatch):
    """No display and MUJOCO_GL=glfw: no headless context can be made."""
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rm = RenderedMeasurement(plant=MujocoPlant(model, Camera()))
    with _no_warning_check(), pytest.raises(RenderingError) as e:
        rm.reset(1e-3, 1)
    assert PACKAGES in str(e.value) and "glfw" in str(e.value)


def _no_warning_check():
    import contextlib
    import warnings

    @contextlib.contextmanager
    def quiet():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw warns about the missing display
            yield

    return quiet()


def test_needs_a_plant_with_a_model():
    with pytest.raises(CameraError, match="needs a plant with a robot model"):
        RenderedMeasurement(plant=object())


def test_rendered_camera_on_servogen_plant(model, can_render):
    """Watching servogen's plant: a MuJoCo model is posed at its state for each frame."""
    from servogen.sim.rk4_plant import Plant

    cam = CAMERAS[1]
    plant = Plant(model, cam)
    rm = RenderedMeasurement(plant=plant)
    rm.reset(1e-3, 1)
    for q, y in _poses(model, cam, 5, seed=9):
        plant.reset(q)
        assert np.linalg.norm(rm.capture(1) - y) <= 0.5
