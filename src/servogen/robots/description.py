"""Robot descriptions as data: planar and spatial serial arms, validated on construction.

This module knows nothing of SymPy or CasADi. A description is an immutable value; its
``physical_vector()`` is the layout ``pi`` that every generated function takes.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from servogen.errors import DescriptionError

PLANAR_FIELDS = ("m", "cx", "cy", "Izz", "fv", "fc")
SPATIAL_FIELDS = ("m", "cx", "cy", "cz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz", "fv", "fc")
# Which physical fields may be declared structural zeros.
PLANAR_ZEROABLE = ("cx", "cy", "fv")
SPATIAL_ZEROABLE = ("cx", "cy", "cz", "Ixy", "Ixz", "Iyz", "fv")



def _where(robot: str, link: int | None, name: str) -> str:
    return f"robot {robot!r}" + (f", link {link}" if link is not None else "") + f", field {name!r}"


def _finite(robot, link, name, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DescriptionError(f"{_where(robot, link, name)}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise DescriptionError(f"{_where(robot, link, name)}: expected a finite number, got {value!r}")
    return v


def _nonneg(robot, link, name, value) -> float:
    v = _finite(robot, link, name, value)
    if v < 0:
        raise DescriptionError(f"{_where(robot, link, name)} = {v!r} is negative; it must be >= 0")
    return v


def _zeros(robot, link, zeros, allowed, values) -> tuple[str, ...]:
    zeros = tuple(zeros)
    for z in zeros:
        if z not in allowed:
            raise DescriptionError(
                f"{_where(robot, link, 'zeros')}: {z!r} cannot be a structural zero; "
                f"allowed: {', '.join(allowed)}"
            )
        if values[z] != 0.0:
            raise DescriptionError(
                f"{_where(robot, link, z)} = {values[z]!r} is declared a structural zero "
                f"(in 'zeros') but is not 0; set it to 0 or remove it from 'zeros'"
            )
    return tuple(sorted(set(zeros), key=allowed.index))


@dataclass(frozen=True)
class PlanarLink:
    """One link of a planar arm: length, mass, COM ``(cx, cy)`` in the link frame,
    inertia ``Izz`` about the COM, viscous ``fv`` and Coulomb ``fc`` friction.
    ``zeros`` lists structural zeros (e.g. ``("cy",)`` for a symmetric link)."""

    length: float
    m: float
    cx: float = 0.0
    cy: float = 0.0
    Izz: float = 0.0
    fv: float = 0.0
    fc: float = 0.0
    zeros: tuple[str, ...] = ()


@dataclass(frozen=True)
class SpatialLink:
    """One link of a spatial arm in DH form: ``a, alpha, d, offset`` (joint angle offset),
    mass, COM ``(cx, cy, cz)`` and inertia tensor about the COM, both in the link frame,
    and friction."""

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


def _check_inertia(robot, link, I: np.ndarray) -> None:
    w = np.linalg.eigvalsh(I)
    if w.min() <= 0:
        raise DescriptionError(
            f"robot {robot!r}, link {link}: inertia tensor about the COM is not positive "
            f"definite (eigenvalues {np.array2string(w, precision=4)}); check Ixx..Izz"
        )


class _Arm:
    """What planar and spatial arms share: layout of ``pi``, identity, common checks."""

    FIELDS: tuple[str, ...] = ()

    def _check_common(self, link_type, target_names) -> None:
        object.__setattr__(self, "links", tuple(self.links))
        if not self.name or not isinstance(self.name, str):
            raise DescriptionError(f"robot name must be a non-empty string, got {self.name!r}")
        if len(self.links) < 1:
            raise DescriptionError(f"robot {self.name!r}: needs at least one link, got 0")
        target = tuple(self.target)
        if len(target) != len(target_names):
            raise DescriptionError(
                f"{_where(self.name, None, 'target')}: expected [{', '.join(target_names)}], got {list(target)!r}"
            )
        object.__setattr__(self, "target", tuple(_finite(self.name, None, nm, t) for t, nm in zip(target, target_names)))
        object.__setattr__(self, "g0", _nonneg(self.name, None, "g0", self.g0))
        for i, L in enumerate(self.links, 1):
            if not isinstance(L, link_type):
                raise DescriptionError(
                    f"robot {self.name!r}, link {i}: expected a {link_type.__name__}, got {type(L).__name__}"
                )

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def field_names(self) -> tuple[str, ...]:
        return self.FIELDS

    def physical_vector(self) -> np.ndarray:
        """``pi``: per link the fields of :attr:`field_names`, links concatenated."""
        return np.array([getattr(L, k) for L in self.links for k in self.FIELDS], float)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["links"] = [{**ld, "zeros": list(ld["zeros"])} for ld in d["links"]]
        d["target"] = list(self.target)
        return d

    def digest(self) -> str:
        return description_hash(self)


@dataclass(frozen=True)
class PlanarArm(_Arm):
    """A planar serial arm of revolute joints (ALGORITHM.md §1).

    ``gravity`` True means a vertical plane with gravity ``(0, -g0)``; ``target`` is the
    offset ``(tx, ty)`` of the target from the tip of the last link, in its frame.
    """

    name: str
    links: tuple[PlanarLink, ...]
    gravity: bool = True
    g0: float = 9.81
    target: tuple[float, float] = (0.0, 0.0)
    source: str = ""
    kind: str = field(default="planar", init=False)

    def __post_init__(self):
        self._check_common(PlanarLink, ("tx", "ty"))
        for i, L in enumerate(self.links, 1):
            if _finite(self.name, i, "length", L.length) <= 0:
                raise DescriptionError(f"{_where(self.name, i, 'length')} = {L.length!r} must be > 0")
            vals = {k: _finite(self.name, i, k, getattr(L, k)) for k in PLANAR_FIELDS}
            for k in ("m", "fv", "fc"):
                _nonneg(self.name, i, k, vals[k])
            if vals["Izz"] <= 0:
                raise DescriptionError(f"{_where(self.name, i, 'Izz')} = {vals['Izz']!r} must be > 0 (inertia about the COM)")
            _zeros(self.name, i, L.zeros, PLANAR_ZEROABLE, vals)

    FIELDS = PLANAR_FIELDS


@dataclass(frozen=True)
class SpatialArm(_Arm):
    """A spatial serial arm of revolute joints in standard or modified DH.

    Gravity acts along ``-z`` of the base frame with magnitude ``g0`` (0 or
    ``gravity=False`` turns it off). ``target`` is the target offset in the last link frame.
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
        self._check_common(SpatialLink, ("tx", "ty", "tz"))
        if self.convention not in ("standard", "modified"):
            raise DescriptionError(
                f"{_where(self.name, None, 'convention')} = {self.convention!r}; use 'standard' or 'modified'"
            )
        for i, L in enumerate(self.links, 1):
            for k in ("a", "alpha", "d", "offset"):
                _finite(self.name, i, k, getattr(L, k))
            vals = {k: _finite(self.name, i, k, getattr(L, k)) for k in SPATIAL_FIELDS}
            for k in ("m", "fv", "fc"):
                _nonneg(self.name, i, k, vals[k])
            _check_inertia(self.name, i, inertia_matrix(L))
            _zeros(self.name, i, L.zeros, SPATIAL_ZEROABLE, vals)

    FIELDS = SPATIAL_FIELDS


def inertia_matrix(L: SpatialLink) -> np.ndarray:
    """The 3×3 inertia tensor about the COM of a spatial link."""
    return np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]], float)


def description_hash(robot) -> str:
    """SHA-256 of the canonical JSON of a description (its identity for caching)."""
    text = json.dumps(robot.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


Robot = PlanarArm | SpatialArm
