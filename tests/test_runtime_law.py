"""Pieces of the law graph (servogen.control.law), evaluated on numbers: bounding term
(49), filters' exact discretisation, Gershgorin, the linearly implicit theta_hat update
(§8)."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

from servogen.control.bounds import Bounds
from servogen.control.law import bounding_term as _bounding_term
from servogen.control.law import filter_coefficients
from servogen.control.law import gershgorin_lower as _gershgorin
from servogen.control.law import implicit_theta_update as _implicit

B = Bounds.from_nominal([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])


def _np(v):
    return np.array(ca.DM(v)).ravel()


def bounding_term(theta, G, bounds, rho, out, work):
    out[:] = _np(_bounding_term(ca.DM(theta), ca.DM(G), bounds, rho))
    return out


def bounding_term_reference(theta_hat, G, bounds, rho):
    """Literal, allocating form of (49): -sgn rho delta |G|."""
    th = np.asarray(theta_hat, float)
    sgn = np.where(th > bounds.M, 1.0, np.where(th < bounds.m, -1.0, 0.0))
    delta = np.where(th >= bounds.u, (th - bounds.u) / (bounds.U - bounds.u),
                     np.where(th <= bounds.l, (bounds.l - th) / (bounds.l - bounds.L), 0.0))
    return -sgn * np.asarray(rho) * delta * np.abs(G)


def gershgorin_lower(P, work_pp, work_p):
    return float(_gershgorin(ca.DM(P)))


def implicit_theta_update(Gamma, T, zeta_1, P, theta_hat, YaTso, b, YfTFf, zeta_0, f_b, A, rhs):
    theta_hat[:] = _np(_implicit(ca.DM(Gamma), T, zeta_1, ca.DM(P), ca.DM(theta_hat),
                                 ca.DM(YaTso), ca.DM(b), ca.DM(YfTFf), zeta_0, ca.DM(f_b)))
    return theta_hat


@pytest.mark.parametrize("th,expect", [
    (1.0, 0.0),            # inside [m, M]: no push
    (3.5, 0.0),            # above M but below u: sgn = 1, delta = 0
    (4.5, -2 * 0.5 * 3.0),  # above u: delta = (4.5 - 4)/(5 - 4), f_b = -rho delta |G|
    (0.15, 0.0),           # below m, above l
    (0.08, 2 * (0.1 - 0.08) / 0.05 * 3.0),  # below l: sgn = -1
    (4.0, 0.0), (0.1, 0.0),  # at u, at l: delta = 0
])
def test_bounding_term_cases(th, expect):
    theta = np.full(7, 1.0)
    theta[0] = th
    G = np.full(7, -3.0)
    out, work = np.zeros(7), np.zeros(7)
    rho = np.full(7, 2.0)
    bounding_term(theta, G, B, rho, out, work)
    assert out[0] == pytest.approx(expect)
    np.testing.assert_allclose(out, bounding_term_reference(theta, G, B, rho))


def test_bounding_term_uses_theta_hat_and_pushes_back():
    """(49) with theta_hat (§9): above u the update -(G - f_b) points down for either sign of G."""
    rho = np.full(7, 2.0)
    for g in (-3.0, 3.0):
        theta = np.full(7, 1.0)
        theta[0] = 4.9  # delta = 0.9, rho delta = 1.8 > 1
        G = np.full(7, g)
        fb = bounding_term_reference(theta, G, B, rho)
        assert -(G[0] - fb[0]) < 0
        theta[0] = 0.06
        fb = bounding_term_reference(theta, G, B, rho)
        assert -(G[0] - fb[0]) > 0


def test_filters_exact_discretisation():
    lf, forgetting, T = 20.0, 1.0, 1e-3
    a_f, a, c = filter_coefficients(lf, forgetting, T)
    # x' = lf (u - x): [x, u]' = [[-lf, lf], [0, 0]] [x, u]
    E = expm(np.array([[-lf, lf], [0, 0]]) * T)
    assert a_f == pytest.approx(E[0, 0]) and 1 - a_f == pytest.approx(E[0, 1])
    E = expm(np.array([[-forgetting, 1.0], [0, 0]]) * T)
    assert a == pytest.approx(E[0, 0]) and c == pytest.approx(E[0, 1])


def test_gershgorin_is_a_lower_bound():
    rng = np.random.default_rng(1)
    for _ in range(50):
        A = rng.normal(size=(6, 6))
        P = A.T @ A + np.diag(rng.uniform(0, 20, 6))
        lb = gershgorin_lower(P, np.zeros((6, 6)), np.zeros(6))
        assert 0.0 <= lb <= np.linalg.eigvalsh(P)[0] + 1e-12


def test_implicit_update_solves_section_8():
    rng = np.random.default_rng(2)
    p, T, z1, z0 = 6, 1e-3, 7.0, 1.3
    A0 = rng.normal(size=(p, p))
    P = A0.T @ A0
    Gam = rng.uniform(10, 100, p)
    th, YaTso, b, YfTFf, fb = (rng.normal(size=p) for _ in range(5))
    new = th.copy()
    implicit_theta_update(Gam, T, z1, P, new, YaTso, b, YfTFf, z0, fb, np.zeros((p, p)),
                          np.zeros(p))
    lhs = (np.diag(Gam) + T * z1 * P) @ new
    rhs = Gam * th - T * (YaTso - z1 * (b + z0 * YfTFf) - fb)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-12)
    assert math.isfinite(new.sum())
