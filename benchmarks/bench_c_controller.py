"""Cost per step of the exported C controller and plant (``servogen export-controller``),
in a native C loop, beside the baseline in the same run.

    python benchmarks/bench_c_controller.py [--scenario paper-circle] [--samples 10000]
                                            [--repeats 9] [--rounds 5]
                                            [--flags "-std=c99 -O2" ...]
                                            [--instructions] [--json FILE]

For each set of flags (default: the exported Makefile's, and ``-O3 -march=native``) the
exported folder's ``bench`` program records a closed loop of ``--samples`` samples and
replays the controller on the recorded ``(t, q, y)`` and the plant on the recorded
torques, ``--repeats`` times (median and minimum per call); it and the baseline run in
turn ``--rounds`` times. The baseline is the law graph and ``plant_step`` as
``Controller`` and ``Plant`` generate them (constants baked in, no common-subexpression
pass, CasADi's code generation through servogen's polish as ``compile_library`` does it),
timed the same way with the same flags. ``--instructions`` adds instructions per call counted by valgrind's
callgrind (libm included), which the load of a shared machine does not change. Prints
Markdown tables; measurements, not tests.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

BASELINE_MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef long long int casadi_int;
int base_step(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int base_plant(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int base_image(const double **arg, double **res, casadi_int *iw, double *w, int mem);
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec; }
static int cmp(const void *a, const void *b) { double x = *(const double *)a,
  y = *(const double *)b; return (x > y) - (x < y); }
static const double X0[NX] = {X0_INIT}, Q0[2] = {Q0_INIT}, PI_[NPI] = {PI_INIT},
  FC[2] = {FC_INIT}, CAM[8] = {CAM_INIT};
static double w[SZW]; static casadi_int iw[SZIW];
int main(int argc, char **argv) {
  long n = atol(argv[1]), reps = atol(argv[2]), k, r;
  double *rec = malloc(sizeof(double) * (size_t)(n * 7)), *tc = malloc(8 * (size_t)reps),
         *tp = malloc(8 * (size_t)reps), x[NX], xn[NX], xp[4], xpn[4], y[2], tau[2], aux[3],
         sink = 0, t0;
  const double *arg[8]; double *res[8];
  int i;
  for (i = 0; i < NX; ++i) x[i] = X0[i];
  xp[0] = Q0[0]; xp[1] = Q0[1]; xp[2] = xp[3] = 0;
  for (k = 0; k < n; ++k) {
    double t = (double)k * T_, *row = rec + 7 * k;
    arg[0] = xp; arg[1] = CAM; res[0] = y; base_image(arg, res, iw, w, 0);
    row[0] = t; row[1] = xp[0]; row[2] = xp[1]; row[3] = y[0]; row[4] = y[1];
    arg[0] = &row[0]; arg[1] = xp; arg[2] = y; arg[3] = x; res[0] = tau; res[1] = xn;
    res[2] = aux; base_step(arg, res, iw, w, 0);
    for (i = 0; i < NX; ++i) x[i] = xn[i];
    row[5] = tau[0]; row[6] = tau[1];
    arg[0] = xp; arg[1] = tau; arg[2] = PI_; arg[3] = FC; res[0] = xpn;
    base_plant(arg, res, iw, w, 0);
    for (i = 0; i < 4; ++i) xp[i] = xpn[i];
  }
  for (r = 0; r < reps; ++r) {
    for (i = 0; i < NX; ++i) x[i] = X0[i];
    t0 = now();
    for (k = 0; k < n; ++k) {
      const double *row = rec + 7 * k;
      arg[0] = &row[0]; arg[1] = row + 1; arg[2] = row + 3; arg[3] = x; res[0] = tau;
      res[1] = xn; res[2] = aux; base_step(arg, res, iw, w, 0);
      for (i = 0; i < NX; ++i) x[i] = xn[i];
      sink += tau[0];
    }
    tc[r] = (now() - t0) / (double)n;
    xp[0] = Q0[0]; xp[1] = Q0[1]; xp[2] = xp[3] = 0;
    t0 = now();
    for (k = 0; k < n; ++k) {
      arg[0] = xp; arg[1] = rec + 7 * k + 5; arg[2] = PI_; arg[3] = FC; res[0] = xpn;
      base_plant(arg, res, iw, w, 0);
      for (i = 0; i < 4; ++i) xp[i] = xpn[i];
    }
    tp[r] = (now() - t0) / (double)n;
    sink += xp[0];
  }
  qsort(tc, (size_t)reps, 8, cmp); qsort(tp, (size_t)reps, 8, cmp);
  printf("controller_step_ns median %.1f min %.1f\n", 1e9 * tc[reps / 2], 1e9 * tc[0]);
  printf("plant_step_ns median %.1f min %.1f\n", 1e9 * tp[reps / 2], 1e9 * tp[0]);
  printf("checksum %.6g\n", sink);
  return 0;
}
"""


def _parse(out):
    res = {}
    for key in ("controller_step_ns", "plant_step_ns"):
        for line in out.splitlines():
            if line.startswith(key):
                f = line.split()
                res[key] = (float(f[2]), float(f[4]))
    return res


def _fmt(v):
    return ", ".join(repr(float(x)) for x in np.ravel(v))


def build_baseline(scenario, work, flags):
    """A C program timing the law graph and plant_step as the runtime generates them
    (same output format as the exported ``bench``); returns its path."""
    from servogen.sim.run import make_run

    run = make_run(scenario, backend="casadi", compile=False, path="per-sample", duration=1.0)
    ctrl, plant = run.controller, run.plant
    plant.reset(run.q0)
    ctrl.reset(0.0, plant.q.copy(), plant.image())
    ws, ps = ctrl.function, plant.plant_step_sx
    img = plant.model.casadi("image")
    # the same graphs under fixed C names
    ws, ps, img = (ca.Function(nm, f.sx_in(), f.call(f.sx_in()))
                   for nm, f in (("base_step", ws), ("base_plant", ps), ("base_image", img)))
    work = Path(work)
    cg = ca.CodeGenerator("baseline_kernels.c", {"with_header": False})
    for f in (ws, ps, img):
        cg.add(f)
    cg.generate(str(work) + os.sep)
    fs = (ws, ps, img)
    # the runtime's compile_library passes CasADi's C through servogen's polish (the inline
    # math kernels, input pointers checked once): so does the baseline
    from servogen.codegen.c_code import polish, zeros_size

    kc = work / "baseline_kernels.c"
    kc.write_text(polish(kc.read_text(), "base_input_zeros", zeros_size(fs)))
    src = (BASELINE_MAIN.replace("NX]", f"{ws.nnz_in(3)}]").replace("NX;", f"{ws.nnz_in(3)};")
           .replace("NPI", str(plant.model.n_pi)).replace("X0_INIT", _fmt(ctrl.x))
           .replace("Q0_INIT", _fmt(run.q0)).replace("PI_INIT", _fmt(plant.pi))
           .replace("FC_INIT", _fmt(plant.fc)).replace("CAM_INIT", _fmt(plant.cam))
           .replace("T_", repr(float(run.T)))
           .replace("SZW", str(max(1, max(f.sz_w() for f in fs))))
           .replace("SZIW", str(max(1, max(f.sz_iw() for f in fs)))))
    (work / "baseline_main.c").write_text(src)
    exe = work / "baseline"
    subprocess.run(["gcc", *flags.split(), "-o", str(exe), str(work / "baseline_main.c"),
                    str(work / "baseline_kernels.c"), "-lm"], check=True, capture_output=True)
    return exe


def timed(exes, samples, repeats, rounds):
    """Run the programs ``exes`` (name -> path) in turn, ``rounds`` times (interleaved, so
    that a change of machine load hits all alike); per program and call, the median of
    the rounds' medians and the smallest minimum (ns)."""
    got = {k: {"controller_step_ns": [], "plant_step_ns": []} for k in exes}
    for _ in range(rounds):
        for k, exe in exes.items():
            out = subprocess.run([str(exe), str(samples), str(repeats)], check=True,
                                 capture_output=True, text=True).stdout
            for key, v in _parse(out).items():
                got[k][key].append(v)
    return {k: {key: (float(np.median([m for m, _ in v])), min(mn for _, mn in v))
                for key, v in d.items()} for k, d in got.items()}


CALLS = {"exported": ("{name}_step", "{name}_plant_step"), "baseline": ("base_step", "base_plant")}


def instructions(exes, name, samples, work):
    """Instructions per call (callgrind, inclusive of libm) of the controller and the plant
    step of each program: a count that a shared machine's load does not change. Each
    program makes ``2 samples`` calls of each (the recording and one replay)."""
    out = {}
    for k, exe in exes.items():
        cg = Path(work) / f"callgrind.{k}"
        out[k] = {"controller_step_ins": float("nan"), "plant_step_ins": float("nan")}
        proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={cg}",
                               str(exe), str(samples), "1"], capture_output=True, check=False)
        if proc.returncode != 0:  # e.g. -march=native instructions valgrind cannot run
            continue
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(cg)], check=True,
                              capture_output=True, text=True).stdout
        for key, fn in zip(("controller_step_ins", "plant_step_ins"), CALLS[k]):
            fn = fn.format(name=name)
            for line in text.splitlines():
                f = line.split()
                if len(f) >= 3 and f[2].endswith(f":{fn}"):
                    out[k][key] = int(f[0].replace(",", "")) / (2 * samples)
    return out


def main(argv=None):
    from servogen.deploy.build import DEFAULT_CFLAGS, make, run_bench
    from servogen.deploy.generator import export_controller

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper-circle")
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved runs of each program")
    ap.add_argument("--flags", nargs="*",
                    default=[DEFAULT_CFLAGS, "-std=c99 -O3 -march=native -Wall -Wextra -pedantic"])
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    ap.add_argument("--instructions", action="store_true",
                    help="also count instructions per call with valgrind's callgrind")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-c-controller-") as work:
        rep = export_controller(a.scenario, Path(work) / "exported")
        info = run_bench(rep.out, 10, 1)  # compiler and CPU names
        for flags in a.flags:
            make(rep.out, "clean")
            make(rep.out, "bench_prog", cflags=flags)
            exes = {"exported": rep.out / "bench_prog",
                    "baseline": build_baseline(a.scenario, work, flags)}
            load0 = os.getloadavg()[0]
            res = timed(exes, a.samples, a.repeats, a.rounds)
            if a.instructions:
                for k, v in instructions(exes, rep.name, 300, work).items():
                    res[k].update(v)
            rows.append({"flags": flags, **res, "compiler": info["compiler"], "cpu": info["cpu"],
                         "load": (load0 + os.getloadavg()[0]) / 2})
    head = (f"Scenario `{a.scenario}`, {a.samples} samples x {a.repeats} repeats x "
            f"{a.rounds} interleaved rounds, {rows[0]['compiler']}, {rows[0]['cpu']}; ns per "
            "call, median of the rounds' medians (smallest minimum).")
    cols = ("| flags | controller step: exported | baseline | plant step (10 RK4): exported | "
            "baseline | load |")
    L = [head, "", cols, "|---|---|---|---|---|---|"]
    for r in rows:
        e, b = r["exported"], r["baseline"]
        L.append(f"| `{r['flags']}` | {e['controller_step_ns'][0]:.0f} "
                 f"({e['controller_step_ns'][1]:.0f}) | {b['controller_step_ns'][0]:.0f} "
                 f"({b['controller_step_ns'][1]:.0f}) | {e['plant_step_ns'][0]:.0f} "
                 f"({e['plant_step_ns'][1]:.0f}) | {b['plant_step_ns'][0]:.0f} "
                 f"({b['plant_step_ns'][1]:.0f}) | {r['load']:.2f} |")
    if a.instructions:
        cols = "| flags | controller step: exported | baseline | plant step: exported | baseline |"
        L += ["", "Instructions per call (callgrind, libm included):", "", cols,
              "|---|---|---|---|---|"]
        for r in rows:
            e, b = r["exported"], r["baseline"]
            L.append(f"| `{r['flags']}` | {e['controller_step_ins']:.0f} | "
                     f"{b['controller_step_ins']:.0f} | {e['plant_step_ins']:.0f} | "
                     f"{b['plant_step_ins']:.0f} |")
    L += ["", "Targets: controller step <= 500 ns, plant step <= 2000 ns."]
    print("\n".join(L))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
