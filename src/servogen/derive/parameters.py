"""Symbols of a derivation: joint variables, geometry, physical and standard parameters.

The *physical* vector ``pi`` (per link ``m, cx, cy, Izz, fv, fc`` for planar arms; ``m,
cx, cy, cz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz, fv, fc`` for spatial ones) is what users give.
The *standard* parameters (per link ``ZZ, MX, MY, M, FV`` planar; ``XX, XY, XZ, YY, YZ,
ZZ, MX, MY, MZ, M, FV`` spatial; inertias about the link-frame origin, first moments
``M c``) are what the equations are linear in (docs/algorithm.md §2). Structural zeros of the
description are substituted as exact zeros, so that a standard parameter that vanishes
identically drops out of the model.

SymPy only; knows nothing of CasADi.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from servogen.robots.description import PlanarArm, Robot, SpatialArm

PLANAR_STD = ("ZZ", "MX", "MY", "M", "FV")
SPATIAL_STD = ("XX", "XY", "XZ", "YY", "YZ", "ZZ", "MX", "MY", "MZ", "M", "FV")


def rational(value: float) -> sp.Rational:
    """The exact rational with the decimal digits of ``value`` (``Rational(repr(x))``, 0
    the integer 0): how a description's numbers enter every derivation.

    Parameters
    ----------
    value : float
        The number.

    Returns
    -------
    sympy.Rational
        The rational.
    """
    x = float(value)
    return sp.Integer(0) if x == 0.0 else sp.Rational(repr(x))


def exact(value: float) -> sp.Expr:
    """An exact SymPy number for a description value: a simple multiple of pi when it is
    one (DH twists such as pi/2), else :func:`rational`.

    Parameters
    ----------
    value : float
        A description's value.

    Returns
    -------
    sympy.Expr
        The exact number.
    """
    v = float(value)
    if v == 0.0:
        return sp.Integer(0)
    ratio = sp.nsimplify(v / float(sp.pi), rational=True, tolerance=1e-12)
    if ratio.q <= 12 and abs(float(ratio) * float(sp.pi) - v) < 1e-12:
        return ratio * sp.pi
    return rational(v)


@dataclass(frozen=True)
class Symbols:
    """Every symbol a model depends on, and the maps between parameter sets.

    Attributes
    ----------
    q, qd, qdd : sympy.Matrix
        Joint angles, velocities and accelerations.
    pi : sympy.Matrix
        The physical vector, structural zeros included as symbols.
    pi_names : tuple of str
        Its names.
    std : sympy.Matrix
        The standard parameters, structurally-zero ones removed.
    std_names : tuple of str
        Their names.
    std_of_pi : sympy.Matrix
        ``std`` as functions of ``pi``.
    zero_pi : dict
        ``{pi symbol: 0}`` for the structural zeros.
    geometry : dict
        ``{geometry symbol: exact value}``.
    g0 : sympy.Expr
        The gravity symbol, or 0 when gravity is off.
    g0_value : float
        Its value.
    dropped_std : tuple of str
        The standard parameters that vanish structurally.
    """

    q: sp.Matrix
    qd: sp.Matrix
    qdd: sp.Matrix
    pi: sp.Matrix               # physical vector, structural zeros included as symbols
    pi_names: tuple[str, ...]
    std: sp.Matrix              # standard parameters, structurally-zero ones removed
    std_names: tuple[str, ...]
    std_of_pi: sp.Matrix        # std as functions of pi (structural zeros substituted)
    zero_pi: dict               # {pi symbol: 0} for the structural zeros
    geometry: dict              # {geometry symbol: exact value} (kept symbolic in H, C, g)
    g0: sp.Expr                 # gravity symbol, or 0 when gravity is off
    g0_value: float
    dropped_std: tuple[str, ...]  # standard parameters that vanish structurally


def joint_symbols(n: int) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """The joint variables ``q``, ``q'``, ``q''`` of an ``n``-joint arm (``q1..qn``,
    ``qd1..qdn``, ``qdd1..qddn``, real).

    Parameters
    ----------
    n : int
        The number of joints.

    Returns
    -------
    tuple of sympy.Matrix
        ``(q, qd, qdd)``, each n x 1.
    """
    return (sp.Matrix(sp.symbols(f"q1:{n + 1}", real=True)), sp.Matrix(sp.symbols(f"qd1:{n + 1}", real=True)),
            sp.Matrix(sp.symbols(f"qdd1:{n + 1}", real=True)))


def physical_symbols(fields: tuple[str, ...], zeros: list[tuple[str, ...]]
                     ) -> tuple[tuple[str, ...], sp.Matrix, dict, list[dict[str, sp.Expr]]]:
    """The physical vector ``pi`` of an arm whose joints have ``fields`` each, with the
    structural ``zeros`` of each joint.

    Parameters
    ----------
    fields : tuple of str
        The physical fields per joint (``PLANAR_FIELDS`` or ``SPATIAL_FIELDS``).
    zeros : list of tuple of str
        Per joint, its structural zeros.

    Returns
    -------
    tuple
        ``(pi_names, pi, zero_pi, per_joint)``: ``pi`` with its names (``m1, cx1, ...``),
        ``{pi symbol: 0}`` for the structural zeros, and per joint ``{field: symbol}``
        with the structural zeros as exact 0.
    """
    n = len(zeros)
    pi_names = tuple(f"{k}{i}" for i in range(1, n + 1) for k in fields)
    pi = sp.Matrix(sp.symbols(pi_names, real=True))
    zero_pi: dict = {}
    per_joint = []
    for i, zs in enumerate(zeros):
        P: dict[str, sp.Expr] = {}
        for k, f in enumerate(fields):
            sym = pi[i * len(fields) + k]
            if f in zs:
                zero_pi[sym] = sp.Integer(0)
                P[f] = sp.Integer(0)
            else:
                P[f] = sym
        per_joint.append(P)
    return pi_names, pi, zero_pi, per_joint


def body_inertials(P: dict[str, sp.Expr]) -> tuple[sp.Expr, sp.Matrix, sp.Matrix]:
    """One body's mass, centre of mass and inertia tensor about it from its physical
    fields ``P`` (fields a layout lacks, such as a planar link's ``cz``, are 0).

    Parameters
    ----------
    P : dict
        ``{field: expression}`` of the body (``m, cx, ..., Izz``).

    Returns
    -------
    tuple
        ``(m, c, I_c)``: an expression, 3 x 1 and 3 x 3 matrices.
    """
    g = lambda k: P.get(k, sp.Integer(0))
    c = sp.Matrix([g("cx"), g("cy"), g("cz")])
    Ic = sp.Matrix([[g("Ixx"), g("Ixy"), g("Ixz")], [g("Ixy"), g("Iyy"), g("Iyz")], [g("Ixz"), g("Iyz"), g("Izz")]])
    return g("m"), c, Ic


def standard_parameters(P: dict[str, sp.Expr]) -> dict[str, sp.Expr]:
    """One body's standard parameters (docs/algorithm.md §2) from its physical ones ``P``
    (fields a layout lacks, such as a planar link's ``cz``, are 0): the inertias about the
    frame origin by the parallel-axis theorem, ``I_o = I_c + m (c^T c 1 - c c^T)``, the
    first moments ``m c``, the mass and the viscous friction.

    Parameters
    ----------
    P : dict
        ``{field: expression}`` of the body (``m, cx, ..., Izz, fv``).

    Returns
    -------
    dict
        ``{"XX", "XY", "XZ", "YY", "YZ", "ZZ", "MX", "MY", "MZ", "M", "FV": expression}``,
        expanded.
    """
    m, c, Ic = body_inertials(P)
    Io = Ic + m * ((c.T * c)[0] * sp.eye(3) - c * c.T)  # parallel axes
    ex = {"XX": Io[0, 0], "XY": Io[0, 1], "XZ": Io[0, 2], "YY": Io[1, 1], "YZ": Io[1, 2], "ZZ": Io[2, 2],
          "MX": m * c[0], "MY": m * c[1], "MZ": m * c[2], "M": m, "FV": P.get("fv", sp.Integer(0))}
    return {k: sp.expand(v) for k, v in ex.items()}


def make_symbols(robot: Robot) -> Symbols:
    """The symbols of a planar or spatial description (the Euler–Lagrange reference's;
    the recursive derivation's, :func:`servogen.derive.recursive.chain_symbols`, are built
    from the same :func:`joint_symbols`, :func:`physical_symbols` and
    :func:`standard_parameters`).

    A planar arm's standard parameters are ``ZZ, MX, MY, M, FV`` per link (what its
    planar equations are linear in); a spatial arm's all eleven.

    Parameters
    ----------
    robot : PlanarArm or SpatialArm
        The description.

    Returns
    -------
    Symbols
        Its symbols.
    """
    if not isinstance(robot, (PlanarArm, SpatialArm)):
        raise TypeError(f"not a robot description: {type(robot).__name__}")
    planar = isinstance(robot, PlanarArm)
    q, qd, qdd = joint_symbols(robot.n)
    pi_names, pi, zero_pi, per_joint = physical_symbols(robot.field_names, [L.zeros for L in robot.links])
    kinds = PLANAR_STD if planar else SPATIAL_STD
    names: list[str] = []
    keep: list[sp.Expr] = []
    dropped: list[str] = []
    for i, P in enumerate(per_joint, 1):
        ex = standard_parameters(P)
        for k in kinds:
            (dropped if ex[k] == 0 else names).append(f"{k}{i}")
            if ex[k] != 0:
                keep.append(ex[k])
    geometry = ({sp.Symbol(f"l{i}", positive=True): exact(L.length) for i, L in enumerate(robot.links, 1)}
                if isinstance(robot, PlanarArm) else {})
    g0 = sp.Symbol("g0", positive=True) if (robot.gravity and robot.g0 > 0) else sp.Integer(0)
    return Symbols(
        q=q, qd=qd, qdd=qdd, pi=pi, pi_names=pi_names,
        std=sp.Matrix(sp.symbols(names, real=True)), std_names=tuple(names),
        std_of_pi=sp.Matrix(keep), zero_pi=zero_pi, geometry=geometry,
        g0=g0, g0_value=float(robot.g0) if g0 != 0 else 0.0, dropped_std=tuple(dropped),
    )


def std_symbol(sym: Symbols, name: str) -> sp.Expr:
    """The symbol of a standard parameter, or exact 0 if it vanishes structurally.

    Parameters
    ----------
    sym : Symbols
        The symbols.
    name : str
        The standard parameter's name.

    Returns
    -------
    sympy.Expr
        The symbol, or 0.
    """
    if name in sym.std_names:
        return sym.std[sym.std_names.index(name)]
    return sp.Integer(0)
