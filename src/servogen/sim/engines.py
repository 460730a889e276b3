"""Where a run's plant and measured camera are chosen: :func:`make_plant` and
:func:`make_measurement`, one small registry each.

A scenario's ``[plant] engine`` names the plant engine (``"servogen"``: the generated
model integrated by RK4, :class:`~servogen.sim.rk4_plant.Plant`) and ``[measurement]
camera`` the measurement (``"model"``: the camera model applied to the true state,
:class:`~servogen.sim.camera.Measurement`). Another engine is one factory added to
:data:`PLANT_ENGINES` (or :data:`MEASUREMENT_CAMERAS`): a function of the spec returning
an object with the plant interface ``reset(q0, qd0=None)``, ``step(t, tau)``, ``q``,
``qd``, ``image(out=None)`` and ``n``, ``cam``, ``x`` (or the measurement interface
``reset(T, n_samples)``, ``measure(k, y_true)``, ``ideal``).

Knows nothing of scenarios' files or of the loops that run the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from servogen.errors import ScenarioError


@dataclass(frozen=True)
class PlantSpec:
    """What a plant engine is built from.

    Attributes
    ----------
    engine : str
        The registry key (``[plant] engine``).
    model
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
    pi_true : tuple or None
        The true physical parameters (None: nominal).
    disturbance
        Callable ``d(t, q, qd)`` or None.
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
    model: object
    camera: object
    T: float
    substeps: int = 10
    integrator: str = "rk4"
    v_s: float = 0.01
    pi_true: tuple | None = None
    disturbance: object = None
    compile: bool = False
    build_dir: Path | None = None  # None: the per-user cache (servogen.model.loader.build_root)
    robot: str = ""
    options: dict = field(default_factory=dict)


def _build_dir(build_dir):
    """``build_dir``, or the per-user cache's ``sim`` folder when None: compiled code never
    goes into the working folder or a results folder."""
    if build_dir is not None:
        return Path(build_dir)
    from servogen.model.loader import build_root

    return build_root() / "sim"


def _servogen_plant(spec):
    from servogen.sim.rk4_plant import Plant

    if spec.options:
        raise ScenarioError(f"[plant] {', '.join(sorted(spec.options))}: only for engine = "
                            f"'mujoco' (this scenario's engine is 'servogen')")

    return Plant(spec.model, spec.camera, pi_true=spec.pi_true, v_s=spec.v_s,
                 disturbance=spec.disturbance, T=spec.T, substeps=spec.substeps,
                 integrator=spec.integrator, compile=spec.compile,
                 build_dir=str(_build_dir(spec.build_dir) / "plant"))


def _mujoco_plant(spec):
    from servogen.sim.mujoco_plant import plant_from_spec

    return plant_from_spec(spec)


PLANT_ENGINES = {"servogen": _servogen_plant, "mujoco": _mujoco_plant}
"""``[plant] engine`` -> factory ``f(PlantSpec) -> plant``."""


def _dispatch(registry, key, where, spec):
    factory = registry.get(key)
    if factory is None:
        raise ScenarioError(f"{where} = {key!r} is unknown; choose one of {sorted(registry)}")
    return factory(spec)


def make_plant(spec):
    """The plant of ``spec.engine`` (a :class:`ScenarioError` for an unknown engine).

    Parameters
    ----------
    spec : PlantSpec
        The plant's engine and what it is built from.

    Returns
    -------
    object
        The plant (``RK4Plant``, ``MujocoPlant``...).
    """
    return _dispatch(PLANT_ENGINES, spec.engine, "[plant] engine", spec)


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
    camera_model : servogen.sim.camera.Camera
        The true camera.
    plant : object
        The plant (a rendered camera draws its state).
    """

    camera: str
    options: dict = field(default_factory=dict)
    camera_model: object = None
    plant: object = None


def _model_measurement(spec):
    from servogen.sim.camera import Measurement

    return Measurement(**spec.options)


def _rendered_measurement(spec):
    from servogen.sim.rendered_camera import measurement_from_spec

    return measurement_from_spec(spec)


MEASUREMENT_CAMERAS = {"model": _model_measurement, "rendered": _rendered_measurement}
"""``[measurement] camera`` -> factory ``f(MeasurementSpec) -> measurement``."""


def make_measurement(spec):
    """The measurement of ``spec.camera`` (a :class:`ScenarioError` for an unknown one).

    Parameters
    ----------
    spec : MeasurementSpec
        What the measurement is built from.

    Returns
    -------
    object
        The measurement (``Measurement``, a rendered camera...).
    """
    return _dispatch(MEASUREMENT_CAMERAS, spec.camera, "[measurement] camera", spec)
