"""The generated Slotine-Li regressor ``regressor_sl(q, qd, v, a)``:
``Y theta = H(q) a + C(q, q') v + D v + g(q)`` with C the Christoffel matrix,

- against the Euler-Lagrange model (the sympy backend: SymPy's own H, Christoffel C, D, g
  and its own regressor) for every preset the backend covers;
- against Pinocchio (``crba``, ``computeCoriolisMatrix``, ``computeGeneralizedGravity``) for
  the PUMA 560 (its DH model rebuilt in Pinocchio) and two URDF arms (UR5, Panda; the
  viscous term from Pinocchio's ``model.damping``, which its algorithms leave out);
- ``Y(q, q', q', q'') = Y(q, q', q'')``, and ``Y`` depends on ``v`` linearly.

A wrong Coriolis factorisation (e.g. ``C(q, v) q'``) is off by the size of the velocity
terms at these random states, far beyond the 1e-9 tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest

import servogen

REL = 1e-9


def _states(n, seed, count=5):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, n), rng.normal(size=n) * 2, rng.normal(size=n) * 2,
               rng.normal(size=n) * 3)


def _check(Ysl, theta, rhs, n, seed, Y=None):
    for q, qd, v, a in _states(n, seed):
        got, ref = np.asarray(Ysl(q, qd, v, a), float) @ theta, rhs(q, qd, v, a)
        assert np.max(np.abs(got - ref)) <= REL * (1 + np.max(np.abs(ref)))
        if Y is not None:  # v = q', a = q'': the base regressor
            np.testing.assert_allclose(np.asarray(Ysl(q, qd, qd, a), float),
                                       np.asarray(Y(q, qd, a), float), rtol=0, atol=1e-11)
        Y1, Y2 = (np.asarray(Ysl(q, qd, w, a * 0), float) for w in (v, 2 * v))
        Y0 = np.asarray(Ysl(q, qd, 0 * v, a * 0), float)
        np.testing.assert_allclose(Y2 - Y0, 2 * (Y1 - Y0), rtol=0, atol=1e-10)


@pytest.mark.parametrize("robot", ["a465_planar", "pelican",
                                   # the Lagrangian PUMA 560 (sympy backend): ~130 s in CI
                                   pytest.param("puma560", marks=pytest.mark.slow)])
def test_against_the_euler_lagrange_model(robot):
    m = servogen.load(robot, backend="compiled")
    el = servogen.load(robot, backend="sympy")
    pi = np.asarray(m.pi_nominal, float)
    theta = np.asarray(m.base_parameters(pi), float)
    fv = np.asarray(m.pi_nominal, float).reshape(m.n, -1)[:, -2]  # per link (..., fv, fc)

    def rhs(q, qd, v, a):
        return (np.asarray(el.inertia(q, pi), float) @ a
                + np.asarray(el.coriolis(q, qd, pi), float) @ v + fv * v
                + np.ravel(el.gravity(q, pi)))

    _check(m.regressor_sl, theta, rhs, m.n, 1, Y=m.regressor)
    for q, qd, v, a in _states(m.n, 2, 3):  # the EL model's own Slotine-Li regressor
        np.testing.assert_allclose(np.asarray(m.regressor_sl(q, qd, v, a), float),
                                   np.asarray(el.regressor_sl(q, qd, v, a), float),
                                   rtol=0, atol=1e-10)


def _pinocchio_rhs(pin, pm, data, q_of=lambda q: q, D=None):
    def rhs(q, qd, v, a):
        qp = q_of(q)
        M = pin.crba(pm, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(pm, data, qp, qd)
        g = pin.computeGeneralizedGravity(pm, data, qp)
        return M @ a + C @ v + g + (0 if D is None else D * v)
    return rhs


def test_puma560_against_pinocchio():
    pin = pytest.importorskip("pinocchio")
    from test_derive_pinocchio import dh_pinocchio

    m = servogen.load("puma560", backend="compiled")
    pm = dh_pinocchio(servogen.robots.preset("puma560"))
    pi = np.asarray(m.pi_nominal, float)
    fv = pi.reshape(m.n, -1)[:, -2]
    _check(m.regressor_sl, np.asarray(m.base_parameters(pi), float),
           _pinocchio_rhs(pin, pm, pm.createData(), D=fv), m.n, 3)


@pytest.mark.slow  # generates the two arms
@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_urdf_arms_against_pinocchio(arm, tmp_path):
    pin = pytest.importorskip("pinocchio")
    from test_derivatives import URDF_ARMS
    from test_urdf import _erd, pin_model, pin_q

    from servogen.model.generate import generate
    from servogen.robots.urdf import load_urdf

    rel, base, tip, held = URDF_ARMS[arm]
    generate(load_urdf(_erd(rel), base=base, tip=tip, name=arm), tmp_path / arm)
    m = servogen.load(tmp_path / arm, backend="compiled")
    pm, data = pin_model(_erd(rel), held)
    pi = np.asarray(m.pi_nominal, float)
    _check(m.regressor_sl, np.asarray(m.base_parameters(pi), float),
           _pinocchio_rhs(pin, pm, data, q_of=lambda q: pin_q(pm, q), D=np.asarray(pm.damping)),
           m.n, 4, Y=m.regressor)
