"""Unrolled linear algebra on CasADi SX for generated code.

:func:`ldl_solve` solves a symmetric positive definite system by an LDLᵀ factorisation
written out entry by entry: no square roots, one division per pivot once
:mod:`servogen.codegen.reciprocals` has shared the pivots' inverses (CasADi itself folds
``x * (1/d)`` back into ``x / d``), about ``n³/6`` multiplications. CasADi's own
``solve`` of an SX matrix is a symbolic QR (``n`` square roots, about three times the
operations at ``n = 6``). Used by ``forward_dynamics`` (``H``) and the law's implicit
``theta_hat`` step (``Gamma + T zeta_1 P``, (44)).
"""

from __future__ import annotations

import casadi as ca


def ldl_solve(H: ca.SX, b: ca.SX) -> ca.SX:
    """``H^-1 b`` by an unrolled LDL^T factorisation of the symmetric positive definite
    ``H`` (no square roots, one division per joint).

    Parameters
    ----------
    H : casadi.SX
        Symmetric positive definite.
    b : casadi.SX
        A vector or a matrix.

    Returns
    -------
    casadi.SX
        ``H^-1 b``.
    """
    return ldl_substitute(*ldl_factor(H), b)


def ldl_factor(H: ca.SX) -> tuple[list, list]:
    """The unrolled factorisation ``H = L D L^T`` of a symmetric positive definite ``H``:
    ``L`` as rows of SX entries below the unit diagonal (``L[i][j]``, ``j < i``) and the
    pivots' inverses ``1/d_j`` (the only divisions).

    Parameters
    ----------
    H : casadi.SX
        Symmetric positive definite.

    Returns
    -------
    tuple of list
        ``(L, dinv)``.
    """
    n = H.shape[0]
    L: list[list] = [[None] * n for _ in range(n)]
    d: list = [None] * n
    dinv: list = [None] * n
    for j in range(n):
        v = [L[j][k] * d[k] for k in range(j)]                  # L_jk d_k
        d[j] = H[j, j] - sum((L[j][k] * v[k] for k in range(j)), ca.SX(0))
        dinv[j] = 1 / d[j]
        for i in range(j + 1, n):
            L[i][j] = (H[i, j] - sum((L[i][k] * v[k] for k in range(j)), ca.SX(0))) * dinv[j]
    return L, dinv


def ldl_substitute(L: list, dinv: list, b: ca.SX) -> ca.SX:
    """``H^-1 b`` from the factors of :func:`ldl_factor`: forward substitution by ``L``,
    scaling by ``D^-1``, back substitution by ``L^T``. ``b`` is a vector or a matrix
    (solved column by column against the one factorisation).

    Parameters
    ----------
    L : list
        The factor's rows.
    dinv : list
        The pivots' inverses.
    b : casadi.SX
        A vector or a matrix.

    Returns
    -------
    casadi.SX
        ``H^-1 b``.
    """
    n = len(dinv)
    if b.shape[1] != 1:
        return ca.horzcat(*(ldl_substitute(L, dinv, b[:, k]) for k in range(b.shape[1])))
    y: list = [None] * n
    for i in range(n):
        y[i] = b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    x: list = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] * dinv[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*x)
