"""Errors of the export layer say what went wrong, where, and what to do; the SymPy →
CasADi converter is correct on every function it accepts and refuses the rest by name."""

from __future__ import annotations

import os
import re

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import servogen
from servogen.codegen import c_code
from servogen.codegen.c_code import CompilerError, compile_shared, find_compiler
from servogen.codegen.compile import have_compiler
from servogen.model.loader import BACKENDS, InputError, ModelNotFound
from servogen.codegen.sympy_to_casadi import ConversionError, Converter, matrix_to_sx, symbol_inputs


@pytest.fixture(scope="module")
def m():
    return servogen.load("a465_planar", backend="casadi")


@pytest.fixture(scope="module")
def mc():
    return servogen.load("a465_planar", backend="compiled")


# ---- inputs ------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["casadi", "compiled"])
@pytest.mark.parametrize("bad, shape", [
    (np.zeros(3), r"\(3,\)"),
    (np.zeros((2, 2)), r"\(2, 2\)"),
    (np.zeros((1, 2)), r"\(1, 2\)"),
    (np.zeros(()), r"\(\)"),
    ([0.1, 0.2, 0.3, 0.4], r"\(4,\)"),
])
def test_wrong_shape_names_function_input_and_shapes(m, mc, backend, bad, shape):
    model = m if backend == "casadi" else mc
    with pytest.raises(InputError, match=rf"a465_planar\.inertia: input 'q' must have shape \(2,\), got {shape}"):
        model.inertia(bad, model.pi_nominal)


def test_wrong_shape_of_later_input(m):
    with pytest.raises(InputError, match=r"a465_planar\.regressor_y: input 'cam' must have shape \(8,\), got \(7,\)"):
        m.regressor_y(np.ones(2), np.ones(2), np.ones(2), np.ones(7))
    with pytest.raises(InputError, match=r"input 'pi' must have shape \(12,\), got \(6,\)"):
        m.gravity([0.1, 0.2], np.ones(6))


def test_column_vectors_and_lists_are_accepted(m):
    q = np.array([0.3, 0.7])
    ref = m.inertia(q, m.pi_nominal)
    np.testing.assert_array_equal(m.inertia(q.reshape(2, 1), m.pi_nominal), ref)
    np.testing.assert_array_equal(m.inertia([0.3, 0.7], list(m.pi_nominal)), ref)
    np.testing.assert_array_equal(m.inertia((0.3, 0.7), tuple(m.pi_nominal)), ref)
    np.testing.assert_array_equal(m.inertia(np.array([0, 1]), m.pi_nominal), m.inertia([0.0, 1.0], m.pi_nominal))
    assert ref.shape == (2, 2) and m.gravity(q, m.pi_nominal).shape == (2,)


@pytest.mark.parametrize("bad, what", [
    ("abc", "must be numeric, got str"),
    ([0.1, "a"], "must be numeric, got list"),
    (np.array(["1", "2"]), "must be numeric, got ndarray"),
    (None, "must be numeric, got NoneType"),
    ([None, 0.1], "must be numeric, got list"),  # float conversion would make it nan
    ({"q": 1}, "must be numeric, got dict"),
    ([[0.1, 0.2], [0.3]], "must be numeric, got list"),
    (np.array([1j, 0.2]), "must be real, got complex"),  # would drop the imaginary part
    (object(), "must be numeric, got object"),
])
def test_wrong_type_names_function_and_input(m, bad, what):
    with pytest.raises(InputError, match=rf"a465_planar\.inertia: input 'q' {what}"):
        m.inertia(bad, m.pi_nominal)


def test_input_error_is_a_value_error(m):
    with pytest.raises(ValueError):
        m.fk([1.0])


@pytest.mark.parametrize("args", [(), (np.zeros(2),), (np.zeros(2), np.zeros(12), np.zeros(2))])
def test_wrong_number_of_inputs(m, args):
    with pytest.raises(InputError, match=rf"a465_planar\.inertia takes 2 inputs \(q, pi\), got {len(args)}"):
        m.inertia(*args)


def test_fast_function_wrong_number_of_inputs(m):
    f = m.fast("inverse_dynamics")
    with pytest.raises(TypeError, match=r"inverse_dynamics takes 4 inputs .*got 2"):
        f(np.zeros(2), np.zeros(2))


def test_unknown_function_lists_available(m):
    with pytest.raises(AttributeError) as e:
        m.invers_dynamics  # noqa: B018
    msg = str(e.value)
    assert "no function 'invers_dynamics'" in msg
    for name in ("inverse_dynamics", "regressor_y", "fk"):
        assert name in msg
    with pytest.raises(AttributeError, match="it has: .*inverse_dynamics"):
        m.fast("nope")
    with pytest.raises(AttributeError, match="it has: "):
        m.casadi("nope")
    with pytest.raises(AttributeError, match="it has: "):
        m.call("nope")
    assert not hasattr(m, "nope") and hasattr(m, "fk")
    assert "inverse_dynamics" in dir(m)
    with pytest.raises(AttributeError):
        m._private  # noqa: B018


def test_function_docs_give_the_signature(m):
    assert m.inertia.__name__ == "inertia"
    assert m.inertia.__doc__.startswith("inertia(q(2, 1), pi(12, 1)) -> H(2, 2)")


def test_unknown_robot_says_how_to_generate(tmp_path):
    with pytest.raises(ModelNotFound, match=r"servogen generate nonexistent_bot"):
        servogen.load("nonexistent_bot")
    with pytest.raises(FileNotFoundError, match="servogen generate"):  # ModelNotFound is one
        servogen.load(tmp_path / "empty", backend="casadi")


def test_unknown_backend(tmp_path):
    with pytest.raises(ValueError, match=r"unknown backend 'jax'; choose one of compiled, casadi, sympy"):
        servogen.load("a465_planar", backend="jax")
    assert BACKENDS == ("compiled", "casadi", "sympy")


# ---- the C compiler ---------------------------------------------------------------------


def test_no_compiler_found(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no cc, gcc or clang
    with pytest.raises(CompilerError, match=r"no C compiler found .*backend='casadi'"):
        find_compiler()
    c = tmp_path / "x.c"
    c.write_text("double f(double x) { return x; }\n")
    with pytest.raises(CompilerError, match="no C compiler found"):
        compile_shared(c, tmp_path / "build")


def test_compiler_path_does_not_exist(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    c = tmp_path / "x.c"
    c.write_text("double f(double x) { return x; }\n")
    with pytest.raises(CompilerError, match=rf"\$CC = '{re.escape(str(tmp_path))}/no-such-cc' is not an "
                                            "executable on the PATH"):
        compile_shared(c, tmp_path / "build")
    assert have_compiler(), "a $CC asked for counts: compiling it says what is wrong"
    monkeypatch.setenv("CC", str(c))  # there, but not executable
    with pytest.raises(CompilerError, match="is not an executable on the PATH"):
        find_compiler()


def test_compiled_backend_without_compiler_is_a_compiler_error(monkeypatch, tmp_path):
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(tmp_path / "build"))  # nothing cached
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(CompilerError, match=r"\$CC = .*no-such-cc' is not an executable"):
        servogen.load("a465_planar", backend="compiled")


def test_compiler_failure_shows_its_output_verbatim(tmp_path):
    c = tmp_path / "broken.c"
    c.write_text("double f(double x) {\n  return x +;\n}\n")
    with pytest.raises(CompilerError) as e:
        compile_shared(c, tmp_path / "build")
    msg = str(e.value)
    assert f"compiling {c} failed" in msg and "--- compiler output ---" in msg
    assert re.search(r"broken\.c:2:\d+: error:", msg), msg
    assert "command: " in msg and "-shared" in msg
    assert not list((tmp_path / "build").rglob("*.so")), "no library left behind"


def test_compile_is_cached_by_source(tmp_path):
    c = tmp_path / "ok.c"
    c.write_text("double f(double x) { return 2 * x; }\n")
    lib = compile_shared(c, tmp_path / "build")
    assert lib.is_file()
    t = lib.stat().st_mtime_ns
    assert compile_shared(c, tmp_path / "build") == lib and lib.stat().st_mtime_ns == t
    c.write_text("double f(double x) { return 3 * x; }\n")
    assert compile_shared(c, tmp_path / "build") != lib


def test_c_identifiers():
    assert c_code.c_identifier("my-arm 2") == "my_arm_2"
    assert c_code.c_identifier("2link") == "_2link"
    assert c_code.c_symbol("a465_planar", "fk") == "a465_planar_fk"


# ---- the converter ----------------------------------------------------------------------

x, y = sp.symbols("x y", real=True)


def _fn(exprs, syms=(x, y)):
    X = ca.SX.sym("X", len(syms))
    conv = Converter(symbol_inputs(syms, X))
    out = conv.convert(exprs)
    f = ca.Function("f", [X], [ca.vertcat(*out)])
    return lambda *v: np.asarray(f(np.array(v, float))).ravel()


def test_unsupported_function_is_named():
    for e, name in ((sp.gamma(x), "gamma"), (sp.besselj(1, x), "besselj"), (sp.Heaviside(x) * y, "Heaviside"),
                    (sp.erf(x) + 1, "erf")):
        with pytest.raises(ConversionError, match=rf"cannot convert SymPy function '{name}'.*supported: "):
            _fn([e])


def test_free_symbol_that_is_not_an_input_is_named():
    z = sp.Symbol("zeta_7")
    with pytest.raises(ConversionError, match=r"free symbol zeta_7 is not an input .*inputs: x, y"):
        _fn([x + sp.sin(z * y)])
    with pytest.raises(ValueError, match="2 symbols for an SX of 3 entries"):
        symbol_inputs([x, y], ca.SX.sym("v", 3))


def test_converter_matches_numpy():
    rng = np.random.default_rng(42)
    cases = [
        (sp.sin(x) * sp.cos(y), lambda a, b: np.sin(a) * np.cos(b)),
        (sp.tan(x / 3), lambda a, b: np.tan(a / 3)),
        (sp.exp(-x * y), lambda a, b: np.exp(-a * b)),
        (sp.log(x**2 + 1), lambda a, b: np.log(a**2 + 1)),
        (sp.sqrt(x**2 + y**2), lambda a, b: np.hypot(a, b)),
        (x**2, lambda a, b: a**2), (x**3, lambda a, b: a**3), (x**7, lambda a, b: a**7),
        (x**-1, lambda a, b: 1 / a), (x**-3, lambda a, b: a**-3.0),
        ((x**2 + 1) ** sp.Rational(1, 2), lambda a, b: np.sqrt(a**2 + 1)),
        ((x**2 + 1) ** sp.Rational(-1, 2), lambda a, b: 1 / np.sqrt(a**2 + 1)),
        ((x**2 + 1) ** sp.Rational(3, 2), lambda a, b: (a**2 + 1) ** 1.5),
        ((x**2 + 1) ** sp.Float(0.3), lambda a, b: (a**2 + 1) ** 0.3),
        ((x**2 + 1) ** y, lambda a, b: (a**2 + 1) ** b),
        (sp.Abs(x - y), lambda a, b: np.abs(a - b)),
        (sp.sign(x), lambda a, b: np.sign(a)),
        (sp.tanh(3 * x), lambda a, b: np.tanh(3 * a)),
        (sp.atan2(y, x), lambda a, b: np.arctan2(b, a)),
        (sp.asin(x / 4), lambda a, b: np.arcsin(a / 4)), (sp.acos(y / 4), lambda a, b: np.arccos(b / 4)),
        (sp.atan(x), lambda a, b: np.arctan(a)), (sp.sinh(x), lambda a, b: np.sinh(a)),
        (sp.cosh(y), lambda a, b: np.cosh(b)),
        (sp.Min(x, y, 0), lambda a, b: min(a, b, 0.0)), (sp.Max(x, y), lambda a, b: max(a, b)),
        (sp.floor(x), lambda a, b: np.floor(a)), (sp.ceiling(y), lambda a, b: np.ceil(b)),
        (sp.pi * x + sp.E, lambda a, b: np.pi * a + np.e),
        (sp.Rational(2, 7) * x - 3 * y, lambda a, b: 2 / 7 * a - 3 * b),
        (x * y / (1 + x**2) - sp.cos(x) ** 2 * sp.sin(y) ** 3, lambda a, b: a * b / (1 + a * a) - np.cos(a) ** 2 * np.sin(b) ** 3),
    ]
    f = _fn([e for e, _ in cases])
    for _ in range(20):
        a, b = rng.uniform(-3, 3, 2)
        got = f(a, b)
        want = np.array([g(a, b) for _, g in cases])
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_converter_shares_common_subexpressions():
    e = sp.sin(x + y) ** 2 + sp.sin(x + y) * sp.cos(x + y)
    X = ca.SX.sym("X", 2)
    out = Converter(symbol_inputs([x, y], X)).convert([e, sp.cos(x + y)])
    f = ca.Function("f", [X], out)
    # sin, cos of one argument, each once
    trig = [f.instruction_id(k) for k in range(f.n_instructions())].count(ca.OP_SIN)
    assert trig == 1


def test_matrix_to_sx_keeps_shape_and_order():
    M = sp.Matrix([[x, 2 * y, 3], [x * y, 0, sp.sin(x)]])
    X = ca.SX.sym("X", 2)
    S = matrix_to_sx(M, symbol_inputs([x, y], X))
    assert S.shape == (2, 3)
    val = np.asarray(ca.Function("f", [X], [S])(np.array([0.5, -2.0])))
    want = np.array(M.subs({x: 0.5, y: -2.0}).tolist(), float)
    np.testing.assert_allclose(val, want, rtol=1e-15)


@pytest.mark.parametrize("kind", ["trig", "polynomial"])
def test_deep_expression_converts_without_recursion_error(kind):
    depth = 5000
    e = x
    for i in range(depth):  # built unevaluated: SymPy's own constructors would recurse
        if kind == "trig":
            e = sp.Add(sp.Mul(sp.sin(e, evaluate=False), sp.Rational(1, 2), evaluate=False), x, evaluate=False)
        else:
            e = sp.Add(sp.Mul(e, y, evaluate=False), sp.Integer(i % 3 - 1), evaluate=False)
    f = _fn([e, x + y])
    a, b = 0.4, 0.9
    want = a
    for i in range(depth):
        want = 0.5 * np.sin(want) + a if kind == "trig" else want * b + (i % 3 - 1)
    got = f(a, b)
    np.testing.assert_allclose(got, [want, a + b], rtol=1e-12)


def test_conversion_is_independent_of_the_inputs_order():
    X = ca.SX.sym("X", 2)
    f1 = Converter(symbol_inputs([x, y], X)).convert([x - 2 * y])[0]
    f2 = Converter(symbol_inputs([y, x], X)).convert([x - 2 * y])[0]
    v = np.array([1.5, 0.25])
    assert float(ca.Function("a", [X], [f1])(v)) == 1.0
    assert float(ca.Function("b", [X], [f2])(v)) == 0.25 - 3.0


def test_module_does_not_import_sympy_at_load_time():
    # the loader and c_code modules must stay free of SymPy (checked in a fresh process in
    # test_export_backends; here only the static import lines)
    import servogen.codegen.c_code as cc
    import servogen.model.loader as ld

    for mod in (cc, ld):
        src = open(mod.__file__).read()
        top = [ln for ln in src.splitlines() if ln.startswith(("import ", "from "))]
        assert not any("sympy" in ln for ln in top), (mod.__name__, top)
    assert os.path.basename(ld.__file__) == "loader.py"
