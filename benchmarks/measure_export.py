"""Per-call cost of the export layer's call paths, and generation times per preset.

    python benchmarks/measure_export.py [--robot a465_planar] [--gen a465_planar pelican]
                                        [--backends compiled casadi sympy] [--json out.json]

Call paths, per backend and function (median per call over ``repeat`` timeit runs):

- ``fast()``: ``f = m.fast(name); f()`` — evaluate only, inputs already in the buffers;
- ``fast(*args)``: the FastFunction call copying the numpy arguments into the buffers;
- ``m.<name>(*args)``: the convenient, shape-checked call (returns copies);
- ``plain``: the backend's own callable with numpy arguments — ``casadi.Function.__call__``
  of the external (compiled) or deserialised (casadi) function, the lambdified function
  (sympy).

Generation (``--gen``): derive, convert, write (serialise + C + manifest) as reported by
``servogen.model.generate.generate``, and compile (``compile_shared`` into a fresh
folder, i.e. without the build cache). Nothing here writes into the repository.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

FUNCTIONS = ("inverse_dynamics", "inertia", "coriolis", "gravity", "regressor", "regressor_y")
CAM = [72727.0, 0.008, 1.2, 0.3, 0.413, 0.137, 320.0, 240.0]


def sample_inputs(m, name, rng):
    """Random inputs by input name (q away from the 2-link elbow singularity)."""
    out = []
    for d in m.manifest["functions"][name]["inputs"]:
        r = d["shape"][0]
        k = d["name"]
        if k == "q":
            v = rng.uniform(-np.pi, np.pi, r)
            if m.n == 2:
                v[1] = rng.choice([-1, 1]) * rng.uniform(0.4, np.pi - 0.4)
        elif k == "pi":
            v = m.pi_nominal * rng.uniform(0.8, 1.2, r)
        elif k == "cam":
            v = np.array(CAM)
            v[3] = rng.uniform(-np.pi, np.pi)
        else:
            v = rng.uniform(-1, 1, r)
        out.append(np.ascontiguousarray(v, float))
    return out


def per_call(stmt, repeat=7, min_time=0.2):
    """Median seconds per call of ``stmt`` (a zero-argument callable)."""
    t = timeit.Timer(stmt)
    number = 1
    while True:
        if t.timeit(number) >= min_time / 5:
            break
        number *= 4
    runs = t.repeat(repeat=repeat, number=number)
    return statistics.median(runs) / number


def measure_calls(robot, backends, functions, repeat=7):
    import servogen

    rng = np.random.default_rng(0)
    rows = []
    for b in backends:
        t0 = time.perf_counter()
        m = servogen.load(robot, backend=b)
        load_s = time.perf_counter() - t0
        for name in functions:
            if name not in m.function_names:
                continue
            args = sample_inputs(m, name, rng)
            f = m.fast(name)
            for dst, a in zip(f.inputs, args):
                dst[...] = a
            conv = getattr(m, name)
            raw = m._backend_function(name)  # the backend's own callable
            rows.append({
                "backend": b, "function": name, "load_s": load_s,
                "fast": per_call(f, repeat),
                "fast_args": per_call(lambda: f(*args), repeat),
                "call": per_call(lambda: conv(*args), repeat),
                "plain": per_call(lambda: raw(*args), repeat),
            })
            print(f"  {b:8s} {name:18s} done", file=sys.stderr, flush=True)
    return rows


def measure_generation(names):
    from servogen.codegen.c_code import compile_shared
    from servogen.model.generate import generate

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            rep = generate(name, Path(tmp) / "gen" / name, force=True)
            t0 = time.perf_counter()
            c_files = list((Path(tmp) / "gen" / name).glob("*.c"))
            compile_shared(c_files[0], Path(tmp) / "build")
            t = dict(rep.timings, compile=time.perf_counter() - t0)
            rows.append({"robot": name, **t, "c_bytes": c_files[0].stat().st_size})
            print(f"  generated {name}", file=sys.stderr, flush=True)
    return rows


def us(x):
    return f"{x * 1e6:.2f}" if x < 1e-3 else f"{x * 1e6:.0f}"


def markdown(calls, gens, robot):
    lines = []
    if calls:
        lines += [f"Per-call time of `{robot}` functions, µs (median of 7 timeit runs):", "",
                  "| backend | function | (a) `fast()` | (b) `fast(*args)` | (c) `m.<name>(*args)` | (d) plain call |",
                  "|---|---|---:|---:|---:|---:|"]
        for r in calls:
            lines.append(f"| {r['backend']} | {r['function']} | {us(r['fast'])} | {us(r['fast_args'])} | "
                         f"{us(r['call'])} | {us(r['plain'])} |")
        loads = {r["backend"]: r["load_s"] for r in calls}
        lines += ["", "Load time: " + ", ".join(f"{b} {s:.2f} s" for b, s in loads.items()), ""]
    if gens:
        lines += ["Generation time per preset, s (compile: fresh build folder, gcc -O3):", "",
                  "| robot | derive | convert | write + C | compile | C size |", "|---|---:|---:|---:|---:|---:|"]
        for r in gens:
            lines.append(f"| {r['robot']} | {r['derive']:.2f} | {r['convert']:.2f} | {r['write']:.2f} | "
                         f"{r['compile']:.2f} | {r['c_bytes'] / 1e3:.0f} kB |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="a465_planar")
    p.add_argument("--backends", nargs="*", default=["compiled", "casadi", "sympy"])
    p.add_argument("--functions", nargs="*", default=list(FUNCTIONS))
    p.add_argument("--gen", nargs="*", default=["a465_planar", "pelican"], help="presets to time the generation of")
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    calls = measure_calls(a.robot, a.backends, a.functions, a.repeat) if a.backends else []
    gens = measure_generation(a.gen) if a.gen else []
    print(markdown(calls, gens, a.robot))
    if a.json:
        a.json.write_text(json.dumps({"calls": calls, "generation": gens}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
