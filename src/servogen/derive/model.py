"""The derived joint-space model of a robot: one call, every quantity, with timings.

``derive(robot)`` returns a :class:`JointModel` holding SymPy matrices in the standard
parameters (for review) and helpers that give them in the physical vector ``pi`` with
the description's numbers substituted (for export). SymPy only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import sympy as sp

from servogen.derive import dynamics, kinematics
from servogen.derive.base_parameters import BaseParameters, find_base_parameters
from servogen.derive.parameters import Symbols, make_symbols, rational
from servogen.derive.trig_ring import spatial_model
from servogen.robots import load_robot

if TYPE_CHECKING:
    from pathlib import Path

    from servogen.robots.chain import Chain
    from servogen.robots.description import PlanarArm, SpatialArm


@dataclass
class JointModel:
    """Joint-space model (1)–(2) of a serial arm.

    Symbolic quantities (functions of ``q, qd, qdd``, the geometry symbols ``l_i`` of
    planar arms, ``g0`` and the standard parameters): ``x`` target position, ``J``,
    ``Jd``, kinetic-energy inertia ``H``, Christoffel ``C``, ``g``, ``D``, potential
    ``V``, standard regressor ``Y_std``, base regressor ``Y`` and ``theta`` (base
    parameters as combinations of the standard ones).

    Attributes
    ----------
    robot : description or Chain
        The robot derived.
    sym : Symbols
        Its symbols (``q``, ``qd``, ``qdd``, geometry, standard parameters).
    x, J, Jd : sympy.Matrix
        Target position, its Jacobian and the Jacobian's time derivative.
    H, C, g, D : sympy.Matrix
        Inertia, Christoffel Coriolis matrix, gravity, viscous damping.
    V : sympy.Expr
        Potential energy.
    Y_std : sympy.Matrix
        The regressor in the standard parameters.
    base : BaseParameters
        The base parameters: ``theta``, the base regressor, their descriptions.
    timings : dict
        Seconds per derivation step.
    """

    robot: Any
    sym: Symbols
    x: sp.Matrix
    J: sp.Matrix
    Jd: sp.Matrix
    H: sp.Matrix
    C: sp.Matrix
    g: sp.Matrix
    D: sp.Matrix
    V: sp.Expr
    Y_std: sp.Matrix
    base: BaseParameters
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.robot.n

    @cached_property
    def Y(self) -> sp.Matrix:
        """Base regressor: ``Y(q, qd, qdd) theta = H qdd + C qd + D qd + g``."""
        return self.Y_std.extract(list(range(self.n)), list(self.base.pivots))

    @property
    def theta(self) -> sp.Matrix:
        return self.base.theta_of_std

    @property
    def tau(self) -> sp.Matrix:
        s = self.sym
        return self.H * s.qdd + self.C * s.qd + self.D * s.qd + self.g

    # ---- numbers and the physical vector ---------------------------------------------
    @cached_property
    def constants(self) -> dict[sp.Symbol, sp.Expr]:
        """Numbers of every non-input symbol: geometry (exact) and ``g0``."""
        c = dict(self.sym.geometry)
        if self.sym.g0 != 0:
            c[self.sym.g0] = rational(self.sym.g0_value)
        return c

    @cached_property
    def std_to_pi(self) -> dict[sp.Symbol, sp.Expr]:
        """{standard symbol: expression in pi} with structural zeros applied."""
        return dict(zip(self.sym.std, self.sym.std_of_pi))

    def in_pi(self, M: sp.Expr | sp.Matrix) -> sp.Expr | sp.Matrix:
        """A standard-parameter expression in terms of ``pi`` with numbers substituted.

        Parameters
        ----------
        M : sympy.Expr or sympy.Matrix
            An expression in the standard parameters.

        Returns
        -------
        sympy.Expr or sympy.Matrix
            The same in the physical vector ``pi``'s symbols.
        """
        return M.xreplace(self.std_to_pi).xreplace(self.constants)

    def numeric(self, M: sp.Expr | sp.Matrix) -> sp.Expr | sp.Matrix:
        """Substitute the geometry and gravity numbers (parameters stay symbolic).

        Parameters
        ----------
        M : sympy.Expr or sympy.Matrix
            An expression of the model.

        Returns
        -------
        sympy.Expr or sympy.Matrix
            The same with the numbers of the description in place of the geometry and ``g0``.
        """
        return M.xreplace(self.constants)

    @cached_property
    def beta(self) -> sp.Matrix:
        """``theta = beta(pi)`` with the description's geometry."""
        return self.in_pi(self.theta)


def derive(robot: str | Path | PlanarArm | SpatialArm | Chain, *,
           verbose: bool = False) -> JointModel:
    """Derive the joint-space model of a robot description (or preset name / TOML path).

    Parameters
    ----------
    robot : str, Path, PlanarArm, SpatialArm or Chain
        A preset's name, a TOML file or a robot already loaded.
    verbose : bool
        Print the time of each step.

    Returns
    -------
    JointModel
        The symbolic model.
    """
    robot = load_robot(robot)
    t = {}
    t0 = time.perf_counter()
    sym = make_symbols(robot)
    D = dynamics.damping_matrix(robot, sym)
    if robot.kind == "spatial":
        x, J, Jd, H, C, g, V, Y_std = spatial_model(robot, sym)
        t["dynamics"] = time.perf_counter() - t0
    else:
        x = kinematics.target_position(robot, sym)
        J = x.jacobian(sym.q).applyfunc(sp.expand)
        Jd = kinematics.jacobian_dot(J, sym.q, sym.qd).applyfunc(sp.expand)
        t["kinematics"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        H, V = dynamics.inertia_matrix(robot, sym)
        t["inertia"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        C = dynamics.coriolis_matrix(H, sym)
        g = dynamics.gravity_vector(V, sym)
        t["coriolis_gravity"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        Y_std = dynamics.standard_regressor(H, C, D, g, sym)
        t["regressor"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    consts = dict(sym.geometry)
    if sym.g0 != 0:
        consts[sym.g0] = rational(sym.g0_value)
    base = find_base_parameters(Y_std, sym, exact=(robot.kind == "planar"), subs=consts)
    t["base_parameters"] = time.perf_counter() - t0
    if verbose:
        print(f"derived {robot.name}: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))
    return JointModel(robot, sym, x, J, Jd, H, C, g, D, V, Y_std, base, t)
