"""codegen/linalg.py: the unrolled LDLᵀ solve of forward_dynamics and the law's implicit
theta_hat step, against NumPy's LU solve on random symmetric positive definite systems."""

import casadi as ca
import numpy as np
import pytest

from servogen.codegen.linalg import ldl_solve
from servogen.codegen.reciprocals import shared_reciprocals


def _solver(n):
    H = ca.SX.sym("H", n, n)
    b = ca.SX.sym("b", n)
    return ca.Function("ldl", [H, b], [ldl_solve(H, b)])


@pytest.mark.parametrize("n", [1, 2, 3, 6, 8])
def test_ldl_solve_equals_numpy_on_random_spd_systems(n):
    rng = np.random.default_rng(40 + n)
    f = _solver(n)
    for _ in range(20):
        A = rng.normal(size=(n, n))
        # eigenvalues spread over six decades, like an inertia matrix in mixed units
        Q = np.linalg.qr(A)[0]
        H = Q @ np.diag(10.0 ** rng.uniform(-3, 3, n)) @ Q.T
        H = (H + H.T) / 2
        b = rng.normal(size=n)
        x = np.asarray(f(H, b)).ravel()
        ref = np.linalg.solve(H, b)
        cond = np.linalg.cond(H)
        assert np.linalg.norm(x - ref) <= 1e-13 * cond * np.linalg.norm(ref)
        np.testing.assert_allclose(H @ x, b, rtol=0, atol=1e-11 * np.abs(H).max() * np.abs(x).max())


def test_ldl_solve_reads_the_lower_triangle_only():
    rng = np.random.default_rng(7)
    n = 5
    A = rng.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)
    b = rng.normal(size=n)
    garbage = H + np.triu(rng.normal(size=(n, n)) * 1e3, 1)
    f = _solver(n)
    np.testing.assert_array_equal(np.asarray(f(garbage, b)), np.asarray(f(H, b)))
    np.testing.assert_allclose(np.asarray(f(H, b)).ravel(), np.linalg.solve(H, b), rtol=1e-13)


def test_ldl_solve_has_no_square_roots_and_one_division_per_pivot():
    """CasADi folds ``x * (1/d)`` into ``x / d``; the shared reciprocals pass (which every
    function servogen generates goes through) leaves one division per pivot."""
    f = shared_reciprocals(_solver(6))
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    assert ca.OP_SQRT not in ops
    assert ops.count(ca.OP_DIV) == 6
    rng = np.random.default_rng(8)
    A = rng.normal(size=(6, 6))
    H, b = A @ A.T + np.eye(6), rng.normal(size=6)
    np.testing.assert_allclose(np.asarray(f(H, b)).ravel(), np.linalg.solve(H, b), rtol=1e-12)
