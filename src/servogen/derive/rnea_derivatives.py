"""Partial derivatives of the inverse dynamics as a straight-line program: the recursive
algorithm of Carpentier and Mansard ("Analytical derivatives of rigid body dynamics
algorithms", RSS 2018), with the chain's numbers folded in.

The algorithm works with spatial vectors — motions ``(v, w)`` (linear velocity of the
point at the frame's origin, angular velocity) and forces ``(f, n)`` (force, moment about
that origin) — all written in one frame fixed to the base at this instant. For each body
``i`` of the chain (joint ``i`` moving it; ``p`` the parent):

- forward: the joint's motion subspace ``S_i``, velocity ``v_i = v_p + S_i q'_i``,
  acceleration ``a_i = a_p + S_i q''_i + (v_i x S_i) q'_i`` (the base accelerated by
  ``-g``), the body's spatial inertia ``Y_i``, its momentum ``h_i = Y_i v_i`` and wrench
  ``f_i = Y_i a_i + v_i x* h_i``, the rate ``Ydot_i = v_i x* Y_i - Y_i v_i x`` of its
  inertia (a spatial inertia of mass rate zero: ten numbers), and the derivatives of the
  subtree's motion with respect to ``q_i`` and ``q'_i``: ``dV/dq_i = v_p x S_i`` (which is
  also ``v_i x S_i``), ``dA/dq_i = a_p x S_i + v_p x dV/dq_i``, ``dA/dq'_i = 2 dV/dq_i``;
- backward: the composite inertia ``Y^C``, its rate ``Ydot^C``, momentum ``h^C`` and
  wrench ``F^C`` of the subtree, ``B^C m = Ydot^C m + m x* h^C`` (Pinocchio's
  ``doYcrb``), and per joint ``dF/da_i = Y^C S_i``, ``dF/dq_i = B^C dV/dq_i + Y^C dA/dq_i
  + S_i x* F^C``, ``dF/dq'_i = B^C S_i + Y^C dA/dq'_i`` and ``(S_i^T B^C)^T``;
- the entries, for ``j`` at or after ``i``: ``d tau_i/d q_j = S_i . dF/dq_j``,
  ``d tau_i/d q'_j = S_i . dF/dq'_j``, and for ``j`` after ``i``: ``d tau_j/d q_i =
  dF/da_j . dA/dq_i + (S_j^T B^C_j) . dV/dq_i``, ``d tau_j/d q'_i = dF/da_j . dA/dq'_i +
  (S_j^T B^C_j) . S_i``; the viscous friction adds ``FV_i`` on the diagonal of
  ``d tau/d q'``.

The same composites give ``H_ij = S_i . Y^C_j S_j`` and the recursion at ``q'' = 0`` the
bias ``C q' + D q' + g``, which the forward-dynamics derivatives share
(:mod:`servogen.codegen.derivatives`).

The frame: any frame fixed to the base at this instant gives the same numbers, and its
choice sets how dense the rotations are. Written in the frame that body ``m`` has at this
instant, the bodies next to ``m`` are one joint rotation away (their axes and inertias
keep the zeros of the fixed rotations, exact multiples of ``pi/2``), while in the base
frame every body's rotation is the product of all the joints before it.
:func:`rnea_derivatives` builds the program in the frame of each candidate body and keeps
the one with the fewest steps (the KUKA iiwa: body 2, 3,824 operations after CasADi's
CSE against 5,101 in the base frame and 6,993 by forward-mode AD of the recursion).
A first joint whose axis is parallel to gravity (in exact numbers) leaves the torques
unchanged: its column of ``d tau/d q`` is zero.

SymPy only; knows nothing of CasADi.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from servogen.derive.program import Program
from servogen.derive.spatial import Spatial, SpatialVector, cross, matvec

ChainPrograms = Any
"""A :class:`servogen.derive.recursive.ChainPrograms` (not imported: that module imports
this one)."""

Z = sp.Integer(0)


@dataclass
class DerivativePrograms:
    """The derivative program of a chain in one frame and its outputs (SymPy matrices of
    program symbols, in the standard parameters given to :func:`derivative_program`).

    Attributes
    ----------
    program : servogen.derive.program.Program
        The program.
    frame : int
        The body whose frame the spatial vectors are written in (0: the base).
    dtau_dq, dtau_dqd : sympy.Matrix
        The derivatives of ``tau``, at the program's ``q''``.
    H : sympy.Matrix
        The inertia matrix, from the same composite inertias.
    bias : list
        ``tau`` at ``q'' = 0``: ``C q' + D q' + g``.
    """

    program: Program
    frame: int            # the body whose frame the spatial vectors are written in (0: the base)
    dtau_dq: sp.Matrix    # at the program's q''
    dtau_dqd: sp.Matrix
    H: sp.Matrix          # from the same composite inertias
    bias: list            # tau at q'' = 0: C q' + D q' + g


def _poses(cp: ChainPrograms, m: int) -> tuple[list, list]:
    """``(R_i, p_i)`` of bodies ``0..n`` (0: the base) in body ``m``'s frame:
    ``x_m = R_i x_i + p_i``."""
    P, n = cp.P, len(cp.links)

    def joint(i):  # body i -> body i-1: x_{i-1} = E x_i + P
        L = cp.links[i - 1]
        return (L.R_o * cp._Rm(L) if L.revolute else L.R_o), sp.Matrix(cp.P_of(i - 1))

    R, p = [None] * (n + 1), [None] * (n + 1)
    R[m], p[m] = sp.eye(3), sp.zeros(3, 1)
    for i in range(m + 1, n + 1):
        E, Pi = joint(i)
        p[i] = sp.Matrix(P.vec(p[i - 1] + R[i - 1] * Pi))
        RE = R[i - 1] * E
        R[i] = sp.Matrix(3, 3, lambda r, k, RE=RE: P.let(RE[r, k]))
    for i in range(m, 0, -1):
        E, Pi = joint(i)
        RE = R[i] * E.T
        R[i - 1] = sp.Matrix(3, 3, lambda r, k, RE=RE: P.let(RE[r, k]))
        p[i - 1] = sp.Matrix(P.vec(p[i] - R[i - 1] * Pi))
    return R, p


def derivative_program(cp: ChainPrograms, std: dict, frame: int) -> DerivativePrograms:
    """The derivatives of ``tau(q, q', q'')`` (the program's symbols, standard parameters
    ``std``: {name: value}, missing ones zero) written in body ``frame``'s frame, built
    into the program of ``cp`` (a :class:`~servogen.derive.recursive.ChainPrograms`: the
    chain's fixed transforms, joint rotations and parameters).

    Parameters
    ----------
    cp : servogen.derive.recursive.ChainPrograms
        The chain's programs.
    std : dict
        Standard name -> value.
    frame : int
        The body whose frame is used.

    Returns
    -------
    DerivativePrograms
        The derivatives.
    """
    P, X, sym = cp.P, Spatial(cp.P), cp.sym
    n = len(cp.links)
    R, p = _poses(cp, frame)
    zero3 = [Z] * 3
    g_base = [-g for g in cp.gravity]
    a0 = (X.vec(matvec(R[0], g_base)), zero3)             # the base accelerated by -g
    body: list[dict] = []
    v: SpatialVector = (zero3, zero3)
    for i, L in enumerate(cp.links):
        Ri, pi_ = R[i + 1], list(p[i + 1])
        z = X.vec(matvec(Ri, L.axis))
        S = (X.vec(cross(pi_, z)), z) if L.revolute else (z, zero3)
        vp = v
        dV = X.cross_motion(vp, S)                         # dV/dq_i = v_p x S_i = v_i x S_i
        v = X.add(vp, X.scale(S, sym.qd[i]))
        M, MS, I = cp.std_of_link(i, std)
        if not L.F_identity:                               # the inertial frame, then frame m
            pi_, Ri = list(P.vec(sp.Matrix(pi_) + Ri * L.p_F)), Ri * L.R_F
        Y = cp._shift(M, MS, I, lambda x, R=Ri: P.vec(matvec(R, x)), pi_)
        h = X.inertia_times(Y, v)
        body.append({"S": S, "vp": vp, "v": v, "dV": dV, "Y": Y, "h": h,
                     "Yd": X.rate_of_inertia(Y, v)})
    # the first joint turning about the direction of gravity (exact numbers) changes nothing
    L0 = cp.links[0]
    axis0 = list(L0.R_o * sp.Matrix(L0.axis))
    still = L0.revolute and all(sp.simplify(x) == 0 for x in cross(axis0, g_base))

    def accelerations(qdd):
        a, out = a0, []
        for i, b in enumerate(body):
            ap = a
            a = X.add(X.add(ap, X.scale(b["S"], qdd[i])), X.scale(b["dV"], sym.qd[i]))
            dA = X.add(X.cross_motion(ap, b["S"]), X.cross_motion(b["vp"], b["dV"]))
            if i == 0 and still:
                dA = (zero3, zero3)
            f = X.add(X.inertia_times(b["Y"], a), X.cross_force(b["v"], b["h"]))
            out.append((dA, f))
        return out

    fv = [std.get(f"FV{i + 1}", Z) for i in range(n)]
    # bias: the wrenches at q'' = 0 summed down the chain, projected
    bias, F, rest = [None] * n, None, accelerations([Z] * n)
    for i in reversed(range(n)):
        f = rest[i][1]
        F = f if F is None else X.add(F, f)
        bias[i] = P.let(X.dot(body[i]["S"], F) + fv[i] * sym.qd[i])
    acc = accelerations(list(sym.qdd))
    dq, dqd, H = sp.zeros(n, n), sp.zeros(n, n), sp.zeros(n, n)
    YC = YdC = hC = FC = None
    dFda: list[Any] = [None] * n
    StB: list[Any] = [None] * n
    dFdq: list[Any] = [None] * n
    dFdqd: list[Any] = [None] * n
    for i in reversed(range(n)):
        b, (dA, f) = body[i], acc[i]
        YC, YdC = X.add_inertia(YC, b["Y"]), X.add_inertia(YdC, b["Yd"])
        hC = b["h"] if hC is None else X.add(hC, b["h"])
        FC = f if FC is None else X.add(FC, f)
        S, dV = b["S"], b["dV"]
        dFda[i] = X.inertia_times(YC, S)
        YdS, Sxh = X.inertia_times(YdC, S), X.cross_force(S, hC)
        BdV = X.add(X.inertia_times(YdC, dV), X.cross_force(dV, hC))
        dF0 = X.add(BdV, X.inertia_times(YC, dA))          # S_i x* F^C leaves tau_i alone
        dFdq[i] = X.add(dF0, X.cross_force(S, FC))
        StB[i] = X.sub(YdS, Sxh)                            # (S_i^T B^C)^T = Ydot^C S_i - S_i x* h^C
        dFdqd[i] = X.add(X.add(YdS, Sxh), X.scale(X.inertia_times(YC, dV), 2))
        dq[i, i] = X.dot(S, dF0)
        dqd[i, i] = P.let(X.dot(S, dFdqd[i]) + fv[i])
        H[i, i] = X.dot(S, dFda[i])
        for j in range(i + 1, n):
            dq[i, j] = X.dot(S, dFdq[j])
            dqd[i, j] = X.dot(S, dFdqd[j])
            H[i, j] = H[j, i] = X.dot(S, dFda[j])
            dq[j, i] = P.let(X.dot(dA, dFda[j]) + X.dot(dV, StB[j]))
            dqd[j, i] = P.let(2 * X.dot(dV, dFda[j]) + X.dot(S, StB[j]))
    return DerivativePrograms(P, frame, dq, dqd, H, bias)


FRAMES = (1, 2)
"""The candidate frames: bodies 1 and 2. Every body's frame was counted on four arms
(operations of ``d tau/d q, d tau/d q'`` after CasADi's CSE, base frame first, then
bodies 1, 2, ...): KUKA iiwa 5101, 4524, **3827**, 4279, 4364, 4547, 4651, 5179; UR5
3891, **2474**, 2968, 3066, 2733, 3400, 3961; Panda 5099, 4142, **4055**, 4394, 4556,
4593, 4671, 5174; PUMA 560 3772, **3004**, 3155, 3035, 3370, 3531, 3873 — the best is body
1 or 2 (the proximal bodies' composite inertias carry the whole arm), and each candidate
costs about a second of SymPy at generation."""


def rnea_derivatives(new_programs: Callable[[], ChainPrograms], std: dict,
                     frames: Sequence[int] = FRAMES) -> DerivativePrograms:
    """:func:`derivative_program` in the frame (of the bodies ``frames`` the chain has)
    whose program has the fewest steps (the step count ranked the frames as the operation
    count did on the four arms of :data:`FRAMES`), each candidate in a program of its
    own (``new_programs()``: a fresh :class:`~servogen.derive.recursive.ChainPrograms`).

    Parameters
    ----------
    new_programs : callable
        Returns a fresh :class:`~servogen.derive.recursive.ChainPrograms`.
    std : dict
        Standard name -> value.
    frames : sequence of int
        The candidate frames.

    Returns
    -------
    DerivativePrograms
        The cheapest.
    """
    best = None
    for m in frames:
        cp = new_programs()
        if m > len(cp.links) and best is not None:
            break
        d = derivative_program(cp, std, min(m, len(cp.links)))
        steps = len(d.program.used_by([*d.dtau_dq, *d.dtau_dqd, *d.H, *d.bias]))
        if best is None or steps < best[0]:
            best = (steps, d)
    assert best is not None  # there is at least one link
    return best[1]
