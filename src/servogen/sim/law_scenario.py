"""Scenarios of the declared laws that the paper's set-up does not cover (joint-space laws
and the fixed-camera ``kelly-1996``): :class:`LawScenario` and :func:`make_law_run`.

A scenario names its law (``law = "slotine-li"``); its ``[params]`` table is the law's own
parameter model (validated by it), its ``[reference]`` the reference the law follows, its
``[plant]`` the true arm::

    name = "puma560-slotine-li"
    robot = "puma560_motors"
    law = "slotine-li"
    duration = 20.0
    T = 0.001
    settle = 10.0
    [params]
    Lambda = 20.0
    K_D = [200, 200, 100, 30, 30, 30]
    [reference]
    kind = "joint_sines"
    offset = [0.0, -0.5, 0.5, 0.0, 0.3, 0.0]
    amplitude = 0.3
    frequency = [0.2, 0.25, 0.3, 0.35, 0.4, 0.45]
    [plant]
    substeps = 2
    pi_scale = 1.0
    torque_limits = [...]      # N m per joint (default: none)

A run ends as ``diverged`` when a joint's error ``|q - q_d|`` exceeds ``q_error_bound``
(rad or m; a joint law's) or the image leaves ``y_bound`` px around the image centre (an
image law's), as the paper's runs do.

A joint law's ``[reference]`` may instead be ``kind = "fourier"``: a trajectory file of
``servogen excite`` (``file = "traj.toml"``, relative to the scenario) or the same
coefficients inline (:class:`~servogen.control.trajectories.FourierSeries`).

The paper's two laws keep their own scenario format (:mod:`servogen.sim.scenarios`).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from servogen.errors import ScenarioError
from servogen.util.validation import describe

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from servogen.model.loader import Model
    from servogen.sim.camera import Camera
    from servogen.sim.law_loop import LawRun
    from servogen.sim.mujoco_plant import MujocoPlant
    from servogen.sim.rk4_plant import Plant

PAPER_LAW_NAMES = ("adaptive", "nonadaptive", "arteaga-adaptive", "arteaga-nonadaptive")

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
PerJoint = Union[Finite, list[Finite]]


class ReferenceModel(BaseModel):
    """``[reference]``: a joint reference (``joint_sines``, ``fourier``) or an image point
    (``point``). A ``fourier`` reference is a trajectory file of ``servogen excite``
    (``file``, relative to the scenario) or its coefficients inline."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["joint_sines", "fourier", "point"] = "joint_sines"
    offset: PerJoint = 0.0       # joint_sines: rad (m)
    amplitude: PerJoint = 0.2    # joint_sines: rad (m)
    frequency: PerJoint = 0.2    # joint_sines: Hz
    y_d: tuple[Finite, Finite] | None = None  # point: px (the law's target)
    file: str | None = None      # fourier: a trajectory file (its [reference] table)
    base_frequency: Positive | None = None    # fourier: Hz
    duration: Positive | None = None          # fourier: the file's length (not used by the run)
    q0: list[Finite] | None = None            # fourier: offsets, one per joint
    a: list[list[Finite]] | None = None       # fourier: n rows of K coefficients
    b: list[list[Finite]] | None = None

    @model_validator(mode="after")
    def _fourier(self):
        given = [k for k in FOURIER_KEYS if getattr(self, k) is not None]
        if self.kind != "fourier":
            if given or self.file is not None:
                raise ValueError(f"{(given or ['file'])[0]} is a key of kind = \"fourier\", not of "
                                 f"kind = {self.kind!r}")
        elif self.file is not None and given:
            raise ValueError(f"give file or the coefficients, not both ({given[0]} with file)")
        elif self.file is None:
            missing = [k for k in FOURIER_KEYS[:4] if getattr(self, k) is None]
            if missing:
                raise ValueError(f"kind = \"fourier\" needs file = \"traj.toml\" (servogen excite) or "
                                 f"base_frequency, q0, a and b; {missing[0]} is missing")
        return self


FOURIER_KEYS = ("base_frequency", "q0", "a", "b", "duration")


class PlantModel(BaseModel):
    """``[plant]``: the true arm: the generated model integrated by RK4 (``"servogen"``,
    fused with the law) or MuJoCo (``"mujoco"``, the law evaluated once per sample)."""

    model_config = ConfigDict(extra="forbid")
    engine: Literal["servogen", "mujoco"] = "servogen"
    substeps: Annotated[int, Field(strict=True, ge=1, le=10000)] = 2
    v_s: Positive = 0.01
    pi_scale: Positive = 1.0          # true parameters = pi_scale * nominal
    torque_limits: PerJoint | None = None   # N m (N) per joint; default a URDF's effort, else none
    noise_q: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0  # rad, on measured q
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0


class CameraModel(BaseModel):
    """``[camera]``: the true camera of an image-space law (the paper's by default)."""

    model_config = ConfigDict(extra="allow")


class LawScenarioModel(BaseModel):
    """A declared law's scenario file."""

    model_config = ConfigDict(extra="forbid")
    name: str | None = None
    description: str = ""
    robot: str | dict   # a preset, folder or TOML; or a URDF table (sim/robot_model.py)
    law: str
    duration: Positive = 10.0
    T: Positive = 1e-3
    settle: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None
    q0: list[Finite] | None = None     # start (rest); default the reference at t = 0
    record_every: Annotated[int, Field(strict=True, ge=1)] = 1
    y_bound: Positive = 1e4            # px from the image centre that ends a run (image laws)
    q_error_bound: Positive = 100.0    # rad (m) of |q - q_d| that ends a run (joint laws)
    params: dict = Field(default_factory=dict)
    reference: ReferenceModel = Field(default_factory=ReferenceModel)
    plant: PlantModel = Field(default_factory=PlantModel)
    camera: CameraModel = Field(default_factory=CameraModel)


def is_law_scenario(data: Any) -> bool:
    """True when the tables ``data`` name a declared law other than the paper's two.

    Parameters
    ----------
    data : dict
        A scenario's tables.

    Returns
    -------
    bool
        Whether its ``law`` is a declared law's name.
    """
    law = data.get("law") if isinstance(data, dict) else None
    return isinstance(law, str) and law not in PAPER_LAW_NAMES


class LawScenario:
    """A validated declared-law scenario: ``data`` (as given), ``model``, ``source``.

    Parameters
    ----------
    data : dict
        The scenario's tables.
    source : str
        Where they came from.
    """

    def __init__(self, data: dict[str, Any], source: str = "<dict>"):
        from servogen.control.laws import get_law

        self.data, self.source = data, source
        try:
            # an unknown law first: the likeliest mistake (none given: get_law's 'unknown law None')
            self.law = get_law(data.get("law"))  # type: ignore[arg-type]
        except ScenarioError as e:
            raise ScenarioError(f"{source}: {e}") from None
        try:
            self.model = LawScenarioModel.model_validate(data)
        except ValidationError as e:
            raise ScenarioError(describe(e, source, tables=("reference", "plant"))) from None
        self.name = self.model.name or Path(source).stem
        self.parameters()  # the law's own parameter model (per-joint lengths: with the robot)
        self.camera()

    def parameter_values(self, T: float | None = None) -> dict[str, Any]:
        """The ``[params]`` values, with the scenario's ``T`` and image target where the
        law's parameters have them and ``[params]`` does not.

        Parameters
        ----------
        T : float, optional
            The sample time (default the scenario's).

        Returns
        -------
        dict
            Parameter name -> value.
        """
        law, m = self.law, self.model
        values = dict(m.params)
        params_model: Any = law.params  # the law's pydantic parameter model (a class)
        if "T" in params_model.model_fields:
            values.setdefault("T", float(T or m.T))
        if law.reference_kind == "image" and m.reference.y_d is not None:
            values.setdefault("y_d", tuple(m.reference.y_d))
        return values

    def parameters(self, model: Model | None = None, T: float | None = None) -> BaseModel:
        """The law's validated parameters (:meth:`Law.parameters`).

        Parameters
        ----------
        model : servogen.model.loader.Model, optional
            The robot's model.
        T : float, optional
            The sample time (default the scenario's).

        Returns
        -------
        pydantic.BaseModel
            The parameters.

        Raises
        ------
        ScenarioError
            naming the scenario, the law and the key (an unknown gain, a bad value).
        """
        try:
            return self.law.parameters(model, **self.parameter_values(T))
        except ValidationError as e:
            raise ScenarioError(describe(e, f"{self.source} [params] of law "
                                            f"{self.law.name!r}")) from None

    def camera(self) -> Camera:
        """The true camera: the paper's, with the ``[camera]`` keys replaced.

        Returns
        -------
        servogen.sim.camera.Camera
            The camera.

        Raises
        ------
        ScenarioError
            an unknown key (naming the known ones) or a bad value.
        """
        from dataclasses import fields

        from servogen.errors import CameraError
        from servogen.sim.camera import Camera

        given = self.model.camera.model_dump()
        known = [f.name for f in fields(Camera)]
        bad = sorted(set(given) - set(known))
        if bad:
            raise ScenarioError(f"{self.source}: unknown key {bad[0]!r} in [camera]; the "
                                f"camera's keys are {', '.join(known)}")
        try:
            return Camera().replace(**given)
        except CameraError as e:
            raise ScenarioError(f"{self.source}: [camera] {e}") from None

    def copy(self) -> LawScenario:
        """A deep copy, validated again.

        Returns
        -------
        LawScenario
            The copy.
        """
        return LawScenario(copy.deepcopy(self.data), self.source)


def fourier_file(file: str, source: str) -> Path:
    """The path of a ``kind = "fourier"`` reference's trajectory ``file``, as given in the
    scenario ``source`` (a file name, or ``"<dict>"``): relative to the scenario's folder.

    Parameters
    ----------
    file : str
        The ``[reference] file`` value.
    source : str
        The scenario's file.

    Returns
    -------
    pathlib.Path
        The trajectory file's path.
    """
    path = Path(file)
    if not path.is_absolute() and source != "<dict>":
        path = Path(source).parent / path
    return path


def _fourier_file(ref, source):
    """The ``[reference]`` of the trajectory file ``ref.file`` (relative to the scenario)."""
    from servogen.util.toml_input import parse_toml

    path = fourier_file(ref.file, source)
    if not path.is_file():
        raise ScenarioError(f"{source}: [reference] file = {ref.file!r}: no such file ({path}); "
                            "write one with `servogen excite ROBOT --out FILE`")
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{source}: [reference] file {path} cannot be read as text: {e}") from None
    table = parse_toml(text, str(path), ScenarioError).get("reference")
    try:
        got = ReferenceModel.model_validate(table if isinstance(table, dict) else {})
    except ValidationError as e:
        raise ScenarioError(describe(e, f"{path} [reference]")) from None
    if got.kind != "fourier" or got.file is not None:
        raise ScenarioError(f"{path}: [reference] must be a kind = \"fourier\" table with its "
                            "coefficients (as servogen excite writes)")
    return got


def _reference(ref, law, source="<dict>", n=None):
    from servogen.control.trajectories import FourierSeries, JointSines

    if law.reference_kind == "joint":
        if ref.kind == "fourier":
            c = _fourier_file(ref, source) if ref.file is not None else ref
            try:
                fs = FourierSeries(c.base_frequency, c.q0, c.a, c.b)
            except ScenarioError as e:
                raise ScenarioError(f"{source}: [reference] {e}") from None
            if n is not None and fs.n != n:
                raise ScenarioError(f"{source}: [reference] kind = \"fourier\" has {fs.n} joints "
                                    f"(q0, a, b), the robot {n}")
            return fs
        if ref.kind != "joint_sines":
            raise ScenarioError(f"law {law.name!r} follows a joint reference; [reference] kind "
                                f"= {ref.kind!r}: use kind = \"joint_sines\" or \"fourier\"")
        return JointSines(offset=ref.offset, amplitude=ref.amplitude, frequency=ref.frequency)
    if ref.kind != "point":
        raise ScenarioError(f"law {law.name!r} regulates to an image point; [reference] kind = "
                            f"{ref.kind!r}: use kind = \"point\" with y_d = [u, v]")
    return None


def make_law_run(scenario: dict[str, Any] | LawScenario, **overrides: Any) -> LawRun:
    """A :class:`~servogen.sim.law_loop.LawRun` of a declared-law scenario.

    The law is checked against the robot before anything is built; the law's ``[params]``
    are validated by the law's own parameter model. ``overrides``: ``duration``, ``T``,
    ``backend`` (of the model, default ``"compiled"``; ``"casadi"`` compiles nothing: a set-up
    to check, as a sweep's check phase does).

    Parameters
    ----------
    scenario : dict or LawScenario
        The scenario (a dict: its tables).
    **overrides
        ``duration``, ``T``, ``backend``.

    Returns
    -------
    servogen.sim.law_loop.LawRun
        The run's parts, ready to execute.
    """
    from servogen.sim.law_loop import LawRun
    from servogen.sim.rk4_plant import Plant
    from servogen.sim.robot_model import load_model, resolve_robot, torque_limits

    sc = scenario if isinstance(scenario, LawScenario) else LawScenario(scenario)
    m = sc.model
    law = sc.law
    model = load_model(resolve_robot(m.robot, sc.source), overrides.get("backend") or "compiled")
    law.check_robot(model)
    duration = float(overrides.get("duration") or m.duration)
    T = float(overrides.get("T") or m.T)
    reference = _reference(m.reference, law, sc.source, int(model.n))
    params = sc.parameters(model, T)
    camera = sc.camera()
    pi_true = np.asarray(model.pi_nominal, float) * m.plant.pi_scale
    given: ArrayLike | None = m.plant.torque_limits
    lim_from = "scenario"
    if given is None:
        given, lim_from = torque_limits(m.robot, sc.source, model), "urdf"
    lim: NDArray[np.float64] | None = None
    if given is not None:
        lim = np.asarray(given, float)
        if lim.ndim and lim.size != model.n:
            raise ScenarioError(f"{sc.source}: [plant] torque_limits has {lim.size} values, robot "
                                f"{model.name!r} has {model.n} joints; give one per joint")
        if np.any(lim <= 0):
            raise ScenarioError(f"{sc.source}: [plant] torque_limits = {lim.tolist()} must be > 0")
        lim = np.broadcast_to(lim, (model.n,))
    plant: MujocoPlant | Plant
    if m.plant.engine == "mujoco":
        from servogen.sim.mujoco_plant import MujocoPlant

        plant = MujocoPlant(model, camera, pi_true=pi_true, v_s=m.plant.v_s, T=T,
                            substeps=m.plant.substeps, torque_limits=lim)
    else:
        plant = Plant(model, camera, pi_true=pi_true, v_s=m.plant.v_s, T=T,
                      substeps=m.plant.substeps)
    if m.q0 is not None:
        q0 = np.asarray(m.q0, float)
    elif reference is not None:
        q0 = np.asarray(reference.initial(0.0), float)
    else:
        raise ScenarioError(f"{sc.source}: law {law.name!r} needs a start: give q0 = [...]")
    if q0.size != model.n:
        raise ScenarioError(f"{sc.source}: q0 has {q0.size} values, robot {model.name!r} has "
                            f"{model.n} joints")
    meta = {"scenario": {"name": sc.name, "source": sc.source, "data": sc.data},
            "robot": model.name, "settle": m.settle, "q0": q0.tolist(),
            "params": params.model_dump(mode="json"), "pi_scale": m.plant.pi_scale,
            "substeps": m.plant.substeps, "engine": m.plant.engine,
            "record_every": m.record_every,
            "torque_limits_from": None if lim is None else lim_from}
    return LawRun(law, params, reference, model, plant, q0, duration, T,
                  torque_limits=lim,
                  noise_q=m.plant.noise_q, seed=m.plant.seed, meta=meta,
                  y_bound=m.y_bound, q_error_bound=m.q_error_bound)
