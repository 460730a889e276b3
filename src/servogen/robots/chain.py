"""A serial kinematic chain: the one form every robot description maps onto.

Planar arms, spatial arms in standard or modified DH and URDF files all become a
:class:`Chain`: per joint its type, the fixed transform from the parent body frame to the
joint frame (URDF's ``<origin xyz rpy>``), the joint axis in the joint frame, and the
inertial parameters of the body it moves; plus gravity in the base frame and the target
(tip) offset. The recursive dynamics of :mod:`servogen.derive.recursive` work on this.

Conventions (URDF's): a transform ``Origin(xyz, rpy)`` is ``Trans(xyz) Rz(y) Ry(p) Rx(r)``;
a sequence of origins is composed left to right. Joint ``i`` moves body ``i`` by
``Rot(axis, q_i + offset)`` (revolute) or ``Trans(axis (q_i + offset))`` (prismatic) after
its origin. A body's inertial parameters are given in its *inertial frame* (``frame``,
relative to the body frame; the identity unless set): mass, centre of mass in that frame,
inertia tensor about the centre of mass in that frame's axes. The standard parameters
(first moments, inertias about a frame origin) that the dynamics are linear in are taken
about the inertial frame, so a DH link keeps its textbook parameters.

``fields`` is the layout of the physical vector ``pi`` per joint (what the generated
functions take); fields a layout lacks (a planar arm's ``cz, Ixx, ...``) are zero, and
``zeros`` per joint lists the fields that are structural zeros.

This module knows nothing of SymPy, CasADi or file formats; numbers stay as given (the
derivation makes them exact).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol

from servogen.errors import DescriptionError


class _HasDict(Protocol):
    def to_dict(self) -> dict: ...

SPATIAL_FIELDS = ("m", "cx", "cy", "cz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "fv", "fc")
PLANAR_FIELDS = ("m", "cx", "cy", "Izz", "fv", "fc")
JOINT_TYPES = ("revolute", "prismatic")


@dataclass(frozen=True)
class Origin:
    """``Trans(xyz) Rz(rpy[2]) Ry(rpy[1]) Rx(rpy[0])`` (URDF ``<origin>``).

    Attributes
    ----------
    xyz : tuple of float
        Translation (m).
    rpy : tuple of float
        Roll, pitch, yaw (rad).
    """

    xyz: tuple[float, ...] = (0.0, 0.0, 0.0)   # three numbers (checked)
    rpy: tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "xyz", _vec3(self.xyz, "origin xyz"))
        object.__setattr__(self, "rpy", _vec3(self.rpy, "origin rpy"))

    @property
    def is_identity(self) -> bool:
        return self.xyz == (0.0, 0.0, 0.0) and self.rpy == (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Inertial:
    """Inertial parameters of one body, in its inertial frame ``frame`` (origins relative
    to the body frame, composed left to right; empty = the body frame).

    ``com`` is the centre of mass and ``inertia = (ixx, ixy, ixz, iyy, iyz, izz)`` the
    tensor about the centre of mass, both in the inertial frame. From URDF: ``frame = ()``,
    ``com`` the ``<inertial><origin xyz>`` and the tensor turned into the body axes (or
    ``frame = (Origin(rpy=...),)`` and ``com`` in that rotated frame).

    Attributes
    ----------
    m : float
        Mass (kg).
    com : tuple of float
        Centre of mass (m).
    inertia : tuple of float
        ``(ixx, ixy, ixz, iyy, iyz, izz)`` about the centre of mass (kg m²).
    frame : tuple of Origin
        The inertial frame.
    """

    m: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6
    frame: tuple[Origin, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "com", _vec3(self.com, "com"))
        vals = tuple(float(v) for v in self.inertia)
        if len(vals) != 6:
            raise DescriptionError(f"inertia must be (ixx, ixy, ixz, iyy, iyz, izz), got {self.inertia!r}")
        object.__setattr__(self, "inertia", vals)
        object.__setattr__(self, "frame", _origins(self.frame))

    def values(self) -> dict[str, float]:
        """The physical fields by name (``m, cx, cy, cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz``).

        Returns
        -------
        dict
            Field -> value.
        """
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        return {"m": float(self.m), "cx": self.com[0], "cy": self.com[1], "cz": self.com[2],
                "Ixx": ixx, "Ixy": ixy, "Ixz": ixz, "Iyy": iyy, "Iyz": iyz, "Izz": izz}


@dataclass(frozen=True)
class Joint:
    """One joint and the body it moves.

    ``origin``: fixed transform from the parent body frame to the joint frame (one
    :class:`Origin` or a sequence composed left to right). ``axis``: unit vector in the
    joint frame. ``offset``: added to the joint variable (DH ``theta`` / ``d`` offsets).
    ``zeros``: physical fields of this joint that are structural zeros.

    Attributes
    ----------
    name : str
        The joint's name.
    type : {"revolute", "prismatic"}
        Its type.
    origin : tuple of Origin
        The fixed transform from the parent body frame.
    axis : tuple of float
        The unit axis in the joint frame.
    inertial : Inertial
        The moving body's inertial parameters.
    fv, fc : float
        Viscous and Coulomb friction.
    offset : float
        Added to the joint variable.
    zeros : tuple of str
        Structural zeros.
    """

    name: str
    type: str
    origin: tuple[Origin, ...]
    axis: tuple[float, float, float]
    inertial: Inertial
    fv: float = 0.0
    fc: float = 0.0
    offset: float = 0.0
    zeros: tuple[str, ...] = ()

    def __post_init__(self):
        if self.type not in JOINT_TYPES:
            raise DescriptionError(f"joint {self.name!r}: type {self.type!r}; use 'revolute' or 'prismatic'")
        object.__setattr__(self, "origin", _origins(self.origin))
        ax = _vec3(self.axis, f"joint {self.name!r} axis")
        norm = math.sqrt(sum(a * a for a in ax))
        if not abs(norm - 1.0) < 1e-9:
            raise DescriptionError(f"joint {self.name!r}: axis {ax!r} must be a unit vector (norm {norm:.6g})")
        object.__setattr__(self, "axis", ax)
        object.__setattr__(self, "zeros", tuple(self.zeros))

    def values(self) -> dict[str, float]:
        """Every physical field of this joint by name (spatial layout).

        Returns
        -------
        dict
            Field -> value.
        """
        return {**self.inertial.values(), "fv": float(self.fv), "fc": float(self.fc)}


@dataclass(frozen=True)
class Chain:
    """A serial chain of joints from the base to the tip.

    ``gravity``: gravity acceleration vector in the base frame (m/s^2). ``tip``: the
    target's transform from the last body frame (origins composed left to right).
    ``fields``: the physical vector layout per joint (``SPATIAL_FIELDS`` or
    ``PLANAR_FIELDS``). ``planar``: motion in the base x-y plane (target is 2-D).
    ``snap_tolerance``, ``snapped``: the angle snapping applied when the chain was built
    (:mod:`servogen.robots.angles`; 0 and none for a chain built by hand). ``command``: the
    ``servogen generate`` line that rebuilds it (for the generated files; not compared).

    Attributes
    ----------
    name : str
        The robot's name.
    joints : tuple of Joint
        Base to tip.
    gravity : tuple of float
        Gravity in the base frame (m/s²).
    tip : tuple of Origin
        The target's transform from the last body frame.
    fields : tuple of str
        The physical vector's layout per joint.
    planar : bool
        Motion in the base x-y plane.
    source : str
        Where the chain came from.
    snap_tolerance : float
        The angle snapping applied (rad).
    snapped : tuple of str
        The angles it changed.
    command : str
        The ``servogen generate`` line that rebuilds it.
    """

    name: str
    joints: tuple[Joint, ...]
    gravity: tuple[float, ...] = (0.0, 0.0, -9.81)   # three numbers (checked)
    tip: tuple[Origin, ...] = ()
    fields: tuple[str, ...] = SPATIAL_FIELDS
    planar: bool = False
    source: str = ""
    snap_tolerance: float = 0.0
    snapped: tuple[str, ...] = ()
    command: str = field(default="", compare=False)

    def __post_init__(self):
        object.__setattr__(self, "joints", tuple(self.joints))
        if not self.joints:
            raise DescriptionError(f"chain {self.name!r}: needs at least one joint")
        object.__setattr__(self, "gravity", _vec3(self.gravity, "gravity"))
        object.__setattr__(self, "tip", _origins(self.tip))
        object.__setattr__(self, "fields", tuple(self.fields))
        object.__setattr__(self, "snap_tolerance", float(self.snap_tolerance))
        object.__setattr__(self, "snapped", tuple(self.snapped))
        for j in self.joints:
            bad = [z for z in j.zeros if z not in self.fields]
            if bad:
                raise DescriptionError(f"chain {self.name!r}, joint {j.name!r}: zeros {bad} not in fields {self.fields}")

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.joints)

    def replace(self, **changes: Any) -> Chain:
        """A copy with ``changes`` (:func:`dataclasses.replace`; a description's
        ``replace`` does the same).

        Parameters
        ----------
        **changes
            New values of fields.

        Returns
        -------
        Chain
            The copy.
        """
        return replace(self, **changes)

    @property
    def kind(self) -> str:
        """``"planar"`` or ``"spatial"`` (the description kinds' word)."""
        return "planar" if self.planar else "spatial"

    @property
    def field_names(self) -> tuple[str, ...]:
        """The physical fields per joint (as a description's ``field_names``)."""
        return self.fields

    def physical_vector(self) -> list[float]:
        """``pi``: per joint the values of :attr:`fields`, joints concatenated.

        Returns
        -------
        list of float
            ``pi``.
        """
        return [j.values()[k] for j in self.joints for k in self.fields]

    def to_dict(self) -> dict:
        """``{"chain": ...}``: the chain as JSON data, without its ``command`` (what a
        generated manifest records as its description; :func:`description_hash`).

        Returns
        -------
        dict
            ``{"chain": ...}``.
        """
        d = asdict(self)
        d.pop("command", None)
        return json.loads(json.dumps({"chain": d}))

    def digest(self) -> str:
        """The chain's identity for caching: :func:`description_hash`.

        Returns
        -------
        str
            A SHA-256 hexadecimal digest.
        """
        return description_hash(self)


def description_hash(robot: Chain | _HasDict) -> str:
    """SHA-256 of the canonical JSON of a description's or a chain's ``to_dict()`` (its
    identity for caching).

    Parameters
    ----------
    robot : Chain, PlanarArm or SpatialArm
        The chain or description.

    Returns
    -------
    str
        The hexadecimal digest.
    """
    text = json.dumps(robot.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _vec3(v, what) -> tuple[float, float, float]:
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise DescriptionError(f"{what}: expected three numbers, got {v!r}") from None
    if len(t) != 3 or not all(math.isfinite(x) for x in t):
        raise DescriptionError(f"{what}: expected three finite numbers, got {v!r}")
    return t


def _origins(o) -> tuple[Origin, ...]:
    if isinstance(o, Origin):
        return (o,)
    out = tuple(o)
    if not all(isinstance(x, Origin) for x in out):
        raise DescriptionError(f"expected an Origin or a sequence of Origins, got {o!r}")
    return tuple(x for x in out if not x.is_identity)


__all__ = [
    "JOINT_TYPES",
    "PLANAR_FIELDS",
    "SPATIAL_FIELDS",
    "Chain",
    "Inertial",
    "Joint",
    "Origin",
    "description_hash",
]
