"""Derivatives of the inverse and forward dynamics, as SX expressions for generated code.

Inverse dynamics ``tau = ID(q, q', q'')``: the partial derivatives ``d tau / d q`` and
``d tau / d q'`` are the outputs of the derivative recursion
(:mod:`servogen.derive.rnea_derivatives`, Carpentier and Mansard's algorithm as a program
with the arm's numbers folded in) converted step by step; ``d tau / d q'' = H`` is the
``inertia`` function.

Forward dynamics ``q'' = FD(q, q', tau)``: differentiating ``ID(q, q', FD(q, q', tau))
= tau`` gives (Carpentier and Mansard, "Analytical derivatives of rigid body dynamics
algorithms", RSS 2018)

    d q''/d q   = -H^-1 d ID/d q  (at q'' = FD),
    d q''/d q'  = -H^-1 d ID/d q' ,
    d q''/d tau =  H^-1,

so the forward-dynamics derivatives are the inverse-dynamics ones at ``q'' = FD(q, q',
tau)`` and one LDLᵀ factorisation of ``H`` (:mod:`servogen.codegen.linalg`), which also
gives ``FD``; ``H`` and the bias come from the derivative recursion's own composite
inertias and wrenches, so the whole function is one recursion (not AD through the
factorisation, whose divisions and substitutions it would go through:
``benchmarks/measure_derivatives.py`` counts both). ``H^-1`` is assembled symmetric from
the factors (its lower triangle, mirrored).

On arms of seven joints or more (:data:`servogen.model.functions.PRODUCTS_FROM`) the
function is built in two parts (:func:`with_products`): the scalar graph of
``(d ID/d q', H^-1, d ID/d q)`` (:func:`forward_dynamics_parts`, an SX function) and the
two products ``-H^-1 d ID/d x`` as CasADi's dense matrix multiplication, which its code
generator writes as a loop the C compiler vectorises instead of ``n^3`` scalar steps
(the KUKA iiwa's function 5–6 % faster, the Panda's 4–9 %, on a 2-core AMD EPYC VM at
``-O3``; ``benchmarks/bench_native.py`` times the generated functions). The sums of each
product are the same, in the same order, as the unrolled ones. Smaller arms keep the
products unrolled in the one SX function (:func:`products` on the SX parts).

Both are written in the base parameters; the ``pi`` forms are the same graphs at
``theta = base_parameters(pi)``, computed once per call (the regrouped parameters spare
the recursion more operations than the map costs). The functions go through the same
``ca.cse``, shared-reciprocal and negation passes as the others
(:func:`servogen.model.functions.build_functions`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from servogen.codegen.linalg import ldl_factor, ldl_substitute


def ldl_inverse(L: list, dinv: list) -> ca.SX:
    """``H^-1 = L^-T D^-1 L^-1`` from the factors of
    :func:`~servogen.codegen.linalg.ldl_factor`, symmetric by construction: ``W = L^-1``
    by forward substitution (unit lower triangular), then the lower triangle
    ``(H^-1)_ij = sum_{k >= i} W_ki W_kj / d_k`` (``i >= j``), mirrored.

    Parameters
    ----------
    L : list
        The factor's rows.
    dinv : list
        The pivots' inverses.

    Returns
    -------
    casadi.SX
        ``H^-1``.
    """
    n = len(dinv)
    W = [[ca.SX(0)] * n for _ in range(n)]           # W[k][j], lower triangular, unit diagonal
    for j in range(n):
        W[j][j] = ca.SX(1)
        for i in range(j + 1, n):
            W[i][j] = -sum((L[i][k] * W[k][j] for k in range(j, i)), ca.SX(0))
    S = [[W[k][j] * dinv[k] for j in range(n)] for k in range(n)]   # D^-1 W
    Hi = ca.SX(n, n)
    for i in range(n):
        for j in range(i + 1):
            Hi[i, j] = sum((W[k][i] * S[k][j] for k in range(i, n)), ca.SX(0))
            Hi[j, i] = Hi[i, j]
    return Hi


PARTS = ("dtau_dqd", "H_inv", "dtau_dq")
"""The outputs of :func:`forward_dynamics_parts`, in the order the scalar graph is written
(``d tau/d q'`` does not depend on ``q''``, so its steps come before the factorisation's
divisions and overlap them)."""


def forward_dynamics_parts(H: ca.SX, bias: ca.SX, tau_in: ca.SX,
                           id_derivatives_at: Callable[[ca.SX], tuple[ca.SX, ca.SX]]
                           ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The scalar part of the forward-dynamics derivatives of ``q'' = H^-1 (tau_in -
    bias)``: ``(d tau/d q', H^-1, d tau/d q)`` at ``q'' = FD(q, q', tau)``, from one LDLᵀ
    factorisation of ``H`` and the inverse-dynamics derivatives (:data:`PARTS`).

    Parameters
    ----------
    H : casadi.SX
        The inertia matrix ``H(q)``.
    bias : casadi.SX
        The inverse dynamics at ``q'' = 0`` (``C q' + D q' + g``).
    tau_in : casadi.SX
        The symbol of the applied torques (the forward dynamics' input).
    id_derivatives_at : callable
        ``qdd -> (d tau/d q, d tau/d q')``, the inverse-dynamics derivatives at the
        accelerations ``qdd`` (an SX vector).

    Returns
    -------
    dtau_dqd, H_inv, dtau_dq : casadi.SX
        ``n x n`` each.
    """
    L, dinv = ldl_factor(H)
    dq, dqd = id_derivatives_at(ldl_substitute(L, dinv, tau_in - bias))   # at q'' = FD(q, q', tau)
    return dqd, ldl_inverse(L, dinv), dq


def products(dqd: Any, Hi: Any, dq: Any) -> tuple[Any, Any, Any]:
    """``(d q''/d q, d q''/d q', d q''/d tau) = (-H^-1 d tau/d q, -H^-1 d tau/d q', H^-1)``
    from the outputs of :func:`forward_dynamics_parts`: on SX the products unrolled, on MX
    dense multiplications (:func:`with_products`).

    Parameters
    ----------
    dqd, Hi, dq : casadi.SX or casadi.MX
        ``d tau/d q'``, ``H^-1`` and ``d tau/d q``.

    Returns
    -------
    dqdd_dq, dqdd_dqd, dqdd_dtau : casadi.SX or casadi.MX
        ``n x n`` each.
    """
    nHi = -Hi                          # once: on SX n(n+1)/2 negations (Hi is symmetric), not 2 n^2
    return nHi @ dq, nHi @ dqd, Hi


def with_products(parts: ca.Function, name: str, names_in: list[str], names_out: list[str]) -> ca.Function:
    """``(d q''/d q, d q''/d q', d q''/d tau) = (-H^-1 d tau/d q, -H^-1 d tau/d q', H^-1)``
    from ``parts`` (a function with the outputs :data:`PARTS`): an MX function calling it
    once, the two products as dense multiplications (one loop each in the generated C).

    Parameters
    ----------
    parts : casadi.Function
        ``(inputs) -> (d tau/d q', H^-1, d tau/d q)``.
    name : str
        The function's name.
    names_in, names_out : list of str
        Its inputs' and outputs' names.

    Returns
    -------
    casadi.Function
        The derivatives.
    """
    x = [ca.MX.sym(parts.name_in(k), parts.sparsity_in(k)) for k in range(parts.n_in())]
    return ca.Function(name, x, list(products(*parts(*x))), names_in, names_out)


def products_parts(f: ca.Function) -> ca.Function | None:
    """The scalar part of ``f`` if ``f`` is a function of :func:`with_products` (an MX
    function calling one SX function with the outputs :data:`PARTS`), else ``None``.

    Parameters
    ----------
    f : casadi.Function
        A function.

    Returns
    -------
    casadi.Function or None
        The SX function it calls.
    """
    if f.is_a("SXFunction"):
        return None
    calls = [f.instruction_MX(k).which_function() for k in range(f.n_instructions())
             if f.instruction_id(k) == ca.OP_CALL]
    if len(calls) != 1 or not calls[0].is_a("SXFunction") or tuple(calls[0].name_out()) != PARTS:
        return None
    return calls[0]


def operation_count(f: ca.Function) -> tuple[int, int]:
    """``(instructions, nodes)`` of ``f``'s generated code: an SX function's own counts;
    for an MX function (:func:`with_products`) the sums over the SX functions it calls,
    plus ``2 r k c`` for each ``r x k`` by ``k x c`` dense product (a multiplication and an
    addition per term) and one per entry for each negation.

    Parameters
    ----------
    f : casadi.Function
        The function.

    Returns
    -------
    tuple of int
        ``(n_instructions, n_nodes)``.
    """
    if f.is_a("SXFunction"):
        return int(f.n_instructions()), int(f.n_nodes())
    ins = nodes = 0
    for k in range(f.n_instructions()):
        op, e = f.instruction_id(k), f.instruction_MX(k)
        if op == ca.OP_CALL:
            a, b = operation_count(e.which_function())
            ins, nodes = ins + a, nodes + b
        elif op == ca.OP_MTIMES:                                  # z + x y: deps (z, x, y)
            x, y = e.dep(1), e.dep(2)
            a = 2 * x.size1() * x.size2() * y.size2()
            ins, nodes = ins + a, nodes + a
        elif op == ca.OP_NEG:
            ins, nodes = ins + e.nnz(), nodes + e.nnz()
    return ins, nodes


def at_base_parameters(f: ca.Function, beta: ca.Function) -> tuple[list, list]:
    """Inputs and outputs of ``f``'s ``pi`` form: ``f``'s inputs with the last one (the
    base parameters ``theta``) replaced by ``pi``, and ``f`` at ``theta = beta(pi)``
    (the map computed once per call).

    Parameters
    ----------
    f : casadi.Function
        A function whose last input is ``theta``.
    beta : casadi.Function
        ``theta = beta(pi)``.

    Returns
    -------
    tuple of list
        ``(inputs, outputs)``.
    """
    ins = [ca.SX.sym(f.name_in(k), f.size1_in(k)) for k in range(f.n_in() - 1)]
    pi = ca.SX.sym("pi", beta.size1_in(0))
    return [*ins, pi], list(f(*ins, beta(pi)))
