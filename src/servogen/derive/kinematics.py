"""Forward kinematics of serial arms (SymPy): link frames, target position, J and J'.

Planar arms are written in *phasor* form: a planar vector is a sum of terms
``c * u(angle)`` with ``u(a) = [cos a, sin a]``, so that dot products come out directly as
``cos`` of angle differences — the compact textbook form (``cos q2`` rather than
``cos q1 cos(q1+q2) + sin q1 sin(q1+q2)``) with no simplification pass.
Spatial arms use standard or modified DH homogeneous transforms with exact constants.
"""

from __future__ import annotations

import sympy as sp

from servogen.derive.parameters import Symbols, exact

Phasor = list[tuple[sp.Expr, sp.Expr]]  # [(coefficient, angle)]: sum of c * u(angle)


def absolute_angles(q: sp.Matrix) -> list[sp.Expr]:
    """theta_i = q_1 + ... + q_i (angle of link i from the robot x-axis)."""
    out, acc = [], sp.Integer(0)
    for qi in q:
        acc = acc + qi
        out.append(acc)
    return out


def phasor_xy(p: Phasor) -> sp.Matrix:
    return sp.Matrix([sum((c * sp.cos(a) for c, a in p), sp.Integer(0)),
                      sum((c * sp.sin(a) for c, a in p), sp.Integer(0))])


def phasor_dot(p1: Phasor, p2: Phasor) -> sp.Expr:
    """u(a) . u(b) = cos(a - b)."""
    return sp.Add(*[c1 * c2 * sp.cos(a1 - a2) for c1, a1 in p1 for c2, a2 in p2])


def planar_target_phasor(robot, sym: Symbols) -> Phasor:
    """Target position: sum_k l_k u(theta_k) + tx u(theta_n) + ty u(theta_n + pi/2)."""
    th = absolute_angles(sym.q)
    ls = list(sym.geometry)
    p: Phasor = [(ls[k], th[k]) for k in range(robot.n)]
    tx, ty = (exact(v) for v in robot.target)
    if tx != 0:
        p.append((tx, th[-1]))
    if ty != 0:
        p.append((ty, th[-1] + sp.pi / 2))
    return p


def _rot(axis: str, a: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(a), sp.sin(a)
    R = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]], "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
    T = sp.eye(4)
    T[:3, :3] = sp.Matrix(R)
    return T


def _trans(axis: str, d: sp.Expr) -> sp.Matrix:
    T = sp.eye(4)
    T["xyz".index(axis), 3] = d
    return T


def dh_transforms(robot, sym: Symbols) -> list[sp.Matrix]:
    """Base-to-link homogeneous transforms ``T_0i`` for i = 1..n.

    Standard DH: ``T_{i-1,i} = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)``.
    Modified DH (Craig): the link's ``a, alpha`` are ``a_{i-1}, alpha_{i-1}``:
    ``T_{i-1,i} = Rx(alpha) Tx(a) Rz(q_i + offset) Tz(d)``.
    """
    T = sp.eye(4)
    out = []
    for qi, L in zip(sym.q, robot.links):
        a, al, d, off = exact(L.a), exact(L.alpha), exact(L.d), exact(L.offset)
        th = qi + off
        if robot.convention == "standard":
            Ti = _rot("z", th) * _trans("z", d) * _trans("x", a) * _rot("x", al)
        else:
            Ti = _rot("x", al) * _trans("x", a) * _rot("z", th) * _trans("z", d)
        T = (T * Ti).applyfunc(sp.expand)
        out.append(T)
    return out


def joint_axes(robot, Ts: list[sp.Matrix]) -> list[sp.Matrix]:
    """Unit axis of each joint in the base frame."""
    if robot.convention == "standard":
        frames = [sp.eye(4)] + Ts[:-1]
    else:
        frames = Ts
    return [F[:3, 2] for F in frames]


def target_position(robot, sym: Symbols) -> sp.Matrix:
    """x(q): the target in the robot (base) frame — 2 coordinates planar, 3 spatial."""
    if robot.kind == "planar":
        return phasor_xy(planar_target_phasor(robot, sym))
    T = dh_transforms(robot, sym)[-1]
    t = sp.Matrix([exact(v) for v in robot.target] + [1])
    return (T * t)[:3, 0].applyfunc(sp.expand)


def jacobian_dot(J: sp.Matrix, q: sp.Matrix, qd: sp.Matrix) -> sp.Matrix:
    """J' = sum_i dJ/dq_i qd_i (a directional derivative along the motion)."""
    return sum((J.diff(qi) * qdi for qi, qdi in zip(q, qd)), sp.zeros(*J.shape))
