"""Property-based: random valid planar descriptions (n <= 3) derive, and their model
satisfies ``Y theta = H q'' + C q' + D q' + g``, both sides equal to an independent
NumPy Newton–Euler of the same arm, at random states; with prismatic joints mixed in,
the generated functions do the same."""

from __future__ import annotations


import numpy as np
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from robots_reference import planar_chain, rnea

import servogen
from servogen.derive.model import derive
from servogen.model.generate import generate
from servogen.robots import PlanarArm, PlanarLink

pos = st.floats(0.05, 1.0)


@st.composite
def planar_links(draw):
    cy_zero = draw(st.booleans())
    return PlanarLink(
        length=draw(pos), m=draw(st.floats(0.1, 5.0)), cx=draw(st.floats(-0.5, 0.5)),
        cy=0.0 if cy_zero else draw(st.floats(-0.2, 0.2)), Izz=draw(st.floats(0.001, 0.2)),
        fv=draw(st.floats(0.0, 1.0)), fc=draw(st.floats(0.0, 0.5)), zeros=("cy",) if cy_zero else (),
    )


@st.composite
def planar_arms(draw):
    n = draw(st.integers(1, 3))
    links = tuple(draw(planar_links()) for _ in range(n))
    return PlanarArm(name="rand", links=links, gravity=draw(st.booleans()), g0=9.81,
                     target=(draw(st.floats(-0.1, 0.1)), draw(st.floats(-0.1, 0.1))))


def _numeric(model):
    s = model.sym
    args = list(s.q) + list(s.qd) + list(s.qdd)
    pi = dict(zip(s.pi, model.robot.physical_vector()))
    tau = sp.lambdify(args, model.in_pi(model.tau).xreplace(pi), "numpy")
    Y = sp.lambdify(args, model.numeric(model.Y), "numpy")
    theta = np.array(model.beta.xreplace(pi), float).ravel()
    return tau, Y, theta


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=planar_arms(), seed=st.integers(0, 2**16))
def test_random_planar_arms_satisfy_the_model_identity(robot, seed):
    model = derive(robot)
    tau, Y, theta = _numeric(model)
    chain, g = planar_chain(robot)
    rng = np.random.default_rng(seed)
    n = robot.n
    for _ in range(3):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n)
        x = [*q, *qd, *qdd]
        t_model = np.asarray(tau(*x), float).ravel()
        t_reg = np.asarray(Y(*x), float).reshape(n, -1) @ theta
        t_ref = rnea(chain, q, qd, qdd, gravity=g)
        scale = 1.0 + np.abs(t_ref).max()
        assert np.abs(t_reg - t_model).max() <= 1e-10 * scale
        assert np.abs(t_model - t_ref).max() <= 1e-10 * scale


@st.composite
def mixed_planar_arms(draw):
    n = draw(st.integers(1, 3))
    links = tuple(draw(planar_links()).replace(joint=draw(st.sampled_from(["revolute", "prismatic"])))
                  for _ in range(n))
    return PlanarArm(name="rand_mixed", links=links, gravity=draw(st.booleans()), g0=9.81)


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=mixed_planar_arms(), seed=st.integers(0, 2**16))
def test_random_planar_arms_with_sliders_generate_and_match_newton_euler(robot, seed, tmp_path_factory):
    out = tmp_path_factory.mktemp("gen") / robot.name
    generate(robot, out)
    m = servogen.load(out, backend="casadi")
    chain, g = planar_chain(robot)
    rng = np.random.default_rng(seed)
    n = robot.n
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.0, 1.0, n), rng.normal(size=n), rng.normal(size=n)
        t_ref = rnea(chain, q, qd, qdd, gravity=g)
        tol = 1e-9 * (1.0 + np.abs(t_ref).max())
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, m.pi_nominal), t_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(m.regressor(q, qd, qdd) @ m.theta_nominal, t_ref, rtol=0, atol=tol)
