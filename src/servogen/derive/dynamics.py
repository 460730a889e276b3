"""Euler–Lagrange model (1)–(2) in the standard parameters (SymPy).

``H`` from the kinetic energy, ``C`` from the Christoffel symbols (so that ``H' - 2C`` is
skew), ``g`` from the potential energy, ``D = diag(FV)``. Everything is linear in the
standard parameters ``Symbols.std``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import sympy as sp

from servogen.derive.kinematics import absolute_angles, phasor_dot
from servogen.derive.parameters import Symbols, std_symbol

if TYPE_CHECKING:
    from servogen.robots.description import PlanarArm, SpatialArm


def linear_coefficients(e: sp.Expr, params: Iterable[sp.Symbol]) -> dict[sp.Symbol, sp.Expr]:
    """{parameter: coefficient} of an expanded expression linear in ``params``, in one
    pass over its terms (much faster than differentiating or ``collect``).

    Parameters
    ----------
    e : sympy.Expr
        The expression, expanded.
    params : iterable of sympy.Symbol
        The parameters.

    Returns
    -------
    dict
        Parameter -> coefficient.
    """
    wanted = set(params)
    out: dict[sp.Symbol, sp.Expr] = {}
    for term in sp.Add.make_args(e):
        hit = [f for f in sp.Mul.make_args(term) if f in wanted]
        if len(hit) != 1:
            if term == 0:
                continue
            raise ValueError(f"term {term} is not linear in exactly one parameter")
        p = hit[0]
        out[p] = out.get(p, 0) + term / p
    return out


def standard_regressor(H: sp.Matrix, C: sp.Matrix, D: sp.Matrix, g: sp.Matrix,
                       sym: Symbols) -> sp.Matrix:
    """Y_std with ``H qdd + C qd + D qd + g = Y_std std``, from the parameter coefficients
    of each (expanded) entry — no product ``tau`` is ever expanded.

    Parameters
    ----------
    H, C, D, g : sympy.Matrix
        The model's matrices.
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    sympy.Matrix
        ``Y_std``.
    """
    n = H.shape[0]
    col = {p: j for j, p in enumerate(sym.std)}
    acc: list[list[list]] = [[[] for _ in sym.std] for _ in range(n)]
    for k in range(n):
        for M, rate in ((H, sym.qdd), (C, sym.qd), (D, sym.qd)):
            for j in range(n):
                for p, c in linear_coefficients(M[k, j], sym.std).items():
                    acc[k][col[p]].append(sp.expand(c * rate[j]))
        for p, c in linear_coefficients(g[k], sym.std).items():
            acc[k][col[p]].append(c)
    return sp.Matrix(n, len(sym.std), lambda k, j: sp.Add(*acc[k][j]))


def planar_energies(robot: PlanarArm, sym: Symbols) -> tuple[sp.Expr, sp.Expr]:
    """Kinetic and potential energy of a planar arm (docs/algorithm.md §1).

    Per link, with ``v_o`` the link-origin velocity and ``ms = MX u(theta) + MY u(theta+pi/2)``:
    ``K_i = 1/2 M |v_o|^2 + v_o . (omega x ms) + 1/2 ZZ omega^2`` and
    ``V_i = g0 (M y_o + ms_y)``.

    Parameters
    ----------
    robot : servogen.robots.description.PlanarArm
        The description.
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    tuple of sympy.Expr
        ``(K, V)``.
    """
    th = absolute_angles(sym.q)
    thd = absolute_angles(sym.qd)  # theta_i' = qd_1 + ... + qd_i
    ls = list(sym.geometry)
    half = sp.Rational(1, 2)
    K, V = sp.Integer(0), sp.Integer(0)
    for i in range(robot.n):
        S = lambda k: std_symbol(sym, f"{k}{i + 1}")  # noqa: B023 -- used in this iteration
        vo = [(ls[k] * thd[k], th[k] + sp.pi / 2) for k in range(i)]
        w_ms = [(S("MX") * thd[i], th[i] + sp.pi / 2), (S("MY") * thd[i], th[i] + sp.pi)]
        K += half * S("M") * phasor_dot(vo, vo) + phasor_dot(vo, w_ms) + half * S("ZZ") * thd[i] ** 2
        yo = sum((ls[k] * sp.sin(th[k]) for k in range(i)), sp.Integer(0))
        V += sym.g0 * (S("M") * yo + S("MX") * sp.sin(th[i]) + S("MY") * sp.cos(th[i]))
    return K, V


def inertia_matrix(robot: PlanarArm, sym: Symbols) -> tuple[sp.Matrix, sp.Expr]:
    """``H(q)`` (symmetric, entries expanded) and the potential energy ``V(q)`` of a
    planar arm (spatial arms: :func:`servogen.derive.trig_ring.spatial_model`).

    Parameters
    ----------
    robot : servogen.robots.description.PlanarArm
        The description (a spatial arm is refused).
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    tuple
        ``(H, V)``.
    """
    if robot.kind != "planar":
        raise TypeError(f"robot {robot.name!r} is spatial: use servogen.derive.trig_ring.spatial_model")
    K, V = planar_energies(robot, sym)
    H = sp.hessian(K, list(sym.qd)).applyfunc(sp.expand)
    return H, V


def coriolis_matrix(H: sp.Matrix, sym: Symbols) -> sp.Matrix:
    """C_kj = sum_i c_ijk qd_i, c_ijk = 1/2 (dH_kj/dq_i + dH_ki/dq_j - dH_ij/dq_k).

    Parameters
    ----------
    H : sympy.Matrix
        The inertia matrix.
    sym : servogen.derive.parameters.Symbols
        The symbols (``q``, ``qd``).

    Returns
    -------
    sympy.Matrix
        ``C``.
    """
    n = H.shape[0]
    dH = [H.diff(qi) for qi in sym.q]
    C = sp.zeros(n, n)
    half = sp.Rational(1, 2)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(
                sum(half * (dH[i][k, j] + dH[j][k, i] - dH[k][i, j]) * sym.qd[i] for i in range(n))
            )
    return C


def gravity_vector(V: sp.Expr, sym: Symbols) -> sp.Matrix:
    """g = dV/dq.

    Parameters
    ----------
    V : sympy.Expr
        The potential energy.
    sym : servogen.derive.parameters.Symbols
        The symbols (``q``).

    Returns
    -------
    sympy.Matrix
        ``g``.
    """
    return sp.Matrix([sp.expand(V.diff(qi)) for qi in sym.q])


def damping_matrix(robot: PlanarArm | SpatialArm, sym: Symbols) -> sp.Matrix:
    """D = diag(FV) (viscous friction; Coulomb friction is not in the model).

    Parameters
    ----------
    robot : PlanarArm or SpatialArm
        The description.
    sym : servogen.derive.parameters.Symbols
        Its symbols.

    Returns
    -------
    sympy.Matrix
        ``D``.
    """
    return sp.diag(*[std_symbol(sym, f"FV{i}") for i in range(1, robot.n + 1)])
