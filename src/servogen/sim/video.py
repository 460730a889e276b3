"""A video of a run: the rendered camera's view with the desired path and the observer's
estimate drawn over it.

:func:`write_video` replays a :class:`~servogen.sim.result.Result`'s joint trajectory in
a MuJoCo model of the robot (:mod:`servogen.sim.mujoco_plant`), renders each video frame
through the camera (:mod:`servogen.sim.rendered_camera`) and draws, with OpenCV, the
desired path ``y_d`` (the whole path faint, the current point as a ring), the observer's
estimate ``y_hat`` (a cross) and the time. It writes ``video.mp4`` (``cv2.VideoWriter``,
codec ``mp4v``) or, where OpenCV has no MPEG-4 encoder, an animated GIF (Pillow).

Works for any run, whichever plant and camera produced it; knows nothing of the
controller.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera
    from servogen.sim.mjcf import Robot
    from servogen.sim.result import Result

PATH_BGR = (80, 200, 255)      # desired path travelled so far: amber
AHEAD_BGR = (40, 90, 120)      # the whole desired path: dim amber
DESIRED_BGR = (0, 220, 255)    # current y_d: yellow ring
ESTIMATE_BGR = (255, 200, 0)   # y_hat: cyan cross
TEXT_BGR = (230, 230, 230)


def _pts(y, shift=4):
    return np.round(np.asarray(y, float) * (1 << shift)).astype(np.int32)


def annotate(bgr: NDArray[np.uint8], t: float, y_d_path: NDArray[np.float64],
             y_d: ArrayLike, y_hat: ArrayLike,
             y_d_all: NDArray[np.float64] | None = None) -> NDArray[np.uint8]:
    """Draw the overlays on a BGR frame in place (sub-pixel positions, 4 fractional bits):
    the whole desired path ``y_d_all`` dim, the part travelled ``y_d_path`` bright.

    Parameters
    ----------
    bgr : numpy.ndarray
        The frame, ``(height, width, 3)`` uint8, drawn on in place.
    t : float
        The frame's time (s), written in a corner.
    y_d_path : numpy.ndarray
        The desired image points travelled so far, ``(k, 2)`` px.
    y_d : numpy.ndarray
        The desired point now (px).
    y_hat : numpy.ndarray
        The observer's estimate now (px).
    y_d_all : numpy.ndarray, optional
        The whole desired path, ``(m, 2)`` px.

    Returns
    -------
    numpy.ndarray
        ``bgr``.
    """
    import cv2

    if y_d_all is not None and len(y_d_all) > 1:
        cv2.polylines(bgr, [_pts(y_d_all).reshape(-1, 1, 2)], False, AHEAD_BGR, 1,
                      lineType=cv2.LINE_AA, shift=4)
    if len(y_d_path) > 1:
        cv2.polylines(bgr, [_pts(y_d_path).reshape(-1, 1, 2)], False, PATH_BGR, 1,
                      lineType=cv2.LINE_AA, shift=4)
    c = _pts(y_d)
    cv2.circle(bgr, (int(c[0]), int(c[1])), 9 << 4, DESIRED_BGR, 1, lineType=cv2.LINE_AA,
               shift=4)
    h = _pts(y_hat)
    d = 7 << 4
    for a, b in (((h[0] - d, h[1]), (h[0] + d, h[1])), ((h[0], h[1] - d), (h[0], h[1] + d))):
        cv2.line(bgr, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), ESTIMATE_BGR, 1,
                 lineType=cv2.LINE_AA, shift=4)
    cv2.putText(bgr, f"t = {t:6.2f} s", (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, TEXT_BGR, 1,
                cv2.LINE_AA)
    cv2.putText(bgr, "y_d path / y_d (ring) / y_hat (cross)", (10, bgr.shape[0] - 10),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, TEXT_BGR, 1, cv2.LINE_AA)
    return bgr


def write_video(result: Result, robot: Model | Robot, camera: Camera, out_dir: str | Path,
                fps: float = 25.0, gif_fps: float = 10.0,
                pi_true: ArrayLike | None = None) -> Path:
    """Render ``result`` as ``out_dir/video.mp4`` (or ``video.gif``); returns the path.

    Parameters
    ----------
    result : servogen.sim.result.Result
        A result with signals ``t, q, y_d, y_hat``.
    robot : servogen.model.loader.Model, description or Chain
        A loaded servogen model or a robot description (its geometry is drawn).
    camera : servogen.sim.camera.Camera
        The true camera.
    out_dir : str or pathlib.Path
        The folder the video is written to.
    fps : float
        Frames per second of the MP4 (one frame per ``1/fps`` s of the run).
    gif_fps : float
        Frames per second of the GIF fallback (at half resolution).
    pi_true : array_like, optional
        The true physical parameters of the rendered arm (default the nominal ones).

    Returns
    -------
    pathlib.Path
        The video written.
    """
    import cv2

    from servogen.sim.mujoco_plant import MujocoPlant
    from servogen.sim.rendered_camera import Renderer

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sig = result.signals
    t, q = np.asarray(sig["t"]), np.asarray(sig["q"])
    yd, yh = np.asarray(sig["y_d"]), np.asarray(sig["y_hat"])
    if len(t) < 2:
        raise ValueError("write_video: the result has fewer than two samples")
    plant = MujocoPlant(robot, camera, pi_true=pi_true)
    W, H = round(camera.width), round(camera.height)
    ren = Renderer(plant.mj_model, W, H)
    path = out / "video.mp4"
    # cv2.VideoWriter_fourcc: the module function (OpenCV's stub lists only the static
    # VideoWriter.fourcc, which a replaced VideoWriter class would not have)
    fourcc = cv2.VideoWriter_fourcc(*"mp4v")  # type: ignore[attr-defined]
    writer = cv2.VideoWriter(str(path), fourcc, float(fps), (W, H))
    gif = not writer.isOpened()
    rate = gif_fps if gif else fps
    frames = []
    try:
        for tf in np.arange(t[0], t[-1] + 1e-12, 1.0 / rate):
            k = min(int(np.searchsorted(t, tf - 1e-12)), len(t) - 1)
            plant.reset(q[k])
            bgr = np.ascontiguousarray(ren.render(plant.mj_data)[..., ::-1])
            annotate(bgr, t[k], yd[: k + 1:10], yd[k], yh[k], y_d_all=yd[::10])
            if gif:
                frames.append(cv2.resize(bgr, (W // 2, H // 2), interpolation=cv2.INTER_AREA))
            else:
                writer.write(bgr)
    finally:
        writer.release()
        ren.close()
    if not gif:
        return path
    from PIL import Image

    path.unlink(missing_ok=True)
    path = out / "video.gif"
    imgs = [Image.fromarray(f[..., ::-1]) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / rate), loop=0)
    return path
