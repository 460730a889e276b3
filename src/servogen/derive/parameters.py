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

from servogen.robots.description import PlanarArm, SpatialArm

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


def make_symbols(robot) -> Symbols:
    """The symbols of a planar or spatial description.

    Parameters
    ----------
    robot : PlanarArm or SpatialArm
        The description.

    Returns
    -------
    Symbols
        Its symbols.
    """
    n = robot.n
    q = sp.Matrix(sp.symbols(f"q1:{n + 1}", real=True))
    qd = sp.Matrix(sp.symbols(f"qd1:{n + 1}", real=True))
    qdd = sp.Matrix(sp.symbols(f"qdd1:{n + 1}", real=True))
    fields = robot.field_names
    pi_names = tuple(f"{k}{i}" for i in range(1, n + 1) for k in fields)
    pi = sp.Matrix(sp.symbols(pi_names, real=True))
    zero_pi = {}
    for i, link in enumerate(robot.links):
        for z in link.zeros:
            zero_pi[pi[i * len(fields) + fields.index(z)]] = sp.Integer(0)
    P = lambda k, i: pi[(i - 1) * len(fields) + fields.index(k)]

    std_all, std_expr = [], []
    if isinstance(robot, PlanarArm):
        for i in range(1, n + 1):
            m, cx, cy = P("m", i), P("cx", i), P("cy", i)
            exprs = {
                "ZZ": P("Izz", i) + m * (cx**2 + cy**2),
                "MX": m * cx,
                "MY": m * cy,
                "M": m,
                "FV": P("fv", i),
            }
            for k in PLANAR_STD:
                std_all.append(f"{k}{i}")
                std_expr.append(exprs[k])
        geometry = {sp.Symbol(f"l{i}", positive=True): exact(L.length) for i, L in enumerate(robot.links, 1)}
    elif isinstance(robot, SpatialArm):
        for i in range(1, n + 1):
            m = P("m", i)
            c = sp.Matrix([P("cx", i), P("cy", i), P("cz", i)])
            Ic = sp.Matrix(
                [
                    [P("Ixx", i), P("Ixy", i), P("Ixz", i)],
                    [P("Ixy", i), P("Iyy", i), P("Iyz", i)],
                    [P("Ixz", i), P("Iyz", i), P("Izz", i)],
                ]
            )
            Io = Ic + m * ((c.T * c)[0] * sp.eye(3) - c * c.T)  # parallel axes
            exprs = {
                "XX": Io[0, 0], "XY": Io[0, 1], "XZ": Io[0, 2],
                "YY": Io[1, 1], "YZ": Io[1, 2], "ZZ": Io[2, 2],
                "MX": m * c[0], "MY": m * c[1], "MZ": m * c[2], "M": m, "FV": P("fv", i),
            }
            for k in SPATIAL_STD:
                std_all.append(f"{k}{i}")
                std_expr.append(sp.expand(exprs[k]))
        geometry = {}
    else:
        raise TypeError(f"not a robot description: {type(robot).__name__}")

    keep, names, dropped = [], [], []
    for name, e in zip(std_all, std_expr):
        e0 = sp.expand(e.xreplace(zero_pi))
        if e0 == 0:
            dropped.append(name)
        else:
            keep.append(e0)
            names.append(name)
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
