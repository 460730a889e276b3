"""A robot description as a MuJoCo model (MJCF): the independent plant's physics.

:func:`to_mjcf` writes, from a :mod:`servogen.robots` description (planar or spatial DH,
standard or modified) and optionally a true physical vector ``pi``, an MJCF document
MuJoCo compiles and its viewer opens: one body per link with a hinge (or slide, for
descriptions whose links say ``joint = "prismatic"``) joint, mass, centre of mass and the
full inertia tensor about it (``fullinertia``), viscous friction as joint ``damping = fv``,
Coulomb friction either as MuJoCo's ``frictionloss`` or left out (so the plant applies
servogen's ``fc tanh(q'/v_s)`` as a force), one unlimited torque (force) motor per joint,
gravity, the target as a site carrying a small emissive marker, and optionally the camera
(:func:`camera_pose`, from the camera parameters of the image model).

Frames. Planar arms move in the MuJoCo ``x, y`` plane (joints about ``z``), gravity
``(0, -g0, 0)``; the camera looks down ``-z`` onto that plane. Spatial arms keep their
base frame; gravity is ``(0, 0, -g0)``. A body's frame is the link frame at which its
joint turns: for standard DH the body of link ``i`` is frame ``i-1`` turned by ``q_i``
about its ``z`` (the link frame ``i`` is then a fixed transform inside it); for modified
DH it is frame ``i`` itself.

This module writes XML only: it knows nothing of servogen's generated functions or of
rendering.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, TypeAlias, TypeGuard, cast
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.util.atomic import write_text

if TYPE_CHECKING:
    from servogen.robots.chain import Chain
    from servogen.robots.description import PlanarArm, SpatialArm
    from servogen.sim.camera import Camera

    Robot: TypeAlias = PlanarArm | SpatialArm | Chain
    """A robot description (planar or spatial DH) or a kinematic chain."""

FRICTION_MODES = ("frictionloss", "tanh", "none")
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")

MARKER_RGBA = (1.0, 0.0, 0.0, 1.0)  # the target marker: pure emissive red
LINK_RGBA = (0.6, 0.6, 0.6, 1.0)  # neutral grey: R - max(G, B) is then the marker coverage


def import_mujoco() -> ModuleType:
    """``import mujoco``, choosing headless EGL rendering when ``MUJOCO_GL`` is unset.

    MuJoCo picks its OpenGL backend when first imported, so every servogen module that
    needs it imports it through here; a missing package raises ``ImportError`` naming the
    extra to install.

    Returns
    -------
    module
        ``mujoco``.
    """
    import os
    import platform

    if platform.system() == "Linux" and not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - the extra is part of dev installs
        raise ImportError(f"the MuJoCo plant needs the 'mujoco' package: pip install "
                          f"'servogen[mujoco]' ({e})") from None
    if mujoco.get_mju_user_warning() is None:  # a handler of the caller's own stays
        mujoco.set_mju_user_warning(mujoco_warning)
    return mujoco


MAX_MUJOCO_WARNINGS = 5
"""MuJoCo warnings shown per process (one line each); later ones are counted only."""

_mujoco_warnings: list[str] = []


def mujoco_warning(message: bytes | str) -> None:
    """MuJoCo's warning handler while servogen uses it: one line on stderr through the
    ``servogen.mujoco`` logger (``MuJoCo warning: ...``), the first
    :data:`MAX_MUJOCO_WARNINGS` of the process; without it MuJoCo appends every warning to
    ``MUJOCO_LOG.TXT`` in the working folder and prints it on stdout.

    Parameters
    ----------
    message : bytes or str
        MuJoCo's warning.
    """
    import logging

    text = " ".join(str(message).split())
    _mujoco_warnings.append(text)
    log = logging.getLogger("servogen.mujoco")
    n = len(_mujoco_warnings)
    if n <= MAX_MUJOCO_WARNINGS:
        log.warning("MuJoCo warning: %s", text)
    elif n == MAX_MUJOCO_WARNINGS + 1:
        log.warning("MuJoCo warning: more warnings follow, not shown")


# ----------------------------------------------------------------------- geometry
def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _quat(R):
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _num(v):
    return repr(float(v))


def _vec(v):
    return " ".join(_num(x) for x in v)


# ----------------------------------------------------------------------- descriptions
def is_chain(robot: Robot) -> TypeGuard[Chain]:
    """True for a kinematic-chain description (``joints``: URDF conversions).

    Parameters
    ----------
    robot : description or Chain
        The robot.

    Returns
    -------
    bool
        Whether it is a chain.
    """
    return hasattr(robot, "joints") and not hasattr(robot, "links")


def is_planar(robot: Robot) -> bool:
    """True for an arm moving in the ``x, y`` plane (a planar description or chain).

    Parameters
    ----------
    robot : description or Chain
        The robot.

    Returns
    -------
    bool
        Whether it is planar.
    """
    return bool(robot.planar) if is_chain(robot) else robot.kind == "planar"


def field_names(robot: Robot) -> tuple[str, ...]:
    """The per-link (per-joint) layout of the physical vector ``pi``.

    Parameters
    ----------
    robot : description or Chain
        The robot.

    Returns
    -------
    tuple of str
        The field names of one link.
    """
    return tuple(robot.fields) if is_chain(robot) else tuple(robot.field_names)


def physical_vector(robot: Robot) -> NDArray[np.float64]:
    """``pi`` of a description or chain.

    Parameters
    ----------
    robot : description or Chain
        The robot.

    Returns
    -------
    numpy.ndarray
        ``pi``.
    """
    return np.asarray(robot.physical_vector(), float)


def with_physical(robot: Robot, pi: ArrayLike | None) -> Robot:
    """The description with its physical fields replaced by the vector ``pi`` (the layout
    of ``physical_vector(robot)``: per link the fields of ``field_names(robot)``).

    Parameters
    ----------
    robot : description or Chain
        The robot.
    pi : array_like
        The physical vector (None: the robot as it is).

    Returns
    -------
    description or Chain
        The robot with those parameters.
    """
    if pi is None:
        return robot
    pi = np.asarray(pi, float).ravel()
    names = field_names(robot)
    if pi.size != len(names) * robot.n:
        raise ValueError(f"pi has {pi.size} values; robot {robot.name!r} needs "
                         f"{len(names) * robot.n} ({len(names)} per link)")
    vals = [dict(zip(names, map(float, pi[i * len(names):(i + 1) * len(names)])))
            for i in range(robot.n)]
    if is_chain(robot):
        return robot.replace(joints=tuple(_joint_with(j, v) for j, v in zip(robot.joints, vals)))
    arm = cast("PlanarArm | SpatialArm", robot)  # not a chain: a description (its links)
    return arm.replace(links=tuple(L.replace(**v) for L, v in zip(arm.links, vals)))


def _joint_with(j, v):
    """A chain joint with the physical values ``v`` (any subset of the spatial fields)."""
    inert = j.inertial
    com = tuple(v.get(k, c) for k, c in zip(("cx", "cy", "cz"), inert.com))
    names = ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
    tensor = tuple(v.get(k, c) for k, c in zip(names, inert.inertia))
    inert = replace(inert, m=v.get("m", inert.m), com=com, inertia=tensor)
    return replace(j, inertial=inert, fv=v.get("fv", j.fv), fc=v.get("fc", j.fc))


def _joint_kind(kind):
    kind = kind or "revolute"
    if kind not in ("revolute", "prismatic"):
        raise ValueError(f"joint type {kind!r}: MJCF export knows 'revolute' and 'prismatic'")
    return "slide" if kind == "prismatic" else "hinge"


def _body(kind, body, com, I, m, fv, fc, seg=None, axis=(0, 0, 1)):
    """One moving body of the MJCF: joint kind and axis, its pose ``(p, R)`` in the parent
    body at ``q = 0``, mass, COM and the inertia tensor about it (body frame), friction,
    and a segment to draw."""
    return {"kind": _joint_kind(kind), "axis": tuple(axis), "body": body,
            "com": np.asarray(com, float), "I": np.asarray(I, float), "m": float(m),
            "fv": float(fv), "fc": float(fc), "seg": seg}


def _bodies(robot):
    """``(bodies, tip)``: :func:`_body` per joint, and the target's position in the last
    body frame.

    Prismatic joints (links with ``joint = "prismatic"``): a planar link keeps the
    previous link's direction and slides along it (``x`` of its body); a DH link's
    distance is ``d = q + offset`` and its angle the constant ``theta``, so its body slides
    along ``z`` and the fixed transforms are those of a revolute link with ``offset ->
    theta`` and ``d -> d + offset``.
    """
    if is_chain(robot):
        return _chain_bodies(robot)
    out = []
    eye = np.eye(3)
    if robot.kind == "planar":
        prev = np.zeros(3)
        for L in robot.links:
            tip = np.array([L.length, 0.0, 0.0])
            kind = getattr(L, "joint", "revolute")
            I = np.diag([L.Izz, L.Izz, L.Izz])  # only Izz acts in the plane; a valid tensor
            out.append(_body(kind, (prev, eye), [L.cx, L.cy, 0.0], I, L.m, L.fv, L.fc,
                             seg=(np.zeros(3), tip),
                             axis=(1, 0, 0) if kind == "prismatic" else (0, 0, 1)))
            prev = tip
        L = robot.links[-1]
        return out, np.array([L.length + robot.target[0], robot.target[1], 0.0])
    from servogen.robots.description import inertia_matrix

    prev = (np.zeros(3), eye)
    for L in robot.links:
        kind = getattr(L, "joint", "revolute")
        if kind == "prismatic":
            th, d = float(getattr(L, "theta", 0.0)), L.d + L.offset
        else:
            th, d = L.offset, L.d
        c, I = np.array([L.cx, L.cy, L.cz]), inertia_matrix(L)
        if robot.convention == "standard":
            # body = F_{i-1} Rz(q); link frame F_i = body Rz(th) Tz(d) Tx(a) Rx(alpha)
            R = _rz(th) @ _rx(L.alpha)
            p = _rz(th) @ np.array([L.a, 0.0, 0.0]) + np.array([0.0, 0.0, d])
            out.append(_body(kind, prev, p + R @ c, R @ I @ R.T, L.m, L.fv, L.fc,
                             seg=(np.zeros(3), p)))
            prev = (p, R)
        else:
            # modified (Craig): body = F_i = F_{i-1} Rx(alpha) Tx(a) Rz(q + th) Tz(d)
            R = _rx(L.alpha) @ _rz(th)
            p = np.array([L.a, 0.0, 0.0]) + _rx(L.alpha) @ np.array([0.0, 0.0, d])
            out.append(_body(kind, (p, R), c, I, L.m, L.fv, L.fc))
    tgt = np.asarray(robot.target, float)
    if robot.convention == "standard":
        tip = prev[0] + prev[1] @ tgt
    else:
        tip = tgt
        for a, b in itertools.pairwise(out):  # draw each link towards the next joint
            a["seg"] = (np.zeros(3), b["body"][0])
    return out, tip


def _ry(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _origin(o):
    """``(p, R)`` of one URDF-style origin ``Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = o.rpy
    return np.array(o.xyz, float), _rz(yaw) @ _ry(pitch) @ _rx(roll)


def _compose(origins):
    p, R = np.zeros(3), np.eye(3)
    for o in origins:
        po, Ro = _origin(o)
        p, R = p + R @ po, R @ Ro
    return p, R


def _axis_rotation(axis, angle):
    k = np.asarray(axis, float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def _chain_bodies(chain):
    """:func:`_bodies` of a kinematic chain: a body per joint at its composed origin (the
    joint offset folded into the pose), the inertial frame composed into COM and tensor."""
    out = []
    for j in chain.joints:
        p, R = _compose(j.origin)
        if j.type == "prismatic":
            p = p + R @ (np.asarray(j.axis, float) * j.offset)
        else:
            R = R @ _axis_rotation(j.axis, j.offset)
        fp, fR = _compose(j.inertial.frame)
        ixx, ixy, ixz, iyy, iyz, izz = j.inertial.inertia
        if chain.planar:  # only Izz acts in the plane; a valid tensor
            ixx = iyy = izz
            ixy = ixz = iyz = 0.0
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out.append(_body(j.type, (p, R), fp + fR @ np.asarray(j.inertial.com, float),
                         fR @ I @ fR.T, j.inertial.m, j.fv, j.fc, axis=j.axis))
    for a, b in itertools.pairwise(out):
        a["seg"] = (np.zeros(3), b["body"][0])
    tip, _ = _compose(chain.tip)
    out[-1]["seg"] = (np.zeros(3), tip)
    return out, tip


def _gravity(robot):
    if is_chain(robot):
        return tuple(robot.gravity)
    g0 = robot.g0 if robot.gravity else 0.0
    return (0.0, -g0, 0.0) if robot.kind == "planar" else (0.0, 0.0, -g0)


# ----------------------------------------------------------------------- camera
def camera_pose(camera: Camera) -> dict[str, tuple[float, ...]]:
    """MuJoCo camera placement from the image model's camera parameters.

    The image model (3) is ``y = alpha_l R_phi (x - [o1, o2]) + [u0, v0]`` with
    ``alpha_l = alpha lambda / (o3 - lambda)``: a pinhole of focal length ``lambda`` at
    ``o3 - lambda`` above the robot plane, pixels ``1/alpha`` m wide, image ``u`` along
    ``(cos phi, sin phi)`` and ``v`` along ``(sin phi, -cos phi)`` of the plane, so the
    camera looks down ``-z``. MuJoCo's camera frame has ``x`` to the image right and ``y``
    up the image, so ``x_cam = (cos phi, sin phi, 0)``, ``y_cam = (-sin phi, cos phi, 0)``.

    Returns a dict of MJCF camera attributes: ``pos``, ``xyaxes``, ``resolution``,
    ``sensorsize`` (m), ``focal`` (m) and ``principal`` (m).

    Pixel convention: servogen's ``(u, v)`` puts pixel centres at integers (OpenCV's); an
    unshifted MuJoCo camera has its axis at ``((W - 1)/2, (H - 1)/2)`` in that convention,
    and MuJoCo's ``principal`` moves the image by minus its value (measured), hence
    ``principal = ((W - 1)/2 - u0, (H - 1)/2 - v0) / alpha``.

    Parameters
    ----------
    camera : servogen.sim.camera.Camera
        The camera.

    Returns
    -------
    dict
        The MJCF attributes.
    """
    c, s = math.cos(camera.phi), math.sin(camera.phi)
    W, H = round(camera.width), round(camera.height)
    pitch = 1.0 / camera.alpha
    return {
        "pos": (camera.o1, camera.o2, camera.o3 - camera.focal),
        "xyaxes": (c, s, 0.0, -s, c, 0.0),
        "resolution": (W, H),
        "sensorsize": (W * pitch, H * pitch),
        "focal": (camera.focal, camera.focal),
        "principal": (((W - 1) / 2 - camera.u0) * pitch, ((H - 1) / 2 - camera.v0) * pitch),
    }


# ----------------------------------------------------------------------- MJCF
def to_mjcf(robot: Robot, pi: ArrayLike | None = None, *, camera: Camera | None = None,
            friction: str = "frictionloss", timestep: float = 1e-4, integrator: str = "RK4",
            marker_radius: float = 0.012, comment: str | None = None,
            torque_limits: Sequence[float] | None = None) -> str:
    """The MJCF document of a robot.

    Parameters
    ----------
    robot : PlanarArm, SpatialArm or Chain
        The robot (:mod:`servogen.robots`).
    pi : array_like or None
        The physical vector to use instead of the description's (the plant's *true*
        parameters).
    camera : servogen.sim.camera.Camera or None
        Adds ``<camera name="camera">`` placed by :func:`camera_pose` (planar arms).
    friction : {"frictionloss", "tanh", "none"}
        ``"frictionloss"``: Coulomb ``fc`` as MuJoCo's joint ``frictionloss`` (a soft
        constraint solved with the dynamics, no smoothing velocity); ``"tanh"`` and
        ``"none"`` leave it out (``"tanh"``: the plant applies ``fc tanh(q'/v_s)``)
    timestep : float
        MuJoCo's step (the plant's sub-step) (s).
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo's integrator.
    marker_radius : float
        Radius of the emissive disc (planar) or sphere (spatial) carried by the target
        site (m).
    comment : str or None
        An XML comment at the top (what made the file).
    torque_limits : sequence of float or None
        Per joint (N m or N): each motor's ``ctrlrange`` (MuJoCo saturates the control);
        ``inf`` or ``None``: unlimited.

    Returns
    -------
    str
        The MJCF document.
    """
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction = {friction!r}; expected one of {list(FRICTION_MODES)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator = {integrator!r}; expected one of {list(INTEGRATORS)}")
    if not timestep > 0:
        raise ValueError(f"timestep = {timestep!r} must be > 0")
    robot = with_physical(robot, pi)
    planar = is_planar(robot)
    gravity = _gravity(robot)
    links, tip = _bodies(robot)
    unphysical = [i for i, lk in enumerate(links, 1) if not _physical(lk["I"])]
    # link geometry sits below the plane z = 0 (planar) so that the camera above sees the
    # marker, whose top face is the plane itself
    zlink = -3.0 * marker_radius if planar else 0.0
    rlink = 0.8 * marker_radius if planar else 0.02
    lines = ['<?xml version="1.0"?>']
    if comment:
        lines.append(f"<!-- {comment.replace('--', '- -')} -->")
    balance = ""
    if unphysical:
        lines.append(
            f"<!-- links {unphysical} have inertia tensors that break the triangle inequality "
            "(A + B >= C), which MuJoCo's compiler refuses: balanceinertia lets this file load "
            "(in the viewer, with those tensors altered); servogen.sim.mjcf.compile_model "
            "restores the exact tensors in the compiled model. -->")
        balance = ' balanceinertia="true"'
    massless = [i for i, lk in enumerate(links, 1) if lk["m"] <= 0]
    if massless:
        lines.append(
            f"<!-- links {massless} are massless in the description; MuJoCo's compiler needs "
            "moving bodies to have mass, so boundmass gives them 1e-9 kg here; "
            "servogen.sim.mjcf.compile_model sets them back to 0. -->")
        balance += ' boundmass="1e-9"'
    lines += [
        f'<mujoco model={quoteattr(robot.name)}>',
        f'  <compiler angle="radian" inertiafromgeom="false" autolimits="true"{balance}/>',
        (f'  <option timestep="{_num(timestep)}" integrator="{integrator}" '
        f'gravity="{_vec(gravity)}">'),
        '    <flag contact="disable"/>',
        '  </option>',
        '  <visual>',
        '    <quality offsamples="8"/>',
        '    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>',
        '    <map znear="0.01"/>',
        '  </visual>',
        '  <asset>',
        (f'    <material name="marker" rgba="{_vec(MARKER_RGBA)}" emission="1" specular="0" '
        'shininess="0"/>'),
        f'    <material name="link" rgba="{_vec(LINK_RGBA)}" specular="0.1"/>',
        '  </asset>',
        '  <worldbody>',
    ]
    if camera is not None:
        cp = camera_pose(camera)
        lines.append(
            f'    <camera name="camera" mode="fixed" pos="{_vec(cp["pos"])}" '
            f'xyaxes="{_vec(cp["xyaxes"])}" resolution="{cp["resolution"][0]} '
            f'{cp["resolution"][1]}" sensorsize="{_vec(cp["sensorsize"])}" '
            f'focal="{_vec(cp["focal"])}" principal="{_vec(cp["principal"])}"/>')
    indent = "    "
    closers = []
    for i, lk in enumerate(links, 1):
        bp, bR = lk["body"]
        lines.append(f'{indent}<body name="link{i}" pos="{_vec(bp)}" quat="{_vec(_quat(bR))}">')
        ind = indent + "  "
        jt = lk["kind"]
        fl = f' frictionloss="{_num(lk["fc"])}"' if friction == "frictionloss" and lk["fc"] > 0 else ""
        lines.append(f'{ind}<joint name="q{i}" type="{jt}" axis="{_vec(lk["axis"])}" pos="0 0 0" '
                     f'damping="{_num(lk["fv"])}"{fl} armature="0"/>')
        com, I = lk["com"], lk["I"]  # in the body frame
        lines.append(f'{ind}<inertial pos="{_vec(com)}" mass="{_num(lk["m"])}" fullinertia="'
                     f'{_vec((I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))}"/>')
        # a capsule along the link (visual only)
        a, b = lk["seg"] if lk["seg"] is not None else (np.zeros(3), np.zeros(3))
        a = a + [0.0, 0.0, zlink]
        b = b + [0.0, 0.0, zlink]
        if np.linalg.norm(b - a) > 1e-9:
            lines.append(f'{ind}<geom type="capsule" fromto="{_vec(a)} {_vec(b)}" '
                         f'size="{_num(rlink)}" material="link" contype="0" conaffinity="0"/>')
        lines.append(f'{ind}<geom type="cylinder" pos="0 0 {_num(zlink)}" size="{_num(1.3 * rlink)} '
                     f'{_num(1.2 * rlink)}" material="link" contype="0" conaffinity="0"/>')
        if i == len(links):
            _target_site(lines, ind, tip, marker_radius, planar)
        closers.append(f"{indent}</body>")
        indent = ind
    lines += reversed(closers)
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    lim = [math.inf] * len(links) if torque_limits is None else list(torque_limits)
    for i in range(1, len(links) + 1):
        rng = (f' ctrllimited="true" ctrlrange="{_num(-lim[i - 1])} {_num(lim[i - 1])}"'
               if math.isfinite(lim[i - 1]) else "")
        lines.append(f'    <motor name="tau{i}" joint="q{i}" gear="1"{rng}/>')
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def _target_site(lines, ind, t, r, planar):
    """The target as a site at ``t`` (its position is the plant's ``x``) carrying the
    marker geom."""
    lines.append(f'{ind}<site name="target" pos="{_vec(t)}" size="{_num(r / 4)}" group="5"/>')
    if planar:
        # a flat disc whose top face is the robot plane: its image is a disc centred on the
        # image of the target point (a sphere's perspective image is not centred)
        h = 1e-5  # thin: a taller disc shows its side wall, whose image is off-centre
        lines.append(f'{ind}<geom name="marker" type="cylinder" pos="{_vec(t - [0, 0, h])}" '
                     f'size="{_num(r)} {_num(h)}" material="marker" contype="0" conaffinity="0"/>')
        return
    lines.append(f'{ind}<geom name="marker" type="sphere" pos="{_vec(t)}" size="{_num(r)}" '
                 'material="marker" contype="0" conaffinity="0"/>')


def _physical(I, tol=1e-12):
    """True when the principal moments of ``I`` satisfy MuJoCo's ``A + B >= C``."""
    w = np.linalg.eigvalsh(I)
    return w[0] + w[1] >= w[2] - tol * max(1.0, w[2])


def compile_model(robot: Robot, pi: ArrayLike | None = None, **kw: Any) -> tuple[Any, str]:
    """Compile :func:`to_mjcf` into a ``mujoco.MjModel`` whose inertias are the
    description's, exactly.

    MuJoCo stores a body's mass as ``body_mass`` and its inertia as principal moments ``body_inertia`` about axes
    ``body_iquat`` at ``body_ipos``, computed when compiling; a tensor that breaks the
    triangle inequality (some published data sets, e.g. PUMA 560 link 3 as tabulated) only
    compiles with ``balanceinertia``, which alters it, and a massless moving body only with
    ``boundmass``. Here each such body's mass, principal moments and axes are set back to those of the exact tensor after compiling, and
    ``mj_setConst`` recomputes what depends on them. Returns ``(model, xml)``.

    Parameters
    ----------
    robot : description or Chain
        The robot.
    pi : array_like, optional
        The physical vector (default the robot's).
    **kw
        The options of :func:`to_mjcf`.

    Returns
    -------
    tuple of (mujoco.MjModel, str)
        The model and its MJCF.
    """
    mujoco = import_mujoco()
    xml = to_mjcf(robot, pi, **kw)
    m = mujoco.MjModel.from_xml_string(xml)
    links, _ = _bodies(with_physical(robot, pi))
    fixed = False
    for i, lk in enumerate(links, 1):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link{i}")
        if lk["m"] <= 0:
            m.body_mass[b] = 0.0
            fixed = True
        if _physical(lk["I"]):
            continue
        w, V = np.linalg.eigh(lk["I"])
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        m.body_inertia[b] = w
        m.body_iquat[b] = _quat(V)
        fixed = True
    if fixed:
        d = mujoco.MjData(m)
        mujoco.mj_setConst(m, d)
    return m, xml


def write_mjcf(path: str | Path, robot: Robot, pi: ArrayLike | None = None, **kw: Any) -> Path:
    """Write :func:`to_mjcf` to ``path`` (e.g. ``results/<run>/model.xml``); returns the path.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    robot : description or Chain
        The robot.
    pi : array_like, optional
        The physical vector (default the robot's).
    **kw
        The options of :func:`to_mjcf`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, to_mjcf(robot, pi, **kw))       # atomic, as every file servogen writes


def mass_matrix(m: Any, d: Any) -> NDArray[np.float64]:
    """MuJoCo's dense joint-space mass matrix at ``d`` (``mj_fullM``; after
    ``mj_forward``), whichever of its two signatures this MuJoCo has.

    Parameters
    ----------
    m : mujoco.MjModel
        The model.
    d : mujoco.MjData
        The state.

    Returns
    -------
    numpy.ndarray
        ``(nv, nv)``.
    """
    mujoco = import_mujoco()
    H = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, H)        # MuJoCo >= 3.3: (model, data, dst)
    except TypeError:
        mujoco.mj_fullM(m, H, d.qM)     # older: (model, dst, qM)
    return H
