"""A camera that sees pixels: MuJoCo renders the scene, OpenCV finds the marker.

:class:`RenderedMeasurement` is a :class:`servogen.sim.camera.Measurement` whose frames
are not the image model evaluated at the state but RGB images rendered offscreen by
MuJoCo through the plant's ``camera`` (placed by :func:`servogen.sim.mjcf.camera_pose`)
at ``frame_rate`` (default 60 Hz), from which :func:`marker_centroid` extracts the
target's centroid to sub-pixel precision (``cv2.inRange`` colour threshold, then
``cv2.moments`` of the red excess around it). Latency, holding between frames, noise and
quantisation are the :class:`Measurement`'s. A frame without the marker ends the run
(:class:`~servogen.errors.MarkerLostError`); a marker not seen at the very first frame is
bad input (:class:`~servogen.errors.CameraError`).

Rendering is headless: ``MUJOCO_GL=egl`` (default on Linux; Debian packages ``libegl1
libopengl0 libgl1-mesa-dri``) or ``MUJOCO_GL=osmesa`` (``libosmesa6``). Without them
:class:`~servogen.errors.RenderingError` names the packages.

With the MuJoCo plant the frames show its own state; with another plant (servogen's)
a MuJoCo model of the same robot (kinematics only) is posed at that plant's ``q`` before
each frame. This module knows the plant only as ``mj_model``, ``mj_data``, ``camera`` (or
``model``, ``camera``, ``q``); it knows nothing of the controller.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from servogen.errors import CameraError, MarkerLostError, RenderingError
from servogen.sim.camera import Measurement
from servogen.sim.mjcf import import_mujoco

if TYPE_CHECKING:
    from servogen.sim.specs import MeasurementSpec

PACKAGES = ("Debian packages libegl1 libopengl0 libgl1-mesa-dri (MUJOCO_GL=egl) or "
            "libosmesa6 (MUJOCO_GL=osmesa)")

# colour threshold of the marker (RGB): saturated red, little green or blue
MARKER_LO = (96, 0, 0)
MARKER_HI = (255, 80, 80)
MIN_PIXELS = 4  # fewer thresholded pixels than this: the marker is not in the frame


def marker_centroid(rgb: NDArray[np.uint8], lo: Sequence[int] = MARKER_LO,
                    hi: Sequence[int] = MARKER_HI,
                    min_pixels: int = MIN_PIXELS) -> NDArray[np.float64] | None:
    """Sub-pixel centroid ``(u, v)`` of the red marker in an RGB image, or None.

    ``cv2.inRange`` finds the marker's pixels; the centroid is ``cv2.moments`` of the red
    excess ``R - max(G, B)`` (which weights the anti-aliased rim by its coverage) over
    the thresholded pixels' bounding box grown by two pixels. Pixel centres are at
    integer coordinates, ``u`` to the right and ``v`` down.

    Parameters
    ----------
    rgb : numpy.ndarray
        ``(height, width, 3)`` uint8.
    lo : tuple of int
        The marker's colour range's low end (RGB).
    hi : tuple of int
        Its high end (RGB).
    min_pixels : int
        Fewer marker pixels than this: no marker.

    Returns
    -------
    numpy.ndarray or None
        ``(u, v)`` (px), or None when there is no marker.
    """
    import cv2

    mask = cv2.inRange(rgb, np.array(lo, np.uint8), np.array(hi, np.uint8))
    if cv2.countNonZero(mask) < min_pixels:
        return None
    x, y, w, h = cv2.boundingRect(mask)
    H, W = mask.shape
    x0, y0 = max(x - 2, 0), max(y - 2, 0)
    x1, y1 = min(x + w + 2, W), min(y + h + 2, H)
    roi = rgb[y0:y1, x0:x1].astype(np.int16)
    excess = np.clip(roi[..., 0] - np.maximum(roi[..., 1], roi[..., 2]), 0, None)
    mom = cv2.moments(excess.astype(np.float32), binaryImage=False)
    if mom["m00"] <= 0:
        return None
    return np.array([x0 + mom["m10"] / mom["m00"], y0 + mom["m01"] / mom["m00"]])


def gl_context(width: int, height: int) -> tuple[Any, str]:
    """A current headless OpenGL context: ``MUJOCO_GL`` if it names one (``egl``,
    ``osmesa``, ``glfw``), else EGL then OSMesa. Returns ``(context, backend)``.

    Chosen here rather than through ``mujoco.Renderer`` because MuJoCo fixes that one's
    backend when first imported, which may have happened before ``MUJOCO_GL`` was set.

    Parameters
    ----------
    width : int
        The framebuffer's width (px).
    height : int
        Its height (px).

    Returns
    -------
    tuple of (GLContext, str)
        ``(context, backend)``.
    """
    import_mujoco()
    gl = os.environ.get("MUJOCO_GL", "").lower().strip()
    order = [gl] if gl in ("egl", "osmesa", "glfw") else ["egl", "osmesa"]
    errors = []
    for backend in order:
        try:
            if backend == "egl":
                from mujoco.egl import GLContext
            elif backend == "osmesa":
                from mujoco.osmesa import GLContext
            else:
                from mujoco.glfw import GLContext
            ctx = GLContext(int(width), int(height))
            if backend == "glfw" and not ctx._context:
                # mujoco.glfw warns and keeps no window when GLFW cannot start (no
                # display); a GL call on that would fail inside MuJoCo's one-time
                # initialisation and abort the next context the process makes
                raise RuntimeError("GLFW made no window (no display?)")
            ctx.make_current()
            return ctx, backend
        except Exception as e:  # noqa: BLE001 - ImportError, OSError, GL errors of any kind
            msg = str(e).splitlines()[0] if str(e) else ""
            errors.append(f"{backend}: {type(e).__name__}: {msg}")
    raise RenderingError(f"offscreen rendering is unavailable ({'; '.join(errors)}); install "
                         f"the {PACKAGES}, or run without --camera rendered")


class Renderer:
    """Offscreen RGB frames of a MuJoCo model through its camera ``camera``.

    Raises :class:`~servogen.errors.RenderingError` when no headless OpenGL is available.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        The model.
    width : int
        The frame's width (px).
    height : int
        The frame's height (px).
    camera : str
        The MJCF camera's name.
    """

    def __init__(self, mj_model: Any, width: int, height: int, camera: str = "camera"):
        mujoco = import_mujoco()
        self._mj = mujoco
        cam_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise CameraError(f"the MuJoCo model has no camera {camera!r} (planar arms only)")
        self.width, self.height = int(width), int(height)
        mj_model.vis.global_.offwidth = max(mj_model.vis.global_.offwidth, self.width)
        mj_model.vis.global_.offheight = max(mj_model.vis.global_.offheight, self.height)
        self._ctx, self.backend = gl_context(self.width, self.height)
        try:
            self._con = mujoco.MjrContext(mj_model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except Exception as e:  # noqa: BLE001 - mujoco.FatalError and GL errors
            raise RenderingError(f"offscreen rendering is unavailable ({self.backend}: "
                                 f"{type(e).__name__}: {e}); install the {PACKAGES}") from None
        self._model = mj_model
        self._scene = mujoco.MjvScene(mj_model, maxgeom=1000)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam_id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.zeros((self.height, self.width, 3), np.uint8)
        self.camera = camera
        import atexit
        import weakref

        ref = weakref.ref(self)
        def close_at_exit() -> None:  # free GL before exit
            r = ref()
            if r is not None:
                r.close()

        atexit.register(close_at_exit)

    def render(self, mj_data: Any) -> NDArray[np.uint8]:
        """The RGB frame (``height x width x 3``, ``uint8``, top row first) at ``mj_data``.

        Parameters
        ----------
        mj_data : mujoco.MjData
            The state to draw.

        Returns
        -------
        numpy.ndarray
            The frame (a buffer, overwritten by the next call).
        """
        mj = self._mj
        self._ctx.make_current()
        mj.mjv_updateScene(self._model, mj_data, self._opt, self._pert, self._cam,
                           mj.mjtCatBit.mjCAT_ALL, self._scene)
        mj.mjr_render(self._rect, self._scene, self._con)
        mj.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return np.flipud(self._rgb)

    def close(self) -> None:
        """Free the GL context (also done at exit)."""
        ctx, self._ctx = getattr(self, "_ctx", None), None
        if ctx is not None:
            ctx.make_current()
            self._con.free()
            ctx.free()


@dataclass
class RenderedMeasurement(Measurement):
    """What a camera watching the MuJoCo plant reads (see the module docstring).

    Parameters
    ----------
    plant : MujocoPlant or plant
        The plant watched: a :class:`~servogen.sim.mujoco_plant.MujocoPlant`, or any
        plant with ``model`` (a loaded servogen model), ``camera`` and ``q``.
    frame_rate : float
        Frames per second (default 60; rounded to whole samples).
    latency : float
        As :class:`Measurement`.
    noise_px : float
        As :class:`Measurement`.
    seed : int
        As :class:`Measurement`.
    quantize : bool
        As :class:`Measurement`.
    on_frame : callable or None
        ``f(k, rgb, y)``, called with each rendered frame.
    """

    plant: Any = None  # duck-typed: mj_model, mj_data, camera (or model, camera, q)
    frame_rate: float | None = 60.0
    on_frame: Callable[[int, NDArray[np.uint8], NDArray[np.float64] | None], object] | None = None
    frames_rendered: int = field(default=0, init=False)
    frame_log: list[tuple[float, ...]] = field(default_factory=list, init=False, repr=False)
    render_time_s: float = field(default=0.0, init=False)
    _renderer: Renderer | None = field(default=None, init=False, repr=False)
    _scene: Any = field(default=None, init=False, repr=False)  # the MuJoCo plant drawn

    def __post_init__(self) -> None:
        super().__post_init__()
        self._scene = self.plant
        if not hasattr(self.plant, "mj_model"):
            if not all(hasattr(self.plant, a) for a in ("model", "camera", "q")):
                raise CameraError("the rendered camera needs a plant with a robot model and "
                                  "a camera (servogen's or MuJoCo's)")
            from servogen.sim.mujoco_plant import MujocoPlant

            self._scene = MujocoPlant(self.plant.model, self.plant.camera,
                                      pi_true=getattr(self.plant, "pi", None))
        if self.frame_rate is None:
            self.frame_rate = 60.0

    @property
    def ideal(self) -> bool:
        """Never: the controller reads the marker found in a rendered frame."""
        return False

    @property
    def renderer(self) -> Renderer:
        """The offscreen renderer of the scene (opened on first use)."""
        if self._renderer is None:
            cam = self._scene.camera
            self._renderer = Renderer(self._scene.mj_model, cam.width, cam.height)
        return self._renderer

    def reset(self, T: float, n_samples: int) -> None:
        """Prepare for ``n_samples`` samples of period ``T``, clear the frame log and open the
        renderer (a missing OpenGL fails here, before the run).

        Parameters
        ----------
        T : float
            The control period (s).
        n_samples : int
            The number of samples of the run.
        """
        super().reset(T, n_samples)
        self.frames_rendered = 0
        self.render_time_s = 0.0
        self.frame_log = []
        _ = self.renderer  # fail now, before the run, if rendering is unavailable

    def capture(self, k: int) -> NDArray[np.float64]:
        """Render the plant now and extract the marker: ``(u, v)`` (raises if lost).

        Parameters
        ----------
        k : int
            The sample.

        Returns
        -------
        numpy.ndarray
            ``(u, v)`` (px).
        """
        import time

        t0 = time.perf_counter()
        if self._scene is not self.plant:  # pose the MuJoCo model at the plant's state
            self._scene.reset(self.plant.q)
        rgb = self.renderer.render(self._scene.mj_data)
        y = marker_centroid(rgb)
        self.render_time_s += time.perf_counter() - t0
        self.frames_rendered += 1
        if self.on_frame is not None:
            self.on_frame(k, rgb, y)
        where = self._scene.image()
        self.frame_log.append((k, *(y if y is not None else (np.nan, np.nan)), *where))
        if y is None:
            cam = self._scene.camera
            if k == 0:
                raise CameraError(
                    f"the camera does not see the target at the start: the image model puts "
                    f"it at ({where[0]:.1f}, {where[1]:.1f}) px, the rendered "
                    f"{cam.width:.0f}x{cam.height:.0f} frame has no marker; move the camera "
                    f"([camera] o1, o2, phi) or the start (y0)")
            raise MarkerLostError(
                f"marker lost at sample {k}: the rendered frame shows no target (the image "
                f"model puts it at ({where[0]:.1f}, {where[1]:.1f}) px, frame "
                f"{cam.width:.0f}x{cam.height:.0f})")
        return y

    def centroid_errors(self) -> NDArray[np.float64]:
        """Per rendered frame: ``(k, u, v, u_model, v_model)``, the extracted centroid and
        the image model's projection of the target at that state (``(n, 5)``).

        Returns
        -------
        numpy.ndarray
            ``(frames, 5)``.
        """
        return np.array(self.frame_log, float).reshape(-1, 5)

    def measure(self, k: int, y_true: NDArray[np.float64]) -> NDArray[np.float64]:
        """The rendered image available at sample ``k`` (``y_true`` is not used for it).

        Parameters
        ----------
        k : int
            The sample.
        y_true : numpy.ndarray
            The true image (unused).

        Returns
        -------
        numpy.ndarray
            The measured image (px).
        """
        y = self.capture(k) if k % self._every == 0 else y_true
        return super().measure(k, y)

    def close(self) -> None:
        """Close the renderer and free its OpenGL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def measurement_from_spec(spec: MeasurementSpec) -> RenderedMeasurement:
    """The ``[measurement] camera = "rendered"`` factory: a :class:`RenderedMeasurement`
    of ``spec.plant`` with ``spec.options`` (``noise_px, seed, quantize, frame_rate,
    latency``; ``frame_rate`` defaults to 60 Hz).

    Parameters
    ----------
    spec : servogen.sim.specs.MeasurementSpec
        The measurement spec.

    Returns
    -------
    RenderedMeasurement
        The measurement.
    """
    opts = dict(getattr(spec, "options", {}) or {})
    if opts.get("frame_rate") is None:
        opts["frame_rate"] = 60.0
    return RenderedMeasurement(plant=spec.plant, **opts)
