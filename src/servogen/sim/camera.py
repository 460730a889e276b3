"""The camera: its parameters and the measured image (noise, quantisation, frame rate,
latency).

:class:`Camera` holds the camera vector (layout
:data:`~servogen.camera_layout.CAMERA_NAMES`: ``alpha, focal, o3, phi, o1, o2, u0, v0``)
and the image size; the controller is given a nominal one and the plant the true one.
:class:`Measurement` turns the true image at each control sample into what the
controller reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.camera_layout import CAMERA_NAMES, camera_problem
from servogen.errors import CameraError, ScenarioError


@dataclass(frozen=True)
class Camera:
    """Pinhole camera over the robot plane (defaults: the paper's camera).

    Parameters
    ----------
    alpha : float
        Pixels per metre on the sensor (px/m).
    focal : float
        Focal length ``lambda`` (m).
    o3 : float
        Distance from the camera to the robot plane (m).
    phi : float
        Rotation of the camera about its optical axis (rad).
    o1, o2 : float
        The camera's origin in the robot plane (m).
    u0, v0 : float
        Principal point (px).
    width, height : int
        Image size (px).
    """

    alpha: float = 72727.0
    focal: float = 0.008
    o3: float = 1.2
    phi: float = 0.0
    o1: float = 0.413
    o2: float = 0.137
    u0: float = 320.0
    v0: float = 240.0
    width: float = 640.0
    height: float = 480.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise CameraError(f"camera {f.name} = {v!r} must be a finite number")
            object.__setattr__(self, f.name, float(v))
        problem = camera_problem({k: getattr(self, k) for k in CAMERA_NAMES})
        if problem:
            raise CameraError(problem)
        if not (self.width > 0 and self.height > 0):
            raise CameraError(f"camera image size {self.width} x {self.height} must be > 0")

    def vector(self) -> NDArray[np.float64]:
        """The camera vector ``cam`` (layout ``CAMERA_NAMES``, the generated functions').

        Returns
        -------
        numpy.ndarray
            ``[alpha, lambda, o3, phi, o1, o2, u0, v0]``.
        """
        return np.array([getattr(self, k) for k in CAMERA_NAMES])

    @property
    def alpha_l(self) -> float:
        """``alpha focal / (o3 - focal)`` (px/m)."""
        return self.alpha * self.focal / (self.o3 - self.focal)

    def replace(self, **kw: Any) -> Camera:
        """A copy with the fields ``kw`` changed (the camera is frozen).

        Parameters
        ----------
        **kw
            Field name -> new value.

        Returns
        -------
        Camera
            The new camera.
        """
        return replace(self, **kw)

    def to_plane(self, y: ArrayLike) -> NDArray[np.float64]:
        """Robot-plane point whose image is ``y`` (inverse of (3)).

        Parameters
        ----------
        y : array_like
            An image point (px).

        Returns
        -------
        numpy.ndarray
            The robot-plane point (m).
        """
        c, s = math.cos(self.phi), math.sin(self.phi)
        R = np.array([[c, s], [s, -c]])
        return R @ (np.asarray(y, float) - [self.u0, self.v0]) / self.alpha_l + [self.o1, self.o2]

    def to_image(self, x: ArrayLike) -> NDArray[np.float64]:
        """Image of the robot-plane point ``x`` (3).

        Parameters
        ----------
        x : array_like
            A robot-plane point (m).

        Returns
        -------
        numpy.ndarray
            Its image (px).
        """
        c, s = math.cos(self.phi), math.sin(self.phi)
        R = np.array([[c, s], [s, -c]])
        return self.alpha_l * R @ (np.asarray(x, float) - [self.o1, self.o2]) + [self.u0, self.v0]


@dataclass
class Measurement:
    """What the controller reads from the camera at each control sample.

    Parameters
    ----------
    noise_px : float
        Standard deviation of additive Gaussian pixel noise (0: none).
    seed : int
        Seed of the noise generator (runs are reproducible).
    quantize : bool
        Round to whole pixels.
    frame_rate : float or None
        Camera frames per second (None: one frame per sample); between frames the last
        frame is held.
    latency : float
        Delay between capture and availability (rounded to samples) (s).
    """

    noise_px: float = 0.0
    seed: int = 0
    quantize: bool = False
    frame_rate: float | None = None
    latency: float = 0.0

    def __post_init__(self) -> None:
        if not (self.noise_px >= 0 and math.isfinite(self.noise_px)):
            raise ScenarioError(f"measurement noise_px = {self.noise_px!r} must be finite, >= 0")
        if self.frame_rate is not None and not (self.frame_rate > 0
                                                and math.isfinite(self.frame_rate)):
            raise ScenarioError(f"measurement frame_rate = {self.frame_rate!r} must be finite, "
                                "> 0 (or None)")
        if not (self.latency >= 0 and math.isfinite(self.latency)):
            raise ScenarioError(f"measurement latency = {self.latency!r} must be finite, >= 0")

    @property
    def ideal(self) -> bool:
        """True when the controller reads the true image (:attr:`additive`, no noise)."""
        return self.noise_px == 0 and self.additive

    @property
    def additive(self) -> bool:
        """True when the measurement is the true image plus noise (no frame rate, latency
        or rounding): the fused loop runs it, drawing the noise with :meth:`noise`."""
        return not self.quantize and self.frame_rate is None and self.latency == 0

    def reset(self, T: float, n_samples: int) -> None:
        """Prepare for ``n_samples`` control samples of period ``T`` (memory independent
        of ``n_samples``: only the frames the latency still needs are kept).

        Parameters
        ----------
        T : float
            The control period (s).
        n_samples : int
            The number of samples of the run.
        """
        # the generator only when there is noise (numpy.random is imported on first use)
        self._rng = np.random.default_rng(self.seed) if self.noise_px > 0 else None
        self._every, self._delay = self.frame_samples(T)
        self._ring = self._delay // self._every + 2  # frames alive at once, at most
        self._frames = np.zeros((self._ring, 2))
        self._out = np.zeros(2)

    def measure(self, k: int, y_true: NDArray[np.float64]) -> NDArray[np.float64]:
        """The image available at sample ``k`` given the true image ``y_true`` at ``k``.

        Parameters
        ----------
        k : int
            The sample index.
        y_true : numpy.ndarray
            The true image at sample ``k`` (px).

        Returns
        -------
        numpy.ndarray
            The measured image (px): a buffer, overwritten by the next call.
        """
        if k % self._every == 0:  # a frame is captured now
            f = self._frames[(k // self._every) % self._ring]
            f[:] = y_true
            if self.noise_px > 0 and self._rng is not None:  # (reset made it for noise)
                self._last_noise = self._rng.normal(0.0, self.noise_px, 2)
                f += self._last_noise
            if self.quantize:
                np.round(f, out=f)
        c = k - self._delay
        c = 0 if c < 0 else c // self._every
        self._out[:] = self._frames[c % self._ring]
        return self._out

    def frame_samples(self, T: float) -> tuple[int, int]:
        """``(every, delay)``: samples per frame and the latency in samples at period ``T``.

        Parameters
        ----------
        T : float
            The control period (s).

        Returns
        -------
        tuple of int
            ``(every, delay)``.
        """
        every = 1 if self.frame_rate is None else max(1, round(1.0 / (self.frame_rate * T)))
        return every, round(self.latency / T)

    def schedule(self, k0: int, m: int, noise: NDArray[np.float64], sched: NDArray[Any],
                 ring: int) -> tuple[NDArray[np.float64], NDArray[Any]]:
        """What the fused loop's camera does at samples ``k0 .. k0 + m - 1``, the same as
        :meth:`measure` (after :meth:`reset`; sample 0's noise drawn there): ``noise[j]``
        the noise added to a frame captured at sample ``k0 + j`` (0 between frames),
        ``sched[j] = (captured, its slot, the slot read)`` in a ring of ``ring`` frames.

        Parameters
        ----------
        k0 : int
            The first sample.
        m : int
            The number of samples.
        noise : numpy.ndarray
            ``(m, 2)``, filled.
        sched : numpy.ndarray
            ``(m, 3)``, filled.
        ring : int
            The number of frame slots of the fused loop's ring.

        Returns
        -------
        tuple of numpy.ndarray
            ``(noise, sched)``.
        """
        k = np.arange(k0, k0 + m)
        cap = k % self._every == 0
        sched[:m, 0] = cap
        sched[:m, 1] = (k // self._every) % ring
        sched[:m, 2] = (np.maximum(k - self._delay, 0) // self._every) % ring
        noise[:m] = 0.0
        if self.noise_px > 0 and self._rng is not None:  # (reset made it for noise)
            idx = np.flatnonzero(cap)
            if k0 == 0 and idx.size:  # sample 0's noise was drawn by measure(0, ...)
                noise[0] = self._last_noise
                idx = idx[1:]
            if idx.size:
                noise[idx] = self._rng.normal(0.0, self.noise_px, (idx.size, 2))
        return noise, sched

    def noise(self, k0: int, m: int, out: NDArray[np.float64]) -> NDArray[np.float64]:
        """The noise of samples ``k0 .. k0 + m - 1`` into ``out`` (``(m, 2)``), the same
        numbers :meth:`measure` adds (an :attr:`additive` measurement, from sample 1:
        sample 0 was measured by :meth:`measure`).

        Parameters
        ----------
        k0 : int
            The first sample.
        m : int
            The number of samples.
        out : numpy.ndarray
            ``(m, 2)``, filled.

        Returns
        -------
        numpy.ndarray
            ``out``.
        """
        if self.noise_px == 0 or self._rng is None:  # (reset made it for noise)
            out[:] = 0.0
            return out
        if k0 == 0:  # sample 0's noise was drawn by measure(0, ...) at reset
            out[0] = self._last_noise
            if m > 1:
                out[1:] = self._rng.normal(0.0, self.noise_px, (m - 1, 2))
            return out
        out[:] = self._rng.normal(0.0, self.noise_px, (m, 2))
        return out
