"""Timing helpers shared by the benchmarks: Python-side medians with spread
(:func:`spread`), their formatting, and a C harness that times one generated CasADi
function in a native loop (:func:`compile_object`, :func:`c_harness`).

Knows nothing of servogen: it times callables and C symbols.
"""

from __future__ import annotations

import gc
import subprocess
import time
from pathlib import Path

import numpy as np


# ------------------------------------------------------------------------------ timing
def spread(fn, total=0.3, batches=40):
    """Per-call seconds of ``fn()``: (median, p10, p90) over ``batches`` timed batches."""
    fn()
    number = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        dt = time.perf_counter() - t0
        if dt >= total / batches or number > 10**7:
            break
        number *= 2
    gcold = gc.isenabled()
    gc.disable()
    try:
        per = []
        for _ in range(batches):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            per.append((time.perf_counter() - t0) / number)
    finally:
        if gcold:
            gc.enable()
    return stats(per)


def stats(samples):
    a = np.asarray(samples, float)
    return float(np.median(a)), float(np.percentile(a, 10)), float(np.percentile(a, 90))


def fmt_t(s, unit="us"):
    """``median (p10-p90)`` in µs or ns."""
    k = 1e6 if unit == "us" else 1e9
    m, lo, hi = (x * k for x in s)
    d = 2 if m < 10 else 1 if m < 100 else 0
    return f"{m:.{d}f} ({lo:.{d}f}–{hi:.{d}f})"


# ------------------------------------------------------------------------------ C harness
HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#define casadi_real double
#define casadi_int long long int
int SYM(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int SYM_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
                          return ts.tv_sec + 1e-9 * ts.tv_nsec; }
static const int n_in = N_IN, n_out = N_OUT;
static const int sz_in[] = {SZ_IN}, sz_out[] = {SZ_OUT};
int main(int argc, char** argv) {
  FILE* fp = fopen(argv[1], "rb");
  long S; if (fread(&S, sizeof(long), 1, fp) != 1) return 2;
  int stride = 0; for (int i = 0; i < n_in; i++) stride += sz_in[i];
  double* data = malloc(sizeof(double) * S * stride);
  if (fread(data, sizeof(double), S * stride, fp) != (size_t)(S * stride)) return 3;
  fclose(fp);
  long runs = atol(argv[2]); double target = atof(argv[3]);
  casadi_int n_arg, n_res, n_iw, n_w;
  SYM_work(&n_arg, &n_res, &n_iw, &n_w);
  const double** arg = malloc(sizeof(double*) * (n_arg > n_in ? n_arg : n_in));
  double** res = malloc(sizeof(double*) * (n_res > n_out ? n_res : n_out));
  casadi_int* iw = malloc(sizeof(casadi_int) * (n_iw + 1));
  double* w = malloc(sizeof(double) * (n_w + 1));
  for (int j = 0; j < n_out; j++) res[j] = calloc(sz_out[j], sizeof(double));
  volatile double sink = 0.0;
  long iters = 1;
  for (;;) {  /* calibrate: one run lasts about `target` seconds */
    double t0 = now(); long s = 0;
    for (long it = 0; it < iters; it++) {
      const double* d = data + s * stride;
      for (int i = 0, o = 0; i < n_in; o += sz_in[i], i++) arg[i] = d + o;
      SYM(arg, res, iw, w, 0); sink += res[0][0];
      if (++s == S) s = 0;
    }
    if (now() - t0 > target) break;
    iters *= 2;
  }
  for (long r = 0; r < runs; r++) {
    double t0 = now(); long s = 0;
    for (long it = 0; it < iters; it++) {
      const double* d = data + s * stride;
      for (int i = 0, o = 0; i < n_in; o += sz_in[i], i++) arg[i] = d + o;
      SYM(arg, res, iw, w, 0); sink += res[0][0];
      if (++s == S) s = 0;
    }
    printf("%.6e\n", (now() - t0) / iters);
  }
  fprintf(stderr, "sink %g\n", (double)sink);
  return 0;
}
"""


def c_harness(obj, symbol, sz_in, sz_out, samples, work, runs=25, target=0.01):
    """Compile a harness against ``obj`` (an object file defining ``symbol``) and return
    per-call seconds (median, p10, p90); ``samples`` is (S, sum(sz_in))."""
    work = Path(work)
    src = (HARNESS.replace("SYM", symbol).replace("N_IN", str(len(sz_in)))
           .replace("N_OUT", str(len(sz_out))).replace("SZ_IN", ", ".join(map(str, sz_in)))
           .replace("SZ_OUT", ", ".join(map(str, sz_out))))
    c = work / f"harness_{symbol}.c"
    c.write_text(src)
    exe = work / f"harness_{symbol}"
    subprocess.run(["gcc", "-O3", "-o", str(exe), str(c), str(obj), "-lm"], check=True)
    data = work / f"data_{symbol}.bin"
    samples = np.ascontiguousarray(samples, float)
    with open(data, "wb") as fh:
        fh.write(np.array([samples.shape[0]], dtype=np.int64).tobytes())
        fh.write(samples.tobytes())
    out = subprocess.run([str(exe), str(data), str(runs), str(target)], capture_output=True,
                         text=True, check=True).stdout
    return stats([float(x) for x in out.split()])


def compile_object(c_file, work):
    obj = Path(work) / (Path(c_file).stem + ".o")
    subprocess.run(["gcc", "-O3", "-fPIC", "-c", "-o", str(obj), str(c_file)], check=True)
    return obj


