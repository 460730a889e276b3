"""Joint limits for excitation design: position range, speed, acceleration, torque.

Robot descriptions (TOML) carry no limits, so they come, in order of precedence, from
the command line (``--q-min/--q-max/--qd-max/--qdd-max/--tau-max``), from a URDF file's
``<limit lower upper velocity effort>`` (``--urdf FILE``, matched by joint name for
models generated from that URDF), and else from these defaults:

=============  ===================  ===========  ================
joint          position             speed        acceleration
=============  ===================  ===========  ================
revolute       ``[-pi, pi]`` rad    2 rad/s      10 rad/s^2
prismatic      ``[-0.2, 0.2]`` m    0.5 m/s      2 m/s^2
=============  ===================  ===========  ================

and no torque limit. The joint types come from the generated model's manifest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from servogen.errors import IdentificationError

if TYPE_CHECKING:
    from servogen.model.loader import Model

DEFAULTS = {
    "revolute": {"q_min": -math.pi, "q_max": math.pi, "qd_max": 2.0, "qdd_max": 10.0},
    "prismatic": {"q_min": -0.2, "q_max": 0.2, "qd_max": 0.5, "qdd_max": 2.0},
}


def joint_types(model: Model) -> tuple[str, ...]:
    """``"revolute"`` or ``"prismatic"`` per joint, from the model's manifest description.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    tuple of str
        One type per joint.
    """
    desc = model.manifest.get("description", {})
    if "chain" in desc:
        return tuple(j["type"] for j in desc["chain"]["joints"])
    return tuple(L.get("joint", "revolute") for L in desc.get("links", ()))


def joint_names(model: Model) -> tuple[str, ...]:
    """Joint names (a URDF chain's, else ``joint1..n``).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    tuple of str
        One name per joint.
    """
    desc = model.manifest.get("description", {})
    if "chain" in desc:
        return tuple(j["name"] for j in desc["chain"]["joints"])
    return tuple(f"joint{i}" for i in range(1, model.n + 1))


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits (arrays of shape ``(n,)``; ``tau_max`` may be ``inf``).

    Attributes
    ----------
    q_min, q_max : numpy.ndarray
        Position range (rad or m).
    qd_max : numpy.ndarray
        Speed limit.
    qdd_max : numpy.ndarray
        Acceleration limit.
    tau_max : numpy.ndarray
        Torque limit (N m or N; ``inf``: none).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self):
        arrs = {k: np.asarray(getattr(self, k), float).reshape(-1)
                for k in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max")}
        n = arrs["q_min"].size
        for k, v in arrs.items():
            if v.size != n:
                raise IdentificationError(f"limits: {k} has {v.size} values, expected {n} (one per joint)")
            if np.isnan(v).any():
                raise IdentificationError(f"limits: {k} = {v.tolist()} contains NaN")
            object.__setattr__(self, k, v)
        for k in ("qd_max", "qdd_max", "tau_max"):
            if (arrs[k] <= 0).any():
                raise IdentificationError(f"limits: {k} = {arrs[k].tolist()} must be positive")
        if not (arrs["q_min"] < arrs["q_max"]).all():
            j = int(np.argmin(arrs["q_max"] - arrs["q_min"]))
            raise IdentificationError(
                f"limits: joint {j + 1}: q_min = {arrs['q_min'][j]:g} must be below q_max = {arrs['q_max'][j]:g}")
        if not (np.isfinite(arrs["q_min"]).all() and np.isfinite(arrs["q_max"]).all()
                and np.isfinite(arrs["qd_max"]).all() and np.isfinite(arrs["qdd_max"]).all()):
            raise IdentificationError("limits: position, speed and acceleration limits must be finite")

    @property
    def n(self) -> int:
        return self.q_min.size

    def to_dict(self) -> dict[str, list[float]]:
        """The limits as lists (the ``[excitation]`` table's ``limits``).

        Returns
        -------
        dict
            Name -> list of float.
        """
        d = {k: getattr(self, k).tolist() for k in ("q_min", "q_max", "qd_max", "qdd_max")}
        if np.isfinite(self.tau_max).any():
            d["tau_max"] = [float(x) if np.isfinite(x) else 1e300 for x in self.tau_max]
        return d


def default_limits(types: Sequence[str]) -> JointLimits:
    """The defaults of the module docstring for these joint types.

    Parameters
    ----------
    types : sequence of str
        ``"revolute"`` or ``"prismatic"`` per joint.

    Returns
    -------
    JointLimits
        The limits.
    """
    rows = [DEFAULTS[t] for t in types]
    q_min, q_max, qd_max, qdd_max = (np.array([r[k] for r in rows])
                                     for k in ("q_min", "q_max", "qd_max", "qdd_max"))
    return JointLimits(q_min, q_max, qd_max, qdd_max, np.full(len(rows), np.inf))


def per_joint(text: str | float | Sequence[float], n: int, what: str) -> np.ndarray:
    """``"2"`` (every joint) or ``"2,2,3"`` (one per joint) as an array of ``n`` floats.

    Parameters
    ----------
    text : str, float or sequence
        The value(s).
    n : int
        The number of joints.
    what : str
        What they are, for the message.

    Returns
    -------
    numpy.ndarray
        ``n`` floats.
    """
    try:
        vals = [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise IdentificationError(f"{what} = {text!r}: expected a number or {n} comma-separated numbers") from None
    if len(vals) == 1:
        vals = vals * n
    if len(vals) != n:
        raise IdentificationError(f"{what} = {text!r}: expected 1 or {n} values (one per joint), got {len(vals)}")
    return np.array(vals)


def urdf_limits(path: str | Path, names: Sequence[str], base: JointLimits) -> JointLimits:
    """``base`` with the ``<limit>`` values of the URDF joints called ``names``, read by
    :func:`servogen.robots.urdf.urdf_limits` (the URDF reader's bounded, entity-free parse;
    a limit that is not a finite number is refused naming its joint).

    Parameters
    ----------
    path : str or Path
        The URDF file.
    names : sequence of str
        The chain's joint names.
    base : JointLimits
        The limits to start from.

    Returns
    -------
    JointLimits
        The limits.
    """
    from servogen.robots.urdf import urdf_limits as read_limits

    found = read_limits(path)
    vals = {k: getattr(base, k).copy() for k in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max")}
    hits = 0
    for i, nm in enumerate(names):
        lim = found.get(nm)
        if lim is None:
            continue
        hits += 1
        for v, key in ((lim.lower, "q_min"), (lim.upper, "q_max")):  # None: continuous
            if v is not None:
                vals[key][i] = v
        for v, key in ((lim.velocity, "qd_max"), (lim.effort, "tau_max")):
            if v is not None and v > 0:
                vals[key][i] = v
    if hits == 0:
        raise IdentificationError(f"URDF {str(path)!r} has no <limit> for any of the joints {', '.join(names)}")
    return JointLimits(**vals)


def resolve_limits(model: Model, urdf: str | Path | None = None, **overrides: Any) -> JointLimits:
    """The limits of :func:`default_limits`, then the URDF's, then ``overrides``
    (``q_min=..., qd_max=...``: a number, a per-joint sequence or a CLI string).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    urdf : str or Path, optional
        A URDF file with ``<limit>`` elements.
    **overrides : str, float or sequence of float
        Limit name -> value(s) (None: not changed).

    Returns
    -------
    JointLimits
        The limits.
    """
    lim = default_limits(joint_types(model))
    if urdf:
        lim = urdf_limits(urdf, joint_names(model), lim)
    changes = {}
    for k, v in overrides.items():
        if v is None:
            continue
        arr = per_joint(v, model.n, f"--{k.replace('_', '-')}") if isinstance(v, str) else \
            np.broadcast_to(np.asarray(v, float), (model.n,)).copy()
        changes[k] = arr
    return replace(lim, **changes) if changes else lim
