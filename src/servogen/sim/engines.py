"""Where a run's plant and measured camera are chosen: :func:`make_plant` and
:func:`make_measurement`, one small registry each.

A scenario's ``[plant] engine`` names the plant engine (``"servogen"``: the generated
model integrated by RK4, :class:`~servogen.sim.rk4_plant.Plant`) and ``[measurement]
camera`` the measurement (``"model"``: the camera model applied to the true state,
:class:`~servogen.sim.camera.Measurement`). Another engine is one factory added to
:data:`PLANT_ENGINES` (or :data:`MEASUREMENT_CAMERAS`): a function of the spec returning
an object with the plant interface (:class:`~servogen.sim.specs.SimPlant`:
``reset(q0, qd0=None)``, ``step(t, tau)``, ``q``, ``qd``, ``image(out=None)`` and ``n``,
``T``, ``cam``, ``x``) or the measurement interface (``reset(T, n_samples)``,
``measure(k, y_true)``, ``ideal``). The specs are :mod:`servogen.sim.specs`'.

Knows nothing of scenarios' files or of the loops that run the plant.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from servogen.errors import ScenarioError
from servogen.sim.specs import MeasurementSpec, PlantSpec, SimPlant

if TYPE_CHECKING:
    from servogen.sim.camera import Measurement

_S = TypeVar("_S")
_R = TypeVar("_R")


def _build_dir(build_dir: str | Path | None) -> Path:
    """``build_dir``, or the per-user cache's ``sim`` folder when None: compiled code never
    goes into the working folder or a results folder."""
    if build_dir is not None:
        return Path(build_dir)
    from servogen.model.loader import build_root

    return build_root() / "sim"


def _servogen_plant(spec: PlantSpec) -> SimPlant:
    from servogen.sim.rk4_plant import Plant

    if spec.options:
        raise ScenarioError(f"[plant] {', '.join(sorted(spec.options))}: only for engine = "
                            f"'mujoco' (this scenario's engine is 'servogen')")

    return Plant(spec.model, spec.camera, pi_true=spec.pi_true, v_s=spec.v_s,
                 disturbance=spec.disturbance, T=spec.T, substeps=spec.substeps,
                 integrator=spec.integrator, compile=spec.compile,
                 build_dir=str(_build_dir(spec.build_dir) / "plant"))


def _mujoco_plant(spec: PlantSpec) -> SimPlant:
    from servogen.sim.mujoco_plant import plant_from_spec

    return plant_from_spec(spec)


PLANT_ENGINES: dict[str, Callable[[PlantSpec], SimPlant]] = {"servogen": _servogen_plant,
                                                             "mujoco": _mujoco_plant}
"""``[plant] engine`` -> factory ``f(PlantSpec) -> plant``."""


def _dispatch(registry: Mapping[str, Callable[[_S], _R]], key: str, where: str, spec: _S) -> _R:
    factory = registry.get(key)
    if factory is None:
        raise ScenarioError(f"{where} = {key!r} is unknown; choose one of {sorted(registry)}")
    return factory(spec)


def make_plant(spec: PlantSpec) -> SimPlant:
    """The plant of ``spec.engine`` (a :class:`ScenarioError` for an unknown engine).

    Parameters
    ----------
    spec : PlantSpec
        The plant's engine and what it is built from.

    Returns
    -------
    SimPlant
        The plant (``Plant``, ``MujocoPlant``...).
    """
    return _dispatch(PLANT_ENGINES, spec.engine, "[plant] engine", spec)


def _model_measurement(spec: MeasurementSpec) -> Measurement:
    from servogen.sim.camera import Measurement

    return Measurement(**spec.options)


def _rendered_measurement(spec: MeasurementSpec) -> Measurement:
    from servogen.sim.rendered_camera import measurement_from_spec

    return measurement_from_spec(spec)


MEASUREMENT_CAMERAS: dict[str, Callable[[MeasurementSpec], Measurement]] = {
    "model": _model_measurement, "rendered": _rendered_measurement}
"""``[measurement] camera`` -> factory ``f(MeasurementSpec) -> measurement``."""


def make_measurement(spec: MeasurementSpec) -> Measurement:
    """The measurement of ``spec.camera`` (a :class:`ScenarioError` for an unknown one).

    Parameters
    ----------
    spec : MeasurementSpec
        What the measurement is built from.

    Returns
    -------
    servogen.sim.camera.Measurement
        The measurement (``Measurement``, a rendered camera...).
    """
    return _dispatch(MEASUREMENT_CAMERAS, spec.camera, "[measurement] camera", spec)
