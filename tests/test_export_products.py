"""codegen/derivatives.with_products, codegen/c_code._products_in_place and the
file-local helpers: the forward dynamics derivatives' products as dense multiplications
(arms of seven joints or more), the same doubles as the unrolled products in CasADi, and
the same values in servogen's C body."""

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from servogen.codegen.c_code import _file_local_helpers, generate_c
from servogen.codegen.derivatives import PARTS, operation_count, with_products

N = 7


def _parts(n=N):
    """A random SX function with the outputs of ``forward_dynamics_parts`` (``d tau/d q'``,
    a symmetric ``H^-1``, ``d tau/d q``) of ``x``, ``n x n`` each."""
    x = ca.SX.sym("x", 6)
    rng = np.random.default_rng(3)

    def mat(k):
        A, B = rng.normal(size=(2, n, n))
        return ca.sin(A * x[k % 6] + B) * x[(k + 1) % 6]
    hi = mat(2)
    return ca.Function("parts", [x], [mat(0), hi + hi.T, mat(1)], ["x"], list(PARTS)), x


def test_the_same_doubles_as_the_unrolled_products():
    parts, x = _parts()
    f = with_products(parts, "fdd", ["x"], ["dqdd_dq", "dqdd_dqd", "dqdd_dtau"])
    dqd, Hi, dq = parts(x)
    nHi = -Hi
    g = ca.Function("g", [x], [nHi @ dq, nHi @ dqd, Hi])        # the SX form smaller arms keep
    assert f.is_a("MXFunction") and f.name_out() == ["dqdd_dq", "dqdd_dqd", "dqdd_dtau"]
    for v in np.random.default_rng(4).uniform(-2, 2, (20, 6)):
        for a, b in zip(f(v), g(v)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))   # sums in the same order
        assert np.abs(np.asarray(f(v)[0])).max() > 0


def test_operation_count_adds_the_products_to_the_scalar_part():
    parts, _ = _parts()
    f = with_products(parts, "fdd", ["x"], ["a", "b", "c"])
    ins, nodes = operation_count(f)
    assert ins == parts.n_instructions() + 2 * (2 * N ** 3) + N * N     # two products, one negation
    assert nodes == parts.n_nodes() + 2 * (2 * N ** 3) + N * N
    assert operation_count(parts) == (parts.n_instructions(), parts.n_nodes())


def test_casadi_helpers_are_file_local():
    text = ("#define casadi_copy CASADI_PREFIX(copy)\n"
            "void casadi_copy(const casadi_real* x, casadi_int n, casadi_real* y) {\n}\n"
            "casadi_real casadi_sq(casadi_real x) { return x*x;}\n"
            "CASADI_SYMBOL_EXPORT int robot_f(const casadi_real** arg) {\n")
    out = _file_local_helpers(text)
    assert "static inline void casadi_copy(" in out
    assert "\ncasadi_real casadi_sq(" in out           # not #define'd through CASADI_PREFIX here
    assert "CASADI_SYMBOL_EXPORT int robot_f(" in out


@pytest.mark.parametrize("n", [7, 10])
def test_compiled_products_match_casadi(tmp_path, n):
    from servogen.codegen.c_code import find_compiler
    from servogen.codegen.compile import have_compiler

    if not have_compiler():
        pytest.skip("no C compiler")
    parts, _ = _parts(n)
    f = with_products(parts, "fdd", ["x"], ["a", "b", "c"])
    info = {"version": "test", "casadi": ca.__version__, "digest": "-", "regenerate": "-"}
    c_file, _ = generate_c({"fdd": f}, "arm", tmp_path, info)
    text = c_file.read_text()
    assert f"servogen_neg_mtimes_{n}(hi, dq, res[0]);" in text        # servogen's body, not CasADi's MX code
    lib = tmp_path / "libarm.so"
    subprocess.run([find_compiler(), "-O2", "-shared", "-fPIC", "-Wall", "-Wextra", "-Werror", "-o", str(lib),
                    str(c_file), "-lm"], check=True)
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True).stdout
    assert "arm_fdd" in symbols and "mtimes_dense" not in symbols and "casadi_copy" not in symbols
    so = ctypes.CDLL(str(lib))
    n_arg, n_res, n_iw, n_w = (ctypes.c_longlong() for _ in range(4))
    so.arm_fdd_work(*(ctypes.byref(v) for v in (n_arg, n_res, n_iw, n_w)))
    x = np.random.default_rng(5).uniform(-2, 2, 6)
    outs = [np.zeros(n * n) for _ in range(3)]
    arg = (ctypes.c_void_p * max(n_arg.value, 1))(x.ctypes.data)
    res = (ctypes.c_void_p * max(n_res.value, 3))(*(o.ctypes.data for o in outs))
    iw = (ctypes.c_longlong * max(n_iw.value, 1))()
    w = (ctypes.c_double * max(n_w.value, 1))()
    assert so.arm_fdd(arg, res, iw, w, 0) == 0
    for got, want in zip(outs, f(x)):
        np.testing.assert_allclose(got, np.asarray(want).ravel(order="F"), rtol=1e-13, atol=1e-13)
    # a missing output is skipped, as in CasADi's code
    res = (ctypes.c_void_p * max(n_res.value, 3))(None, outs[1].ctypes.data, None)
    outs[1][:] = 0
    assert so.arm_fdd(arg, res, iw, w, 0) == 0
    np.testing.assert_allclose(outs[1], np.asarray(f(x)[1]).ravel(order="F"), rtol=1e-13, atol=1e-13)
