"""An independent, plain-NumPy recursive Newton–Euler of a serial chain, for the robot
tests only (no servogen import): each joint is ``(type, origin, axis, mass, com, inertia,
fv)`` with ``origin`` the 4x4 pose of the joint frame in the parent body's frame, ``axis``
a unit vector in the joint frame, ``com`` and ``inertia`` (about the COM) in the child
body's frame. Everything is computed in the world frame, the textbook way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RefJoint:
    kind: str               # "revolute" | "prismatic"
    origin: np.ndarray      # 4x4
    axis: np.ndarray        # 3
    mass: float
    com: np.ndarray         # 3
    inertia: np.ndarray     # 3x3 about the COM
    fv: float = 0.0


def rot(axis, angle) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def transform(R=None, p=(0, 0, 0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = (np.eye(3) if R is None else R), p
    return T


def rpy(r, p, y) -> np.ndarray:
    return rot([0, 0, 1], y) @ rot([0, 1, 0], p) @ rot([1, 0, 0], r)


def rnea(chain: list[RefJoint], q, qd, qdd, gravity=(0, 0, -9.81), friction=True) -> np.ndarray:
    n = len(chain)
    T = np.eye(4)
    w, dw = np.zeros(3), np.zeros(3)
    a = -np.asarray(gravity, float)            # base "acceleration" carries gravity
    p_prev = np.zeros(3)
    frames = []
    for i, J in enumerate(chain):
        T = T @ J.origin
        z = T[:3, :3] @ J.axis
        if J.kind == "revolute":
            T = T @ transform(rot(J.axis, q[i]))
        else:
            T = T @ transform(p=np.asarray(J.axis) * q[i])
        p = T[:3, 3]
        r = p - p_prev
        a = a + np.cross(dw, r) + np.cross(w, np.cross(w, r))   # rigid with the parent
        if J.kind == "revolute":
            dw = dw + np.cross(w, z * qd[i]) + z * qdd[i]
            w = w + z * qd[i]
        else:                                                   # relative + Coriolis
            a = a + z * qdd[i] + 2 * np.cross(w, z * qd[i])
        R = T[:3, :3]
        c = p + R @ J.com
        rc = c - p
        ac = a + np.cross(dw, rc) + np.cross(w, np.cross(w, rc))
        Iw = R @ J.inertia @ R.T
        F = J.mass * ac
        N = Iw @ dw + np.cross(w, Iw @ w)
        frames.append((p, z, c, F, N))
        p_prev = p
    tau = np.zeros(n)
    f, nm, p_child = np.zeros(3), np.zeros(3), None
    for i in reversed(range(n)):
        p, z, c, F, N = frames[i]
        nm = N + np.cross(c - p, F) + nm + (np.cross(p_child - p, f) if p_child is not None else 0)
        f = F + f
        p_child = p
        tau[i] = z @ (nm if chain[i].kind == "revolute" else f)
        if friction:
            tau[i] += chain[i].fv * qd[i]
    return tau


def mass_matrix(chain, q) -> np.ndarray:
    n = len(chain)
    z = np.zeros(n)
    return np.column_stack([rnea(chain, q, z, np.eye(n)[k], gravity=(0, 0, 0), friction=False) for k in range(n)])


def planar_chain(robot) -> tuple[list[RefJoint], tuple]:
    """A planar description as a chain (x along each link, z out of the plane) and its
    gravity vector ``(0, -g0, 0)`` (vertical plane) or zero."""
    chain, prev = [], 0.0
    for L in robot.links:
        chain.append(RefJoint(
            L.joint, transform(p=(prev, 0, 0)),
            np.array([0.0, 0, 1]) if L.joint == "revolute" else np.array([1.0, 0, 0]),
            L.m, np.array([L.cx, L.cy, 0.0]), np.diag([L.Izz, L.Izz, L.Izz]), L.fv,
        ))
        prev = L.length
    g = (0.0, -robot.g0, 0.0) if robot.gravity else (0.0, 0.0, 0.0)
    return chain, g
