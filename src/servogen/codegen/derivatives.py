"""Derivatives of the inverse and forward dynamics, as SX expressions for generated code.

Inverse dynamics ``tau = ID(q, q', q'')``: the partial derivatives ``d tau / d q`` and
``d tau / d q'`` are the Jacobians of the recursive Newton–Euler graph by CasADi's
forward-mode algorithmic differentiation of the straight-line SX program (``sin q_i``
and ``cos q_i`` are nodes of the graph, so their derivatives are the values already
computed); ``d tau / d q'' = H`` is the ``inertia`` function.

Forward dynamics ``q'' = FD(q, q', tau)``: differentiating ``ID(q, q', FD(q, q', tau))
= tau`` gives (Carpentier and Mansard, "Analytical derivatives of rigid body dynamics
algorithms", RSS 2018)

    d q''/d q   = -H^-1 d ID/d q  (at q'' = FD),
    d q''/d q'  = -H^-1 d ID/d q' ,
    d q''/d tau =  H^-1,

so the forward-dynamics derivatives reuse the inverse-dynamics derivatives and the one
LDLᵀ factorisation of ``H`` that ``forward_dynamics`` already computes
(:mod:`servogen.codegen.linalg`): about half the operations of differentiating the
forward-dynamics graph itself, whose divisions and substitutions AD would have to go
through (``benchmarks/measure_derivatives.py`` counts both). ``H^-1`` is assembled
symmetric from the factors (its lower triangle, mirrored).

Both are written in the base parameters, from the finished ``inverse_dynamics_theta`` and
``H(q, theta)`` (their graphs after ``ca.cse`` and the shared reciprocals); the ``pi``
forms are the same graphs at ``theta = base_parameters(pi)``, computed once per call: the
regrouped parameters spare the derivative recursion more operations than the map costs
(UR5: 4637 instead of 5531 for the inverse-dynamics derivatives differentiated in ``pi``,
6516 instead of 7698 for the forward-dynamics ones). The functions go through the same
pass again (:func:`servogen.model.functions.build_functions`).
"""

from __future__ import annotations

import casadi as ca

from servogen.codegen.linalg import ldl_factor, ldl_substitute


def inverse_dynamics_derivatives(tau: ca.SX, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``(d tau/d q, d tau/d q')`` of the inverse-dynamics expression ``tau(q, q', q'')``.

    Parameters
    ----------
    tau : casadi.SX
        The joint torques, an ``n``-vector expression of ``q``, ``qd`` (and ``qdd`` and
        the parameters, held fixed).
    q, qd : casadi.SX
        The symbols of the joint positions and velocities.

    Returns
    -------
    dtau_dq, dtau_dqd : casadi.SX
        ``n x n`` Jacobians (forward-mode AD of the SX graph).
    """
    return ca.jacobian(tau, q), ca.jacobian(tau, qd)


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


def forward_dynamics_derivatives(tau: ca.SX, H: ca.SX, bias: ca.SX, q: ca.SX, qd: ca.SX,
                                 qdd: ca.SX, tau_in: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(d q''/d q, d q''/d q', d q''/d tau)`` of the forward dynamics
    ``q'' = H^-1 (tau_in - bias)``, from the inverse-dynamics derivatives.

    Parameters
    ----------
    tau : casadi.SX
        The inverse dynamics ``tau(q, q', q'')`` (symbols ``q``, ``qd``, ``qdd``).
    H : casadi.SX
        The inertia matrix ``H(q)`` of the same parameters.
    bias : casadi.SX
        ``tau`` at ``q'' = 0`` (``C q' + D q' + g``).
    q, qd, qdd : casadi.SX
        The symbols ``tau`` is written in.
    tau_in : casadi.SX
        The symbol of the applied torques (the forward dynamics' input).

    Returns
    -------
    dqdd_dq, dqdd_dqd, dqdd_dtau : casadi.SX
        ``n x n`` each; ``dqdd_dtau = H^-1``.
    """
    L, dinv = ldl_factor(H)
    a = ldl_substitute(L, dinv, tau_in - bias)                   # q'' = FD(q, q', tau)
    dq, dqd = inverse_dynamics_derivatives(tau, q, qd)
    dq, dqd = ca.substitute([dq, dqd], [qdd], [a])               # at q'' = FD (dqd: free of q'')
    Hi = ldl_inverse(L, dinv)
    nHi = -Hi                                                    # 21 negations, not 2 n^2
    return nHi @ dq, nHi @ dqd, Hi


def derivative_exprs(name: str, funcs: dict, inertia_theta: ca.Function) -> tuple[list, list]:
    """Inputs and outputs of the contract function ``name`` (``inverse_dynamics_derivatives``,
    ``forward_dynamics_derivatives`` or their ``_theta`` forms) from the finished functions
    ``funcs`` (``inverse_dynamics_theta``, ``base_parameters``) and ``inertia_theta``
    (``H(q, theta)``, finished the same way); the ``pi`` forms evaluate the ``theta`` ones at
    ``theta = base_parameters(pi)``.

    Parameters
    ----------
    name : str
        The derivative function to write.
    funcs : dict of casadi.Function
        The contract functions built so far.
    inertia_theta : casadi.Function
        ``H`` in the base parameters (not a contract function of its own).

    Returns
    -------
    inputs, outputs : list of casadi.SX
        Symbols ``q, qd, qdd`` (or ``tau``), ``pi`` (or ``theta``) and the derivative
        matrices.
    """
    ID, M = funcs["inverse_dynamics_theta"], inertia_theta
    n = ID.size1_in(0)
    q, qd, qdd, tau = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd", "tau"))
    if name.endswith("_theta"):
        p = th = ca.SX.sym("theta", ID.size1_in(3))
    else:  # the pi form: the theta form at theta = beta(pi), once per call
        p = ca.SX.sym("pi", funcs["base_parameters"].size1_in(0))
        th = funcs["base_parameters"](p)
    t = ID(q, qd, qdd, th)
    if name.startswith("inverse_dynamics_derivatives"):
        return [q, qd, qdd, p], list(inverse_dynamics_derivatives(t, q, qd))
    if name.startswith("forward_dynamics_derivatives"):
        bias = ID(q, qd, ca.SX.zeros(n), th)
        H = M(q, th)
        return [q, qd, tau, p], list(forward_dynamics_derivatives(t, H, bias, q, qd, qdd, tau))
    raise KeyError(f"no derivative function {name!r}")
