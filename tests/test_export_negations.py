"""codegen/negations.py: negations folded into the operations using them, the doubles kept."""

import casadi as ca
import numpy as np
import pytest

from servogen.codegen.negations import fold_negations


def _negations(f) -> int:
    return sum(f.instruction_id(k) == ca.OP_NEG for k in range(f.n_instructions()))


def _random_function(rng, n_in=4, n_ops=300):
    """A random SX graph of + - * / sin and negations, some outputs negated sums."""
    x = ca.SX.sym("x", n_in)
    vals = [x[i] for i in range(n_in)]
    for _ in range(n_ops):
        a, b = (vals[int(rng.integers(len(vals)))] for _ in range(2))
        k = int(rng.integers(7))
        v = (a + b, a - b, a * b * 0.5, a / (2 + b * b), ca.sin(a), -a, -(a - b) * ca.cos(b))[k]
        vals.append(v)
    outs = [*vals[-12:], -(vals[-13] + vals[-14]), -(vals[-15] - vals[-16])]
    return ca.Function("f", [x], [ca.cse(ca.vertcat(*outs))], ["x"], ["y"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_doubles_fewer_operations(seed):
    rng = np.random.default_rng(seed)
    f = _random_function(rng)
    g = fold_negations(f)
    assert g.n_instructions() < f.n_instructions() and _negations(g) <= _negations(f)
    assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
    assert g.sparsity_out(0) == f.sparsity_out(0)
    X = rng.uniform(-2, 2, (200, 4))
    a = np.hstack([np.asarray(f(x)) for x in X])
    b = np.hstack([np.asarray(g(x)) for x in X])
    np.testing.assert_array_equal(b, a)     # a negation is exact: the same doubles


def test_negated_sums_and_products():
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [ca.vertcat(-(x[0] - x[1]), x[2] + x[0] * (-x[1]), (-x[0]) * (-x[2]))])
    g = fold_negations(f)
    assert _negations(f) > 0 and _negations(g) == 0
    v = [0.3, -1.7, 2.9]
    np.testing.assert_array_equal(np.asarray(g(v)), np.asarray(f(v)))


def test_left_alone_without_negations():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [x[0] * x[1] + x[0]])
    assert fold_negations(f) is f
