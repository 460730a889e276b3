"""Sweep and whole-process timings (not part of the tests; prints a Markdown table).

    python benchmarks/bench_sweep.py [--robustness] [--json FILE]

1. ``servogen simulate paper-circle --no-figures`` (the fused loop, compiled): the whole process
   (start-up, load, cached library, 40 s run, writing results) against the 40 s simulated,
   and the loop alone (``wall_time_s`` of summary.json); the library cache is warmed first,
   then the median of :data:`REPEATS` processes is reported, with their range.
2. ``servogen sweep paper-gamma`` (24 runs x 40 s) on a LocalCluster (one worker per core):
   cold (an empty build folder: every library compiled in the prepare phase) and warm;
   wall time of the process, runs/s of the run phase, per-run overhead beyond the loop
   (mean of ``run_time_s - wall_time_s``).
3. The same on a ``dask scheduler`` and two ``dask worker`` processes started separately.
4. With ``--robustness``: ``servogen sweep paper-robustness`` wall time.

Each sweep number is from one run; the machine's load average is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable


def _load():
    return os.getloadavg()[0]


def _run(args, env=None, cwd=None):
    t0 = time.perf_counter()
    subprocess.run([PY, "-m", "servogen.cli", *args], check=True, env=env, cwd=cwd,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


REPEATS = 7
"""Processes timed for section 1 (after one that warms the library cache): the median is
reported, and the range beside it."""


def simulate(tmp, repeats=REPEATS):
    out = Path(tmp) / "sim"
    args = ["simulate", "paper-circle", "--no-figures",
            "--no-progress", "--out", str(out)]
    _run(args)  # warm the library cache
    load = _load()
    walls, loops = [], []
    for _ in range(repeats):
        walls.append(_run(args))
        loops.append(json.loads((out / "summary.json").read_text())["metrics"]["wall_time_s"])
    wall, loop = statistics.median(walls), statistics.median(loops)
    return {"process_s": wall, "loop_s": loop, "process_x_real": 40.0 / wall,
            "loop_x_real": 40.0 / loop, "load": load, "repeats": repeats,
            "process_range_s": [min(walls), max(walls)], "loop_range_s": [min(loops), max(loops)]}


def _sweep(name, out, extra=(), env=None):
    load = _load()
    wall = _run(["sweep", name, "--out", str(out), "--no-progress", "--no-figures", *extra],
                env=env)
    doc = json.loads((Path(out) / "sweep.json").read_text())
    t = doc["timings"]
    return {"wall_s": wall, "runs": doc["runs"], "runs_per_s": t.get("runs_per_s"),
            "run_phase_s": t.get("runs_s"), "prepare_s": t.get("prepare_s"),
            "check_s": t.get("check_s"), "libraries": doc.get("libraries"),
            "mean_loop_s": t.get("mean_loop_s"), "overhead_per_run_s": t.get("mean_overhead_s"),
            "totals": doc.get("totals"), "load": load}


def cluster(tmp, n_workers=2, env=None):
    """A scheduler and ``n_workers`` workers as separate processes; returns (address, procs)."""
    sfile = Path(tmp) / "scheduler.json"
    procs = [subprocess.Popen([PY, "-m", "distributed.cli.dask_scheduler", "--host",
                               "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                               str(sfile)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env=env)]
    while not sfile.exists():
        time.sleep(0.1)
    time.sleep(0.3)
    addr = json.loads(sfile.read_text())["address"]
    for _ in range(n_workers):
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_worker", addr,
                                       "--nthreads", "1", "--host", "127.0.0.1",
                                       "--no-dashboard"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=env))
    time.sleep(3.0)
    return addr, procs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robustness", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        res["simulate"] = simulate(tmp)
        cold = dict(os.environ, SERVOGEN_BUILD_DIR=str(Path(tmp) / "cold-build"))
        res["gamma_local_cold"] = _sweep("paper-gamma", Path(tmp) / "g1", env=cold)
        res["gamma_local_warm"] = _sweep("paper-gamma", Path(tmp) / "g2", env=cold)
        addr, procs = cluster(tmp, env=cold)  # the workers find the libraries built
        try:
            res["gamma_scheduler_warm"] = _sweep("paper-gamma", Path(tmp) / "g3",
                                                 ["--scheduler", addr], env=cold)
        finally:
            for p in procs[::-1]:
                p.terminate()
                p.wait(20)
        if a.robustness:
            res["robustness_local"] = _sweep("paper-robustness", Path(tmp) / "r", env=cold)
    s = res["simulate"]
    print("| what | measured | load |\n|---|---|---|")
    lo, hi = s["process_range_s"]
    print(f"| `servogen simulate paper-circle --no-figures` (whole process, cached library; median "
          f"of {s['repeats']}, {lo:.2f}–{hi:.2f} s) | {s['process_s']:.2f} s = "
          f"{s['process_x_real']:.0f}x real time | {s['load']:.2f} |")
    lo, hi = s["loop_range_s"]
    print(f"| the same, loop alone (median of {s['repeats']}, {lo * 1e3:.0f}–{hi * 1e3:.0f} ms) | "
          f"{s['loop_s']:.3f} s = {s['loop_x_real']:.0f}x real time | |")
    for k, v in res.items():
        if k == "simulate":
            continue
        print(f"| `{k}` ({v['runs']} runs, {v['libraries']} libraries) | wall {v['wall_s']:.1f} s"
              f" (prepare {v['prepare_s']:.1f} s, runs {v['run_phase_s']:.1f} s, "
              f"{v['runs_per_s']:.2f} runs/s); loop {v['mean_loop_s'] * 1e3:.0f} ms/run, "
              f"overhead {v['overhead_per_run_s'] * 1e3:.0f} ms/run | {v['load']:.2f} |")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2) + "\n")
    return res


if __name__ == "__main__":
    main()
