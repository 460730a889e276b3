"""Forward kinematics of serial arms (SymPy): link frames, target position, J and J'.

Planar arms are written in *phasor* form: a planar vector is a sum of terms
``c * u(angle)`` with ``u(a) = [cos a, sin a]``, so that dot products come out directly as
``cos`` of angle differences — the compact textbook form (``cos q2`` rather than
``cos q1 cos(q1+q2) + sin q1 sin(q1+q2)``) with no simplification pass.
Spatial arms are derived in :mod:`servogen.derive.trig_ring`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import sympy as sp

from servogen.derive.parameters import Symbols, exact

if TYPE_CHECKING:
    from servogen.robots.description import PlanarArm

Phasor = list[tuple[sp.Expr, sp.Expr]]  # [(coefficient, angle)]: sum of c * u(angle)


def absolute_angles(q: sp.Matrix) -> list[sp.Expr]:
    """theta_i = q_1 + ... + q_i (angle of link i from the robot x-axis).

    Parameters
    ----------
    q : sympy.Matrix
        Joint angles.

    Returns
    -------
    list of sympy.Expr
        ``theta_i``.
    """
    out, acc = [], sp.Integer(0)
    for qi in q:
        acc = acc + qi
        out.append(acc)
    return out


def phasor_xy(p: Phasor) -> sp.Matrix:
    """The ``(x, y)`` coordinates of a phasor sum ``sum_k c_k u(a_k)``.

    Parameters
    ----------
    p : list of tuple
        ``(coefficient, angle)`` pairs.

    Returns
    -------
    sympy.Matrix
        2 x 1.
    """
    return sp.Matrix([sum((c * sp.cos(a) for c, a in p), sp.Integer(0)),
                      sum((c * sp.sin(a) for c, a in p), sp.Integer(0))])


def phasor_dot(p1: Phasor, p2: Phasor) -> sp.Expr:
    """u(a) . u(b) = cos(a - b).

    Parameters
    ----------
    p1, p2 : list of tuple
        Phasor sums.

    Returns
    -------
    sympy.Expr
        The dot product.
    """
    return sp.Add(*[c1 * c2 * sp.cos(a1 - a2) for c1, a1 in p1 for c2, a2 in p2])


def planar_target_phasor(robot: PlanarArm, sym: Symbols) -> Phasor:
    """Target position: sum_k l_k u(theta_k) + tx u(theta_n) + ty u(theta_n + pi/2).

    Parameters
    ----------
    robot : servogen.robots.description.PlanarArm
        The description.
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    list of tuple
        The phasor sum.
    """
    th = absolute_angles(sym.q)
    ls = list(sym.geometry)
    p: Phasor = [(ls[k], th[k]) for k in range(robot.n)]
    tx, ty = (exact(v) for v in robot.target)
    if tx != 0:
        p.append((tx, th[-1]))
    if ty != 0:
        p.append((ty, th[-1] + sp.pi / 2))
    return p


def target_position(robot: PlanarArm, sym: Symbols) -> sp.Matrix:
    """x(q): the target of a planar arm in the robot frame (spatial arms:
    :func:`servogen.derive.trig_ring.spatial_model`).

    Parameters
    ----------
    robot : servogen.robots.description.PlanarArm
        The description (a spatial arm is refused).
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    sympy.Matrix
        ``x``.
    """
    if robot.kind != "planar":
        raise TypeError(f"robot {robot.name!r} is spatial: use servogen.derive.trig_ring.spatial_model")
    return phasor_xy(planar_target_phasor(robot, sym))


def jacobian_dot(J: sp.Matrix, q: sp.Matrix, qd: sp.Matrix) -> sp.Matrix:
    """J' = sum_i dJ/dq_i qd_i (a directional derivative along the motion).

    Parameters
    ----------
    J : sympy.Matrix
        The Jacobian.
    q, qd : sympy.Matrix
        Joint angles and velocities.

    Returns
    -------
    sympy.Matrix
        ``J'``.
    """
    return sum((J.diff(qi) * qdi for qi, qdi in zip(q, qd)), sp.zeros(*J.shape))
