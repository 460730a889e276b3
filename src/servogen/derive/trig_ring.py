"""Spatial arms in a polynomial ring: fast, exact, canonical trigonometric algebra.

Every quantity of a revolute serial arm with numeric DH constants is a polynomial in
``s_i = sin q_i``, ``c_i = cos q_i``, the joint rates and the (linear) standard
parameters. Working in SymPy's sparse polynomial ring over QQ, reduced modulo
``s_i^2 + c_i^2 - 1`` after every product, is orders of magnitude faster than
``Expr`` arithmetic, and the reduced form is canonical (equal functions, equal
polynomials), so cancellations happen without any simplification pass.
``d/dq_i = c_i d/ds_i - s_i d/dc_i``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyElement, ring

from servogen.derive.parameters import Symbols, exact, rational

if TYPE_CHECKING:
    from servogen.robots.description import SpatialArm


def _rational(value: sp.Expr):
    v = sp.nsimplify(value) if value.is_number else value
    if v.is_Rational:
        return QQ(int(v.p), int(v.q))
    return QQ.from_sympy(rational(float(v)))


class TrigRing:
    """The polynomial ring over QQ in ``sin q_i, cos q_i``, the rates, the standard parameters
    and ``g0``, with the ideal ``sin^2 + cos^2 - 1`` that reduces its elements.

    Parameters
    ----------
    sym : servogen.derive.parameters.Symbols
        The model's symbols.
    """
    def __init__(self, sym: Symbols) -> None:
        n = len(sym.q)
        self.sym = sym
        self.s = sp.symbols(f"_s1:{n + 1}", real=True)
        self.c = sp.symbols(f"_c1:{n + 1}", real=True)
        extra = [sym.g0] if sym.g0 != 0 else []
        gens = [*self.s, *self.c, *sym.qd, *sym.qdd, *sym.std, *extra]
        self.R, *g = ring(gens, QQ)
        self.S, self.C = g[:n], g[n: 2 * n]
        self.QD = g[2 * n: 3 * n]
        self.QDD = g[3 * n: 4 * n]
        self.STD = dict(zip(sym.std_names, g[4 * n: 4 * n + len(sym.std)]))
        self.G0 = g[-1] if extra else self.R(0)
        self.ideal = [si**2 + ci**2 - 1 for si, ci in zip(self.S, self.C)]
        self.n = n

    def std(self, name: str) -> PolyElement:
        """The ring element of a standard parameter (0 when it vanishes structurally).

        Parameters
        ----------
        name : str
            The parameter's name.

        Returns
        -------
        PolyElement
            The element.
        """
        return self.STD.get(name, self.R(0))

    def const(self, value: float | sp.Expr) -> PolyElement:
        """An exact constant of the ring.

        Parameters
        ----------
        value : float or sympy.Expr
            The value (made rational).

        Returns
        -------
        PolyElement
            The element.
        """
        return self.R(_rational(value))

    def red(self, p: PolyElement) -> PolyElement:
        """``p`` reduced by ``sin^2 + cos^2 = 1``.

        Parameters
        ----------
        p : PolyElement
            An element.

        Returns
        -------
        PolyElement
            The remainder.
        """
        return p.rem(self.ideal)

    def d(self, p: PolyElement, i: int) -> PolyElement:
        """d p / d q_i.

        Parameters
        ----------
        p : PolyElement
            An element.
        i : int
            The joint (0-based).

        Returns
        -------
        PolyElement
            The derivative, reduced.
        """
        return self.red(self.C[i] * p.diff(self.S[i]) - self.S[i] * p.diff(self.C[i]))

    def mat_mul(self, A: list[list[PolyElement]],
                B: list[list[PolyElement]]) -> list[list[PolyElement]]:
        """The product of two matrices of ring elements (lists of rows), reduced.

        Parameters
        ----------
        A, B : list of list of PolyElement
            The matrices.

        Returns
        -------
        list of list of PolyElement
            ``A B``.
        """
        return [[self.red(sum((A[i][k] * B[k][j] for k in range(len(B))), self.R(0)))
                 for j in range(len(B[0]))] for i in range(len(A))]

    def to_expr(self, p: PolyElement) -> sp.Expr:
        """A ring element as a SymPy expression in ``sin q_i``, ``cos q_i``.

        Parameters
        ----------
        p : PolyElement
            The element.

        Returns
        -------
        sympy.Expr
            The expression.
        """
        e = p.as_expr()
        rep = {**{s: sp.sin(q) for s, q in zip(self.s, self.sym.q)},
               **{c: sp.cos(q) for c, q in zip(self.c, self.sym.q)}}
        return e.xreplace(rep)

    def to_matrix(self, M: list[list[PolyElement]]) -> sp.Matrix:
        """A matrix of ring elements as a SymPy matrix.

        Parameters
        ----------
        M : list of list of PolyElement
            The matrix.

        Returns
        -------
        sympy.Matrix
            The matrix.
        """
        return sp.Matrix([[self.to_expr(p) for p in row] for row in M])


def _dh(tr: TrigRing, i: int, L, convention: str):
    """T_{i-1,i} with joint variable q_i (+ offset) as ring elements."""
    R = tr.R
    off = exact(L.offset)
    co, so = tr.const(sp.cos(off)), tr.const(sp.sin(off))
    ct = tr.C[i] * co - tr.S[i] * so     # cos(q_i + offset)
    st = tr.S[i] * co + tr.C[i] * so     # sin(q_i + offset)
    al = exact(L.alpha)
    ca_, sa = tr.const(sp.cos(al)), tr.const(sp.sin(al))
    a, d = tr.const(exact(L.a)), tr.const(exact(L.d))
    one, zero = R(1), R(0)
    if convention == "standard":  # Rz(th) Tz(d) Tx(a) Rx(alpha)
        return [[ct, -st * ca_, st * sa, a * ct],
                [st, ct * ca_, -ct * sa, a * st],
                [zero, sa, ca_, d],
                [zero, zero, zero, one]]
    # modified (Craig): Rx(alpha) Tx(a) Rz(th) Tz(d)
    return [[ct, -st, zero, a],
            [st * ca_, ct * ca_, -sa, -sa * d],
            [st * sa, ct * sa, ca_, ca_ * d],
            [zero, zero, zero, one]]


def spatial_model(robot: SpatialArm, sym: Symbols) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix,
                                                             sp.Matrix, sp.Matrix, sp.Matrix,
                                                             sp.Expr, sp.Matrix]:
    """x, J, Jd, H, C, g, V and the standard regressor Y_std of a spatial arm (SymPy,
    standard parameters). ``D = diag(FV)`` is added to the regressor here.

    Parameters
    ----------
    robot : servogen.robots.description.SpatialArm
        The description.
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    tuple
        ``(x, J, Jd, H, C, g, V, Y_std)``.
    """
    tr = TrigRing(sym)
    n = tr.n
    R0 = tr.R(0)
    T = [[tr.R(int(i == j)) for j in range(4)] for i in range(4)]
    Ts = []
    for i, L in enumerate(robot.links):
        T = tr.mat_mul(T, _dh(tr, i, L, robot.convention))
        Ts.append(T)
    frames = ([[[tr.R(int(i == j)) for j in range(4)] for i in range(4)]] + Ts[:-1]
              if robot.convention == "standard" else Ts)
    axes = [[F[r][2] for r in range(3)] for F in frames]

    def col(T, k):
        return [T[r][k] for r in range(3)]

    H = [[R0] * n for _ in range(n)]
    V = R0
    for i in range(n):
        Ri = [[Ts[i][r][c] for c in range(3)] for r in range(3)]
        p = col(Ts[i], 3)
        Jo = [[tr.d(p[r], j) for j in range(n)] for r in range(3)]
        Jw = [[axes[j][r] if j <= i else R0 for j in range(n)] for r in range(3)]
        S = lambda k: tr.std(f"{k}{i + 1}")  # noqa: B023 -- used in this iteration
        MS = [S("MX"), S("MY"), S("MZ")]
        ms = [tr.red(sum((Ri[r][k] * MS[k] for k in range(3)), R0)) for r in range(3)]
        Io = [[S("XX"), S("XY"), S("XZ")], [S("XY"), S("YY"), S("YZ")], [S("XZ"), S("YZ"), S("ZZ")]]
        RIRt = tr.mat_mul(tr.mat_mul(Ri, Io), [list(r) for r in zip(*Ri)])
        wJ = [list(r) for r in zip(*Jw)]  # Jw^T (n x 3)
        oJ = [list(r) for r in zip(*Jo)]
        skew = [[R0, -ms[2], ms[1]], [ms[2], R0, -ms[0]], [-ms[1], ms[0], R0]]
        cross = tr.mat_mul(tr.mat_mul(wJ, skew), Jo)     # Jw^T S(ms) Jo
        rot = tr.mat_mul(tr.mat_mul(wJ, RIRt), Jw)       # Jw^T I_o Jw
        lin = tr.mat_mul(oJ, Jo)                         # Jo^T Jo
        M = S("M")
        for a_ in range(n):
            for b in range(n):
                H[a_][b] = H[a_][b] + tr.red(M * lin[a_][b]) + cross[a_][b] + cross[b][a_] + rot[a_][b]
        V = V + tr.G0 * (M * p[2] + ms[2])
    dH = [[[tr.d(H[k][j], i) for j in range(n)] for k in range(n)] for i in range(n)]
    half = QQ(1, 2)
    C = [[sum(((dH[i][k][j] + dH[j][k][i] - dH[k][i][j]) * tr.QD[i] for i in range(n)), R0) * half
          for j in range(n)] for k in range(n)]
    g = [[tr.d(V, i)] for i in range(n)]
    tgt = [tr.const(exact(v)) for v in robot.target] + [tr.R(1)]
    x = [[tr.red(sum((Ts[-1][r][k] * tgt[k] for k in range(4)), R0))] for r in range(3)]
    J = [[tr.d(x[r][0], j) for j in range(n)] for r in range(3)]
    Jd = [[tr.red(sum((tr.d(J[r][j], i) * tr.QD[i] for i in range(n)), R0)) for j in range(n)] for r in range(3)]
    tau = [sum((H[k][j] * tr.QDD[j] + C[k][j] * tr.QD[j] for j in range(n)), R0)
           + g[k][0] + tr.std(f"FV{k + 1}") * tr.QD[k] for k in range(n)]
    gens_std = [tr.STD[nm] for nm in sym.std_names]
    Y = [[t.diff(p) for p in gens_std] for t in tau]
    m = tr.to_matrix
    Y_std = m(Y) if gens_std else sp.zeros(n, 0)
    return m(x), m(J), m(Jd), m(H), m(C), m(g), tr.to_expr(V), Y_std
