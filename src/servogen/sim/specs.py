"""What a plant engine and a measurement are built from (:class:`PlantSpec`,
:class:`MeasurementSpec`), and the plant interface every engine gives (:class:`SimPlant`).

The registries that turn a spec into a plant or a measurement are
:mod:`servogen.sim.engines`'; the specs live here, below the engines, so that the
factories (:func:`servogen.sim.mujoco_plant.plant_from_spec`,
:func:`servogen.sim.rendered_camera.measurement_from_spec`) name their types without
importing the module that imports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera

Disturbance = Callable[[float, NDArray[np.float64], NDArray[np.float64]], ArrayLike]
"""``d(t, q, qd) -> (n,)``: a bounded extra torque on the plant."""


class SimPlant(Protocol):
    """The plant interface of every engine (:data:`servogen.sim.engines.PLANT_ENGINES`):
    the state ``x = [q, q']`` of ``n`` joints, sampled every ``T`` seconds, and the true
    image of the target under the true camera (``cam``, its vector)."""

    n: int
    T: float
    x: NDArray[np.float64]
    cam: NDArray[np.float64]

    @property
    def q(self) -> NDArray[np.float64]: ...

    @property
    def qd(self) -> NDArray[np.float64]: ...

    def reset(self, q0: ArrayLike, qd0: ArrayLike | None = None) -> None:
        """Set the state (at rest by default).

        Parameters
        ----------
        q0 : array_like
            Joint positions.
        qd0 : array_like, optional
            Joint velocities (default zero).
        """

    def step(self, t: float, tau: ArrayLike) -> NDArray[np.float64]:
        """Advance from ``t`` to ``t + T`` under the zero-order-held ``tau``.

        Parameters
        ----------
        t : float
            The sample's time (s).
        tau : array_like
            The torque held over the period.

        Returns
        -------
        numpy.ndarray
            The state ``x`` at ``t + T``.
        """
        ...

    def image(self, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The true image of the target at the current state.

        Parameters
        ----------
        out : numpy.ndarray, optional
            Write the image here.

        Returns
        -------
        numpy.ndarray
            The image (px).
        """
        ...


@dataclass(frozen=True)
class PlantSpec:
    """What a plant engine is built from.

    Attributes
    ----------
    engine : str
        The registry key (``[plant] engine``).
    model : servogen.model.loader.Model
        The loaded servogen model (nominal parameters, generated functions).
    camera : Camera
        The *true* camera.
    T : float
        Control sample time (s).
    substeps : int
        Integration substeps per sample.
    integrator : {"rk4", "solve_ivp"}
        How the plant is integrated over a sample (``solve_ivp``: RK45 with ``rtol``, ``atol``).
    v_s : float
        Coulomb smoothing velocity (rad/s).
    pi_true : tuple of float or None
        The true physical parameters (None: nominal).
    disturbance : callable or None
        ``d(t, q, qd)``, a bounded extra torque.
    compile : bool
        Compile generated functions to C.
    build_dir : Path or None
        Where compiled code goes (None: the per-user cache).
    robot : str
        The scenario's robot (preset, generated folder or description file).
    options : dict
        The other keys of ``[plant]`` (engine-specific).
    """

    engine: str
    model: Model
    camera: Camera
    T: float
    substeps: int = 10
    integrator: str = "rk4"
    v_s: float = 0.01
    pi_true: tuple[float, ...] | None = None
    disturbance: Disturbance | None = None
    compile: bool = False
    build_dir: Path | None = None  # None: the per-user cache (servogen.model.loader.build_root)
    robot: str = ""
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class MeasurementSpec:
    """What a measurement is built from: ``camera`` (the registry key, ``[measurement]
    camera``), ``options`` (the other keys of ``[measurement]``), the true ``camera_model``
    (Camera) and the ``plant``.

    Parameters
    ----------
    camera : str
        The registry key (``"model"``, ``"rendered"``).
    options : dict
        The other keys of ``[measurement]``.
    camera_model : servogen.sim.camera.Camera or None
        The true camera.
    plant : SimPlant or None
        The plant (a rendered camera draws its state).
    """

    camera: str
    options: dict[str, Any] = field(default_factory=dict)
    camera_model: Camera | None = None
    plant: SimPlant | None = None
