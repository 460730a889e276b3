"""Trajectories (the paper's section 4): derivatives against finite differences; CasADi = numpy."""

import casadi as ca
import numpy as np
import pytest

from servogen.control.trajectories import (
    Circle, Quintic, VelocityField, make_trajectory, velocity_field_rates)


def _fd_check(traj, ts, h=1e-5, tol=1e-6):
    for t in ts:
        d = traj(t)
        dp, dm = traj(t + h), traj(t - h)
        np.testing.assert_allclose(d[1], (dp[0] - dm[0]) / (2 * h), atol=tol)
        np.testing.assert_allclose(d[2], (dp[1] - dm[1]) / (2 * h), atol=tol)


def test_circle_values_and_derivatives():
    c = Circle()
    c.reset(0.0, [265, 125])
    np.testing.assert_allclose(c(0.0)[0], [265.0, 125.0])  # (52): y_d(0) = (265, 125)
    _fd_check(c, [0.0, 1.3, 7.7, 31.0])


def test_quintic_endpoints_and_derivatives():
    q = Quintic(y_f=(300.0, 150.0), t_f=4.0)
    q.reset(1.0, [250.0, 200.0])
    np.testing.assert_allclose(q(1.0), [[250, 200], [0, 0], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(q(5.0), [[300, 150], [0, 0], [0, 0]], atol=1e-9)
    np.testing.assert_allclose(q(9.0)[0], [300, 150])
    _fd_check(q, [1.5, 2.9, 4.4], tol=1e-5)


def test_velocity_field_uses_y_d_not_y_and_analytic_second_derivative():
    """(63) with e = y_d - y_f (§9): the field is a function of y_d only."""
    yf = np.array([300.0, 200.0])
    yd = np.array([250.0, 170.0])
    k0, k1, eps = 10.0, 0.5, 5.0
    v, a = velocity_field_rates(yd, yf, k0, k1, eps)
    e = yd - yf
    np.testing.assert_allclose(v, k1 * (yf - yd) - k0 * e / (np.linalg.norm(e) + eps))
    h = 1e-6
    vp, _ = velocity_field_rates(yd + h * v, yf, k0, k1, eps)
    vm, _ = velocity_field_rates(yd - h * v, yf, k0, k1, eps)
    np.testing.assert_allclose(a, (vp - vm) / (2 * h), rtol=1e-6, atol=1e-8)
    f = VelocityField(y_f=tuple(yf), k0=k0, k1=k1, eps=eps)
    f.reset(0.0, yd)
    out = f(0.0)
    np.testing.assert_allclose(out[0], yd)
    for _ in range(20000):
        f.advance(0.0, 1e-3)
    assert np.linalg.norm(f.state() - yf) < 1.0  # converges towards y_f


@pytest.mark.parametrize("traj", [Circle(), Quintic(y_f=(280.0, 150.0), t_f=3.0),
                                  VelocityField()])
def test_symbolic_matches_numeric(traj):
    traj.reset(0.0, [265.0, 125.0])
    t = ca.SX.sym("t")
    xs = ca.SX.sym("xs", traj.n_state)
    yd, v, a, xn = traj.symbolic(t, xs, 1e-3)
    f = ca.Function("f", [t, xs], [yd, v, a, xn])
    for tk in (0.0, 0.7, 2.5):
        out = [np.array(o).ravel() for o in f(tk, traj.state())]
        np.testing.assert_allclose(np.vstack(out[:3]), traj(tk), rtol=1e-12, atol=1e-12)


def test_make_trajectory_rejects_unknown():
    with pytest.raises(ValueError, match="unknown trajectory kind"):
        make_trajectory({"kind": "spiral"})
    with pytest.raises(ValueError, match="radius_px"):
        make_trajectory({"kind": "circle", "radius_px": 3})
