"""Scenarios: TOML files describing a closed-loop run, shipped in ``sim/scenarios/``.

A scenario names the robot, the true and the nominal camera, the trajectory, the law,
gain overrides, duration, sample time, the plant and the measurement. One pydantic model,
:class:`ScenarioModel` (tables :class:`CameraTable`, ``[camera_nominal]``,
``[trajectory]``, ``[gains]`` (:class:`~servogen.control.gains.Gains`), ``[bounds]``,
``[plant]``, ``[measurement]``), checks every key and value where the file is read: an
unknown key, a wrong type, a non-finite number or a value out of range raises
:class:`~servogen.errors.ScenarioError` naming the file, the table, the key, the value and
the allowed range (:class:`~servogen.errors.CameraError` for the camera tables; gains given in code, ``Gains(...)``, raise
:class:`~servogen.errors.GainsError` from the same schema).
:func:`scenario_json_schema` gives the JSON Schema (committed as
``docs/schemas/scenario.schema.json`` for editors).

Knows nothing of how a run is set up or executed (that is :mod:`servogen.sim.run`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from servogen.control.gains import Gains
from servogen.errors import CameraError, ScenarioError
from servogen.util.json_text import schema_text, write_schema
from servogen.util.validation import describe

if TYPE_CHECKING:
    from servogen.sim.law_scenario import LawScenario

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
Pair = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CameraTable(_Table):
    """``[camera]``: the true camera (defaults: the paper's camera)."""

    alpha: Positive = Field(72727.0, description="pixels per metre, > 0")
    focal: Positive = Field(0.008, description="focal length lambda (m), > 0")
    o3: Positive = Field(1.2, description="distance from the camera to the plane (m), > focal")
    phi: Finite | None = Field(None, description="rotation (rad); or phi_deg")
    phi_deg: Finite | None = Field(None, description="rotation (degrees); or phi")
    o1: Finite = 0.413
    o2: Finite = 0.137
    u0: Finite = 320.0
    v0: Finite = 240.0
    width: Positive = 640.0
    height: Positive = 480.0

    @model_validator(mode="after")
    def _check(self):
        if self.o3 <= self.focal:
            raise ValueError(f"o3 = {self.o3!r} must be > focal = {self.focal!r} (the robot "
                             "plane lies beyond the focal point)")
        if self.phi is not None and self.phi_deg is not None:
            raise ValueError("give phi or phi_deg, not both")
        return self


class CameraNominalTable(_Table):
    """``[camera_nominal]``: what the controller believes; the true camera unless a key is
    given here. ``phi' = phi + phi_offset``."""

    alpha: Positive | None = None
    focal: Positive | None = None
    o3: Positive | None = None
    phi: Finite | None = None
    phi_deg: Finite | None = None
    phi_offset: Finite | None = Field(None, description="rad, phi' = phi + phi_offset")
    o1: Finite | None = None
    o2: Finite | None = None
    u0: Finite | None = None
    v0: Finite | None = None
    width: Positive | None = None
    height: Positive | None = None


class CircleTable(_Table):
    """Circle (52): ``y_d = center + radius [sin(omega t), -cos(omega t)]`` (px)."""

    kind: Literal["circle"] = "circle"
    center: Pair = [265.0, 185.0]
    radius: Positive = 60.0
    omega: Finite = 0.2


class QuinticTable(_Table):
    """Quintic point-to-point to ``y_f`` in ``t_f`` s."""

    kind: Literal["quintic"]
    y_f: Pair = [300.0, 200.0]
    t_f: Positive = 5.0
    y_start: Pair | None = None


class VelocityFieldTable(_Table):
    """Velocity field (63) towards ``y_f``."""

    kind: Literal["velocity_field"]
    y_f: Pair = [300.0, 200.0]
    k0: NonNegative = 10.0
    k1: NonNegative = 0.5
    eps: Positive = 5.0


Trajectory = Annotated[CircleTable | QuinticTable | VelocityFieldTable,
                       Field(discriminator="kind")]


class BoundsTable(_Table):
    """``[bounds]``: factors of the nominal ``theta`` giving ``L < l < m <= M < u < U``."""

    L: Positive | None = None
    l: Positive | None = None
    m: Positive | None = None
    M: Positive | None = None
    u: Positive | None = None
    U: Positive | None = None
    zero_scale: Positive | None = Field(
        None, description="absolute scale S of parameters whose nominal value is 0: their "
                          "bounds are [-5 S, 5 S] (needed by the adaptive law for such robots)")


class PlantTable(_Table):
    """``[plant]``: the simulated robot (``engine`` chooses it; see ``servogen.sim.engines``)."""

    engine: str = Field("servogen", description='plant engine: "servogen" (generated RK4) or '
                        '"mujoco" (MuJoCo, docs/mujoco.md)')
    v_s: Positive = Field(0.01, description="Coulomb smoothing velocity (rad/s)")
    pi_true: list[Finite] | None = Field(None, description="true physical parameters")
    pi_scale: Positive | None = Field(None, description="true = pi_scale * nominal")
    friction: Literal["frictionloss", "tanh", "tanh-held", "none"] | None = Field(
        None, description='engine "mujoco": Coulomb friction model (default "frictionloss")')
    mujoco_integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] | None = Field(
        None, description='engine "mujoco": MuJoCo integrator (default "RK4")')
    marker_radius: Positive | None = Field(
        None, description='engine "mujoco": radius of the target marker (m, default 0.012)')


class MeasurementTable(_Table):
    """``[measurement]``: what the controller reads from the camera."""

    camera: str = Field("model", description='"model": the camera model applied to the true state; '
                        '"rendered": MuJoCo frames and OpenCV')
    noise_px: NonNegative = Field(0.0, description="std of Gaussian pixel noise (px), >= 0")
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    quantize: Annotated[bool, Field(strict=True)] = False
    frame_rate: Positive | None = Field(None, description="frames per second, > 0")
    latency: NonNegative = Field(0.0, description="capture-to-use delay (s), >= 0")


class ScenarioModel(_Table):
    """A scenario file (TOML). Every key is optional; the defaults run ``paper-circle``."""

    name: str | None = None
    description: str | None = None
    robot: str = Field("a465_planar", description="preset, generated folder or description TOML")
    backend: Literal["compiled", "casadi", "sympy"] = "compiled"
    law: Literal["adaptive", "nonadaptive"] = "adaptive"
    path: Literal["fused", "per-sample"] = Field(
        "fused", description="fused: many samples per generated call; per-sample: the "
                             "Controller, one sample per call")
    duration: Positive = Field(40.0, description="s, > 0")
    T: Positive = Field(1e-3, description="sample time (s), > 0")
    substeps: Annotated[int, Field(strict=True, ge=1, le=10000)] = Field(
        10, description="RK4 substeps per sample, 1 to 10000 (the step is one unrolled graph)")
    integrator: Literal["rk4", "solve_ivp"] = "rk4"
    elbow: Literal["up", "down"] = "up"
    theta_hat0_factor: Finite = 0.5
    compile: Annotated[bool, Field(strict=True)] | None = Field(
        None, description="compile to C (default: when a C compiler is found)")
    y_bound: Positive = Field(1e4, description="px from the image centre that ends a run")
    settle: NonNegative | None = Field(
        None, description="settling time (s) after which the metrics are taken (default: 15 s, "
                          "or half of runs shorter than 30 s)")
    record_every: Annotated[int, Field(strict=True, ge=1)] = Field(
        1, description="keep every n-th sample in result.npz (metrics use every sample), >= 1")
    singular_tol: Annotated[float, Field(strict=True, ge=0, lt=1, allow_inf_nan=False)] = 0.02
    y0: Pair | None = None
    camera: CameraTable = CameraTable()
    camera_nominal: CameraNominalTable = CameraNominalTable()
    trajectory: Trajectory = CircleTable()
    gains: Gains = Gains()
    bounds: BoundsTable = BoundsTable()
    plant: PlantTable = PlantTable()
    measurement: MeasurementTable = MeasurementTable()

    @model_validator(mode="before")
    @classmethod
    def _default_kind(cls, data):
        if isinstance(data, dict) and isinstance(data.get("trajectory"), dict):
            data = dict(data)
            data["trajectory"] = {"kind": "circle", **data["trajectory"]}
        return data


TABLES = ("camera", "camera_nominal", "trajectory", "gains", "bounds", "plant", "measurement")
_TAGS = ("circle", "quintic", "velocity_field")


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (``docs/schemas/scenario.schema.json``).

    Returns
    -------
    dict
        The schema (JSON Schema draft 2020-12, from :class:`ScenarioModel`).
    """
    schema = ScenarioModel.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "servogen scenario"
    schema["$comment"] = ("Generated by servogen.sim.scenarios.scenario_json_schema(); do not "
                          "edit: regenerate with python tools/write_schemas.py.")
    return schema


def scenario_json_schema_text() -> str:
    """:func:`scenario_json_schema` as the committed file's text.

    Returns
    -------
    str
        Indented, sorted JSON with a final newline.
    """
    return schema_text(scenario_json_schema())


def write_scenario_schema(path: str | Path) -> Path:
    """Write :func:`scenario_json_schema` to ``path`` (the repository keeps it in
    ``docs/schemas/scenario.schema.json``: ``python tools/write_schemas.py``); returns the
    path.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_schema(path, scenario_json_schema())


def validate(data: Any, source: str = "<dict>") -> ScenarioModel:
    """Validate scenario ``data`` (the TOML tables); returns the :class:`ScenarioModel`.

    Parameters
    ----------
    data : dict
        The scenario's tables, as read from TOML.
    source : str
        Where they came from, for the messages.

    Returns
    -------
    ScenarioModel
        The validated scenario, defaults filled in.

    Raises
    ------
    ScenarioError
        A bad key or value, named with the file, table, key, value and range.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a TOML table, got {type(data).__name__}")
    try:
        return ScenarioModel.model_validate(data)
    except ValidationError as e:
        loc = e.errors()[0].get("loc", ())
        kind = CameraError if loc and loc[0] in ("camera", "camera_nominal") else ScenarioError
        raise kind(describe(e, source, tables=TABLES, tags=_TAGS)) from None


@dataclass
class Scenario:
    """A validated scenario: ``data`` (the TOML tables as given), ``model`` (validated,
    defaults filled in) and where it came from.

    Parameters
    ----------
    data : dict
        The scenario's tables.
    source : str
        Where they came from (a file, a packaged name, ``"<dict>"``).

    Attributes
    ----------
    name : str
        The scenario's name (its ``name`` key, else the file's stem).
    model : ScenarioModel
        The validated tables, defaults filled in.
    """

    data: dict[str, Any]
    source: str = "<dict>"
    name: str = field(init=False)
    model: ScenarioModel = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.model = validate(self.data, self.source)
        self.name = self.model.name or Path(self.source).stem

    def get(self, key: str, default: Any = None) -> Any:
        """A top-level value (the default when the file does not give it).

        Parameters
        ----------
        key : str
            A top-level key (``duration``, ``robot``...).
        default : object, optional
            What to return when the key is not set.

        Returns
        -------
        object
            The value.
        """
        v = getattr(self.model, key, None)
        return default if v is None else v

    def section(self, name: str, given_only: bool = False) -> dict[str, Any]:
        """A table as a dict (``given_only``: only the keys the file gives).

        Parameters
        ----------
        name : str
            The table's name (``camera``, ``gains``...).
        given_only : bool
            Only the keys the file gives (no defaults).

        Returns
        -------
        dict
            The table.
        """
        table = getattr(self.model, name)
        return table.model_dump(exclude_unset=given_only, exclude_none=True)

    def copy(self) -> Scenario:
        """A deep copy (changing it leaves this scenario as it is).

        Returns
        -------
        Scenario
            The copy, validated again.
        """
        return Scenario(copy.deepcopy(self.data), self.source)


def scenario_dir() -> Path:
    """The folder of the packaged scenarios.

    Returns
    -------
    pathlib.Path
        ``servogen/sim/scenarios/`` in the installed package.
    """
    return Path(str(resources.files("servogen.sim") / "scenarios"))


def list_scenarios() -> list[str]:
    """Names of the packaged scenarios.

    Returns
    -------
    list of str
        The names, sorted.
    """
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def read_toml(path: str | Path, what: str = "scenario") -> dict[str, Any]:
    """The tables of a TOML file; a missing, unreadable, binary or malformed file is a
    :class:`ScenarioError` naming it.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file is, for the messages.

    Returns
    -------
    dict
        The file's tables.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{what} file {path} does not exist") from None
    except IsADirectoryError:
        raise ScenarioError(f"{what} file {path} is a folder, not a TOML file") from None
    except OSError as e:
        raise ScenarioError(f"{what} file {path} cannot be read: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {e.start}); a {what} is a "
                            "TOML file") from None
    if "\x00" in text:
        raise ScenarioError(f"{path}: not a text file (contains NUL bytes); a {what} is a "
                            "TOML file")
    from servogen.util.toml_input import parse_toml

    return parse_toml(text, str(path), ScenarioError)


def load_scenario(name_or_path: str | Path | dict[str, Any] | Scenario,
                  ) -> Scenario | LawScenario:
    """Load a packaged scenario by name, or a TOML file by path (or pass a Scenario/dict).

    Parameters
    ----------
    name_or_path : str, pathlib.Path, dict or Scenario
        A packaged name (``"paper-circle"``), a TOML file, its tables, or a scenario
        (copied).

    Returns
    -------
    Scenario or servogen.sim.law_scenario.LawScenario
        The validated scenario (a declared-law scenario when it names a ``law``).
    """
    if isinstance(name_or_path, Scenario):
        return name_or_path.copy()
    if isinstance(name_or_path, dict):
        return Scenario(copy.deepcopy(name_or_path))
    s = str(name_or_path)
    path = Path(s)
    if not (path.suffix == ".toml" or path.exists()):
        path = scenario_dir() / f"{s}.toml"
        if not path.exists():
            raise ScenarioError(f"no scenario {s!r}: not a file, and not one of the packaged "
                                f"scenarios {list_scenarios()} (`servogen list` shows them)")
    if path.suffix.lower() in (".urdf", ".xacro"):
        raise ScenarioError(
            f"{s} is a URDF robot description, not a scenario: run `servogen generate {s}`, "
            "then name the model it writes in a scenario's line robot = \"NAME\" "
            "(docs/scenarios.md)")
    data = read_toml(path)
    check_not_robot(data, s)
    from servogen.sim.law_scenario import LawScenario, is_law_scenario

    if is_law_scenario(data):  # a declared law's scenario (joint-space laws, kelly-1996)
        return LawScenario(data, str(path))
    return Scenario(data, str(path))


def check_not_robot(data: dict[str, Any], given: str) -> None:
    """A :class:`ScenarioError` when the tables ``data`` (of the file ``given``) are a robot
    description (``[[links]]``, ``kind``) rather than a scenario: the message shows the
    scenario line that uses the description.

    Parameters
    ----------
    data : dict
        The tables read.
    given : str
        The file they were read from.

    Raises
    ------
    ScenarioError
        When the tables are a robot description.
    """
    if "links" in data or data.get("kind") in ("planar", "spatial"):
        raise ScenarioError(
            f"{given} is a robot description (it has {'[[links]]' if 'links' in data else 'kind'}"
            f"), not a scenario: a scenario uses it with the line robot = \"{given}\" (every "
            "other key has a default; docs/scenarios.md)")
