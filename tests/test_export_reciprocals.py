"""codegen/reciprocals.py: shared denominators inverted once, the values kept to a rounding."""

import casadi as ca
import numpy as np
import pytest

import servogen
from servogen.codegen.reciprocals import division_count, shared_reciprocals


def _random_function(rng, n_in=4, n_ops=300):
    """A random SX graph of + - * / sin sqrt, with denominators reused on purpose."""
    x = ca.SX.sym("x", n_in)
    vals = [x[i] for i in range(n_in)]
    dens = [1.5 + x[i] * x[i] for i in range(n_in)]   # positive: no division by ~0
    for _ in range(n_ops):
        a, b = (vals[int(rng.integers(len(vals)))] for _ in range(2))
        k = int(rng.integers(6))
        v = (a + b, a - b, a * b * 0.5, a / dens[int(rng.integers(len(dens)))], ca.sin(a),
             ca.sqrt(1 + a * a))[k]
        vals.append(v)
        if k == 2 and len(dens) < 12:
            dens.append(2 + ca.sin(v))
    return ca.Function("f", [x], [ca.vertcat(*vals[-20:])], ["x"], ["y"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_values_kept_and_divisions_fewer(seed):
    rng = np.random.default_rng(seed)
    f = _random_function(rng)
    g = shared_reciprocals(f)
    assert division_count(g) < division_count(f)
    assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
    assert g.sparsity_out(0) == f.sparsity_out(0)
    X = rng.uniform(-2, 2, (200, 4))
    a = np.hstack([np.asarray(f(x)) for x in X])
    b = np.hstack([np.asarray(g(x)) for x in X])
    # a few roundings apart, relative to the values' scale (cancellation can make a
    # relative error large on a value near 0, not on the scale)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * (1 + np.abs(a).max()))
    assert np.any(a != b)   # the rewrite did change some roundings: it ran


def test_x_over_d_twice_becomes_one_division():
    x, y, d = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("d")
    f = ca.Function("f", [x, y, d], [ca.vertcat(x / d, y / d, x / (d + 1))])
    g = shared_reciprocals(f)
    assert division_count(f) == 3 and division_count(g) == 2   # x/(d+1): used once, kept
    out = np.asarray(g(3.0, 5.0, 7.0)).ravel()
    assert out[0] == 3.0 * (1 / 7.0) and out[1] == 5.0 * (1 / 7.0) and out[2] == 3.0 / 8.0


def test_nothing_shared_or_not_sx_is_returned_as_is():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [x / 3 + 1])
    assert shared_reciprocals(f) is f
    m = ca.MX.sym("m")
    h = ca.Function("h", [m], [m / 2 + m / 2])
    assert shared_reciprocals(h) is h


def test_generated_forward_dynamics_has_one_division_per_joint():
    """The LDL^T solve divides by each pivot once (CasADi had folded its reciprocals back
    into a division per use)."""
    for name in ("a465_planar", "puma560"):
        m = servogen.load(name, backend="casadi")
        assert division_count(m.casadi("forward_dynamics")) == m.n, name
