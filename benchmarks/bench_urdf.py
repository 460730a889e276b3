"""Robots from URDF (UR5, Franka Panda): generation time split, per-call cost of
``inverse_dynamics`` from Python and native, beside Pinocchio's ``rnea`` on the same URDF.

    python benchmarks/bench_urdf.py [--robots ur5 panda] [--json FILE]

For each robot of example-robot-data (the UR5 ``base_link`` to ``ee_link``; the Panda
``panda_link0`` to ``panda_hand``, fingers held):

- generation: parse (``load_urdf``; yourdfpy imported beforehand), derive, convert, write (the timings
  ``servogen.model.generate.generate`` reports) and compile (``compile_shared``, gcc -O3,
  fresh folder), all in a temporary folder with a temporary build and cache folder
  (nothing in the repository changes);
- from Python, compiled loader: ``f = m.fast("inverse_dynamics")``, ``f()`` (inputs already
  in the bound buffers) and ``f(*args)``;
- native: the generated C ``<robot>_inverse_dynamics`` in a C loop over 256 random states
  (the harness of ``run.py``, benchmarks/_harness.py);
- Pinocchio: ``pin.rnea(model, data, q, v, a)`` from Python on ``buildModelFromUrdf`` of the
  same file (``buildReducedModel`` where joints are held), with the largest difference from
  ``inverse_dynamics`` (+ ``D qd``, which Pinocchio leaves out) at those states.

Prints a Markdown table; measurements, not tests.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _harness import c_harness, compile_object, fmt_t, spread

# name: (file in example-robot-data, base link, tip link, joints held at zero)
ROBOTS = {
    "ur5": ("robots/ur_description/urdf/ur5_robot.urdf", "base_link", "ee_link", []),
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_link0", "panda_hand",
              ["panda_finger_joint1", "panda_finger_joint2"]),
}


def erd_file(rel: str) -> Path:
    """A file of the installed example-robot-data package."""
    for f in importlib.metadata.files("example-robot-data") or ():
        if str(f).endswith(rel):
            return Path(f.locate())
    raise FileNotFoundError(f"example-robot-data has no {rel}; pip install example-robot-data")


def pin_model(urdf: Path, held: list[str]):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    if held:
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in held],
                                      pin.neutral(model))
    return model, model.createData()


def pin_q(model, q):
    """Pinocchio's configuration of joint values ``q`` (continuous joints: cos, sin)."""
    out = []
    for k in range(1, model.njoints):
        qi = q[model.joints[k].idx_v]
        out += [np.cos(qi), np.sin(qi)] if model.joints[k].nq == 2 else [qi]
    return np.array(out)


def bench_robot(name, work: Path, log=lambda *a: None):
    import pinocchio as pin
    import yourdfpy  # noqa: F401  (imported before the clock: parse times the parsing)

    import servogen
    from servogen.codegen.c_code import c_identifier, compile_shared
    from servogen.model.generate import generate
    from servogen.robots.urdf import load_urdf

    rel, base, tip, held = ROBOTS[name]
    urdf = erd_file(rel)
    t0 = time.perf_counter()
    chain = load_urdf(urdf, base=base, tip=tip, name=name)
    parse = time.perf_counter() - t0
    out = work / "generated" / name
    rep = generate(chain, out, force=True)
    c_file = out / f"{c_identifier(name)}.c"
    t0 = time.perf_counter()
    compile_shared(c_file, work / "build")
    comp = time.perf_counter() - t0
    gen = {"parse": parse, **rep.timings, "compile": comp}
    gen["total"] = sum(gen.values())
    log(f"  {name}: " + ", ".join(f"{k} {v:.1f} s" for k, v in gen.items()))

    m = servogen.load(out, backend="compiled")  # the library compiled above (same key)
    n = m.n
    rng = np.random.default_rng(0)
    S = 256
    Q = rng.uniform(-1.5, 1.5, (S, n))
    QD, QDD = rng.normal(size=(S, n)), rng.normal(size=(S, n))
    pi = np.asarray(m.pi_nominal, float)
    f = m.fast("inverse_dynamics")
    args = (Q[0], QD[0], QDD[0], pi)
    for dst, a in zip(f.inputs, args):
        dst[...] = a
    py = {"fast": spread(f), "fast_args": spread(lambda: f(*args))}

    sig = m.manifest["functions"]["inverse_dynamics"]
    sz_in = [d["shape"][0] * d["shape"][1] for d in sig["inputs"]]
    sz_out = [d["shape"][0] * d["shape"][1] for d in sig["outputs"]]
    assert [d["name"] for d in sig["inputs"]] == ["q", "qd", "qdd", "pi"], sig["inputs"]
    obj = compile_object(c_file, work)
    samples = np.column_stack([Q, QD, QDD, np.tile(pi, (S, 1))])
    native = c_harness(obj, f"{c_identifier(name)}_inverse_dynamics", sz_in, sz_out, samples,
                       work)

    model, data = pin_model(urdf, held)
    fv = np.array([j.fv for j in chain.joints])
    agree = 0.0
    for k in range(16):
        qp = pin_q(model, Q[k])
        ours = np.asarray(m.inverse_dynamics(Q[k], QD[k], QDD[k], pi)).ravel()
        agree = max(agree, float(np.max(np.abs(ours - pin.rnea(model, data, qp, QD[k], QDD[k])
                                                - fv * QD[k]))))
    qp = pin_q(model, Q[0])
    rnea = spread(lambda: pin.rnea(model, data, qp, QD[0], QDD[0]))
    log(f"  {name}: fast() {py['fast'][0] * 1e6:.2f} us, native {native[0] * 1e9:.0f} ns, "
        f"pin.rnea {rnea[0] * 1e6:.2f} us, agree {agree:.1e}")
    return {"robot": name, "urdf": rel, "base": base, "tip": tip, "held": held, "n": n,
            "n_theta": m.n_theta, "generation": gen,
            "tau_instructions": sig["n_instructions"], "c_kB": c_file.stat().st_size / 1e3,
            "python": py, "native": native, "pinocchio_rnea": rnea, "agree": agree}


def markdown(rows, load):
    L = [(f"Load average {load[0]:.2f} at the start, {load[1]:.2f} at the end, "
          f"{os.cpu_count()} cores. Generation in seconds; per call: median (10th–90th "
          "percentile)."), "",
         ("| robot (URDF, base → tip) | joints | base params | parse | derive | convert | write "
          "| compile | total |"), "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        g = r["generation"]
        held = f", {', '.join(r['held'])} held" if r["held"] else ""
        L.append(f"| {r['robot']} (`{Path(r['urdf']).name}`, {r['base']} → {r['tip']}{held}) | "
                 f"{r['n']} | {r['n_theta']} | {g['parse']:.2f} | {g['derive']:.2f} | "
                 f"{g['convert']:.2f} | {g['write']:.2f} | {g['compile']:.2f} | {g['total']:.1f} |")
    L += ["", ("| robot | `inverse_dynamics` ops | `fast()`, µs | `fast(*args)`, µs | native, ns | "
               "Pinocchio `rnea`, µs | agree (N m) |"), "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['robot']} | {r['tau_instructions']} | {fmt_t(r['python']['fast'])} | "
                 f"{fmt_t(r['python']['fast_args'])} | {fmt_t(r['native'], 'ns')} | "
                 f"{fmt_t(r['pinocchio_rnea'])} | {r['agree']:.1e} |")
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS), choices=list(ROBOTS))
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    a = ap.parse_args(argv)

    def log(*x):
        print(*x, file=sys.stderr, flush=True)

    load0 = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-urdf-") as tmp:
        work = Path(tmp)
        # compiled libraries and the per-user cache stay in the temporary folder
        os.environ["SERVOGEN_BUILD_DIR"] = str(work / "build")
        os.environ["SERVOGEN_CACHE"] = str(work / "cache")
        for name in a.robots:
            rows.append(bench_robot(name, work, log))
    load = (load0, os.getloadavg()[0])
    print(markdown(rows, load))
    if a.json:
        Path(a.json).write_text(json.dumps({"load": load, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
