"""The run video: MP4 through OpenCV, or an animated GIF where no encoder is available."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
cv2 = pytest.importorskip("cv2")

import servogen
from servogen.errors import RenderingError
from servogen.sim.camera import Camera
from servogen.sim.result import Result
from servogen.sim.video import annotate, write_video


@pytest.fixture(scope="module")
def short_result():
    t = np.arange(0, 0.5 + 1e-9, 1e-3)
    q = np.c_[0.14 + 0.2 * t, 1.436 - 0.3 * t]
    yd = np.c_[265 + 10 * t, 125 + 5 * t]
    return Result({"t": t, "q": q, "y_d": yd, "y_hat": yd + 0.5}, {"duration": 0.5})


def _render_or_skip(fn):
    try:
        return fn()
    except RenderingError as e:
        pytest.skip(f"offscreen rendering impossible here: {e}")


def test_mp4(short_result, tmp_path):
    M = servogen.load("a465_planar", backend="casadi")
    p = _render_or_skip(lambda: write_video(short_result, M, Camera(), tmp_path, fps=20))
    if p.suffix != ".mp4":
        pytest.skip("this OpenCV has no mp4v encoder (the GIF path is tested below)")
    cap = cv2.VideoCapture(str(p))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 11  # 0 .. 0.5 s at 20 frames/s
    ok, frame = cap.read()
    assert ok and frame.shape == (480, 640, 3)


def test_gif_fallback(short_result, tmp_path, monkeypatch):
    class NoEncoder:
        def __init__(self, *a, **k):
            pass

        def isOpened(self):
            return False

        def write(self, f):
            raise AssertionError("no frames to a closed writer")

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoWriter", NoEncoder)
    M = servogen.load("a465_planar", backend="casadi")
    p = _render_or_skip(lambda: write_video(short_result, M, Camera(), tmp_path, gif_fps=10))
    assert p.name == "video.gif" and not (tmp_path / "video.mp4").exists()
    from PIL import Image

    im = Image.open(p)
    assert im.n_frames == 6 and im.size == (320, 240)


def test_annotate_draws_at_subpixel_positions():
    img = np.zeros((480, 640, 3), np.uint8)
    annotate(img, 1.0, np.array([[100.0, 100.0], [200.0, 150.0]]), np.array([300.25, 200.5]),
             np.array([400.0, 300.0]))
    assert img[300, 393:408].any() and img[293:308, 400].any()  # the estimate's cross
    assert img[200, 309:312].any()  # the ring around y_d (radius 9)
