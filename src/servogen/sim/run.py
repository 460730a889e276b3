"""Setting a run up: a scenario plus overrides -> a :class:`Run` (nothing executed yet).

:func:`make_run` validates the scenario (:mod:`servogen.sim.scenarios`), loads the model,
builds the true and the nominal camera, the trajectory, the gains and bounds, the
controller (:class:`~servogen.control.controller.Controller`), the plant and the
measurement (through :mod:`servogen.sim.engines`), and checks the start and the
workspace. Knows nothing of how the loop runs (:mod:`servogen.sim.loop`,
:mod:`servogen.sim.fused`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from servogen.control.laws import get_law
from servogen.errors import BoundsError, ScenarioError
from servogen.sim.result import settle_time
from servogen.sim.robot_model import load_model, resolve_robot
from servogen.sim.scenarios import Finite, Positive
from servogen.util.validation import describe

if TYPE_CHECKING:
    from servogen.control.controller import Controller
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera, Measurement
    from servogen.sim.scenarios import Scenario
    from servogen.sim.specs import SimPlant

PAPER_LAWS = {"adaptive": "arteaga-adaptive", "nonadaptive": "arteaga-nonadaptive"}
"""A scenario's ``law`` (the paper's two) -> the registered law (:mod:`servogen.control.laws`)."""

MAX_SAMPLES = 10**9
"""Most samples a run may have (11.6 days at ``T = 1 ms``)."""

@dataclass(frozen=True)
class Run:
    """Everything a closed-loop run needs, built by :func:`make_run`.

    Attributes
    ----------
    scenario : Scenario
        The validated scenario.
    model : servogen.model.loader.Model
        The loaded servogen model.
    camera : Camera
        The true camera (the plant's).
    camera_nominal : Camera
        The controller's camera.
    trajectory : Trajectory
        The desired image trajectory (its ``symbolic`` form gives ``y_d, y_d', y_d''``).
    controller : Controller
        The controller.
    plant : servogen.sim.specs.SimPlant
        Plant (see :mod:`servogen.sim.engines`).
    measurement : servogen.sim.camera.Measurement
        Measurement (see :mod:`servogen.sim.engines`).
    q0 : numpy.ndarray
        The start configuration (at rest).
    duration : float
        The run's length (s).
    T : float
        The control period (s).
    y_bound : float
        px from the image centre that ends the run as diverged.
    record_every : int
        Keep every n-th sample (:mod:`servogen.sim.record`).
    settle : float
        The settling time of the metrics (s).
    path : {"fused", "per-sample"}
        The loop that will run (fused only when eligible).
    compile : bool
        Generated code compiled to C.
    build_dir : Path
        Where compiled code goes.
    progress : bool or None
        Progress bar (None: on a terminal, for long runs).
    meta : dict
        JSON-serialisable description of the run (saved with the result).
    """

    scenario: Scenario
    model: Model
    camera: Camera
    camera_nominal: Camera
    trajectory: Trajectory
    controller: Controller
    plant: SimPlant
    measurement: Measurement
    q0: NDArray[np.float64]
    duration: float
    T: float
    y_bound: float
    record_every: int
    settle: float
    path: str
    compile: bool
    build_dir: Path
    progress: bool | None
    meta: dict[str, Any]


def _camera(section, base=None):
    from servogen.sim.camera import Camera

    sec = dict(section)
    offset = sec.pop("phi_offset", None)
    if "phi_deg" in sec:
        sec["phi"] = math.radians(sec.pop("phi_deg"))
    cam = (base or Camera()).replace(**sec)
    if offset is not None:
        cam = cam.replace(phi=cam.phi + offset)
    return cam


class OverridesModel(BaseModel):
    """Every override :func:`make_run` (and ``simulate``) accepts: the numbers and choices
    checked here (and the CLI's options); the objects (``Any``) where they are used."""

    model_config = ConfigDict(extra="forbid")

    phi: Finite | None = None
    phi_nominal: Finite | None = None
    law: Literal["adaptive", "nonadaptive"] | None = None
    duration: Positive | None = None
    path: Literal["fused", "per-sample"] | None = None
    compile: Any = None
    build_dir: Any = None
    progress: Any = None
    backend: Literal["compiled", "casadi", "sympy"] | None = None
    T: Positive | None = None
    substeps: Annotated[int, Field(strict=True, ge=1, le=10000)] | None = None
    integrator: Literal["rk4", "solve_ivp"] | None = None
    gains: Any = None
    measurement: Any = None
    elbow: Literal["up", "down"] | None = None
    theta_hat0_factor: Finite | None = None
    disturbance: Any = None
    pi_true: Any = None
    model: Any = None
    trajectory: Any = None
    check_workspace: Any = None
    y_bound: Positive | None = None
    theta_update: Literal["implicit", "explicit"] | None = None
    inspect: Any = None
    record_every: Annotated[int, Field(strict=True, ge=1)] | None = None
    settle: Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)] | None = None


OVERRIDES = tuple(OverridesModel.model_fields)
"""Keyword overrides :func:`make_run` (and ``simulate``) accept."""


def check_overrides(ov: dict[str, Any], where: str = "simulate", option_names: bool = False) -> None:
    """Validate the overrides ``ov`` (finite numbers, ranges, choices); a bad one is a
    :class:`ScenarioError` naming it (as a ``--option`` with ``option_names``).

    Parameters
    ----------
    ov : dict
        The overrides, name -> value.
    where : str
        What the message names as the source (``"simulate"``, a file).
    option_names : bool
        Name each override as its command-line option (``--phi-nominal``).

    Raises
    ------
    ScenarioError
        A bad override, named with its value and the allowed range.
    """
    try:
        OverridesModel.model_validate(ov)
    except ValidationError as e:
        msg = describe(e, where)
        key = str(e.errors()[0]["loc"][0])
        if option_names:
            msg = msg.replace(f": {key} =", f": --{key.replace('_', '-')} =", 1)
        raise ScenarioError(msg) from None


def check_run_size(duration: float, T: float, n: int, p: int, record_every: int,
                   where: str) -> None:
    """A :class:`ScenarioError` when a run would have more than :data:`MAX_SAMPLES`
    samples, or a record larger than :data:`~servogen.sim.record.MAX_RECORD_BYTES`.

    Parameters
    ----------
    duration : float
        The run's length (s).
    T : float
        The sampling period (s).
    n : int
        The number of joints.
    p : int
        The number of image coordinates (the measured output).
    record_every : int
        Every how many samples one is recorded.
    where : str
        What the message names as the source.

    Raises
    ------
    ScenarioError
        When the run or its record would be too large (the message says what to change).
    """
    from servogen.sim.record import MAX_RECORD_BYTES, record_bytes

    n_samples = duration / T
    if not n_samples <= MAX_SAMPLES:
        raise ScenarioError(f"{where}: duration / T = {duration:g} / {T:g} = {n_samples:.3g} "
                            f"samples, more than {MAX_SAMPLES:.0e}; shorten the run")
    size = record_bytes(int(round(n_samples)) + 1, n, p, record_every)
    if size > MAX_RECORD_BYTES:
        need = math.ceil(record_every * size / MAX_RECORD_BYTES)
        raise ScenarioError(f"{where}: recording {n_samples:.3g} samples every {record_every} "
                            f"would take {size / 2**30:.1f} GiB (more than "
                            f"{MAX_RECORD_BYTES / 2**30:g}); set record_every >= {need} "
                            "(--record-every)")


def make_run(scenario: str | Path | dict[str, Any] | Scenario, **overrides: Any) -> Run:
    """Set up a run from a scenario and overrides (see :func:`servogen.sim.simulate`).

    Parameters
    ----------
    scenario : str, pathlib.Path, dict or Scenario
        A packaged scenario name, a TOML file, or its content.
    **overrides
        As for :func:`servogen.sim.simulation.simulate`.

    Returns
    -------
    Run
        The run, set up.

    Raises
    ------
    ScenarioError
        A bad scenario or override, or a declared law's scenario (not one of the paper's
        two laws: :func:`servogen.sim.law_scenario.make_law_run` sets those up).
    """
    from servogen.codegen.compile import have_compiler
    from servogen.control.bounds import Bounds
    from servogen.control.controller import Controller
    from servogen.control.gains import Gains, check_camera_alignment
    from servogen.control.trajectories import make_trajectory
    from servogen.model.loader import build_root
    from servogen.sim.engines import (
        MeasurementSpec,
        PlantSpec,
        make_measurement,
        make_plant,
    )
    from servogen.sim.fused import fused_eligible
    from servogen.sim.ik import check_trajectory_workspace, ik_image
    from servogen.sim.scenarios import Scenario, load_scenario

    bad = set(overrides) - set(OVERRIDES)
    if bad:
        raise TypeError(f"simulate: unknown override(s) {sorted(bad)}; known: {list(OVERRIDES)}")
    sc = load_scenario(scenario)
    if not isinstance(sc, Scenario):  # a declared law's (LawScenario): it has its own loop
        raise ScenarioError(f"{sc.source}: law = {sc.law.name!r} is a declared law; its scenario "
                            "runs with servogen.sim.law_loop.run_law(servogen.sim.law_scenario."
                            "make_law_run(scenario)) or `servogen simulate`, not simulate()")
    ov = {k: v for k, v in overrides.items() if v is not None}
    check_overrides(ov)
    get = lambda k: ov.get(k, sc.get(k))
    backend = get("backend")
    if "backend" not in ov and "backend" not in sc.data and not have_compiler():
        backend = "casadi"  # the default "compiled" needs a C compiler
    model = ov.get("model") or load_model(resolve_robot(get("robot"), sc.source), backend)
    law = get("law")
    get_law(PAPER_LAWS.get(law, law)).check_robot(model)  # before anything is built
    cam_sec = sc.section("camera")
    if "phi" in ov:
        cam_sec.pop("phi", None)
        cam_sec["phi_deg"] = float(ov["phi"])
    cam_true = _camera(cam_sec)
    nom_sec = sc.section("camera_nominal")
    if "phi_nominal" in ov:
        nom_sec.pop("phi_offset", None)
        nom_sec.pop("phi", None)
        nom_sec["phi_deg"] = float(ov["phi_nominal"])
    cam_nom = _camera(nom_sec, base=cam_true)
    check_camera_alignment(cam_true.phi, cam_nom.phi)
    traj = ov.get("trajectory") or make_trajectory(sc.section("trajectory"))
    gains = Gains().replace(**sc.section("gains", given_only=True))
    if ov.get("gains"):
        gains = gains.replace(**ov["gains"])
    factors = sc.section("bounds", given_only=True)
    zero_scale = factors.pop("zero_scale", None)
    try:
        bounds = Bounds.from_nominal(model.theta_nominal, factors=factors or None,
                                     names=tuple(model.theta_names), zero_scale=zero_scale)
    except BoundsError:
        if law == "adaptive":
            raise
        bounds = None  # the non-adaptive law (30) has no bounding term: it runs without
    T = float(get("T"))
    duration = float(get("duration"))
    record_every = int(get("record_every"))
    check_run_size(duration, T, model.n, model.n_theta, record_every,
                   sc.source if "duration" not in ov else "simulate")
    settle = settle_time(duration, get("settle"))
    singular_tol = float(sc.get("singular_tol"))
    y0 = sc.get("y0")
    y_start = traj.initial(0.0) if y0 is None else np.asarray(y0, float)
    q0 = ik_image(model, cam_true, y_start, elbow=get("elbow"), singular_tol=singular_tol)
    if ov.get("check_workspace", True):
        check_trajectory_workspace(model, cam_true, traj, 0.0, duration, y_start,
                                   singular_tol=singular_tol)
    compile_ = get("compile")
    if compile_ is None:
        compile_ = have_compiler()
    compile_ = bool(compile_)
    build_dir = Path(ov["build_dir"]) if "build_dir" in ov else build_root() / "sim"
    psec = sc.section("plant")
    pi_true = ov.get("pi_true", psec.pop("pi_true", None))
    scale = psec.pop("pi_scale", None)
    if pi_true is None and scale is not None:
        pi_true = [v * scale for v in model.pi_nominal]
    plant = make_plant(PlantSpec(
        engine=psec.pop("engine"), model=model, camera=cam_true, T=T,
        substeps=int(get("substeps")), integrator=get("integrator"), v_s=psec.pop("v_s"),
        pi_true=None if pi_true is None else tuple(pi_true), disturbance=ov.get("disturbance"),
        compile=compile_, build_dir=build_dir, robot=str(get("robot")), options=psec))
    msec = sc.section("measurement")
    msec.update(ov.get("measurement", {}) or {})
    meas = make_measurement(MeasurementSpec(camera=msec.pop("camera", "model"), options=msec,
                                            camera_model=cam_true, plant=plant))
    path = get("path")
    if path == "fused" and not fused_eligible(plant, meas):
        path = "per-sample"  # a disturbance function, solve_ivp or a rounded or rendered camera
    ctrl = Controller(model, cam_nom, traj, gains=gains, bounds=bounds, T=T,
                      theta_hat0_factor=float(get("theta_hat0_factor")),
                      adaptive=(law == "adaptive"), singular_tol=singular_tol,
                      theta_update=ov.get("theta_update", "implicit"),
                      compile=compile_ and path == "per-sample", build_dir=build_dir / "law",
                      inspect=bool(ov.get("inspect", False)), lazy=(path == "fused"))
    meta = {"scenario": {"name": sc.name, "source": sc.source, "data": sc.data},
            "law": law, "path": path, "compile": compile_, "backend": model.backend,
            "duration": duration, "settle": settle, "record_every": record_every, "camera": cam_true.vector().tolist(),
            "camera_nominal": cam_nom.vector().tolist(), "phi_deg": math.degrees(cam_true.phi),
            "phi_nominal_deg": math.degrees(cam_nom.phi), "gains": gains.__dict__,
            "theta_names": list(model.theta_names),
            "theta_nominal": [float(v) for v in model.theta_nominal], "q0": q0.tolist(),
            "robot": model.name,
            "model": {"path": str(Path(model.path).resolve()), "hash": model.content_hash}}
    return Run(scenario=sc, model=model, camera=cam_true, camera_nominal=cam_nom,
               trajectory=traj, controller=ctrl, plant=plant, measurement=meas, q0=q0,
               duration=duration, T=T, y_bound=float(get("y_bound")),
               record_every=record_every, settle=settle, path=path,
               compile=compile_, build_dir=build_dir, progress=ov.get("progress"), meta=meta)
