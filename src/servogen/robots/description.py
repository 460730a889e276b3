"""Robot descriptions as data: planar and spatial serial arms, validated on construction.

This module knows nothing of SymPy or CasADi. A description is an immutable value; its
``physical_vector()`` is the layout ``pi`` that every generated function takes. The
checks themselves live in :mod:`servogen.robots.schema` (pydantic models of the file
format); constructing a dataclass runs them on the dataclass's own dictionary.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from servogen.errors import DescriptionError
from servogen.robots.chain import description_hash
from servogen.robots.schema import (
    PLANAR_FIELDS,
    PLANAR_ZEROABLE,
    SPATIAL_FIELDS,
    SPATIAL_ZEROABLE,
    validate,
)


@dataclass(frozen=True)
class PlanarLink:
    """One link of a planar arm: length, mass, COM ``(cx, cy)`` in the link frame,
    inertia ``Izz`` about the COM, viscous ``fv`` and Coulomb ``fc`` friction.
    ``zeros`` lists structural zeros (e.g. ``("cy",)`` for a symmetric link).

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

    length: float
    m: float
    cx: float = 0.0
    cy: float = 0.0
    Izz: float = 0.0
    fv: float = 0.0
    fc: float = 0.0
    zeros: tuple[str, ...] = ()
    joint: str = "revolute"


@dataclass(frozen=True)
class SpatialLink:
    """One link of a spatial arm in DH form: ``a, alpha, d, offset`` (joint angle offset),
    mass, COM ``(cx, cy, cz)`` and inertia tensor about the COM, both in the link frame,
    and friction.

    ``joint = "prismatic"``: the DH distance is the joint variable, ``d = q_i + offset``
    (the field ``d`` stays 0) and ``theta`` is the constant DH angle.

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

    a: float
    alpha: float
    d: float
    m: float
    offset: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    cz: float = 0.0
    Ixx: float = 0.0
    Ixy: float = 0.0
    Ixz: float = 0.0
    Iyy: float = 0.0
    Iyz: float = 0.0
    Izz: float = 0.0
    fv: float = 0.0
    fc: float = 0.0
    zeros: tuple[str, ...] = ()
    joint: str = "revolute"
    theta: float = 0.0


class _Arm:
    """What planar and spatial arms share: layout of ``pi``, identity, common checks."""

    FIELDS: tuple[str, ...] = ()
    # declared by the dataclasses below (annotations only: not fields of this mixin)
    name: str
    links: tuple
    kind: str
    target: tuple

    def _check(self, link_type) -> None:
        """Validate with the file-format schema (the same checks as a TOML file) and
        normalise ``links``, ``target``, ``g0`` and ``zeros``."""
        object.__setattr__(self, "links", tuple(self.links))
        if not self.name or not isinstance(self.name, str):
            raise DescriptionError(f"robot name must be a non-empty string, got {self.name!r}")
        for i, L in enumerate(self.links, 1):
            if not isinstance(L, link_type):
                raise DescriptionError(
                    f"robot {self.name!r}, link {i}: expected a {link_type.__name__}, got {type(L).__name__}"
                )
        spec = validate(self.to_dict(), origin=f"robot {self.name!r}")
        object.__setattr__(self, "target", tuple(spec.target))
        object.__setattr__(self, "g0", spec.g0)
        allowed = PLANAR_ZEROABLE if self.kind == "planar" else SPATIAL_ZEROABLE
        links = tuple(
            L if L.zeros == (z := tuple(sorted(set(L.zeros), key=allowed.index)))
            else replace(L, zeros=z)
            for L in self.links
        )
        object.__setattr__(self, "links", links)

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def field_names(self) -> tuple[str, ...]:
        return self.FIELDS

    def physical_vector(self) -> np.ndarray:
        """``pi``: per link the fields of :attr:`field_names`, links concatenated."""
        return np.array([getattr(L, k) for L in self.links for k in self.FIELDS], float)

    @property
    def joint_types(self) -> tuple[str, ...]:
        """``"revolute"`` or ``"prismatic"`` per joint, base to tip."""
        return tuple(L.joint for L in self.links)

    def to_dict(self) -> dict:
        """The TOML layout. Revolute links omit ``joint`` (and spatial ones ``theta``), so
        descriptions of revolute arms keep the identity they had before prismatic joints."""
        d = asdict(self)  # type: ignore[call-overload]  # (a dataclass subclass)
        links = []
        for ld in d["links"]:
            ld = {**ld, "zeros": list(ld["zeros"])}
            if ld.get("joint") == "revolute":
                ld.pop("joint")
                if ld.get("theta") == 0.0:
                    ld.pop("theta", None)
            links.append(ld)
        d["links"] = links
        d["target"] = list(self.target)
        return d

    def digest(self) -> str:
        return description_hash(self)


@dataclass(frozen=True)
class PlanarArm(_Arm):
    """A planar serial arm of revolute and prismatic joints.

    ``gravity`` True means a vertical plane with gravity ``(0, -g0)``; ``target`` is the
    offset ``(tx, ty)`` of the target from the tip of the last link, in its frame.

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
    """

    name: str
    links: tuple[PlanarLink, ...]
    gravity: bool = True
    g0: float = 9.81
    target: tuple[float, float] = (0.0, 0.0)
    source: str = ""
    kind: str = field(default="planar", init=False)

    def __post_init__(self):
        self._check(PlanarLink)

    FIELDS = PLANAR_FIELDS


@dataclass(frozen=True)
class SpatialArm(_Arm):
    """A spatial serial arm of revolute and prismatic joints in standard or modified DH.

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
    """

    name: str
    links: tuple[SpatialLink, ...]
    convention: str = "standard"
    gravity: bool = True
    g0: float = 9.81
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = ""
    kind: str = field(default="spatial", init=False)

    def __post_init__(self):
        self._check(SpatialLink)

    FIELDS = SPATIAL_FIELDS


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
