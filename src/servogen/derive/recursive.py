"""Recursive dynamics of a serial chain as straight-line programs (SymPy).

The numeric functions are derived here in recursive form, each quantity a step of a
:class:`~servogen.derive.program.Program` over the inputs ``s_i = sin q_i``,
``c_i = cos q_i`` (each computed once), ``q_i`` (prismatic joints), ``q', q''`` and the
standard parameters:

- inverse dynamics ``tau`` by recursive Newton–Euler (velocities and accelerations
  forward, wrenches backward; gravity as a base acceleration ``-g``), so that gravity is
  the recursion at rest and the bias ``C q' + D q' + g`` the recursion at ``q'' = 0``;
- the base regressor from the linearity of the recursion in each link's parameters: each
  base parameter's column is that link's unit wrench propagated down the chain;
- ``H`` by the composite-rigid-body recursion;
- the target position by the chain of transforms.

Numbers of the chain (lengths, gravity) enter as exact rationals of their decimal digits
(``Rational(repr(x))``); fixed angles that are multiples of ``pi/2`` (the chain has snapped
the ones written within a tolerance of one: :mod:`servogen.robots.angles`) give exact 0
and +-1, so structural zeros stay zero. Any other fixed angle is a number: its cosine and
sine enter as floating-point values (no rational approximation of a transcendental
value). The Euler–Lagrange derivation (:mod:`.model`) stays the reviewed model and the
source of the Christoffel ``C``; the tests check both agree.

Exact base parameters: when the regressor program is all rational, it is evaluated exactly
(rational arithmetic) at rational points of the joint torus (``s, c`` from Pythagorean
triples); the reduced row echelon form over QQ of those samples gives the base columns and
exact regrouping coefficients (checked on fresh samples). A program holding a
floating-point number is evaluated in floating point at the same points, and the
regrouping is found numerically (:func:`~servogen.derive.base_parameters.base_from_samples`:
rounding noise never becomes a coefficient).

SymPy only; knows nothing of CasADi.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from servogen.derive.base_parameters import BaseParameters, base_from_samples
from servogen.derive.parameters import (
    SPATIAL_STD,
    body_inertials,
    joint_symbols,
    physical_symbols,
    rational,
    standard_parameters,
)
from servogen.derive.program import Program, exact_evaluator, float_evaluator
from servogen.derive.rnea_derivatives import rnea_derivatives
from servogen.derive.spatial import cross, dot, matTvec, matvec
from servogen.robots.angles import SNAP_TOLERANCE, quarter_turns
from servogen.robots.chain import Chain, Origin
from servogen.robots.description import Robot, chain_from_description

Vec = list[Any]  # three SymPy expressions


# ---- exact numbers and fixed transforms --------------------------------------------------

def cos_sin(angle: float) -> tuple[sp.Expr, sp.Expr, bool]:
    """``(cos, sin, exact)`` of a fixed angle: exact 0 and +-1 for a multiple of ``pi/2``
    (its floating-point value: the chain has snapped the angles near one); otherwise the
    floating-point cosine and sine (``exact`` False).

    Parameters
    ----------
    angle : float
        The angle (rad).

    Returns
    -------
    tuple
        ``(cos, sin, exact)``.
    """
    a = float(angle)
    k = quarter_turns(a)
    if k is not None:
        return ((sp.Integer(1), sp.Integer(0)), (sp.Integer(0), sp.Integer(1)),
                (sp.Integer(-1), sp.Integer(0)), (sp.Integer(0), sp.Integer(-1)))[k % 4] + (True,)
    return sp.Float(math.cos(a)), sp.Float(math.sin(a)), False


def _rpy(rpy) -> tuple[sp.Matrix, bool]:
    (cr, sr, e1), (cp, sp_, e2), (cy, sy, e3) = (cos_sin(a) for a in rpy)
    Rx = sp.Matrix([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = sp.Matrix([[cp, 0, sp_], [0, 1, 0], [-sp_, 0, cp]])
    Rz = sp.Matrix([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz * Ry * Rx, e1 and e2 and e3


def fixed_transform(origins: Sequence[Origin]) -> tuple[sp.Matrix, sp.Matrix, bool]:
    """``(R, p, exact)`` of origins composed left to right.

    Parameters
    ----------
    origins : sequence of servogen.robots.chain.Origin
        The origins.

    Returns
    -------
    tuple
        ``(R, p, exact)``.
    """
    R, p, exact = sp.eye(3), sp.zeros(3, 1), True
    for o in origins:
        Ro, e = _rpy(o.rpy)
        p = p + R * sp.Matrix([rational(v) for v in o.xyz])
        R = R * Ro
        exact = exact and e
    return R, p, exact


# ---- symbols ------------------------------------------------------------------------------

@dataclass(frozen=True)
class ChainSymbols:
    """Inputs and parameters of a chain's programs (names as in :mod:`.parameters`).

    Attributes
    ----------
    q, qd, qdd : sympy.Matrix
        Joint angles, velocities and accelerations.
    s, c : tuple
        ``sin q_i``, ``cos q_i`` (program inputs).
    pi : sympy.Matrix
        The physical vector.
    pi_names : tuple of str
        Its names.
    zero_pi : dict
        ``{pi symbol: 0}`` for the structural zeros.
    std : sympy.Matrix
        The standard parameters.
    std_names : tuple of str
        Their names.
    std_of_pi : sympy.Matrix
        ``std`` as functions of ``pi``.
    dropped_std : tuple of str
        The standard parameters that vanish structurally.
    links : tuple
        Per joint ``{"m", "c", "I", "fv"}`` in ``pi``.
    """

    q: sp.Matrix
    qd: sp.Matrix
    qdd: sp.Matrix
    s: tuple            # sin q_i (program inputs)
    c: tuple            # cos q_i
    pi: sp.Matrix
    pi_names: tuple[str, ...]
    zero_pi: dict
    std: sp.Matrix
    std_names: tuple[str, ...]
    std_of_pi: sp.Matrix
    dropped_std: tuple[str, ...]
    links: tuple = ()   # per joint {"m", "c" (3), "I" (3x3 about the COM), "fv"} in pi (zeros applied)


def chain_symbols(chain: Chain) -> ChainSymbols:
    """The symbols of a chain's programs.

    Parameters
    ----------
    chain : servogen.robots.chain.Chain
        The chain.

    Returns
    -------
    ChainSymbols
        Its symbols.
    """
    n = chain.n
    q, qd, qdd = joint_symbols(n)
    s = sp.symbols(f"_s1:{n + 1}", real=True)
    c = sp.symbols(f"_c1:{n + 1}", real=True)
    pi_names, pi, zero_pi, per_joint = physical_symbols(chain.fields, [jt.zeros for jt in chain.joints])
    names, exprs, dropped, links = [], [], [], []
    for i, P in enumerate(per_joint, 1):
        m, cc, Ic = body_inertials(P)
        links.append({"m": m, "c": list(cc), "I": Ic, "fv": P.get("fv", sp.Integer(0))})
        ex = standard_parameters(P)
        for kind in SPATIAL_STD:
            if ex[kind] == 0:
                dropped.append(f"{kind}{i}")
            else:
                names.append(f"{kind}{i}")
                exprs.append(ex[kind])
    return ChainSymbols(q, qd, qdd, s, c, pi, pi_names, zero_pi,
                        sp.Matrix(sp.symbols(names, real=True)) if names else sp.zeros(0, 1),
                        tuple(names), sp.Matrix(exprs) if exprs else sp.zeros(0, 1), tuple(dropped),
                        tuple(links))


# ---- the recursions -----------------------------------------------------------------------

@dataclass
class _Link:
    """Per joint: fixed origin (R_o, p_o), motion, and inertial frame (R_F, p_F)."""

    revolute: bool
    axis: list
    R_o: sp.Matrix
    p_o: sp.Matrix
    R_F: sp.Matrix
    p_F: sp.Matrix
    F_identity: bool
    cth: sp.Expr = None   # cos / sin of q_i + offset (revolute)
    sth: sp.Expr = None
    disp: sp.Expr = None  # q_i + offset (prismatic)


class ChainPrograms:
    """Builds the programs of one chain (shared kinematics, one :class:`Program`).

    Parameters
    ----------
    chain : servogen.robots.chain.Chain
        The chain.
    sym : ChainSymbols
        Its symbols.
    """

    def __init__(self, chain: Chain, sym: ChainSymbols):
        self.chain, self.sym = chain, sym
        self.P = Program("w")
        self.exact = True
        self.links: list[_Link] = []
        for i, jt in enumerate(chain.joints):
            R_o, p_o, e1 = fixed_transform(jt.origin)
            R_F, p_F, e2 = fixed_transform(jt.inertial.frame)
            ax = [rational(a) for a in jt.axis]
            if sum(a * a for a in ax) != 1:
                self.exact = False
            self.exact = self.exact and e1 and e2
            L = _Link(jt.type == "revolute", ax, R_o, p_o, R_F, p_F, not jt.inertial.frame)
            if L.revolute:
                co, so, e3 = cos_sin(jt.offset)
                self.exact = self.exact and e3
                L.cth = self.P.let(sym.c[i] * co - sym.s[i] * so)
                L.sth = self.P.let(sym.s[i] * co + sym.c[i] * so)
            else:
                L.disp = sym.q[i] + rational(jt.offset)
            self.links.append(L)
        self.gravity = [rational(g) for g in chain.gravity]

    # rotation of the joint motion and of the whole joint transform
    def _Rm(self, L: _Link) -> sp.Matrix:
        if not L.revolute:
            return sp.eye(3)
        c, s = L.cth, L.sth
        k = L.axis
        if k == [0, 0, 1]:
            return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        K = sp.Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        return sp.eye(3) + s * K + (1 - c) * K * K   # Rodrigues

    def rotT(self, i: int, v: Sequence[Any]) -> Vec:
        """``E_i^T v``: a parent-frame vector in body ``i``'s frame.

        Parameters
        ----------
        i : int
            The body (0-based).
        v : sequence
            A parent-frame vector.

        Returns
        -------
        list
            The vector in body ``i``'s frame.
        """
        L = self.links[i]
        v = self.P.vec(matTvec(L.R_o, v))
        return self.P.vec(matTvec(self._Rm(L), v)) if L.revolute else v

    def rot(self, i: int, v: Sequence[Any]) -> Vec:
        """``E_i v``: a body-``i`` vector in the parent frame.

        Parameters
        ----------
        i : int
            The body (0-based).
        v : sequence
            A body-frame vector.

        Returns
        -------
        list
            The vector in the parent frame.
        """
        L = self.links[i]
        if L.revolute:
            v = self.P.vec(matvec(self._Rm(L), v))
        return self.P.vec(matvec(L.R_o, v))

    def P_of(self, i: int) -> list:
        """Position of body ``i``'s origin in the parent frame.

        Parameters
        ----------
        i : int
            The body (0-based).

        Returns
        -------
        list
            The position.
        """
        L = self.links[i]
        p = list(L.p_o)
        if not L.revolute:
            p = [p[r] + sum((L.R_o[r, k] * L.axis[k] for k in range(3)), sp.Integer(0)) * L.disp for r in range(3)]
        return self.P.vec(p)

    def _shift_acc(self, a, w, wd, p) -> list:
        """Acceleration of a point ``p`` of a body: ``a + wd x p + w x (w x p)``."""
        P = self.P
        if all(x == 0 for x in p):
            return list(a)
        wxp = P.vec(cross(w, p))
        return P.vec([a[r] + x + y for r, (x, y) in enumerate(zip(cross(wd, p), cross(w, wxp)))])

    def kinematics(self, qd: Sequence[Any], qdd: Sequence[Any], gravity: bool = True) -> list[tuple[Vec, Vec, Vec]]:
        """Forward recursion: per body (w, wd, a) in its frame, ``a`` of its origin with the
        base accelerated by ``-g``. ``qd``/``qdd`` may be zero vectors.

        Parameters
        ----------
        qd, qdd : sequence
            Joint velocities and accelerations (symbols or zeros).
        gravity : bool
            Accelerate the base by ``-g``.

        Returns
        -------
        list
            Per body ``(w, wd, a)``.
        """
        P, z0 = self.P, sp.Integer(0)
        w, wd = [z0] * 3, [z0] * 3
        a = [-g for g in self.gravity] if gravity else [z0] * 3
        out = []
        for i, L in enumerate(self.links):
            a_par = self._shift_acc(a, w, wd, self.P_of(i))
            wj, wdj, aj = self.rotT(i, w), self.rotT(i, wd), self.rotT(i, a_par)
            ax = L.axis
            if L.revolute:
                w = P.vec([wj[r] + ax[r] * qd[i] for r in range(3)])
                wd = P.vec([wdj[r] + x * qd[i] + ax[r] * qdd[i] for r, x in enumerate(cross(wj, ax))])
                a = aj
            else:
                w, wd = wj, wdj
                a = P.vec([aj[r] + 2 * x * qd[i] + ax[r] * qdd[i] for r, x in enumerate(cross(w, ax))])
            out.append((w, wd, a))
        return out

    def _in_inertial_frame(self, i: int, kin: tuple[Vec, Vec, Vec]) -> tuple[Vec, Vec, Vec]:
        """Body ``i``'s ``(w, wd, a)`` in its inertial frame (``a`` of that frame's origin)."""
        w, wd, a = kin
        L = self.links[i]
        if L.F_identity:
            return w, wd, a
        aF = self._shift_acc(a, w, wd, list(L.p_F))
        w2, wd2, a2 = (self.P.vec(matTvec(L.R_F, v)) for v in (w, wd, aF))
        return w2, wd2, a2

    def _in_body_frame(self, i: int, F: Vec, N: Vec) -> tuple[Vec, Vec]:
        """A wrench about the inertial frame's origin, in its axes, as one about body ``i``'s
        origin in the body frame."""
        L = self.links[i]
        if L.F_identity:
            return F, N
        F = self.P.vec(matvec(L.R_F, F))
        N = self.P.vec([x + y for x, y in zip(matvec(L.R_F, N), cross(list(L.p_F), F))])
        return F, N

    def link_wrench(self, i: int, kin: tuple[Vec, Vec, Vec], M: Any, MS: Sequence[Any],
                    I: sp.Matrix) -> tuple[Vec, Vec]:
        """Newton–Euler wrench (force, moment about the body origin, body frame) of link
        ``i`` with standard parameters ``M, MS, I`` (about its inertial frame).

        Parameters
        ----------
        i : int
            The body (0-based).
        kin : list
            :meth:`kinematics`'s output.
        M, MS, I : sympy.Expr
            Mass, first moments and inertia about the inertial frame's origin.

        Returns
        -------
        tuple of list
            ``(F, N)``.
        """
        P = self.P
        w, wd, a = self._in_inertial_frame(i, kin)
        wxms = P.vec(cross(w, MS))
        F = P.vec([M * a[r] + x + y for r, (x, y) in enumerate(zip(cross(wd, MS), cross(w, wxms)))])
        Iw = P.vec(matvec(I, w))
        N = P.vec([x + y + z for x, y, z in zip(matvec(I, wd), cross(w, Iw), cross(MS, a))])
        return self._in_body_frame(i, F, N)

    def link_wrench_com(self, i: int, kin: tuple[Vec, Vec, Vec], m: Any, c: Sequence[Any],
                        Ic: sp.Matrix) -> tuple[Vec, Vec]:
        """The same wrench from the physical parameters (mass, COM, inertia about the COM,
        in the inertial frame): ``F = m a_c``, ``N = I_c wd + w x (I_c w) + c x F`` —
        no per-call map to the standard parameters.

        Parameters
        ----------
        i : int
            The body (0-based).
        kin : list
            :meth:`kinematics`'s output.
        m, c, Ic : sympy.Expr
            Mass, centre of mass and inertia about it.

        Returns
        -------
        tuple of list
            ``(F, N)``.
        """
        P = self.P
        w, wd, a = self._in_inertial_frame(i, kin)
        ac = self._shift_acc(a, w, wd, c)
        F = P.vec([m * x for x in ac])
        Iw = P.vec(matvec(Ic, w))
        N = P.vec([x + y + z for x, y, z in zip(matvec(Ic, wd), cross(w, Iw), cross(c, F))])
        return self._in_body_frame(i, F, N)

    def project(self, i: int, f: Sequence[Any], n: Sequence[Any]) -> Any:
        """The joint torque (or force) of body ``i``'s wrench: its moment (or force) along the axis.

        Parameters
        ----------
        i : int
            The body (0-based).
        f, n : list
            Force and moment in the body frame.

        Returns
        -------
        sympy.Expr
            The program's symbol of the torque.
        """
        L = self.links[i]
        return self.P.let(dot(L.axis, n if L.revolute else f))

    def to_parent(self, i: int, f: Sequence[Any], n: Sequence[Any]) -> tuple[Vec, Vec]:
        """Body ``i``'s wrench in its parent's frame (moment about the parent's origin).

        Parameters
        ----------
        i : int
            The body (0-based).
        f, n : list
            Force and moment in the body frame.

        Returns
        -------
        tuple of list
            ``(f, n)`` in the parent frame.
        """
        f2 = self.rot(i, f)
        n2 = self.P.vec([x + y for x, y in zip(self.rot(i, n), cross(self.P_of(i), f2))])
        return f2, n2

    def std_of_link(self, i: int, std: dict) -> tuple[Any, Vec, sp.Matrix]:
        """``M, MS, I`` of link ``i`` from {standard name: value} (missing: 0).

        Parameters
        ----------
        i : int
            The link (0-based).
        std : dict
            Standard name -> value.

        Returns
        -------
        tuple
            ``(M, MS, I)``.
        """
        g = lambda k: std.get(f"{k}{i + 1}", sp.Integer(0))
        I = sp.Matrix([[g("XX"), g("XY"), g("XZ")], [g("XY"), g("YY"), g("YZ")], [g("XZ"), g("YZ"), g("ZZ")]])
        return g("M"), [g("MX"), g("MY"), g("MZ")], I

    def inverse_dynamics(self, qd: Sequence[Any], qdd: Sequence[Any], std: dict | None = None,
                         gravity: bool = True, links: Sequence[dict] | None = None) -> list:
        """``tau = H qdd + C qd + D qd + g`` by recursive Newton–Euler, in the standard
        parameters ``std`` ({name: value}) or in the physical ones (``links``: per joint
        ``{"m", "c", "I", "fv"}``).

        Parameters
        ----------
        qd, qdd : sequence
            Joint velocities and accelerations.
        std : dict, optional
            Standard name -> value.
        gravity : bool
            Include gravity.
        links : sequence of dict, optional
            Per joint physical parameters (instead of ``std``).

        Returns
        -------
        list
            ``tau``.
        """
        kin = self.kinematics(qd, qdd, gravity)
        n = len(self.links)
        tau: list[Any] = [None] * n
        f: Vec | None = None
        nn: Vec = []
        for i in reversed(range(n)):
            if links is not None:
                F, N = self.link_wrench_com(i, kin[i], links[i]["m"], links[i]["c"], links[i]["I"])
                fv = links[i]["fv"]
            else:
                assert std is not None  # the standard parameters when no links are given
                F, N = self.link_wrench(i, kin[i], *self.std_of_link(i, std))
                fv = std.get(f"FV{i + 1}", 0)
            if f is not None:
                fp, np_ = self.to_parent(i + 1, f, nn)
                F, N = self.P.vec([x + y for x, y in zip(F, fp)]), self.P.vec([x + y for x, y in zip(N, np_)])
            f, nn = F, N
            tau[i] = self.P.let(self.project(i, f, nn) + fv * qd[i])
        return tau

    def regressor_columns(self, qd: Sequence[Any], qdd: Sequence[Any], names: Sequence[str]) -> dict[str, list]:
        """Column ``d tau / d p`` for each standard parameter name ``p`` (e.g. ``"MX3"``).

        Parameters
        ----------
        qd, qdd : sequence
            Joint velocities and accelerations.
        names : sequence of str
            Standard parameter names.

        Returns
        -------
        dict
            Name -> column.
        """
        kin = self.kinematics(qd, qdd, True)
        n, z = len(self.links), sp.Integer(0)
        cols = {}
        for name in names:
            k, i = name.rstrip("0123456789"), int(name[len(name.rstrip("0123456789")):]) - 1
            col = [z] * n
            if k == "FV":
                col[i] = qd[i]
                cols[name] = col
                continue
            M, MS, I = self.std_of_link(i, {name: sp.Integer(1)})
            f, nn = self.link_wrench(i, kin[i], M, MS, I)
            for j in range(i, -1, -1):
                col[j] = self.project(j, f, nn)
                if j:
                    f, nn = self.to_parent(j, f, nn)
            cols[name] = col
        return cols

    def conjugate_joint(self, i: int, I: sp.Matrix) -> sp.Matrix:
        """``E_i I E_i^T`` of a symmetric ``I`` (body ``i``'s rotation, its joint's motion
        and fixed rotation). About ``z``, the joint's part by the double angle
        (``cos 2q = c^2 - s^2``, ``sin 2q = 2 s c``, once per joint): ``I'_xx + I'_yy =
        I_xx + I_yy``, ``I'_xx - I'_yy = (I_xx - I_yy) cos 2q - 2 I_xy sin 2q``, ``I'_xy =
        (I_xx - I_yy)/2 sin 2q + I_xy cos 2q`` — 18 operations instead of 33.

        Parameters
        ----------
        i : int
            The body (0-based).
        I : sympy.Matrix
            A symmetric 3 x 3 matrix in body ``i``'s frame.

        Returns
        -------
        sympy.Matrix
            ``E_i I E_i^T``.
        """
        P, L = self.P, self.links[i]
        if L.revolute and L.axis == [0, 0, 1]:
            c, s = L.cth, L.sth
            c2, s2 = P.let(c * c - s * s), P.let(2 * s * c)
            t, u = P.let(I[0, 0] + I[1, 1]), P.let((I[0, 0] - I[1, 1]) / 2)
            xx = P.let(t / 2 + u * c2 - I[0, 1] * s2)
            xy, yy = P.let(u * s2 + I[0, 1] * c2), P.let(t - xx)
            xz, yz = P.let(c * I[0, 2] - s * I[1, 2]), P.let(s * I[0, 2] + c * I[1, 2])
            J = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, I[2, 2]]])
        elif L.revolute:
            R = self._Rm(L)
            J = R * I * R.T
        else:
            J = I
        J = L.R_o * J * L.R_o.T
        return sp.Matrix(3, 3, lambda r, k: P.let(J[max(r, k), min(r, k)]))

    def _shift(self, M, h, I, rotate, p, conjugate=None):
        """Body parameters (mass, first moment and inertia about its frame origin) in a
        frame where the body frame sits at ``rotate`` (``v -> R v``) and position ``p``:
        ``h' = R h + M p``, ``I' = R I R^T + M(|p|^2 E - p p^T) + 2(p.Rh)E - p Rh^T - Rh p^T``
        (``conjugate``: ``I -> R I R^T`` when there is a cheaper one than two rotations)."""
        P = self.P
        Rh = rotate(h)
        if conjugate is not None:
            RI = conjugate(I)
        else:
            A = [rotate([I[0, k], I[1, k], I[2, k]]) for k in range(3)]        # columns of R I
            B = [rotate([A[0][r], A[1][r], A[2][r]]) for r in range(3)]        # R (R I)^T = R I R^T
            RI = sp.Matrix(3, 3, lambda r, k: B[max(r, k)][min(r, k)])   # symmetric: the lower triangle
        if all(x == 0 for x in p):
            return M, Rh, RI
        E3 = sp.eye(3)
        pp, ph = dot(p, p), P.let(dot(p, Rh))
        I2 = sp.Matrix(3, 3, lambda r, k: P.let(RI[r, k] + M * (pp * E3[r, k] - p[r] * p[k])
                                                 + 2 * ph * E3[r, k] - p[r] * Rh[k] - Rh[r] * p[k]))
        return M, P.vec([Rh[r] + M * p[r] for r in range(3)]), I2

    def inertia(self, std: dict) -> sp.Matrix:
        """``H(q)`` by the composite-rigid-body recursion.

        Parameters
        ----------
        std : dict
            Standard name -> value.

        Returns
        -------
        sympy.Matrix
            ``H``.
        """
        P, n = self.P, len(self.links)
        comp: list[Any] = [None] * n
        for i in reversed(range(n)):
            L = self.links[i]
            M, MS, I = self.std_of_link(i, std)
            if not L.F_identity:
                M, MS, I = self._shift(M, MS, I, lambda v, R=L.R_F: P.vec(matvec(R, v)), list(L.p_F))
            if i + 1 < n:
                Mc, hc, Ic = comp[i + 1]
                Mc, hc, Ic = self._shift(Mc, hc, Ic, lambda v, j=i + 1: self.rot(j, v), self.P_of(i + 1),
                                         lambda I, j=i + 1: self.conjugate_joint(j, I))
                M, MS, I = P.let(M + Mc), P.vec([x + y for x, y in zip(MS, hc)]), I + Ic
                I = sp.Matrix(3, 3, lambda r, k, I=I: P.let(I[r, k]))
            comp[i] = (M, MS, I)
        H = sp.zeros(n, n)
        for i in range(n):
            L = self.links[i]
            M, h, I = comp[i]
            ax = L.axis
            if L.revolute:
                f, nn = P.vec(cross(ax, h)), P.vec(matvec(I, ax))
            else:
                f, nn = P.vec([M * a for a in ax]), P.vec(cross(h, ax))
            for j in range(i, -1, -1):
                H[j, i] = H[i, j] = self.project(j, f, nn)
                if j:
                    f, nn = self.to_parent(j, f, nn)
        return H

    def target(self) -> list:
        """Target position in the base frame (the chain of transforms and the tip; the
        tip's numbers do not enter the regressor, so they leave :attr:`exact` alone).

        Returns
        -------
        list
            ``x``.
        """
        _, pt, _ = fixed_transform(self.chain.tip)
        x = list(pt)
        for i in reversed(range(len(self.links))):   # x_parent = E_i x + P_i
            x = self.P.vec([u + v for u, v in zip(self.rot(i, x), self.P_of(i))])
        return x


# ---- the model --------------------------------------------------------------------------

@dataclass
class RecursiveModel:
    """Programs of a chain's numeric functions and its exact base parameters.

    ``program`` holds every step; ``tau``, ``H``, ``Y`` (base columns), ``x`` are its
    outputs. ``std_symbols`` are the program's parameter inputs (``sym.std``);
    ``theta = base.theta_of_std`` (exact).

    Attributes
    ----------
    robot : object
        The robot derived.
    chain : servogen.robots.chain.Chain
        Its chain.
    sym : ChainSymbols
        The symbols.
    program : servogen.derive.program.Program
        Every step.
    tau : list
        Inverse dynamics in the standard parameters.
    tau_pi : list
        The same in the physical parameters.
    H : sympy.Matrix
        The inertia matrix.
    Y : sympy.Matrix
        The base regressor's columns.
    x : list
        The target position.
    base : servogen.derive.base_parameters.BaseParameters
        The base parameters.
    exact : bool
        Every number of the chain is exact.
    timings : dict
        Seconds per step.
    """

    robot: object
    chain: Chain
    sym: ChainSymbols
    program: Program
    tau: list             # in the standard parameters (the *_theta variants)
    tau_pi: list          # in the physical parameters pi (no per-call map)
    H: sp.Matrix
    Y: sp.Matrix
    x: list
    base: BaseParameters
    exact: bool
    timings: dict = field(default_factory=dict)
    derivatives: object = None   # DerivativePrograms in the base parameters (rnea_derivatives.py)

    @property
    def n(self) -> int:
        return self.chain.n

    @property
    def beta(self) -> sp.Matrix:
        """``theta = beta(pi)`` (structural zeros applied)."""
        return self.base.theta_of_std.xreplace(dict(zip(self.sym.std, self.sym.std_of_pi)))

    @property
    def std(self) -> dict:
        return dict(zip(self.sym.std_names, self.sym.std))


def _torus_point(rng, n, nq):
    """A rational point: (s_i, c_i) on the unit circle, q (prismatic), qd, qdd."""
    s, c = [], []
    for _ in range(n):
        t = Fraction(int(rng.integers(-9, 10)), int(rng.integers(1, 8)))
        s.append(2 * t / (1 + t * t))
        c.append((1 - t * t) / (1 + t * t))
    r = lambda: Fraction(int(rng.integers(-20, 21)), int(rng.integers(1, 6)))
    return s, c, [r() for _ in range(nq)], [r() for _ in range(n)], [r() for _ in range(n)]


def derive_recursive(robot: str | Path | Robot | Chain, *, verbose: bool = False,
                     snap: float = SNAP_TOLERANCE) -> RecursiveModel:
    """Programs and exact base parameters of a description (or preset name / TOML path)
    or a :class:`~servogen.robots.chain.Chain` (taken as it is: ``snap``, the angle
    snapping tolerance of :func:`~servogen.robots.description.chain_from_description`, applies
    to descriptions).

    Parameters
    ----------
    robot : str, path, description or Chain
        The robot.
    verbose : bool
        Print the time of each step.
    snap : float
        The angle snapping tolerance (rad).

    Returns
    -------
    RecursiveModel
        The programs.
    """
    from servogen.robots import load_robot

    t0 = time.perf_counter()
    if isinstance(robot, Chain):
        chain = robot
    else:
        robot = load_robot(robot)
        chain = chain_from_description(robot, snap=snap)
    sym = chain_symbols(chain)
    cp = ChainPrograms(chain, sym)
    std = dict(zip(sym.std_names, sym.std))
    tau = cp.inverse_dynamics(list(sym.qd), list(sym.qdd), std)
    tau_pi = cp.inverse_dynamics(list(sym.qd), list(sym.qdd), links=sym.links)
    H = cp.inertia(std)
    x = cp.target()
    if chain.planar:
        x = x[:2]
    cols = cp.regressor_columns(list(sym.qd), list(sym.qdd), sym.std_names)
    t = {"programs": time.perf_counter() - t0}

    t0 = time.perf_counter()
    prism = [i for i, j in enumerate(chain.joints) if j.type == "prismatic"]
    flat = [cols[nm][k] for k in range(chain.n) for nm in sym.std_names]
    inputs = [*sym.s, *sym.c, *[sym.q[i] for i in prism], *sym.qd, *sym.qdd]
    rng = np.random.default_rng(0)
    p, n = len(sym.std_names), chain.n
    try:      # rational numbers only: exact samples
        f_eval, exact, n_samples = exact_evaluator(cp.P, inputs, flat), cp.exact, -(-p // n) + 3
    except ValueError:      # a floating-point cosine or sine: samples in floating point, more of them
        f_eval, exact, n_samples = float_evaluator(cp.P, inputs, flat), False, 3 * -(-p // n) + 3

    def rows(k):
        out = []
        for _ in range(k):
            v = f_eval(*(x for part in _torus_point(rng, n, len(prism)) for x in part))
            out.extend(v[r * p:(r + 1) * p] for r in range(n))
        return out

    base = base_from_samples(rows(n_samples), rows(3), sym.std_names, sym.std, exact=exact)
    t["base_parameters"] = time.perf_counter() - t0
    Y = sp.Matrix(n, len(base.pivots), lambda k, j: cols[sym.std_names[base.pivots[j]]][k])
    t0 = time.perf_counter()
    deriv = rnea_derivatives(lambda: ChainPrograms(chain, sym), theta_standard(sym, base))
    t["derivatives"] = time.perf_counter() - t0
    if verbose:
        print(f"derived {chain.name} (recursive): {len(cp.P)} steps, " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    return RecursiveModel(robot, chain, sym, cp.P, tau, tau_pi, H, Y, x, base, exact, t, deriv)


def theta_standard(sym: ChainSymbols, base: BaseParameters) -> dict:
    """{standard name: value} of the base-parameter form: each base parameter's own
    standard symbol (it stands for ``theta_j``), the other standard parameters zero.

    Parameters
    ----------
    sym : ChainSymbols
        The chain's symbols.
    base : servogen.derive.base_parameters.BaseParameters
        The base parameters.

    Returns
    -------
    dict
        Standard name -> value.
    """
    std = {nm: sp.Integer(0) for nm in sym.std_names}
    for k in base.pivots:
        std[sym.std_names[k]] = sym.std[k]
    return std
