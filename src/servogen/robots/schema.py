"""The robot-description file format as pydantic models: one per file type (planar and
spatial arms), its ranges, and its JSON Schema.

This is where description values are checked, whether they come from a TOML file, a
dictionary or the dataclasses of :mod:`servogen.robots.description` (which call
:func:`validate` on construction). Every failure becomes one :class:`DescriptionError`
line naming the file, the table (``links[2]``, counted from 1 like the ``[[links]]``
tables in the file), the key, the value and the allowed range.

This module knows nothing of the dataclasses, SymPy or CasADi.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from servogen.errors import DescriptionError
from servogen.util.names import name_problem
from servogen.util.validation import describe

PLANAR_FIELDS = ("m", "cx", "cy", "Izz", "fv", "fc")
SPATIAL_FIELDS = ("m", "cx", "cy", "cz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "fv", "fc")
# Which physical fields may be declared structural zeros.
PLANAR_ZEROABLE = ("cx", "cy", "fv")
SPATIAL_ZEROABLE = ("cx", "cy", "cz", "Ixy", "Ixz", "Iyz", "fv")
JOINTS = ("revolute", "prismatic")
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
INERTIA_RTOL = 1e-12  # eigenvalue slack, relative to the largest moment

# numbers: TOML integers or floats (never booleans or strings), finite
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _check_zeros(zeros: list[str], allowed: tuple[str, ...]) -> list[str]:
    for z in zeros:
        if z not in allowed:
            raise ValueError(f"{z!r} cannot be a structural zero; allowed: {', '.join(allowed)}")
    return zeros


def _zeros_are_zero(link: PlanarLinkSpec | SpatialLinkSpec) -> None:
    for z in link.zeros:
        v = getattr(link, z)
        if v != 0.0:
            raise ValueError(
                f"key {z!r} = {v!r} is declared a structural zero (in 'zeros') but is not 0; "
                "set it to 0 or remove it from 'zeros'"
            )


class PlanarLinkSpec(_Strict):
    """One ``[[links]]`` table of a planar arm (SI units, link frame: x along the link)."""

    joint: Literal["revolute", "prismatic"] = Field(
        "revolute", description="revolute: q_i is the angle to the previous link; prismatic: "
        "q_i slides the link along the previous link's direction")
    length: Positive = Field(description="distance from this joint to the next one along x, m")
    m: NonNegative = Field(description="mass, kg")
    cx: Number = Field(0.0, description="centre of mass along the link, m")
    cy: Number = Field(0.0, description="centre of mass across the link, m")
    Izz: Positive = Field(description="inertia about the centre of mass, kg m^2 (> 0)")
    fv: NonNegative = Field(0.0, description="viscous friction, N m s (N s for prismatic)")
    fc: NonNegative = Field(0.0, description="Coulomb friction (plant only)")
    zeros: list[str] = Field(default_factory=list, description=f"structural zeros among {', '.join(PLANAR_ZEROABLE)}")

    @field_validator("zeros")
    @classmethod
    def _zeros(cls, v):
        return _check_zeros(v, PLANAR_ZEROABLE)

    @model_validator(mode="after")
    def _structural(self):
        _zeros_are_zero(self)
        return self


class SpatialLinkSpec(_Strict):
    """One ``[[links]]`` table of a spatial arm in DH form (SI units, radians)."""

    joint: Literal["revolute", "prismatic"] = Field(
        "revolute", description="revolute: q_i is the DH angle theta (plus offset); "
        "prismatic: q_i is the DH distance d (plus offset)")
    a: Number = Field(description="DH link length, m (modified DH: a_{i-1})")
    alpha: Number = Field(description="DH twist, rad (modified DH: alpha_{i-1})")
    d: Number = Field(0.0, description="DH offset along z, m; a prismatic link's d is its joint variable (0 or absent)")
    theta: Number = Field(0.0, description="constant DH angle of a prismatic link, rad (revolute: 0 or absent)")
    offset: Number = Field(0.0, description="added to the joint variable (rad, or m for prismatic)")
    m: NonNegative = Field(description="mass, kg")
    cx: Number = 0.0
    cy: Number = 0.0
    cz: Number = 0.0
    Ixx: Number = Field(0.0, description="inertia tensor about the COM in the link frame, kg m^2")
    Ixy: Number = 0.0
    Ixz: Number = 0.0
    Iyy: Number = 0.0
    Iyz: Number = 0.0
    Izz: Number = 0.0
    fv: NonNegative = 0.0
    fc: NonNegative = 0.0
    zeros: list[str] = Field(default_factory=list, description=f"structural zeros among {', '.join(SPATIAL_ZEROABLE)}")

    @field_validator("zeros")
    @classmethod
    def _zeros(cls, v):
        return _check_zeros(v, SPATIAL_ZEROABLE)

    @model_validator(mode="before")
    @classmethod
    def _revolute_needs_d(cls, data):
        if isinstance(data, dict) and data.get("joint", "revolute") == "revolute" and "d" not in data:
            raise ValueError("missing field 'd' (the DH offset along z of a revolute link)")
        return data

    @model_validator(mode="after")
    def _physical(self):
        if self.joint == "prismatic" and self.d != 0.0:
            raise ValueError(
                f"key 'd' = {self.d!r}: d is the joint variable of a prismatic link; "
                "remove it and put its constant part in 'offset'"
            )
        if self.joint == "revolute" and self.theta != 0.0:
            raise ValueError(
                f"key 'theta' = {self.theta!r}: theta is the joint variable of a revolute link; "
                "remove it and put its constant part in 'offset'"
            )
        check_inertia(np.array([[self.Ixx, self.Ixy, self.Ixz], [self.Ixy, self.Iyy, self.Iyz],
                                [self.Ixz, self.Iyz, self.Izz]]))
        _zeros_are_zero(self)
        return self


def check_inertia(I: np.ndarray) -> None:
    """Raise ``ValueError`` unless ``I`` is symmetric positive semidefinite.

    The triangle inequality of a rigid body's principal moments is not required: published
    data sets violate it (the PUMA 560 preset's link 3: 0.0125 + 0.066 < 0.086), and the
    model is well defined without it.

    Parameters
    ----------
    I : numpy.ndarray
        3 x 3.

    Raises
    ------
    ValueError
        Not symmetric, or not positive semidefinite.
    """
    scale = float(np.abs(I).max())
    if scale == 0.0:
        return
    w = np.linalg.eigvalsh(I / scale) * scale  # scaled: no overflow for huge entries
    tol = INERTIA_RTOL * scale
    if w.min() < -tol:
        raise ValueError(
            "inertia tensor about the COM is not positive definite (not even semidefinite): "
            f"eigenvalues {np.array2string(w, precision=4)}; check Ixx..Izz"
        )


class _ArmSpec(_Strict):
    name: str = Field(description="a C identifier: prefixes the generated C symbols",
                      json_schema_extra={"pattern": NAME_PATTERN})  # checked by _name
    gravity: bool = Field(True, description="false: no gravity")
    g0: NonNegative = Field(9.81, description="gravitational acceleration, m/s^2")
    source: str = Field("", description="where the numbers come from")

    @field_validator("name")
    @classmethod
    def _name(cls, v):  # the one check of names that become C symbols or folders
        problem = name_problem(v, kind="c")
        if problem:
            raise ValueError(problem)
        return v

    @field_validator("links", check_fields=False)
    @classmethod
    def _some_links(cls, v):
        if not v:
            raise ValueError("must be a non-empty list of [[links]] tables")
        return v


class PlanarSpec(_ArmSpec):
    """A planar serial arm (``kind = "planar"``): vertical plane with gravity ``(0, -g0)``,
    or horizontal (``gravity = false``)."""

    kind: Literal["planar"] = "planar"
    target: list[Number] = Field([0.0, 0.0], description="target offset [tx, ty] from the last tip, in its frame")
    links: list[PlanarLinkSpec] = Field(description="one [[links]] table per link, base to tip")

    @field_validator("target")
    @classmethod
    def _target(cls, v):
        if len(v) != 2:
            raise ValueError(f"expected [tx, ty], got {v!r}")
        return v


class SpatialSpec(_ArmSpec):
    """A spatial serial arm in standard or modified DH (``kind = "spatial"``); gravity
    along ``-z`` of the base."""

    kind: Literal["spatial"]
    convention: Literal["standard", "modified"] = "standard"
    target: list[Number] = Field([0.0, 0.0, 0.0], description="target offset [tx, ty, tz] in the last link frame")
    links: list[SpatialLinkSpec] = Field(description="one [[links]] table per link, base to tip")

    @field_validator("target")
    @classmethod
    def _target(cls, v):
        if len(v) != 3:
            raise ValueError(f"expected [tx, ty, tz], got {v!r}")
        return v


SPECS: dict[str, type[PlanarSpec] | type[SpatialSpec]] = {"planar": PlanarSpec, "spatial": SpatialSpec}


def validate(data: Any, origin: str = "<dict>") -> PlanarSpec | SpatialSpec:
    """Check a description in the TOML layout (a dictionary); return its validated spec.

    Parameters
    ----------
    data : dict
        The description's tables.
    origin : str
        Where they came from.

    Returns
    -------
    PlanarSpec or SpatialSpec
        The validated spec.

    Raises
    ------
    DescriptionError
        On the first problem, naming ``origin``, the table, the key, the value and the
        allowed range.
    """
    if not isinstance(data, dict):
        raise DescriptionError(f"{origin}: a robot description must be a table of keys, got {type(data).__name__}")
    kind = data.get("kind", "planar")
    if not isinstance(kind, str) or kind not in SPECS:
        raise DescriptionError(f"{origin}: key 'kind' = {kind!r}; use 'planar' or 'spatial'")
    spec = SPECS[kind]
    link = PlanarLinkSpec if spec is PlanarSpec else SpatialLinkSpec
    try:
        return spec.model_validate(data)
    except ValidationError as e:
        raise DescriptionError(describe(e, origin, counted={"links": "link"}, known=lambda t: sorted(
            (link if t == "links" else spec).model_fields))) from None


# ---- JSON Schema ------------------------------------------------------------------------

def json_schema() -> dict:
    """The JSON Schema of a robot-description file (either kind), for editors.

    Returns
    -------
    dict
        The schema.
    """
    planar = PlanarSpec.model_json_schema(mode="validation")
    spatial = SpatialSpec.model_json_schema(mode="validation")
    defs = {**planar.pop("$defs", {}), **spatial.pop("$defs", {})}
    defs["PlanarSpec"], defs["SpatialSpec"] = planar, spatial
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://servogen.dev/schemas/robot.schema.json",
        "title": "servogen robot description",
        "description": "A robot description TOML file: kind = \"planar\" (default) or \"spatial\". "
                       "Generated by servogen.robots.schema.json_schema(); do not edit by hand.",
        "anyOf": [{"$ref": "#/$defs/PlanarSpec"}, {"$ref": "#/$defs/SpatialSpec"}],
        "$defs": dict(sorted(defs.items())),
    }


def json_schema_text() -> str:
    """:func:`json_schema` as the bytes committed to ``docs/schemas/robot.schema.json``.

    Returns
    -------
    str
        Indented, sorted JSON with a final newline.
    """
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"


def write_json_schema(path: str | Path) -> Path:
    """Write :func:`json_schema_text` to ``path`` (``docs/schemas/robot.schema.json``).

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json_schema_text())
    return path
