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

Both are written in the base parameters; the ``pi`` forms are the same graphs at
``theta = base_parameters(pi)``, computed once per call (the regrouped parameters spare
the recursion more operations than the map costs). The functions go through the same
``ca.cse``, shared-reciprocal and negation passes as the others
(:func:`servogen.model.functions.build_functions`).
"""

from __future__ import annotations

from collections.abc import Callable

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


def forward_dynamics_derivatives(H: ca.SX, bias: ca.SX, tau_in: ca.SX,
                                 id_derivatives_at: Callable[[ca.SX], tuple[ca.SX, ca.SX]]
                                 ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(d q''/d q, d q''/d q', d q''/d tau)`` of the forward dynamics
    ``q'' = H^-1 (tau_in - bias)``, from the inverse-dynamics derivatives.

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
    dqdd_dq, dqdd_dqd, dqdd_dtau : casadi.SX
        ``n x n`` each; ``dqdd_dtau = H^-1``.
    """
    L, dinv = ldl_factor(H)
    dq, dqd = id_derivatives_at(ldl_substitute(L, dinv, tau_in - bias))   # at q'' = FD(q, q', tau)
    Hi = ldl_inverse(L, dinv)
    nHi = -Hi                                                    # n(n+1)/2 negations, not 2 n^2
    return nHi @ dq, nHi @ dqd, Hi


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
