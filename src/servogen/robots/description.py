"""Robot descriptions: planar and spatial serial arms as the file format declares them.

A description is what a TOML robot file says, as an immutable pydantic model: the one
declaration of its keys, their ranges and the checks across them (the file format's JSON
Schema, :mod:`servogen.robots.schema`, is made from these classes). Constructing one in
Python runs the same checks as loading a file, and a failure is one
:class:`~servogen.errors.DescriptionError` line. Its ``physical_vector()`` is the layout
``pi`` that every generated function takes.

Every description becomes a :class:`~servogen.robots.chain.Chain` (the one in-memory robot
the recursive derivation works on; URDF files load straight into it) through
:func:`~servogen.robots.description.chain_from_description`. The Euler–Lagrange reference
derivation reads the description's DH or planar parameters directly.

This module knows nothing of SymPy or CasADi.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Self

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictStr,
    ValidationError,
    field_validator,
    model_validator,
)

from servogen.errors import DescriptionError
from servogen.robots.angles import SNAP_TOLERANCE, Snapper
from servogen.robots.chain import (
    JOINT_TYPES,
    PLANAR_FIELDS,
    SPATIAL_FIELDS,
    Chain,
    Inertial,
    Joint,
    Origin,
    description_hash,
)
from servogen.util.names import name_problem
from servogen.util.validation import describe

# Which physical fields may be declared structural zeros.
PLANAR_ZEROABLE = ("cx", "cy", "fv")
SPATIAL_ZEROABLE = ("cx", "cy", "cz", "Ixy", "Ixz", "Iyz", "fv")
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
INERTIA_RTOL = 1e-12  # eigenvalue slack, relative to the largest moment

# numbers: TOML integers or floats (never booleans or strings), finite; kept as floats
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
JointType = Literal["revolute", "prismatic"]
assert JOINT_TYPES == ("revolute", "prismatic")  # the chain's joint types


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


def _summary(schema: dict[str, Any], cls: type) -> None:
    """A JSON Schema's ``description``: the class docstring's first paragraph, one line."""
    first = (cls.__doc__ or "").strip().split("\n\n")[0]
    schema["description"] = " ".join(first.split())


class _Description(BaseModel):
    """Frozen, unknown keys refused; construction errors are one DescriptionError line.

    The fields may also be given positionally, in the order of ``POSITIONAL`` (default: as
    declared, ``kind`` aside).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, json_schema_extra=_summary)
    POSITIONAL: ClassVar[tuple[str, ...]] = ()

    def __init__(self, *args: Any, **data: Any) -> None:
        names = list(self.POSITIONAL) or [k for k in type(self).model_fields if k != "kind"]
        what = type(self).__name__
        if len(args) > len(names):
            raise DescriptionError(f"{what}: takes at most {len(names)} values by position, got {len(args)}")
        for k, v in zip(names, args):
            if k in data:
                raise DescriptionError(f"{what}: {k!r} given twice (by position and by name)")
            data[k] = v
        try:
            super().__init__(**data)
        except ValidationError as e:
            where = f"robot {data['name']!r}" if isinstance(data.get("name"), str) else what
            raise DescriptionError(describe(e, where, counted={"links": "link"},
                                            known=lambda t: known_keys(type(self), t))) from None

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes``, validated like a new description (what
        :func:`dataclasses.replace` is to a dataclass).

        Parameters
        ----------
        **changes
            New values of fields.

        Returns
        -------
        description
            The copy.
        """
        return type(self)(**{**{k: getattr(self, k) for k in type(self).model_fields}, **changes})

    # validating a file's tables (model_validate, nested links) goes straight to pydantic's
    # validator, as for BaseModel's own __init__: the errors then name the file's table and key
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]


def known_keys(cls: type[BaseModel], table: str | None) -> list[str]:
    """The keys a description class allows (``table`` None), or those of its links
    (``table == "links"``): what a message lists after an unknown key.

    Parameters
    ----------
    cls : type
        A description class.
    table : str or None
        ``"links"`` or None.

    Returns
    -------
    list of str
        The keys, sorted.
    """
    if table == "links":
        cls = PlanarLink if cls is PlanarArm else SpatialLink
    return sorted(cls.model_fields)


def _zeros(v: tuple[str, ...], allowed: tuple[str, ...]) -> tuple[str, ...]:
    """Checked, without repeats, in the order of ``allowed``."""
    for z in v:
        if z not in allowed:
            raise ValueError(f"{z!r} cannot be a structural zero; allowed: {', '.join(allowed)}")
    return tuple(sorted(set(v), key=allowed.index))


def _zeros_are_zero(link: PlanarLink | SpatialLink) -> None:
    for z in link.zeros:
        v = getattr(link, z)
        if v != 0.0:
            raise ValueError(
                f"key {z!r} = {v!r} is declared a structural zero (in 'zeros') but is not 0; "
                "set it to 0 or remove it from 'zeros'"
            )


class PlanarLink(_Description):
    """One link of a planar arm (one ``[[links]]`` table; SI units, link frame: x along the
    link): length, mass, COM ``(cx, cy)`` in the link frame, inertia ``Izz`` about the COM,
    viscous ``fv`` and Coulomb ``fc`` friction. ``zeros`` lists structural zeros (e.g.
    ``("cy",)`` for a symmetric link).

    ``joint = "revolute"``: ``q_i`` is the angle of the link to the previous one;
    ``"prismatic"``: the link keeps the previous link's direction and ``q_i`` slides it
    along that direction (its frame's origin is ``q_i`` beyond the previous tip).

    Attributes
    ----------
    length : float
        The link's length (m).
    m : float
        Mass (kg).
    cx, cy : float
        Centre of mass in the link frame (m).
    Izz : float
        Inertia about the centre of mass (kg m²).
    fv, fc : float
        Viscous and Coulomb friction.
    zeros : tuple of str
        Structural zeros.
    joint : {"revolute", "prismatic"}
        The joint's type.
    """

    length: Positive = Field(description="distance from this joint to the next one along x, m")
    m: NonNegative = Field(description="mass, kg")
    cx: Number = Field(0.0, description="centre of mass along the link, m")
    cy: Number = Field(0.0, description="centre of mass across the link, m")
    Izz: Positive = Field(description="inertia about the centre of mass, kg m^2 (> 0)")
    fv: NonNegative = Field(0.0, description="viscous friction, N m s (N s for prismatic)")
    fc: NonNegative = Field(0.0, description="Coulomb friction (plant only)")
    zeros: tuple[StrictStr, ...] = Field((), description=f"structural zeros among {', '.join(PLANAR_ZEROABLE)}")
    joint: JointType = Field(
        "revolute", description="revolute: q_i is the angle to the previous link; prismatic: "
        "q_i slides the link along the previous link's direction")

    @field_validator("zeros")
    @classmethod
    def _zeros(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        return _zeros(v, PLANAR_ZEROABLE)

    @model_validator(mode="after")
    def _structural(self) -> PlanarLink:
        _zeros_are_zero(self)
        return self


class SpatialLink(_Description):
    """One link of a spatial arm in DH form (one ``[[links]]`` table; SI units, radians):
    ``a, alpha, d, offset`` (joint variable offset), mass, COM ``(cx, cy, cz)`` and inertia
    tensor about the COM, both in the link frame, and friction.

    ``joint = "prismatic"``: the DH distance is the joint variable, ``d = q_i + offset``
    (the key ``d`` is 0 or absent) and ``theta`` is the constant DH angle.

    Attributes
    ----------
    a, alpha, d : float
        DH parameters (m, rad, m).
    m : float
        Mass (kg).
    offset : float
        Joint variable offset (rad, or m for a prismatic joint).
    cx, cy, cz : float
        Centre of mass in the link frame (m).
    Ixx, Ixy, Ixz, Iyy, Iyz, Izz : float
        The inertia tensor about the centre of mass (kg m²).
    fv, fc : float
        Viscous and Coulomb friction.
    zeros : tuple of str
        Structural zeros.
    joint : {"revolute", "prismatic"}
        The joint's type.
    theta : float
        The constant DH angle of a prismatic joint (rad).
    """

    a: Number = Field(description="DH link length, m (modified DH: a_{i-1})")
    alpha: Number = Field(description="DH twist, rad (modified DH: alpha_{i-1})")
    d: Number = Field(0.0, description="DH offset along z, m; a prismatic link's d is its joint variable (0 or absent)")
    m: NonNegative = Field(description="mass, kg")
    offset: Number = Field(0.0, description="added to the joint variable (rad, or m for prismatic)")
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
    zeros: tuple[StrictStr, ...] = Field((), description=f"structural zeros among {', '.join(SPATIAL_ZEROABLE)}")
    joint: JointType = Field(
        "revolute", description="revolute: q_i is the DH angle theta (plus offset); "
        "prismatic: q_i is the DH distance d (plus offset)")
    theta: Number = Field(0.0, description="constant DH angle of a prismatic link, rad (revolute: 0 or absent)")

    @field_validator("zeros")
    @classmethod
    def _zeros(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        return _zeros(v, SPATIAL_ZEROABLE)

    @model_validator(mode="before")
    @classmethod
    def _revolute_needs_d(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("joint", "revolute") == "revolute" and "d" not in data:
            raise ValueError("missing field 'd' (the DH offset along z of a revolute link)")
        return data

    @model_validator(mode="after")
    def _physical(self) -> SpatialLink:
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
        check_inertia(inertia_matrix(self))
        _zeros_are_zero(self)
        return self


class _Arm(_Description):
    """What planar and spatial arms share: name, gravity, source; layout of ``pi``, identity."""

    FIELDS: ClassVar[tuple[str, ...]] = ()

    name: StrictStr = Field(description="a C identifier: prefixes the generated C symbols",
                            json_schema_extra={"pattern": NAME_PATTERN})  # checked by _name
    gravity: StrictBool = Field(True, description="false: no gravity")
    g0: NonNegative = Field(9.81, description="gravitational acceleration, m/s^2")
    source: StrictStr = Field("", description="where the numbers come from")
    links: tuple[PlanarLink, ...] | tuple[SpatialLink, ...]  # each arm declares its own

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:  # the one check of names that become C symbols or folders
        problem = name_problem(v, kind="c")
        if problem:
            raise ValueError(problem)
        return v

    @field_validator("links")
    @classmethod
    def _some_links(cls, v: tuple) -> tuple:
        if not v:
            raise ValueError("must be a non-empty list of [[links]] tables")
        return v

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.links)

    @property
    def field_names(self) -> tuple[str, ...]:
        """The physical fields per link (the layout of ``pi``)."""
        return self.FIELDS

    def physical_vector(self) -> np.ndarray:
        """``pi``: per link the fields of :attr:`field_names`, links concatenated.

        Returns
        -------
        numpy.ndarray
            ``pi``.
        """
        return np.array([getattr(L, k) for L in self.links for k in self.FIELDS], float)

    @property
    def joint_types(self) -> tuple[str, ...]:
        """``"revolute"`` or ``"prismatic"`` per joint, base to tip."""
        return tuple(L.joint for L in self.links)

    def to_dict(self) -> dict:
        """The TOML layout. Revolute links omit ``joint`` (and spatial ones ``theta``), so
        descriptions of revolute arms keep the identity they had before prismatic joints.

        Returns
        -------
        dict
            The description's tables.
        """
        d = self.model_dump(mode="json")
        for ld in d["links"]:
            if ld.get("joint") == "revolute":
                ld.pop("joint")
                if ld.get("theta") == 0.0:
                    ld.pop("theta", None)
        return d

    def digest(self) -> str:
        """The description's identity for caching: :func:`~servogen.robots.chain.description_hash`.

        Returns
        -------
        str
            A SHA-256 hexadecimal digest.
        """
        return description_hash(self)


class PlanarArm(_Arm):
    """A planar serial arm of revolute and prismatic joints (``kind = "planar"``).

    ``gravity`` True means a vertical plane with gravity ``(0, -g0)``; false a horizontal
    one. ``target`` is the offset ``(tx, ty)`` of the target from the tip of the last link,
    in its frame.

    Attributes
    ----------
    name : str
        The robot's name (a C identifier).
    links : tuple of PlanarLink
        Base to tip.
    gravity : bool
        A vertical plane with gravity.
    g0 : float
        Gravity's magnitude (m/s²).
    target : tuple of float
        The target's offset from the last tip (m).
    source : str
        Where the description came from.
    kind : str
        ``"planar"``.
    """

    FIELDS = PLANAR_FIELDS
    POSITIONAL = ("name", "links", "gravity", "g0", "target", "source")

    links: tuple[PlanarLink, ...] = Field(description="one [[links]] table per link, base to tip")
    target: tuple[Number, ...] = Field((0.0, 0.0), description="target offset [tx, ty] from the last tip, in its frame")
    kind: Literal["planar"] = "planar"

    @field_validator("target")
    @classmethod
    def _target(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) != 2:
            raise ValueError(f"expected [tx, ty], got {list(v)!r}")
        return v


class SpatialArm(_Arm):
    """A spatial serial arm of revolute and prismatic joints in standard or modified DH
    (``kind = "spatial"``).

    Gravity acts along ``-z`` of the base frame with magnitude ``g0`` (0 or
    ``gravity=False`` turns it off). ``target`` is the target offset in the last link frame.

    Attributes
    ----------
    name : str
        The robot's name (a C identifier).
    links : tuple of SpatialLink
        Base to tip.
    convention : {"standard", "modified"}
        The DH convention.
    gravity : bool
        Gravity on.
    g0 : float
        Gravity's magnitude (m/s²).
    target : tuple of float
        The target's offset in the last link frame (m).
    source : str
        Where the description came from.
    kind : str
        ``"spatial"``.
    """

    FIELDS = SPATIAL_FIELDS
    POSITIONAL = ("name", "links", "convention", "gravity", "g0", "target", "source")

    links: tuple[SpatialLink, ...] = Field(description="one [[links]] table per link, base to tip")
    convention: Literal["standard", "modified"] = "standard"
    target: tuple[Number, ...] = Field((0.0, 0.0, 0.0), description="target offset [tx, ty, tz] in the last link frame")
    kind: Literal["spatial"] = "spatial"

    @field_validator("target")
    @classmethod
    def _target(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) != 3:
            raise ValueError(f"expected [tx, ty, tz], got {list(v)!r}")
        return v


def inertia_matrix(L: SpatialLink) -> np.ndarray:
    """The 3×3 inertia tensor about the COM of a spatial link.

    Parameters
    ----------
    L : SpatialLink
        The link.

    Returns
    -------
    numpy.ndarray
        3 x 3.
    """
    return np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]], float)


Robot = PlanarArm | SpatialArm
"""A robot description: a planar or a spatial arm."""


# ---- descriptions -> chains -------------------------------------------------------------

def _snapped_angles(link: SpatialLink, snap: Snapper, where: str) -> tuple[float, float, float]:
    """A DH link's ``(alpha, offset, theta)`` with its angles snapped: ``alpha``, and
    ``offset`` (revolute) or the constant ``theta`` (prismatic; its ``offset`` is a length)."""
    alpha = snap(link.alpha, f"{where} alpha")
    if link.joint == "prismatic":
        return alpha, link.offset, snap(link.theta, f"{where} theta")
    return alpha, snap(link.offset, f"{where} offset"), link.theta


_Z = (0.0, 0.0, 1.0)
_X = (1.0, 0.0, 0.0)


def chain_from_description(desc: PlanarArm | SpatialArm, snap: float = SNAP_TOLERANCE) -> Chain:
    """The chain of a planar or spatial (standard / modified DH) arm description.

    Planar arm: joint ``i`` turns about ``z`` at the tip of link ``i - 1`` (a prismatic
    joint slides along the link's ``x``); the body frame is the link frame. Standard DH
    (``Rz(theta) Tz(d) Tx(a) Rx(alpha)``): body ``i``'s frame is link frame ``i - 1`` turned
    by ``theta_i``; its inertial frame is ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` from there (the
    DH link frame ``i``). Modified DH (``Rx(alpha) Tx(a) Rz(theta) Tz(d)``): the body frame is
    the DH link frame. A prismatic DH joint moves ``d = q + offset`` (the description's
    ``d`` is 0) and turns by its constant ``theta``.

    The DH angles (``alpha``, ``theta``, ``offset``) within ``snap`` rad of a multiple of
    pi/2 become that multiple (:mod:`servogen.robots.angles`; 0: as written); the chain
    records what moved.

    Parameters
    ----------
    desc : PlanarArm or SpatialArm
        The description.
    snap : float
        The angle snapping tolerance (rad).

    Returns
    -------
    Chain
        The chain.
    """
    if isinstance(desc, PlanarArm):
        return _planar_chain(desc, Snapper(snap))
    if isinstance(desc, SpatialArm):
        return _dh_chain(desc, Snapper(snap))
    raise DescriptionError(f"cannot make a chain of {type(desc).__name__}: give a PlanarArm or SpatialArm")


def _planar_chain(desc: PlanarArm, snap: Snapper) -> Chain:
    joints = []
    prev = 0.0
    for i, L in enumerate(desc.links, 1):
        typ = L.joint
        inert = Inertial(L.m, (L.cx, L.cy, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, L.Izz))
        joints.append(Joint(f"joint{i}", typ, (Origin((prev, 0.0, 0.0)),), _Z if typ == "revolute" else _X,
                            inert, L.fv, L.fc, 0.0, tuple(L.zeros)))
        prev = L.length
    tx, ty = desc.target
    g = (0.0, -desc.g0 if desc.gravity else 0.0, 0.0)
    tip = (Origin((desc.links[-1].length, 0.0, 0.0)), Origin((tx, ty, 0.0)))
    return Chain(desc.name, tuple(joints), g, tip, PLANAR_FIELDS, True, desc.source, snap.tolerance)


def _dh_chain(desc: SpatialArm, snap: Snapper) -> Chain:
    joints = []
    std = desc.convention == "standard"
    after: tuple[Origin, ...] = ()           # standard DH: X_{i-1} = Tz(d) Tx(a) Rx(alpha)
    for i, L in enumerate(desc.links, 1):
        typ = L.joint
        alpha, off, theta = _snapped_angles(L, snap, f"links[{i}]")
        inert = Inertial(L.m, (L.cx, L.cy, L.cz), (L.Ixx, L.Ixy, L.Ixz, L.Iyy, L.Iyz, L.Izz))
        if std:
            if typ == "revolute":
                origin, offset = after, off
                frame = (Origin((L.a, 0.0, L.d), (alpha, 0.0, 0.0)),)
            else:                            # Rz(theta) then Tz(q + d), then Tx(a) Rx(alpha)
                origin, offset = after + (Origin(rpy=(0.0, 0.0, theta)),), off + L.d
                frame = (Origin((L.a, 0.0, 0.0), (alpha, 0.0, 0.0)),)
            inert = Inertial(inert.m, inert.com, inert.inertia, frame)
            after = frame
        else:                                # Rx(alpha) Tx(a) then Rz(q + theta) Tz(d)
            if typ == "revolute":
                origin = (Origin((L.a, 0.0, 0.0), (alpha, 0.0, 0.0)), Origin((0.0, 0.0, L.d)))
                offset = off
            else:
                origin = (Origin((L.a, 0.0, 0.0), (alpha, 0.0, 0.0)), Origin(rpy=(0.0, 0.0, theta)))
                offset = off + L.d
        joints.append(Joint(f"joint{i}", typ, origin, _Z, inert, L.fv, L.fc, offset, tuple(L.zeros)))
    g = (0.0, 0.0, -desc.g0 if desc.gravity else 0.0)
    tip = (after if std else ()) + (Origin(tuple(desc.target)),)
    return Chain(desc.name, tuple(joints), g, tip, SPATIAL_FIELDS, False, desc.source,
                 snap.tolerance, tuple(snap.snapped))

__all__ = [
    "PLANAR_ZEROABLE",
    "SPATIAL_ZEROABLE",
    "PlanarArm",
    "PlanarLink",
    "Robot",
    "SpatialArm",
    "SpatialLink",
    "chain_from_description",
    "check_inertia",
    "inertia_matrix",
]
