"""Peak memory and wall time of long closed-loop runs (issue 15), each in a fresh process.

    .venv/bin/python benchmarks/bench_long_run.py            # the 40 s and 1 h cases
    .venv/bin/python benchmarks/bench_long_run.py --quick    # 40 s and 10 min only

Each case runs ``servogen.sim.simulate`` in its own subprocess (compiled; the fused loop
unless the case says "per-sample loop"; the compiled code is built once beforehand so no
case pays for gcc) and reports the loop's wall time (``meta["wall_time_s"]``), the
process's wall time, and its peak resident memory (``resource.getrusage(RUSAGE_SELF)
.ru_maxrss`` at the end) next to the bytes the record holds. Prints a Markdown table;
writes nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from servogen.sim.simulation import simulate
case = json.loads(sys.argv[1])
sc = {"name": "long", "gains": {"Gamma": 1000.0},
      "measurement": {"noise_px": case["noise_px"]}}
r = simulate(sc, duration=case["duration"], record_every=case["record_every"],
             path=case.get("path", "fused"), progress=False)
m = r.metrics()
nbytes = sum(v.nbytes for v in r.signals.values())
print(json.dumps({"status": r.status, "loop_s": r.meta["wall_time_s"],
                  "process_s": time.perf_counter() - t0, "n_samples": m["n_samples"],
                  "n_recorded": m["n_recorded"], "record_mb": nbytes / 2**20,
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "theta_hat_in_bounds": m.get("theta_hat_in_bounds"),
                  "tracking_max_px": m["tracking_max_px"]}))
"""

CASES = [
    {"label": "40 s, every sample kept", "duration": 40.0, "record_every": 1, "noise_px": 0.0},
    {"label": "40 s, noise 0.5 px, every sample kept", "duration": 40.0, "record_every": 1,
     "noise_px": 0.5},
    {"label": "10 min, noise 0.5 px, record_every 100", "duration": 600.0,
     "record_every": 100, "noise_px": 0.5},
    {"label": "10 min, noise 0.5 px, record_every 100, per-sample loop", "duration": 600.0,
     "record_every": 100, "noise_px": 0.5, "path": "per-sample"},
    {"label": "1 h, noise 0.5 px, record_every 100", "duration": 3600.0, "record_every": 100,
     "noise_px": 0.5},
    {"label": "1 h, noise 0.5 px, record_every 10", "duration": 3600.0, "record_every": 10,
     "noise_px": 0.5},
]


def run_case(case):
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(case)], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 1 h cases")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if not (args.quick and c["duration"] > 600)]
    run_case(dict(CASES[0], duration=0.01))  # build the compiled code once
    load = os.getloadavg()[0]
    print(f"# long runs (T = 1 ms, compiled; load average {load:.1f} at start, "
          f"{os.cpu_count()} cores)\n")
    print("| case | samples | rows kept | record (MB) | peak RSS (MB) | loop wall (s) | "
          "process wall (s) | status | theta_hat in [L, U] |")
    print("|---|---|---|---|---|---|---|---|---|")
    t0 = time.perf_counter()
    for c in cases:
        r = run_case(c)
        print(f"| {c['label']} | {r['n_samples']:,} | {r['n_recorded']:,} | "
              f"{r['record_mb']:.1f} | {r['maxrss_mb']:.0f} | {r['loop_s']:.2f} | "
              f"{r['process_s']:.2f} | {r['status']} | {r['theta_hat_in_bounds']} |",
              flush=True)
    print(f"\n(total {time.perf_counter() - t0:.0f} s; load average "
          f"{os.getloadavg()[0]:.1f} at the end)")


if __name__ == "__main__":
    main()
