"""Adaptive law (44)–(49) with the filtered regressor, as small pure functions.

Knows only matrices and vectors (regressor values, filter states, bounds); the robot and
the camera enter through the regressors evaluated by the controller.
"""

from __future__ import annotations

import math

import numpy as np


def filter_coefficients(lambda_f, lam, T):
    """Exact discretisation with the input held over a sample.

    Returns ``(a_f, a, c)``: ``x' = lambda_f (u - x)`` → ``x+ = a_f x + (1 - a_f) u``;
    ``x' = -lam x + u`` → ``x+ = a x + c u`` with ``a = exp(-lam T)``, ``c = (1 - a)/lam``.
    """
    a_f = math.exp(-lambda_f * T)
    a = math.exp(-lam * T)
    return a_f, a, (1.0 - a) / lam


def filtered_regressor(Y_P, P_f, N_f, lambda_f, out):
    """``Y_f = lambda_f (Y_P - W(s) Y_P) + W(s) Y_N`` (filter states before the update)."""
    np.subtract(Y_P, P_f, out=out)
    out *= lambda_f
    out += N_f
    return out


def gershgorin_lower(P, work_pp, work_p):
    """Gershgorin lower bound of ``lambda_min(P)``, clipped at 0 (allowed by (48))."""
    np.abs(P, out=work_pp)
    work_pp.sum(axis=1, out=work_p)
    d = np.diagonal(P)
    # P_ii - sum_{j != i} |P_ij| = P_ii + |P_ii| - rowsum_i
    np.subtract(d, work_p, out=work_p)
    work_p += np.abs(d)
    v = float(work_p.min())
    return v if v > 0.0 else 0.0


def zeta_1_rule(YaTso_norm, lmin, alpha_1, alpha_2, eps_1, eps_2):
    """(48): ``zeta_1 = alpha_1 |Y_a^T s_o| / ((lambda_min(P) + eps_2) eps_1) + alpha_2``."""
    return alpha_1 * YaTso_norm / ((lmin + eps_2) * eps_1) + alpha_2


def bounding_term(theta_hat, G, bounds, rho, out, work):
    """Bounding term (49), per parameter, written into ``out``.

    ``f_b,i = -sgn_i rho_i delta_i |G_i|`` with ``sgn_i = +1`` above ``M_i``, ``-1`` below
    ``m_i``; ``delta_i = (theta_hat_i - u_i)/(U_i - u_i)`` at or above ``u_i``,
    ``(l_i - theta_hat_i)/(l_i - L_i)`` at or below ``l_i``, else 0 (§9: ``theta_hat``).
    Since ``l < m`` and ``M < u``, ``delta_i != 0`` implies ``sgn_i != 0``.
    """
    out.fill(0.0)
    th = theta_hat
    for i in np.flatnonzero((th >= bounds.u) | (th <= bounds.l)):
        if th[i] >= bounds.u[i]:
            out[i] = -rho[i] * (th[i] - bounds.u[i]) / (bounds.U[i] - bounds.u[i]) * abs(G[i])
        else:
            out[i] = rho[i] * (bounds.l[i] - th[i]) / (bounds.l[i] - bounds.L[i]) * abs(G[i])
    return out


def bounding_term_reference(theta_hat, G, bounds, rho):
    """Literal, allocating form of (49) (for tests)."""
    th = np.asarray(theta_hat, float)
    sgn = np.where(th > bounds.M, 1.0, np.where(th < bounds.m, -1.0, 0.0))
    delta = np.where(th >= bounds.u, (th - bounds.u) / (bounds.U - bounds.u),
                     np.where(th <= bounds.l, (bounds.l - th) / (bounds.l - bounds.L), 0.0))
    return -sgn * np.asarray(rho) * delta * np.abs(G)


def implicit_theta_update(Gamma, T, zeta_1, P, theta_hat, YaTso, b, YfTFf, zeta_0, f_b, A, rhs):
    """Linearly implicit step of (44) (§8), in place on ``theta_hat``.

    ``(Gamma + T zeta_1 P) theta_hat+ = Gamma theta_hat - T (Y_a^T s_o - zeta_1 (b +
    zeta_0 Y_f^T F_f) - f_b)``; ``Gamma`` is the diagonal (length ``p``).
    """
    np.multiply(P, T * zeta_1, out=A)
    A.flat[:: A.shape[0] + 1] += Gamma
    np.multiply(YfTFf, zeta_0, out=rhs)
    rhs += b
    rhs *= -zeta_1
    rhs += YaTso
    rhs -= f_b
    rhs *= -T
    rhs += Gamma * theta_hat
    theta_hat[:] = np.linalg.solve(A, rhs)
    return theta_hat


def explicit_theta_update(Gamma, T, G, f_b, theta_hat):
    """Explicit Euler step of (44): ``theta_hat += -T Gamma^-1 (G - f_b)`` (unstable; §8)."""
    theta_hat -= T * (G - f_b) / Gamma
    return theta_hat
