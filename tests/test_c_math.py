"""servogen's inline C math (codegen/c_math.py) against libm, in ulps, on random arguments.

The kernels are compiled with the flags servogen uses (-O3) into a test library beside
libm's own functions; agreement is measured in units of libm's last place."""

import ctypes
import math
import subprocess

import numpy as np
import pytest

from servogen.errors import CompilerError
from servogen.codegen import c_math
from servogen.codegen.compile import have_compiler

pytestmark = pytest.mark.skipif(not have_compiler(), reason="needs a C compiler")

SOURCE = """#include <math.h>
{kernels}
void k_sin(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = servogen_sin(x[i]); }}
void k_cos(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = servogen_cos(x[i]); }}
void k_tanh(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = servogen_tanh(x[i]); }}
void k_both(const double* x, double* y, long n) {{
  for (long i = 0; i < n; i++) y[i] = servogen_sin(x[i]) - 2.0 * servogen_cos(x[i]); }}
void m_sin(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = sin(x[i]); }}
void m_cos(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = cos(x[i]); }}
void m_tanh(const double* x, double* y, long n) {{ for (long i = 0; i < n; i++) y[i] = tanh(x[i]); }}
"""


def _build(tmp_path, defines=()):
    from servogen.codegen.c_code import find_compiler

    src = tmp_path / "kernels.c"
    src.write_text(SOURCE.format(kernels=c_math.kernels({"sin", "cos", "tanh"})))
    lib = tmp_path / f"libk{len(defines)}.so"
    cmd = [find_compiler(), "-std=c99", "-O3", "-Wall", "-Wextra", "-Werror", "-pedantic", *defines,
           "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("cmath"))


def _call(lib, name, x):
    x = np.ascontiguousarray(x, float)
    y = np.empty_like(x)
    p = ctypes.POINTER(ctypes.c_double)
    getattr(lib, name)(x.ctypes.data_as(p), y.ctypes.data_as(p), ctypes.c_long(x.size))
    return y


def _ulps(got, want):
    both = np.isfinite(want)
    err = np.zeros_like(want)
    err[both] = np.abs(got[both] - want[both]) / np.spacing(np.abs(want[both]))
    return err


RANGES = {
    "joint angles": (-4.0, 4.0),
    "many turns": (-200.0, 200.0),
    "to the reduction's limit": (-8.2e5, 8.2e5),
    "small": (-1e-4, 1e-4),
}


@pytest.mark.parametrize("rng_name", list(RANGES))
@pytest.mark.parametrize("fn", ["sin", "cos"])
def test_sin_cos_within_two_ulp_of_libm(lib, fn, rng_name):
    lo, hi = RANGES[rng_name]
    x = np.random.default_rng(11).uniform(lo, hi, 200_000)
    err = _ulps(_call(lib, f"k_{fn}", x), _call(lib, f"m_{fn}", x))
    assert err.max() <= 2.0, (fn, rng_name, err.max(), x[err.argmax()])
    assert err.mean() < 0.3   # mostly the same double


def test_near_multiples_of_half_pi(lib):
    """The reduction's hard case: x next to k pi/2, where sin or cos is tiny and a short
    reduction loses all its digits."""
    k = np.arange(-4000, 4001)
    x = k * (math.pi / 2)
    x = np.concatenate([x, np.nextafter(x, np.inf), np.nextafter(x, -np.inf), [355.0, 103993.0]])
    for fn in ("sin", "cos"):
        got, want = _call(lib, f"k_{fn}", x), _call(lib, f"m_{fn}", x)
        assert _ulps(got, want).max() <= 2.0, fn


def test_sin_cos_beyond_the_reduction_are_libm(lib):
    rng = np.random.default_rng(12)
    x = np.concatenate([rng.uniform(8.3e5, 1e7, 500), -np.exp(rng.uniform(14, 690, 500)),
                        [np.inf, -np.inf, np.nan, 823549.7, -823549.7, 1e22]])
    for fn in ("sin", "cos"):
        np.testing.assert_array_equal(_call(lib, f"k_{fn}", x), _call(lib, f"m_{fn}", x))


HUGE = r"""#include <math.h>
#include <stdio.h>
{kernels}
/* every double class beyond the exact reduction: libm's result, and no undefined
 * behaviour (x 2/pi was cast to int before the range check) */
int main(void) {{
  static const double x[] = {{1e300, -1e300, 1e19, -1e19, 4e9, 2147483648.0 * 1.5707963267948966,
                             823549.7, -823549.7, 1e308, 1.7976931348623157e308, 1e22, 3e6
#ifndef __FAST_MATH__
                             , INFINITY, -INFINITY, NAN
#endif
  }};
  unsigned i, bad = 0;
  for (i = 0; i < sizeof x / sizeof x[0]; ++i) {{
    double s = servogen_sin(x[i]), c = servogen_cos(x[i]);
    if (!(s == sin(x[i]) || (isnan(s) && isnan(sin(x[i]))))) bad++;
    if (!(c == cos(x[i]) || (isnan(c) && isnan(cos(x[i]))))) bad++;
  }}
  printf("%u\n", bad);
  return bad != 0;
}}
"""


@pytest.mark.parametrize("flags", [("-O2",), ("-O2", "-ffast-math")])
def test_huge_arguments_are_defined_behaviour(tmp_path, flags):
    """Built with -fsanitize=float-cast-overflow (which gcc's -fsanitize=undefined leaves
    out): huge, infinite and NaN arguments go to libm without a cast out of int's range."""
    from servogen.codegen.c_code import find_compiler

    src, exe = tmp_path / "huge.c", tmp_path / "huge"
    src.write_text(HUGE.format(kernels=c_math.kernels({"sin", "cos"})))
    cmd = [find_compiler(), "-std=c99", *flags, "-Wall", "-Wextra", "-Werror", "-pedantic",
           "-fsanitize=undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-o",
           str(exe), str(src), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0 and "ubsan" in proc.stderr.lower():
        pytest.skip("the compiler cannot link the undefined-behaviour sanitizer here")
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert "runtime error" not in run.stderr, run.stderr
    assert run.returncode == 0 and run.stdout.strip() == "0", (run.stdout, run.stderr)


def test_sin_and_cos_of_one_argument_inline_together(lib):
    """sin and cos of the same argument in one expression (the kernels merged by the
    compiler) give the same doubles as each alone."""
    x = np.random.default_rng(13).uniform(-10, 10, 10_000)
    np.testing.assert_array_equal(_call(lib, "k_both", x), _call(lib, "k_sin", x) - 2.0 * _call(lib, "k_cos", x))


def test_signed_zeros_and_tiny(lib):
    x = np.array([0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300])
    for fn in ("sin", "cos", "tanh"):
        got, want = _call(lib, f"k_{fn}", x), _call(lib, f"m_{fn}", x)
        np.testing.assert_array_equal(got, want, err_msg=fn)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(want), err_msg=fn)


@pytest.mark.parametrize("lo, hi", [(-0.625, 0.625), (-3.0, 3.0), (-40.0, 40.0), (-1e-6, 1e-6)])
def test_tanh_within_two_ulp_of_libm(lib, lo, hi):
    x = np.random.default_rng(14).uniform(lo, hi, 200_000)
    err = _ulps(_call(lib, "k_tanh", x), _call(lib, "m_tanh", x))
    assert err.max() <= 2.0, (lo, hi, err.max(), x[err.argmax()])


def test_tanh_specials(lib):
    x = np.array([np.inf, -np.inf, np.nan, 0.625, -0.625, np.nextafter(0.625, 1), 800.0, -800.0])
    got, want = _call(lib, "k_tanh", x), _call(lib, "m_tanh", x)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    assert _ulps(got, want).max() <= 2.0


def test_libm_define_calls_libm(tmp_path):
    lib = _build(tmp_path, ("-DSERVOGEN_LIBM",))
    x = np.random.default_rng(15).uniform(-10, 10, 5000)
    for fn in ("sin", "cos", "tanh"):
        np.testing.assert_array_equal(_call(lib, f"k_{fn}", x), _call(lib, f"m_{fn}", x))


def test_use_kernels_rewrites_calls_only():
    text = ("#include <math.h>\nstatic double f(double a) {\n  /* sin(a) */\n"
            "  return sin(a) + cos(a) * tanh(a) + casadi_sin(a) + asin(a) + p->sin(a);\n}\n")
    out = c_math.use_kernels(text)
    body = out[out.index("static double f"):]
    assert "servogen_sin(a) + servogen_cos(a) * servogen_tanh(a)" in body
    assert "casadi_sin(a)" in body and "asin(a)" in body and "p->sin(a)" in body
    assert "SERVOGEN_INLINE double servogen_tanh" in out
    # only the kernels a file calls are defined (clang warns of an unused static function)
    out = c_math.use_kernels("#include <math.h>\ndouble g(double a) { return tanh(a); }\n")
    assert "servogen_tanh" in out and "servogen_sin" not in out and "servogen_sincos_kernels" not in out
    assert c_math.use_kernels("#include <math.h>\ndouble h(double a) { return a; }\n").count("servogen") == 0
    with pytest.raises(ValueError, match="math.h"):
        c_math.use_kernels("double h(double a) { return sin(a); }\n")


def test_math_mode_from_the_environment(monkeypatch):
    monkeypatch.delenv("SERVOGEN_C_MATH", raising=False)
    assert c_math.libm_flags() == ()
    monkeypatch.setenv("SERVOGEN_C_MATH", "libm")
    assert c_math.libm_flags() == ("-DSERVOGEN_LIBM",)
    monkeypatch.setenv("SERVOGEN_C_MATH", "fast")
    with pytest.raises(CompilerError, match="SERVOGEN_C_MATH='fast'"):
        c_math.libm_flags()
