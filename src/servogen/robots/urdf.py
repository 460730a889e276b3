"""URDF input: the serial chain from a base link to a tip link of a URDF file.

Parsed with yourdfpy (no hand-written XML handling); the chain is built from the joint
origins and axes directly, without any DH conversion:

- every ``<origin xyz rpy>`` is taken as written (the numbers of the file, not recovered
  from a matrix), composed as the URDF specification says: ``Trans(xyz) Rz(y) Ry(p) Rx(r)``;
  its angles within the snapping tolerance of a multiple of pi/2 become that multiple
  (:mod:`servogen.robots.angles`; the chain records which), before anything is built
  from them, so the chain's frames and the merged inertias use the same angles;

- revolute and continuous joints become revolute joints, prismatic ones prismatic;
- fixed joints on the path compose into the next joint's origin (or the tip);
- every link rigidly attached to a chain body — by fixed joints, or by movable joints off
  the chain, which are held at zero — is merged into that body: masses add, the centre of
  mass is the mass-weighted mean, inertias are rotated into the body frame and moved to
  the common centre of mass (parallel axes); this is what Pinocchio's
  ``buildReducedModel`` does with the held joints;
- ``<dynamics damping friction>`` become ``fv`` and ``fc``;
- gravity acts along ``-z`` of the base link unless given.

Links above the base (and their other branches) are fixed to the ground and ignored.

This module knows nothing of SymPy or CasADi; it only maps a file to a
:class:`~servogen.robots.chain.Chain`. Every problem is one :class:`DescriptionError`
(or :class:`InputFileError` for a file that is not UTF-8 XML) naming the file and the
link or joint.
"""

from __future__ import annotations

import math
import re
import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from servogen.errors import DescriptionError, InputFileError
from servogen.robots.angles import SNAP_TOLERANCE, Snapper, snap_option
from servogen.robots.chain import SPATIAL_FIELDS, Chain, Inertial, Joint, Origin
from servogen.robots.description import check_inertia
from servogen.util.names import check_name

MOVABLE = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}
SUPPORTED = ("revolute", "continuous", "prismatic", "fixed")


@dataclass
class _Body:
    """A rigid body being assembled: mass, first moment and inertia about its frame origin,
    all in the body frame."""

    m: float = 0.0
    mc: np.ndarray | Any = None      # m * com (zeros when not given)
    I_o: np.ndarray | Any = None     # inertia about the body frame's origin

    def __post_init__(self):
        self.mc = np.zeros(3) if self.mc is None else self.mc
        self.I_o = np.zeros((3, 3)) if self.I_o is None else self.I_o

    def add(self, T: np.ndarray, inertial, T_origin: np.ndarray, where: str) -> None:
        """Add a link's ``<inertial>`` (its ``<origin>`` ``T_origin``) whose link frame is at
        ``T`` in the body frame."""
        if inertial is None:
            return
        m = _float(inertial.mass if inertial.mass is not None else 0.0, f"{where}: <mass value>")
        if m < 0:
            raise DescriptionError(f"{where}: <mass value> = {m!r} is negative; allowed: >= 0")
        T_i = T @ T_origin
        R, c = T_i[:3, :3], T_i[:3, 3]
        I_c = np.asarray(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), float)
        if I_c.shape != (3, 3) or not np.all(np.isfinite(I_c)):
            raise DescriptionError(f"{where}: <inertia> must be six finite numbers, got {I_c.tolist()!r}")
        try:
            check_inertia(I_c)
        except ValueError as e:
            raise DescriptionError(f"{where}: <inertia>: {e}") from None
        self.m += m
        self.mc = self.mc + m * c
        self.I_o = self.I_o + R @ I_c @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))

    def inertial(self) -> Inertial:
        c = self.mc / self.m if self.m > 0 else np.zeros(3)
        I_c = self.I_o - self.m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axes back
        I_c = (I_c + I_c.T) / 2
        return Inertial(self.m, tuple(_clean(c)),
                        tuple(_clean([I_c[0, 0], I_c[0, 1], I_c[0, 2], I_c[1, 1], I_c[1, 2], I_c[2, 2]])))


def _clean(v, digits: int = 15):
    """Floats rounded to ``digits`` significant digits (merging leaves 1e-17 dust that
    would otherwise become huge exact rationals), exact zeros kept."""
    return [float(f"{x:.{digits}g}") if x != 0 else 0.0 for x in np.asarray(v, float).ravel()]


def _written(element, what: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``(xyz, rpy)`` of the ``<origin>`` child of ``element`` as the file writes them
    (absent: zeros, as in the URDF specification)."""
    o = None if element is None else element.find("origin")
    if o is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    out = []
    for key in ("xyz", "rpy"):
        parts = (o.get(key) or "0 0 0").split()
        if len(parts) != 3:
            raise DescriptionError(f"{what} {key}={o.get(key)!r}: expected three numbers")
        out.append(tuple(_float(x, f"{what} {key}") for x in parts))
    return out[0], out[1]


def _matrix_of(o: Origin) -> np.ndarray:
    """The homogeneous transform of one origin: ``Trans(xyz) Rz(y) Ry(p) Rx(r)``."""
    (r, p, y), T = o.rpy, np.eye(4)
    cr, sr, cp, sp_, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp_], [0.0, 1.0, 0.0], [-sp_, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = o.xyz
    return T


def _c_name(name: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_]", "_", name or "robot")
    return out if not out[0].isdigit() else "_" + out


MAX_URDF_BYTES = 8 * 2**20
"""Largest URDF file read (8 MiB: a robot's URDF without meshes is kilobytes)."""
MAX_ELEMENTS = 2000
"""Most ``<link>`` and most ``<joint>`` elements a URDF may have."""
MAX_CHAIN_JOINTS = 12
"""Most movable joints on the chain from base to tip (derivation grows fast with it)."""
MAX_DEPTH = 2000
"""Deepest path of links from a root (fixed links included)."""


def _read(path) -> tuple[str, str]:
    path = Path(path)
    origin = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_URDF_BYTES and path.is_file():
            raise InputFileError(f"URDF {origin!r} has {size} bytes, more than the "
                                 f"{MAX_URDF_BYTES} servogen reads; give the URDF of one robot "
                                 "(meshes stay in their own files)")
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputFileError(f"URDF {origin!r} is a folder, not a file") from None
    except OSError as e:
        raise InputFileError(f"URDF {origin!r} cannot be read: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputFileError(f"URDF {origin!r} is not UTF-8 text (byte {e.start}); give a URDF (XML) file") from None
    return origin, text


def _parse(origin: str, text: str):
    import yourdfpy
    from lxml import etree

    # one strict parse, no entity expanded, nothing fetched; yourdfpy's own loader would
    # re-parse a failing file with a recovering parser and report something else
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             remove_blank_text=True, huge_tree=False)
    try:
        root = etree.fromstring(text.encode(), parser)
    except etree.XMLSyntaxError as e:
        raise InputFileError(f"URDF {origin!r} is not XML: {e}") from None
    if root.getroottree().docinfo.internalDTD is not None:
        raise InputFileError(f"URDF {origin!r} declares a DTD (<!DOCTYPE ... [...]>): servogen "
                             "expands no XML entities; remove the DOCTYPE")
    if root.tag != "robot":
        raise InputFileError(f"URDF {origin!r} is not a URDF file: its root element is <{root.tag}>, not <robot>")
    for tag in ("link", "joint"):
        n = sum(1 for _ in root.iterchildren(tag))
        if n > MAX_ELEMENTS:
            raise DescriptionError(f"URDF {origin!r} has {n} <{tag}> elements, more than the "
                                   f"{MAX_ELEMENTS} servogen accepts")
    etree.strip_tags(root, etree.Comment)
    try:
        robot = yourdfpy.URDF._parse_robot(xml_element=root)
    except (ValueError, TypeError, AttributeError, KeyError, IndexError) as e:
        raise DescriptionError(f"URDF {origin!r} cannot be parsed: {type(e).__name__}: {e}") from None
    return robot, root


def _float(x, what) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise DescriptionError(f"{what}: expected a number, got {x!r}") from None
    if not math.isfinite(v):
        raise DescriptionError(f"{what}: expected a finite number, got {x!r}")
    return v


def load_urdf(path: str | Path, base: str, tip: str, name: str | None = None,
              gravity: Sequence[float] | None = None,
              g0: float = 9.81, snap: float = SNAP_TOLERANCE) -> Chain:
    """The chain from ``base`` to ``tip`` of a URDF file.

    Parameters
    ----------
    path : str or Path
        The URDF file (meshes are not loaded).
    base, tip : str
        Link names: the fixed base and the last body; the tip link's frame is the target.
    name : str, optional
        The model name (a C identifier); default: the URDF's robot name made one.
    gravity : sequence of 3 floats, optional
        Gravity acceleration in the base frame; default ``(0, 0, -g0)``.
    g0 : float
        The gravity acceleration used for the default ``gravity`` (m/s²).
    snap : float, optional
        Angles of ``<origin rpy>`` within ``snap`` rad of a multiple of pi/2 become that
        multiple (default :data:`~servogen.robots.angles.SNAP_TOLERANCE`, 1e-4; 0: as
        written). The chain lists them in ``snapped``.

    Returns
    -------
    Chain
        Give it to :func:`servogen.model.generate.generate` like a description.

    NumPy's overflow warnings are kept from the terminal; every number of the chain is
    checked finite instead (absurd ``1e308`` values overflow when frames and inertias are
    combined).

    Raises
    ------
    InputFileError
        The file cannot be read, is not UTF-8 or not XML.
    DescriptionError
        A missing link, a closed loop, a mimic or unsupported joint on the chain, no chain
        from ``base`` to ``tip``, a bad number.
    """
    with np.errstate(all="ignore"):
        chain = _load_urdf(path, base, tip, name, gravity, g0, snap)
    _check_finite(chain, f"URDF {str(path)!r}")
    return chain


@dataclass(frozen=True)
class JointLimit:
    """A URDF joint's ``<limit lower upper velocity effort>`` (``None``: not written).

    Attributes
    ----------
    lower, upper : float or None
        The position range.
    velocity : float or None
        The speed limit.
    effort : float or None
        The torque (force) limit.
    """

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None


def urdf_limits(path: str | Path) -> dict[str, JointLimit]:
    """The ``<limit>`` of every joint of a URDF file that writes one, by joint name.

    Parameters
    ----------
    path : str or Path
        The URDF file, read and parsed as :func:`load_urdf` does (bounded, no entities).

    Returns
    -------
    dict of str to JointLimit
        Joints without ``<limit>`` are absent; a continuous joint's ``lower``/``upper``
        are ``None`` (it has no position range).

    Raises
    ------
    InputFileError, DescriptionError
        As :func:`load_urdf`; a limit that is not a finite number is a
        :class:`DescriptionError` naming the joint.
    """
    origin, text = _read(path)
    _, root = _parse(origin, text)
    out = {}
    for j in root.iterchildren("joint"):
        lim = j.find("limit")
        if lim is None:
            continue
        name = j.get("name")
        vals: dict[str, float | None] = {}
        for attr in ("lower", "upper", "velocity", "effort"):
            v = lim.get(attr)
            if v is None or (attr in ("lower", "upper") and j.get("type") == "continuous"):
                vals[attr] = None
            else:
                vals[attr] = _float(v, f"URDF {origin!r}: joint {name!r} <limit {attr}>")
        out[name] = JointLimit(**vals)
    return out


def _check_finite(chain: Chain, where: str) -> None:
    for j in chain.joints:
        parts = {"origin": [v for o in j.origin for v in (*o.xyz, *o.rpy)], "axis": j.axis,
                 "inertial": [j.inertial.m, *j.inertial.com, *j.inertial.inertia]}
        for what, vals in parts.items():
            if not all(math.isfinite(v) for v in vals):
                raise DescriptionError(
                    f"{where}: joint {j.name!r}: its {what} is not finite once the frames and "
                    "inertias are combined (numbers too large to compute with); use SI values")
    if not all(math.isfinite(v) for o in chain.tip for v in (*o.xyz, *o.rpy)):
        raise DescriptionError(f"{where}: the tip frame is not finite once the frames are "
                               "combined (numbers too large to compute with); use SI values")


def _load_urdf(path, base: str, tip: str, name: str | None = None, gravity=None,
               g0: float = 9.81, snap: float = SNAP_TOLERANCE) -> Chain:
    """The body of :func:`load_urdf`."""
    snapper = Snapper(snap)
    origin, text = _read(path)
    robot, root = _parse(origin, text)
    where = f"URDF {origin!r}"
    links = {L.name: L for L in robot.links}
    if not links:
        raise DescriptionError(f"{where}: no <link> elements")
    for j in robot.joints:
        for role in ("parent", "child"):
            ln = getattr(j, role)
            if ln not in links:
                raise DescriptionError(f"{where}: joint {j.name!r} names {role} link {ln!r}, which is not defined")
    parent_joint: dict[str, Any] = {}
    for j in robot.joints:
        if j.child in parent_joint:
            raise DescriptionError(
                f"{where}: closed loop: link {j.child!r} is the child of joints "
                f"{parent_joint[j.child].name!r} and {j.name!r} (a URDF must be a tree)")
        parent_joint[j.child] = j
    children: dict[str, list] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    roots = [ln for ln in links if ln not in parent_joint]
    if not roots:
        raise DescriptionError(f"{where}: closed loop: every link has a parent joint (no root link)")
    for ln in (base, tip):
        if ln not in links:
            raise DescriptionError(f"{where}: no link {ln!r}; links: {', '.join(links)}")
    # the path tip -> base through parent joints
    path_joints, ln, seen = [], tip, set()
    while ln != base:
        if ln in seen:
            raise DescriptionError(f"{where}: closed loop through link {ln!r}")
        seen.add(ln)
        j = parent_joint.get(ln)
        if j is None:
            raise DescriptionError(
                f"{where}: no chain from {base!r} to {tip!r}: {tip!r} is not below {base!r} "
                f"(its root is {ln!r})")
        path_joints.append(j)
        ln = j.parent
    path_joints.reverse()
    if base == tip:
        raise DescriptionError(f"{where}: base and tip are the same link {base!r}")
    for j in path_joints:
        if j.type not in SUPPORTED:
            raise DescriptionError(
                f"{where}: joint {j.name!r} on the chain is {j.type!r}; supported: {', '.join(SUPPORTED)}")
        if j.mimic is not None:
            raise DescriptionError(
                f"{where}: joint {j.name!r} on the chain mimics {j.mimic.joint!r}; mimic joints are not "
                "supported on the chain (choose a tip before it)")
    movable = [j for j in path_joints if j.type in MOVABLE]
    if not movable:
        raise DescriptionError(f"{where}: the chain from {base!r} to {tip!r} has no movable joint")
    chain_joints = {j.name for j in movable}
    joint_xml = {j.name: e for j, e in zip(robot.joints, root.findall("joint"))}  # names are unique
    link_xml = {L.name: e for L, e in zip(robot.links, root.findall("link"))}
    frames: dict[str, Origin] = {}

    def frame(j) -> Origin:
        """Joint ``j``'s ``<origin>`` as written, its angles snapped (once per joint)."""
        if j.name not in frames:
            xyz, rpy = _written(joint_xml.get(j.name), f"{where}: joint {j.name!r} <origin>")
            frames[j.name] = Origin(xyz, snapper.rpy(rpy, f"joint {j.name!r} origin"))
        return frames[j.name]

    def inertial_origin(link_name: str) -> np.ndarray:
        el = link_xml.get(link_name)
        xyz, rpy = _written(None if el is None else el.find("inertial"),
                            f"{where}: link {link_name!r} <inertial><origin>")
        return _matrix_of(Origin(xyz, snapper.rpy(rpy, f"link {link_name!r} inertial origin")))

    if len(movable) > MAX_CHAIN_JOINTS:
        raise DescriptionError(
            f"{where}: the chain from {base!r} to {tip!r} has {len(movable)} movable joints, "
            f"more than the {MAX_CHAIN_JOINTS} servogen derives; choose a nearer tip")

    def attached(link_name: str, T: np.ndarray, body: _Body) -> None:
        """Merge ``link_name`` (at ``T`` in the body frame) and everything rigidly hung on
        it into ``body``: fixed joints, and movable joints off the chain held at zero (their
        origin only); the chain's own movable joints start the next body. Walked with a
        stack, not recursion: a deep tree of fixed links is fine."""
        stack = [(link_name, T, 0)]
        while stack:
            ln, T_l, depth = stack.pop()
            if depth > MAX_DEPTH:
                raise DescriptionError(f"{where}: links hang more than {MAX_DEPTH} deep below "
                                       f"{link_name!r}")
            inertial = links[ln].inertial
            if inertial is not None:
                body.add(T_l, inertial, inertial_origin(ln), f"{where}: link {ln!r}")
            for j in reversed(children.get(ln, [])):
                if j.name not in chain_joints:
                    stack.append((j.child, T_l @ _matrix_of(frame(j)), depth + 1))

    joints = []
    pending: list[Origin] = []       # fixed origins since the last movable joint
    for j in path_joints:
        pending.append(frame(j))
        if j.type == "fixed":
            continue
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or not np.abs(axis).max() > 0:
            raise DescriptionError(f"{where}: joint {j.name!r} has axis {axis.tolist()!r}; give a non-zero vector")
        axis = axis / np.abs(axis).max()  # scaled first: the norm of 1e308s does not overflow
        nrm = np.linalg.norm(axis)
        body = _Body()
        attached(j.child, np.eye(4), body)
        dyn = j.dynamics
        fv = _float(dyn.damping, f"{where}: joint {j.name!r} damping") if dyn is not None and dyn.damping is not None else 0.0
        fc = _float(dyn.friction, f"{where}: joint {j.name!r} friction") if dyn is not None and dyn.friction is not None else 0.0
        if fv < 0 or fc < 0:
            raise DescriptionError(f"{where}: joint {j.name!r}: damping {fv} and friction {fc} must be >= 0")
        joints.append(Joint(j.name, MOVABLE[j.type], tuple(pending), tuple(_clean(axis / nrm)),
                            body.inertial(), fv, fc))
        pending = []
    what = f"{where}: name" if name is not None else f"{where}: robot name (give another with --name)"
    name = _c_name(robot.name) if name is None else name
    check_name(name, what, error=DescriptionError)
    g = (0.0, 0.0, -float(g0)) if gravity is None else tuple(float(x) for x in gravity)
    source = f"URDF {Path(origin).name}, robot {robot.name!r}, chain {base} -> {tip}"
    command = " ".join(["servogen generate", *map(shlex.quote, (str(path), "--base", base, "--tip", tip,
                                                                 "--name", name)), *snap_option(snapper.tolerance)])
    return Chain(name, tuple(joints), g, tuple(pending), SPATIAL_FIELDS, False, source,
                 snapper.tolerance, tuple(snapper.snapped), command)
