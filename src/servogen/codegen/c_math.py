"""The C math of servogen's generated code: ``sin``, ``cos`` and ``tanh`` as inline kernels.

A robot's functions spend most of their time in libm: the two-link arm's inverse
dynamics is about 50 arithmetic operations and two ``sincos`` calls, and the plant's
RK4 step evaluates ``sin``, ``cos`` and ``tanh`` forty times. Every C file servogen
writes (``generated/<robot>/<robot>.c``, the compiled law, plant and fused loop, the
exported controller) therefore calls ``servogen_sin``, ``servogen_cos`` and
``servogen_tanh``, defined ``static inline`` at the top of the file (C99, libm only):

- ``sin``/``cos``: Cody–Waite reduction by pi/2 in three 33-bit parts and a tail (exact
  products for ``|x| <= 2^19 pi/2``, so an ``x`` next to a multiple of pi/2 keeps its
  digits), then fdlibm's minimax polynomials on [-pi/4, pi/4] (FreeBSD ``k_sin.c`` and
  ``k_cos.c``, Copyright (C) 1993 by Sun Microsystems, "Permission to use, copy, modify,
  and distribute this software is freely granted, provided that this notice is
  preserved."), the sine's and the cosine's evaluated side by side in one SSE2 register
  where there is one, the quadrant picked by two selects (no table lookup). ``sin`` and ``cos`` of
  one argument share all of it once inlined, so a joint's pair costs less than one libm
  call. Larger ``|x|``, infinities and NaN go to libm: ``|x|`` is checked first, before
  ``x 2/pi`` is converted to ``int``, so every double is defined behaviour (the tests
  build with ``-fsanitize=float-cast-overflow``), and the results are libm's there.
- ``tanh``: ``±1`` above 19.1 (where ``1 - 2 exp(-2|x|)`` rounds to 1),
  ``(1 - e)/(1 + e)``, ``e = exp(-2|x|)``, above 0.625, Cephes' rational approximation below (S. L. Moshier, the form SciPy ships under BSD terms).

Accuracy against glibc, measured by ``tests/test_c_math.py`` (200 000 random arguments
per range, and every double next to ``k pi/2`` for ``|k| <= 4000``): within 2 ulp, and
within 1 ulp next to multiples of pi/2 (glibc is within 1 ulp of the exact value).
``±0``, infinities and NaN give libm's results.

The results are not libm's bit for bit, so a compiled path and the SX interpreter (which
calls libm) agree to rounding, not exactly; where the law switches (``sign(s_1)``, (29))
such differences grow, on ``paper-circle`` to about 1e-2 N m in torque and 2e-3 px in
the image over 40 s. Compile with ``-DSERVOGEN_LIBM`` to call libm's ``sin``, ``cos``
and ``tanh`` instead (the same source; ``$SERVOGEN_C_MATH=libm`` adds the flag wherever
servogen compiles, and every path is then bit-identical). The kernels assume IEEE double
arithmetic; under ``-ffast-math`` they round to the nearest quadrant without the
IEEE-order trick.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable

from servogen.errors import CompilerError

_PREAMBLE = r"""
/* ---- servogen's inline math (servogen.codegen.c_math): sin, cos, tanh -------------------
 * sin/cos: Cody-Waite reduction by pi/2 (three 33-bit parts and a tail, |x| <= 2^19 pi/2),
 * fdlibm's kernels on [-pi/4, pi/4] (FreeBSD k_sin.c, k_cos.c: Copyright (C) 1993 by Sun
 * Microsystems, Inc. Permission to use, copy, modify, and distribute this software is
 * freely granted, provided that this notice is preserved), quadrant by selects;
 * larger |x|, inf and NaN call libm (checked before any cast to int). tanh: +-1 above 19.1, (1-e)/(1+e), e = exp(-2|x|), above 0.625,
 * Cephes' rational form below (S. L. Moshier). Within 2 ulp of glibc.
 * Define SERVOGEN_LIBM to call libm's sin, cos and tanh instead. */
"""

_INLINE = r"""#if defined(__GNUC__) || defined(__clang__)
#define SERVOGEN_INLINE static inline __attribute__((always_inline))
#else
#define SERVOGEN_INLINE static inline
#endif
"""

_SHARED = r"""#if defined(__SSE2__) || defined(_M_X64)
#include <emmintrin.h>
#define SERVOGEN_SSE2 1
#endif
/* x = n pi/2 + r, |r| <= pi/4 (a hair more at the rounding edge): sin r and cos r by
 * fdlibm's polynomials, both in one pass (sin r = r + r z P_s(z), cos r = 1 - z/2 + z^2
 * P_c(z), z = r^2, each P as lo(z) + z^3 hi(z): the two evaluated side by side in one SSE2
 * register where there is one), n, and 1; 0 (and nothing computed) when |x| is beyond the
 * exact range */
SERVOGEN_INLINE int servogen_sincos_kernels(double x, double* s, double* c, int* n) {
  const double invpio2 = 6.36619772367581382433e-01;
  const double pio2_1 = 1.57079632673412561417e+00;   /* first 33 bits of pi/2 */
  const double pio2_2 = 6.07710050630396597660e-11;   /* next 33 bits */
  const double pio2_3 = 2.02226624871116645580e-21;   /* next 33 bits */
  const double pio2_3t = 8.47842766036889956997e-32;  /* the rest */
  if (!(fabs(x) <= 823549.6)) {   /* beyond the exact reduction, inf, NaN: the caller calls */
    *s = *c = x;                   /* libm. Checked before x 2/pi is cast to int (undefined */
    *n = 0;                        /* behaviour for a huge x) */
    return 0;
  }
#ifdef __FAST_MATH__
  int k = (int)(x * invpio2 + copysign(0.5, x));      /* the rounding trick below needs IEEE order */
  double fn = (double)k;
#else
  double fn = (x * invpio2 + 6755399441055744.0) - 6755399441055744.0;   /* nearest integer, 1.5 2^52 */
  int k = (int)fn;
#endif
  double r = (((x - fn * pio2_1) - fn * pio2_2) - fn * pio2_3) - fn * pio2_3t;
  double z = r * r, w = z * z, zw = z * w, ts, tc;
  double hz = 0.5 * z, one_hz = 1.0 - hz;
#ifdef SERVOGEN_SSE2
  __m128d zz = _mm_set1_pd(z), lo, hi, t;
  lo = _mm_add_pd(_mm_setr_pd(-1.66666666666666324348e-01, 4.16666666666666019037e-02),
       _mm_mul_pd(zz, _mm_add_pd(_mm_setr_pd(8.33333333332248946124e-03, -1.38888888888741095749e-03),
                                 _mm_mul_pd(zz, _mm_setr_pd(-1.98412698298579493134e-04, 2.48015872894767294178e-05)))));
  hi = _mm_add_pd(_mm_setr_pd(2.75573137070700676789e-06, -2.75573143513906633035e-07),
       _mm_mul_pd(zz, _mm_add_pd(_mm_setr_pd(-2.50507602534068634195e-08, 2.08757232129817482790e-09),
                                 _mm_mul_pd(zz, _mm_setr_pd(1.58969099521155010221e-10, -1.13596475577881948265e-11)))));
  t = _mm_mul_pd(_mm_setr_pd(r * z, w), _mm_add_pd(lo, _mm_mul_pd(_mm_set1_pd(zw), hi)));
  ts = _mm_cvtsd_f64(t);
  tc = _mm_cvtsd_f64(_mm_unpackhi_pd(t, t));
#else
  ts = (r * z) * ((-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * -1.98412698298579493134e-04))
                  + zw * (2.75573137070700676789e-06 + z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)));
  tc = w * ((4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * 2.48015872894767294178e-05))
            + zw * (-2.75573143513906633035e-07 + z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)));
#endif
  *s = x == 0.0 ? x : r + ts;   /* keeps the sign of a zero */
  *c = one_hz + (((1.0 - one_hz) - hz) + tc);
  *n = k;
  return 1;
}
/* a if n is even, else b; negated if bit 1 of m is set (selects, not a table: a lookup
 * through memory puts a store and a load on the chain of every sincos) */
SERVOGEN_INLINE double servogen_quadrant(double a, double b, int n, int m) {
  double v = (n & 1) ? b : a;
  return (m & 2) ? -v : v;
}
"""

_DEFS = {
    "sin": r"""SERVOGEN_INLINE double servogen_sin(double x) {
  double s, c;
  int n;
  if (!servogen_sincos_kernels(x, &s, &c, &n)) return sin(x);
  return servogen_quadrant(s, c, n, n);
}
""",
    "cos": r"""SERVOGEN_INLINE double servogen_cos(double x) {
  double s, c;
  int n;
  if (!servogen_sincos_kernels(x, &s, &c, &n)) return cos(x);
  return servogen_quadrant(c, s, n, n + 1);
}
""",
    "tanh": r"""SERVOGEN_INLINE double servogen_tanh(double x) {
  double ax = fabs(x), z, p, q, e;
  if (ax > 19.1) return copysign(1.0, x);      /* 1 - 2 exp(-2|x|) rounds to 1 */
  if (ax > 0.625) {
    e = exp(-2.0 * ax);
    return copysign((1.0 - e) / (1.0 + e), x);
  }
  if (x == 0.0) return x;
  z = x * x;
  p = (-9.64399179425052238628e-01 * z - 9.92877231001918586564e+01) * z - 1.61468768441708447952e+03;
  q = ((z + 1.12811678491632931402e+02) * z + 2.23548839060100448583e+03) * z + 4.84406305325125486048e+03;
  return x + x * z * (p / q);
}
""",
}

_END = "/* ---- end of servogen's inline math ------------------------------------------------------ */\n"


def kernels(used: Iterable[str]) -> str:
    """The C block defining the kernels of ``used`` (names among ``sin``, ``cos``, ``tanh``):
    only those, so that no unused static function is left (clang warns of one). Each piece
    has its own include guard: two servogen files may share a translation unit.

    Parameters
    ----------
    used : collection of str
        The functions used.

    Returns
    -------
    str
        The C block.
    """
    names = set(used)
    used = [k for k in _DEFS if k in names]
    if not used:
        return ""

    def guarded(tag: str, text: str) -> str:
        return f"#ifndef SERVOGEN_MATH_{tag}\n#define SERVOGEN_MATH_{tag}\n{text}#endif\n"

    trig = bool({"sin", "cos"} & set(used))
    inline = guarded("SINCOS", _SHARED) if trig else ""
    inline += "".join(guarded(k.upper(), _DEFS[k]) for k in used)
    libm = "".join(f"#define servogen_{k}(x) {k}(x)\n" for k in used)
    return (_PREAMBLE + "#ifdef SERVOGEN_LIBM\n" + libm + "#else\n" + guarded("INLINE", _INLINE) + inline
            + "#endif\n" + _END)


_INCLUDE = "#include <math.h>\n"
_CALL = re.compile(r"(?<![\w.>])(sin|cos|tanh)\(")

LIBM_FLAG = "-DSERVOGEN_LIBM"


def use_kernels(text: str) -> str:
    """CasADi's C ``text`` with its ``sin``, ``cos`` and ``tanh`` calls going to the inline
    kernels, which are defined right after its ``#include <math.h>``.

    Parameters
    ----------
    text : str
        CasADi's C.

    Returns
    -------
    str
        The C.
    """
    i = text.find(_INCLUDE)
    if i < 0:
        raise ValueError("no '#include <math.h>' in the generated C: cannot place the math kernels")
    j = i + len(_INCLUDE)
    rest = text[j:]
    used = {m.group(1) for m in _CALL.finditer(rest)}
    return text[:j] + kernels(used) + _CALL.sub(r"servogen_\1(", rest)


def libm_flags() -> tuple[str, ...]:
    """``("-DSERVOGEN_LIBM",)`` when ``$SERVOGEN_C_MATH`` is ``libm``, else ``()``: the flag
    servogen adds wherever it compiles generated C.

    Returns
    -------
    tuple of str
        The flags.
    """
    mode = os.environ.get("SERVOGEN_C_MATH", "").strip().lower()
    if mode in ("", "servogen", "inline"):
        return ()
    if mode == "libm":
        return (LIBM_FLAG,)
    raise CompilerError(f"SERVOGEN_C_MATH={mode!r} is not a C math mode: use 'libm' or 'inline' "
                      "(the default), or unset it")
