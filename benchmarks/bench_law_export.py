"""Cost per step of a declared law's exported C controller (``servogen export-controller``
of a law scenario), in the exported folder's own ``bench`` program.

    python benchmarks/bench_law_export.py [--scenarios puma560-slotine-li ...]
                                          [--samples 10000] [--repeats 9] [--rounds 3]
                                          [--flags "-std=c99 -O2" ...] [--instructions]
                                          [--json FILE]

For each scenario and set of flags (default: the exported Makefile's, and ``-O3
-march=native``) the folder's ``bench`` records a closed loop of ``--samples`` samples
(the exported plant, its actuator limits) and replays the controller on the recorded
measurements ``--repeats`` times (median and minimum per call); the programs run in turn
``--rounds`` times. ``--instructions`` adds instructions per call counted by valgrind's
callgrind (libm included): a count the load of a shared machine does not change. Prints a
Markdown table; measurements, not tests. The issue's target: the exported
``puma560-slotine-li`` step <= 1 us.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SCENARIOS = ("puma560-slotine-li", "puma560-computed-torque", "pelican-pd-gravity",
             "a465-kelly-1996")


def _parse(out):
    for line in out.splitlines():
        if line.startswith("controller_step_ns"):
            f = line.split()
            return float(f[2]), float(f[4])
    raise RuntimeError(f"no timing in the bench output: {out!r}")


def instructions(exe, name, samples=300):
    """Instructions per ``<name>_step`` call (callgrind, inclusive): the bench makes
    ``2 samples`` calls (the recording and one replay)."""
    with tempfile.TemporaryDirectory() as d:
        cg = Path(d) / "callgrind.out"
        proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={cg}",
                               str(exe), str(samples), "1"], capture_output=True, check=False)
        if proc.returncode != 0:  # e.g. -march=native instructions valgrind cannot run
            return float("nan")
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100",
                               str(cg)], check=True, capture_output=True, text=True).stdout
    for line in text.splitlines():  # "333,000 ( 4.52%)  ???:NAME_step [exe]"
        f = line.split()
        if any(w.endswith(f":{name}_step") for w in f[1:4]):
            return int(f[0].replace(",", "")) / (2 * samples)
    return float("nan")


def main(argv=None):
    from servogen.deploy.build import DEFAULT_CFLAGS, _cpu, make, run_bench
    from servogen.deploy.generator import export_controller

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--rounds", type=int, default=3, help="runs of each program, in turn")
    ap.add_argument("--flags", nargs="*",
                    default=[DEFAULT_CFLAGS, "-std=c99 -O3 -march=native -Wall -Wextra -pedantic"])
    ap.add_argument("--instructions", action="store_true",
                    help="also count instructions per call with valgrind's callgrind")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    a = ap.parse_args(argv)
    rows, compiler = [], None
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-law-export-") as work:
        exes = {}
        for sc in a.scenarios:
            rep = export_controller(sc, Path(work) / sc)
            for i, flags in enumerate(a.flags):
                folder = Path(work) / f"{sc}-{i}"
                shutil.copytree(rep.out, folder)
                make(folder, "bench_prog", cflags=flags)
                exes[(sc, flags)] = (folder / "bench_prog", rep)
            if compiler is None:
                compiler = run_bench(rep.out, 10, 1)["compiler"]
        got = {k: [] for k in exes}
        for _ in range(a.rounds):
            for k, (exe, _) in exes.items():
                out = subprocess.run([str(exe), str(a.samples), str(a.repeats)], check=True,
                                     capture_output=True, text=True).stdout
                got[k].append(_parse(out))
        for (sc, flags), v in got.items():
            exe, rep = exes[(sc, flags)]
            row = {"scenario": sc, "flags": flags, "n": rep.n, "law": rep.values["law"],
                   "controller_step_ns": (float(np.median([m for m, _ in v])),
                                          min(mn for _, mn in v))}
            if a.instructions:
                row["controller_step_ins"] = instructions(exe, rep.name)
            rows.append(row)
    load = (load0 + os.getloadavg()[0]) / 2
    L = [f"{a.samples} samples x {a.repeats} repeats x {a.rounds} rounds, {compiler}, {_cpu()}, "
         f"load average {load:.1f} (2 cores); ns per `step` call, median of the rounds' "
         "medians (smallest minimum).", "",
         "| scenario | law | joints | flags | controller step |"
         + (" instructions per call |" if a.instructions else ""),
         "|---|---|---|---|---|" + ("---|" if a.instructions else "")]
    for r in rows:
        c = r["controller_step_ns"]
        L.append(f"| `{r['scenario']}` | `{r['law']}` | {r['n']} | `{r['flags']}` | "
                 f"{c[0]:.0f} ns ({c[1]:.0f}) |"
                 + (f" {r['controller_step_ins']:.0f} |" if a.instructions else ""))
    L += ["", "Target (issue 23): the exported `puma560-slotine-li` step <= 1 us."]
    print("\n".join(L))
    if a.json:
        Path(a.json).write_text(json.dumps({"rows": rows, "load": load, "compiler": compiler},
                                           indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
