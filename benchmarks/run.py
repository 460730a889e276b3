"""servogen benchmark suite (``make bench``): writes BENCHMARKS.md and
benchmarks/generation_scaling.png.

    python benchmarks/run.py [--sections 1 2 ... 12] [--quick] [--with-puma | --no-puma]
                             [--peer-python PY --peer-path DIR]
                             [--out BENCHMARKS.md] [--json results.json]
    python benchmarks/run.py --from-json results.json [--out FILE]   # report only

Sections:

1. per-call cost of the two-link functions from Python, per backend and call path,
   beside Pinocchio's ``rnea``;
2. native cost of the generated C (a C harness, -O3, varying inputs, volatile sink);
3. controller step: the runtime ``Controller`` evaluating the law graph (interpreted,
   compiled) from Python, and the law's C from a C loop;
4. simulation throughput of the 40 s ``paper-circle`` run per path;
5. generation scaling: derive / convert / compile times and operation counts for planar
   arms of 2-6 joints (and puma560);
6. generated code against its peer: PUMA 560 inverse dynamics and regressor beside
   SymPyBotics' generated C in the same C loop (when ``--peer-python`` / ``--peer-path``
   or ``$SERVOGEN_PEER_PYTHON`` / ``$SERVOGEN_PEER_PATH`` give a Python with numpy < 2 and
   a SymPyBotics checkout; skipped with a note otherwise), ``a465_planar``'s inverse
   dynamics beside four libm trig calls, forward dynamics beside Pinocchio's ABA.

Sections 7-12 run the standalone scripts as subprocesses of this Python and put their
Markdown tables (and, through their ``--json``, the targets' numbers) in the report; a
script that fails shows its last stderr lines there instead of stopping the suite.
``--quick`` runs their quick variants (a smoke run, not for BENCHMARKS.md):

7. ``bench_sweep.py --robustness`` (quick: without ``--robustness``): whole-process
   ``servogen simulate``, sweeps on a LocalCluster and on a scheduler;
8. ``bench_c_controller.py --instructions`` (quick: fewer samples, no callgrind): the
   exported C controller and plant step;
9. ``measure_mujoco.py`` (quick: ``--skip-rendered``): MuJoCo plant, rendered camera;
10. ``bench_long_run.py`` (quick: ``--quick``): memory and wall time of long runs;
11. ``bench_urdf.py`` (quick: the UR5 only): UR5 and Panda from URDF against Pinocchio;
12. ``bench_native.py`` (quick: the UR5 only, 11 rounds): servogen's generated C against
    Pinocchio's C++ in one native program (KUKA iiwa, UR5, Panda): dynamics, regressor,
    Coriolis and the derivatives;
13. ``bench_identify.py`` (quick: without the 7-joint Panda): identification of the PUMA 560
    (OLS, SDP, held-out validation, excitation, stacking and SDP time).
14. ``bench_law_export.py --instructions`` (quick: ``puma560-slotine-li`` only, fewer
    samples, no callgrind): the exported C step of every packaged declared-law scenario.

Nothing here writes into generated/ (compilation goes to temporary folders). Timings are
medians over many batches with the 10th-90th percentile spread; they are measurements,
never pass/fail tests.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

from _harness import c_harness, compile_object, fmt_t, spread, stats  # noqa: E402,F401  (peer.py: spread)
from measure_export import CAM, sample_inputs  # noqa: E402  (the export timings' inputs)
from peer import section_peer  # noqa: E402

ROBOT = "a465_planar"
FUNCS = ("inverse_dynamics", "inertia", "coriolis", "gravity", "regressor", "regressor_y")
# Puma's derivation + conversion (~60 s) and -O3 compile (~100 s CPU) fit in the 10 min
# budget on the reference machine; --no-puma leaves it out.
PUMA_DEFAULT = True


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ machine
def machine():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi
    import sympy

    try:
        import pinocchio

        pin_v = pinocchio.__version__
    except ImportError:
        pin_v = "not installed"
    try:
        gcc = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True).stdout.strip()
    except OSError:
        gcc = "not found"
    return {
        "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
        "python": platform.python_version(), "numpy": np.__version__, "casadi": casadi.__version__,
        "sympy": sympy.__version__, "gcc": gcc, "pinocchio": pin_v,
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "loadavg_start": os.getloadavg()[0],
    }


# ------------------------------------------------------------------------------ section 1
def pinocchio_model(robot):
    """2-joint planar Pinocchio model: revolute-Z joints, links along x, gravity -y."""
    import pinocchio as pin

    model = pin.Model()
    parent, place = 0, pin.SE3.Identity()
    for i, ln in enumerate(robot.links):
        jid = model.addJoint(parent, pin.JointModelRZ(), place, f"j{i + 1}")
        I = np.diag([ln.Izz, ln.Izz, ln.Izz])
        model.appendBodyToJoint(jid, pin.Inertia(ln.m, np.array([ln.cx, ln.cy, 0.0]), I),
                                pin.SE3.Identity())
        parent = jid
        place = pin.SE3(np.eye(3), np.array([ln.length, 0.0, 0.0]))
    model.gravity.linear = np.array([0.0, -robot.g0, 0.0])
    return model


def section_calls():
    import servogen
    from servogen.robots import load_robot

    rng = np.random.default_rng(0)
    rows = []
    models = {}
    for backend in ("compiled", "casadi", "sympy"):
        t0 = time.perf_counter()
        m = models[backend] = servogen.load(ROBOT, backend=backend)
        log(f"  loaded {backend} in {time.perf_counter() - t0:.2f} s")
        for name in FUNCS:
            args = sample_inputs(m, name, rng)
            f = m.fast(name)
            for dst, a in zip(f.inputs, args):
                dst[...] = a
            raw = m._backend_function(name)
            conv = getattr(m, name)
            r = {"backend": backend, "function": name,
                 "fast": spread(f), "fast_args": spread(lambda: f(*args)),
                 "call": spread(lambda: conv(*args)), "plain": spread(lambda: raw(*args))}
            rows.append(r)
        log(f"  {backend}: done")
    # Pinocchio rnea + D qd
    import pinocchio as pin

    robot = load_robot(ROBOT)
    pm = pinocchio_model(robot)
    pd = pm.createData()
    fv = np.array([ln.fv for ln in robot.links])
    q, qd, qdd = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
    ours = models["compiled"].inverse_dynamics(q, qd, qdd, models["compiled"].pi_nominal)
    theirs = pin.rnea(pm, pd, q, qd, qdd) + fv * qd
    pin_row = {"rnea": spread(lambda: pin.rnea(pm, pd, q, qd, qdd)),
               "rnea_D": spread(lambda: pin.rnea(pm, pd, q, qd, qdd) + fv * qd),
               "agree": float(np.max(np.abs(ours - theirs)))}
    return {"rows": rows, "pinocchio": pin_row}


def section_native(work):
    import servogen

    m = servogen.load(ROBOT, backend="casadi")
    obj = compile_object(m.path / f"{ROBOT}.c", work)
    rng = np.random.default_rng(1)
    rows = []
    for name in FUNCS:
        sig = m.manifest["functions"][name]
        sz_in = [d["shape"][0] * d["shape"][1] for d in sig["inputs"]]
        sz_out = [d["shape"][0] * d["shape"][1] for d in sig["outputs"]]
        samples = np.array([np.concatenate(sample_inputs(m, name, rng)) for _ in range(256)])
        rows.append({"function": name, "n_instructions": sig["n_instructions"],
                     "native": c_harness(obj, f"{ROBOT}_{name}", sz_in, sz_out, samples, work)})
        log(f"  native {name}: {rows[-1]['native'][0] * 1e9:.1f} ns")
    return {"rows": rows}


# ------------------------------------------------------------------------------ section 3
def record_run(duration=2.0):
    """A closed-loop record (t, q, y_meas) of paper-circle to feed the controllers."""
    from servogen.sim.simulation import simulate

    r = simulate("paper-circle", duration=duration, progress=False, compile=False)
    return r.signals["t"], r.signals["q"], r.signals["y_meas"]


def time_steps(ctrl, rec, batch=100, passes=4):
    t, q, y = rec
    S = (len(t) - 1) // batch * batch
    per = []
    for _ in range(passes):
        ctrl.reset(t[0], q[0], y[0])
        step = ctrl.step
        gc.disable()
        for b0 in range(0, S, batch):
            t0 = time.perf_counter()
            for k in range(b0, b0 + batch):
                step(t[k], q[k], y[k])
            per.append((time.perf_counter() - t0) / batch)
        gc.enable()
    return stats(per)


def section_controller(work):
    import casadi as ca

    from servogen.sim.run import make_run

    rec = record_run()
    rows = []
    for label, kw in (("runtime `Controller` (law in the SX interpreter)", dict(compile=False)),
                      ("runtime `Controller`, compile=True (law compiled to C)",
                       dict(compile=True))):
        ctrl = make_run("paper-circle", duration=2.0, path="per-sample",
                        build_dir=str(Path(work) / "ws"), **kw).controller
        rows.append({"path": label, "step": time_steps(ctrl, rec)})
        log(f"  {label}: {rows[-1]['step'][0] * 1e6:.2f} us")
        ctrl.reset(rec[0][0], rec[1][0], rec[2][0])
        rows.append({"path": "law buffer `trigger()` only" + (", compile=True" if kw["compile"]
                                                               else " (SX interpreter)"),
                     "step": spread(ctrl._trig)})
    # native: the law's C and plant_step C in a C loop, on recorded inputs
    b = make_run("paper-circle", duration=2.0, path="per-sample", compile=False)
    ctrl, plant = b.controller, b.plant
    t, q, y = rec
    ctrl.reset(t[0], q[0], y[0])
    xs, taus = [], []
    for k in range(len(t) - 1):
        xs.append(ctrl.x.copy())
        taus.append(ctrl.step(t[k], q[k], y[k]).copy())
    samples = np.column_stack([t[:-1], q[:-1], y[:-1], np.array(xs)])
    f = ctrl.function
    cg_dir = Path(work) / "cg"
    cg_dir.mkdir(exist_ok=True)
    cg = ca.CodeGenerator("bench_native.c", {"with_header": False})
    cg.add(f)
    cg.add(plant.plant_step_sx)
    cwd = os.getcwd()
    os.chdir(cg_dir)
    try:
        cg.generate()
    finally:
        os.chdir(cwd)
    obj = compile_object(cg_dir / "bench_native.c", work)
    native = [{"path": "law C from a C loop", "step": c_harness(
        obj, "law", [1, 2, 2, f.nnz_in(3)], [2, f.nnz_out(1), 3], samples, work)}]
    xp = np.column_stack([q[:-1], np.zeros_like(q[:-1])])
    ps = plant.plant_step_sx
    psamp = np.column_stack([xp, np.array(taus), np.tile(plant.pi, (len(xp), 1)),
                             np.tile(plant.fc, (len(xp), 1))])
    native.append({"path": "plant_step C (10 RK4 substeps) from a C loop", "step": c_harness(
        obj, "plant_step", [ps.nnz_in(i) for i in range(4)], [ps.nnz_out(0)], psamp, work)})
    for r in native:
        log(f"  {r['path']}: {r['step'][0] * 1e9:.0f} ns")
    return {"rows": rows, "native": native}


# ------------------------------------------------------------------------------ section 4
def section_simulation(work):
    from servogen.sim.simulation import simulate

    rows = []
    ref = None
    bd = Path(work) / "sim"
    for label, kw in (
            ("runtime (per sample), SX interpreter", dict(path="per-sample", compile=False)),
            ("runtime (per sample), law and plant compiled", dict(path="per-sample", compile=True)),
            ("fused (1000 periods per call, SX interpreter)", dict(path="fused", compile=False)),
            ("fused + compiled (1000 periods per call, C; the default)",
             dict(path="fused", compile=True))):
        t0 = time.perf_counter()
        r = simulate("paper-circle", progress=False, build_dir=str(bd), **kw)
        total = time.perf_counter() - t0
        wall = r.meta["wall_time_s"]
        row = {"path": label, "status": r.status, "wall": wall, "total": total,
               "rate": r.meta["duration"] / wall, "samples": len(r.t)}
        if ref is None:
            ref = r
            row["dtau"] = 0.0
        else:
            row["dtau"] = float(np.max(np.abs(r.signals["tau"] - ref.signals["tau"])))
            row["dy"] = float(np.max(np.abs(r.signals["y"] - ref.signals["y"])))
        rows.append(row)
        log(f"  {label}: {wall:.2f} s loop, {total:.2f} s total, {row['rate']:.0f}x real time")
    # a second compiled fused run: library cached
    t0 = time.perf_counter()
    r = simulate("paper-circle", progress=False, build_dir=str(bd), path="fused", compile=True)
    rows.append({"path": "fused + compiled, library cached (second run)",
                 "status": r.status, "wall": r.meta["wall_time_s"],
                 "total": time.perf_counter() - t0, "rate": 40.0 / r.meta["wall_time_s"],
                 "samples": len(r.t),
                 "dtau": float(np.max(np.abs(r.signals["tau"] - ref.signals["tau"]))),
                 "dy": float(np.max(np.abs(r.signals["y"] - ref.signals["y"])))})
    return {"rows": rows}


# ------------------------------------------------------------------------------ section 5
def planar(n):
    from servogen.robots import PlanarArm, PlanarLink

    return PlanarArm(name=f"planar{n}", links=tuple(
        PlanarLink(length=0.3, m=1.0, cx=0.1, cy=0.01, Izz=0.01, fv=0.1) for _ in range(n)))


def sx_ops(folder, name):
    """Operation count of a generated function: ``n_instructions`` of its SX form
    (an MX function, e.g. puma560's composed ones, is expanded first: its own
    ``n_instructions`` counts calls as one)."""
    import casadi as ca

    f = ca.Function.load(str(Path(folder) / f"{name}.casadi"))
    try:
        return int((f if f.is_a("SXFunction") else f.expand()).n_instructions())
    except RuntimeError:  # not expandable (a linear solve node): count of the MX graph
        return None


def section_generation(work, with_puma):
    from servogen.codegen.c_code import compile_shared
    from servogen.model.generate import generate

    rows = []
    robots = [(n, planar(n)) for n in range(2, 7)]
    if with_puma:
        robots.append((6, "puma560"))
    for n, robot in robots:
        name = robot if isinstance(robot, str) else robot.name
        out = Path(work) / "gen" / name
        t0 = time.perf_counter()
        rep = generate(robot, out, force=True)
        gen_total = time.perf_counter() - t0
        c_file = next(out.glob("*.c"))
        t0 = time.perf_counter()
        compile_shared(c_file, Path(work) / "gen_build")
        comp = time.perf_counter() - t0
        man = json.loads((out / "manifest.json").read_text())
        fn = man["functions"]
        rows.append({"robot": name, "n": n, **rep.timings, "generate_total": gen_total,
                     "compile": comp, "total": gen_total + comp,
                     "tau_ops": sx_ops(out, "inverse_dynamics"),
                     "fd_ops": sx_ops(out, "forward_dynamics"),
                     "Y_ops": sx_ops(out, "regressor"),
                     "tau_instr": fn["inverse_dynamics"]["n_instructions"],
                     "c_kB": c_file.stat().st_size / 1e3, "n_theta": len(man["layouts"]["theta"])})
        log(f"  {name}: derive {rep.timings['derive']:.1f} s, convert {rep.timings['convert']:.1f} s, "
            f"write {rep.timings['write']:.1f} s, compile {comp:.1f} s")
    return {"rows": rows}


def plot(gen, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in gen["rows"] if r["robot"].startswith("planar")]
    puma = [r for r in gen["rows"] if r["robot"] == "puma560"]
    n = [r["n"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for key, lab in (("derive", "derive"), ("convert", "convert"), ("write", "write (serialise + C)"),
                     ("compile", "compile (gcc -O3)"), ("total", "total")):
        ln, = a.plot(n, [r[key] for r in rows], "o-", label=lab)
        if puma:
            a.plot([6.15], [puma[0][key]], "*", ms=11, color=ln.get_color())
    a.axhline(30, ls=":", color="gray")
    a.text(3.5, 31, "target: 6 joints in 30 s", color="gray", fontsize=8, va="bottom")
    a.set_yscale("log")
    a.set_xlabel("joints (planar arm; star: puma560)")
    a.set_ylabel("seconds")
    a.set_title("generation time")
    a.legend(fontsize=8, loc="lower right")
    for key, lab in (("tau_ops", "inverse_dynamics"), ("Y_ops", "regressor"),
                     ("fd_ops", "forward_dynamics")):
        ln, = b.plot(n, [r[key] for r in rows], "o-", label=lab)
        if puma and puma[0][key] is not None:
            b.plot([6.15], [puma[0][key]], "*", ms=11, color=ln.get_color())
    b.set_yscale("log")
    b.set_xlabel("joints (planar arm; star: puma560)")
    b.set_ylabel("SX operations (n_instructions)")
    b.set_title("operation count")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------ sections 7-12
# The standalone scripts, each run as a subprocess of this Python: (result key, script,
# full arguments, --quick arguments, takes --json, heading, what it measures).
SCRIPTS = {
    7: ("sweep", "bench_sweep.py", ["--robustness"], [], True,
        "Sweeps and the whole process (issue 11)",
        "`servogen simulate paper-circle` as a whole process and its loop alone; "
        "`servogen sweep paper-gamma` on a LocalCluster (cold, warm) and on a scheduler with "
        "two workers, and `paper-robustness`: wall time, runs/s, per-run overhead beyond the loop."),
    8: ("c_controller", "bench_c_controller.py", ["--instructions"],
        ["--samples", "2000", "--repeats", "3", "--rounds", "2"], True,
        "Exported C controller and plant (issue 13)",
        "`servogen export-controller paper-circle`'s controller step and plant step (10 RK4 "
        "substeps) in the exported `bench` program's C loop, beside the runtime's own "
        "generated code with the same flags; ns per call (and callgrind instructions per call)."),
    9: ("mujoco", "measure_mujoco.py", [], ["--skip-rendered"], True,
        "MuJoCo plant and rendered camera (issue 12)",
        "the MuJoCo plant against servogen's plant in open loop (2 s) and in the closed "
        "`paper-circle` loop, the rendered camera's centroid against the projected target and "
        "its closed loop at 60 Hz, and the render/extraction time per frame."),
    10: ("long_run", "bench_long_run.py", [], ["--quick"], False,
         "Long runs: memory and wall time (issue 15)",
         "40 s, 10 min and 1 h closed loops, each in a fresh process: samples, rows kept, "
         "record size, peak resident memory, loop and process wall time."),
    11: ("urdf", "bench_urdf.py", [], ["--robots", "ur5"], True,
         "Robots from URDF: UR5 and Franka Panda (issue 14)",
         "generation from the example-robot-data URDFs (parse, derive, convert, write, compile) "
         "and `inverse_dynamics` per call from Python (compiled loader) and natively, beside "
         "Pinocchio's `rnea` on the same URDF."),
    12: ("native_pinocchio", "bench_native.py", [], ["--robots", "ur5", "--rounds", "11"], True,
         "servogen's C against Pinocchio's C++, natively (issue 25)",
         "one C++ program (`g++ -O3 -DNDEBUG` against the `pin` wheel) linking each arm's "
         "generated C, agreement with Pinocchio checked at 1e-9 first, then interleaved rounds "
         "on the same states: ID, M, FD, regressor, gravity, Coriolis and both derivatives "
         "against `rnea`, `crba`, `aba`, `computeJointTorqueRegressor`, "
         "`computeGeneralizedGravity`, `computeCoriolisMatrix`, `computeRNEADerivatives`, "
         "`computeABADerivatives`."),
    13: ("identify", "bench_identify.py", [], ["--no-panda"], True,
         "Identification (issue 24)",
         "the PUMA 560's base parameters from noise-free and noisy (0.001 rad, 1 % torque) "
         "simulated data by OLS and the semidefinite fit, validated on a held-out "
         "trajectory; the mass matrix's positive-definite share over 10,000 configurations; "
         "the excitation's condition number (PUMA, and the 7-joint Panda); the time to stack "
         "100,000 regressor samples and of the SDP."),
    14: ("law_export", "bench_law_export.py", ["--instructions"],
         ["--scenarios", "puma560-slotine-li", "--samples", "2000", "--repeats", "3",
          "--rounds", "1"], True,
         "Exported C controllers of the declared laws (issue 23)",
         "`servogen export-controller` of each packaged declared-law scenario: the step in the "
         "exported `bench` program's C loop on a recorded closed loop, ns per call (and "
         "callgrind instructions per call)."),
}


SECTION_KEYS = {1: "calls", 2: "native", 3: "controller", 4: "simulation", 5: "generation",
                6: "codegen", **{n: spec[0] for n, spec in SCRIPTS.items()}}


def section_script(number, work, quick=False, tail=15):
    """Run section ``number``'s script (``SCRIPTS``) as a subprocess of this Python and
    return its Markdown (stdout), its ``--json`` numbers, the command, the wall time and,
    when it fails, its last ``tail`` stderr lines (stderr is echoed as it comes)."""
    import collections

    key, script, full, quick_args, has_json, _, _ = SCRIPTS[number]
    args = list(quick_args if quick else full)
    shown = " ".join(["python", f"benchmarks/{script}", *args])
    jpath = Path(work) / f"{key}.json"
    cmd = [sys.executable, str(HERE / script), *args] + (["--json", str(jpath)] if has_json else [])
    last = collections.deque(maxlen=tail)
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.PIPE, text=True, cwd=REPO)
        for line in proc.stderr:
            last.append(line.rstrip("\n"))
            log(f"  [{key}] {line.rstrip()}")
        rc = proc.wait()
        out.seek(0)
        md = out.read()
    r = {"script": script, "command": shown, "quick": quick, "returncode": rc,
         "seconds": time.perf_counter() - t0, "markdown": md}
    if rc != 0:
        r["stderr_tail"] = list(last)
    if has_json and rc == 0 and jpath.exists():
        r["data"] = json.loads(jpath.read_text())
    return r


def section_script_markdown(number, r):
    key, script, _, _, _, heading, what = SCRIPTS[number]
    L = [f"## {number}. {heading}", "",
         f"Measures {what} Command: `{r['command']}`"
         + (" (the quick variant, `run.py --quick`)" if r.get("quick") else "")
         + f"; {r['seconds']:.0f} s in this run.", ""]
    if r["returncode"] != 0:
        L += [f"**Failed** (exit code {r['returncode']}); its last stderr lines:", "", "```"]
        L += r.get("stderr_tail", []) + ["```", ""]
        return L
    for line in r["markdown"].strip().splitlines():  # the script's headings sit below ours
        L.append("##" + line if line.startswith("#") else line)
    return L + [""]


# ------------------------------------------------------------------------------ report
def _ok(res, key):
    """Section ``key``'s result when it ran (and, for a script section, succeeded)."""
    r = res.get(key)
    if r is None or ("returncode" in r and r["returncode"] != 0):
        return None
    return r


def targets_table(res):
    out = ["| issue | target | goal | measured | met |", "|---|---|---|---|---|"]
    issue = [""]

    def row(what, goal, val, ok, note=""):
        met = "—" if ok is None else "yes" if ok else "**no**"
        out.append(f"| {issue[0]} | {what} | {goal} | {val}{note} | {met} |")

    def missing(key, what, goal, why=None):
        r = res.get(key)
        if why is None:
            why = ("not run" if r is None else
                   f"failed (section {key}, exit code {r['returncode']})")
        row(what, goal, why, None)

    # ---- issue 10: generated code against its peer, generation time
    issue[0] = "10"
    if "codegen" in res:
        cg = res["codegen"]
        # ratios of the fastest decile (p10) of interleaved runs: interference on a shared
        # machine only ever adds time; the medians are in section 6
        nat = {r["case"]: r["t"] for r in cg["native"]}
        sg = next(v for k, v in nat.items() if k.startswith("servogen inverse_dynamics ("))
        th = next(v for k, v in nat.items() if k.startswith("servogen inverse_dynamics_theta"))
        peer = next((v for k, v in nat.items() if k.startswith("SymPyBotics tau")), None)
        if peer:
            row("puma560 `inverse_dynamics` native vs SymPyBotics' C, same loop (p10)", "≤ 0.8×",
                f"{sg[1] / peer[1]:.2f}× ({sg[1] * 1e9:.0f} vs {peer[1] * 1e9:.0f} ns; medians "
                f"{sg[0] / peer[0]:.2f}×; `_theta`: {th[1] / peer[1]:.2f}×)", sg[1] / peer[1] <= 0.8)
        else:
            row("puma560 `inverse_dynamics` native vs SymPyBotics' C", "≤ 0.8×",
                f"peer not run ({cg['peer'].get('skipped', '')}); servogen {sg[0] * 1e9:.0f} ns", None)
        po = cg.get("peer_ops", {})
        ar = cg["arith"]["regressor"]
        row("puma560 base regressor (6×42), arithmetic SX operations", "≤ 1,200",
            f"{ar:,} ({cg['ops']['regressor']:,} instructions with the 252 dense outputs and inputs)"
            + (f"; SymPyBotics: {po['regressor'][1]:,} ({po['regressor'][0]:,}), its `tau` "
               f"{po['tau'][1]:,}" if po else ""), ar <= 1200)
        a = cg["a465"]
        row("a465_planar `inverse_dynamics` native vs four libm trig calls, same loop (p10)", "≤ 1×",
            f"{a['inverse_dynamics'][1] / a['trig4'][1]:.2f}× ({a['inverse_dynamics'][1] * 1e9:.1f} vs "
            f"{a['trig4'][1] * 1e9:.1f} ns)", a["inverse_dynamics"][1] <= a["trig4"][1])
    else:
        missing("codegen", "puma560 `inverse_dynamics` native vs SymPyBotics' C", "≤ 0.8×")
        missing("codegen", "puma560 base regressor (6×42), arithmetic SX operations", "≤ 1,200")
        missing("codegen", "a465_planar `inverse_dynamics` native vs four libm trig calls", "≤ 1×")
    p = None
    if "generation" in res:
        p = next((r for r in res["generation"]["rows"] if r["robot"] == "puma560"), None)
    if p:
        row("puma560 derived, exported, compiled", "≤ 10 s",
            f"{p['total']:.1f} s (derive {p['derive']:.1f}, convert {p['convert']:.1f}, "
            f"write {p['write']:.1f}, compile {p['compile']:.1f})", p["total"] <= 10)
    else:
        missing("generation", "puma560 derived, exported, compiled", "≤ 10 s",
                "not run (`--no-puma`)" if "generation" in res else None)
    if "generation" in res:
        r = next(r for r in res["generation"]["rows"] if r["robot"] == "planar6")
        row("six-joint planar arm derived, exported, compiled", "≤ 3 s",
            f"{r['total']:.1f} s (derive {r['derive']:.1f}, convert {r['convert']:.1f}, "
            f"write {r['write']:.1f}, compile {r['compile']:.1f})", r["total"] <= 3)
    else:
        missing("generation", "six-joint planar arm derived, exported, compiled", "≤ 3 s")

    # ---- issue 11: whole process, loop, sweeps
    issue[0] = "11"
    sw = _ok(res, "sweep")
    if sw and "data" in sw:
        s = sw["data"]["simulate"]
        med = f", median of {s['repeats']}" if s.get("repeats") else ""
        row("`servogen simulate paper-circle --no-figures` whole process (cached library)", "≥ 40× real time",
            f"{s['process_x_real']:.0f}× ({s['process_s']:.2f} s{med})", s["process_x_real"] >= 40)
        row("the 40 s run's loop alone (fused, compiled)", "≥ 400× real time",
            f"{s['loop_x_real']:.0f}× ({s['loop_s'] * 1e3:.0f} ms{med})", s["loop_x_real"] >= 400)
        ov = {k: v["overhead_per_run_s"] for k, v in sw["data"].items()
              if k != "simulate" and "cold" not in k and v.get("overhead_per_run_s") is not None}
        if ov:
            worst = max(ov.values())
            row("sweep per-run overhead beyond the loop (warm)", "≤ 50 ms",
                ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in ov.items()), worst <= 0.05)
        else:
            missing("sweep", "sweep per-run overhead beyond the loop (warm)", "≤ 50 ms",
                    "not reported")
    else:
        missing("sweep", "`servogen simulate paper-circle` whole process", "≥ 40× real time")
        sim = res.get("simulation")
        if sim:
            best = max((r for r in sim["rows"] if r["status"] == "ok"), key=lambda r: r["rate"])
            row("the 40 s run's loop alone (section 4)", "≥ 400× real time",
                f"{best['rate']:.0f}× ({best['path']})", best["rate"] >= 400)
        else:
            missing("sweep", "the 40 s run's loop alone (fused, compiled)", "≥ 400× real time")
        missing("sweep", "sweep per-run overhead beyond the loop (warm)", "≤ 50 ms")

    # ---- issue 12: MuJoCo plant and rendered camera
    issue[0] = "12"
    mj = _ok(res, "mujoco")
    if mj and "data" in mj:
        cl = mj["data"]["closed_loop"]
        ren = cl.get("MuJoCo plant + rendered camera 60 Hz")
        if ren:
            row("rendered centroid vs projected target, max over the run (640×480)", "≤ 0.5 px",
                f"{ren['centroid_max_px']:.3f} px (mean {ren['centroid_mean_px']:.3f})",
                ren["centroid_max_px"] <= 0.5)
            tr = max(ren["tracking_max_px"])
            row("rendered camera closed loop, max tracking error after 15 s (60 Hz)", "≤ 2 px",
                f"{tr:.3f} px ({ren['status']})", tr <= 2 and ren["status"] == "ok")
        else:
            for what, goal in (("rendered centroid vs projected target, max", "≤ 0.5 px"),
                               ("rendered camera closed loop, max tracking error after 15 s",
                                "≤ 2 px")):
                missing("mujoco", what, goal, "not run (`--skip-rendered`)")
        sv = cl.get("servogen plant")

        def diff(mp):  # largest difference of the max tracking / observation errors after 15 s
            return max(abs(a - b) for k in ("tracking_max_px", "observation_max_px")
                       for a, b in zip(mp[k], sv[k]))

        mp, mt = cl.get("MuJoCo plant, frictionloss"), cl.get("MuJoCo plant, tanh")
        if sv and mt:
            # the plants compared with the same friction law (MuJoCo applies servogen's tanh
            # Coulomb torque); MuJoCo's own frictionloss model is shown beside it
            d = diff(mt)
            row("MuJoCo plant + model camera, same friction (`friction = \"tanh\"`): "
                "paper-circle metrics vs servogen's plant", "≤ 0.05 px",
                f"{d:.4f} px (largest difference of the max tracking / observation errors "
                "after 15 s)" + (f"; with MuJoCo's `frictionloss` instead: {diff(mp):.4f} px "
                                 "(a different friction model, docs/mujoco.md)" if mp else ""),
                d <= 0.05)
    else:
        missing("mujoco", "rendered centroid vs projected target, max", "≤ 0.5 px")
        missing("mujoco", "rendered camera closed loop, max tracking error after 15 s", "≤ 2 px")
        missing("mujoco", "MuJoCo plant + model camera: metrics vs servogen's plant", "≤ 0.05 px")

    # ---- issue 13: exported C controller, with the exported build's flags (first row)
    issue[0] = "13"
    cc = _ok(res, "c_controller")
    if cc and "data" in cc and cc["data"]:
        r0 = cc["data"][0]
        e = r0["exported"]
        c_ns, p_ns = e["controller_step_ns"][0], e["plant_step_ns"][0]
        row(f"exported controller step (C loop, `{r0['flags']}`)", "≤ 0.5 µs",
            f"{c_ns:.0f} ns (min {e['controller_step_ns'][1]:.0f})", c_ns <= 500)
        row(f"exported plant step, 10 RK4 substeps (`{r0['flags']}`)", "≤ 2 µs",
            f"{p_ns:.0f} ns (min {e['plant_step_ns'][1]:.0f})", p_ns <= 2000)
    else:
        missing("c_controller", "exported controller step (C loop)", "≤ 0.5 µs")
        missing("c_controller", "exported plant step, 10 RK4 substeps", "≤ 2 µs")

    # ---- issue 23: the exported puma560-slotine-li step, with the exported build's flags
    issue[0] = "23"
    le = _ok(res, "law_export")
    rows = [r for r in ((le or {}).get("data") or {}).get("rows", [])
            if r["scenario"] == "puma560-slotine-li"]
    if rows:
        r0 = rows[0]
        c = r0["controller_step_ns"]
        ins = r0.get("controller_step_ins")
        row(f"exported `puma560-slotine-li` step (C loop, `{r0['flags']}`)", "≤ 1 µs",
            f"{c[0]:.0f} ns (min {c[1]:.0f})" + (f", {ins:.0f} instructions" if ins else ""),
            c[0] <= 1000)
    else:
        missing("law_export", "exported `puma560-slotine-li` step (C loop)", "≤ 1 µs")

    # ---- issue 25: every function at most 0.3x Pinocchio's time, natively, on the arms
    issue[0] = "25"
    nat = _ok(res, "native_pinocchio")
    if nat and "data" in nat:
        by_fn = {}
        for r in nat["data"]["summary"]:
            by_fn.setdefault(r["function"], []).append(r)
        for fn, rs in by_fn.items():
            worst = max(r["ratio_p10"] for r in rs)
            row(f"`{fn}` native vs Pinocchio's `{rs[0]['pinocchio']}` (p10)", "≤ 0.3×",
                ", ".join(f"{r['robot']} {r['ratio_p10']:.2f}× ({r['servogen_p10']:.0f} vs "
                          f"{r['pinocchio_p10']:.0f} ns)" for r in rs), worst <= 0.3)
    else:
        missing("native_pinocchio", "every function native vs Pinocchio (p10)", "≤ 0.3×")

    # ---- first round (issues 1-8): kept for comparison, labelled
    issue[0] = "1st round"
    if "calls" in res:
        rows = [r for r in res["calls"]["rows"] if r["backend"] == "compiled"]
        worst = max(rows, key=lambda r: r["fast_args"][0])
        best = max(r["fast"][0] for r in rows)
        row("two-link functions from Python, compiled loader", "≤ 2 µs per call",
            f"`fast()` ≤ {best * 1e6:.2f} µs, `fast(*args)` ≤ {worst['fast_args'][0] * 1e6:.2f} µs "
            f"(slowest: {worst['function']})", worst["fast_args"][0] <= 2e-6)
    else:
        missing("calls", "two-link functions from Python, compiled loader", "≤ 2 µs per call")
    if "native" in res:
        r = next(r for r in res["native"]["rows"] if r["function"] == "inverse_dynamics")
        row("native generated `inverse_dynamics`", "≤ 50 ns", f"{r['native'][0] * 1e9:.1f} ns",
            r["native"][0] <= 50e-9)
    else:
        missing("native", "native generated `inverse_dynamics`", "≤ 50 ns")
    if "controller" in res:
        rows = res["controller"]["rows"]
        rt = min((r for r in rows if r["path"].startswith("runtime")), key=lambda r: r["step"][0])
        ws = min((r for r in rows if r["path"].startswith("runtime") and "compile=True" in r["path"]),
                 key=lambda r: r["step"][0])
        row("adaptive controller step from Python, runtime", "≤ 20 µs",
            f"{rt['step'][0] * 1e6:.1f} µs ({rt['path']})", rt["step"][0] <= 20e-6)
        row("adaptive controller step from Python, compiled law", "≤ 5 µs",
            f"{ws['step'][0] * 1e6:.2f} µs ({ws['path']})", ws["step"][0] <= 5e-6)
    else:
        missing("controller", "adaptive controller step from Python", "≤ 20 µs / ≤ 5 µs compiled")
    out += ["", "Issue 14 (URDF robots) and issue 15 (long runs) set no timing targets; their "
            "numbers are in sections 11 and 10. The first-round targets are kept for "
            "comparison; the 40 s run's \"≤ 1 s wall\" is superseded by issue 11's ≥ 400×."]
    return out


NOTES = [
    "Notes on the targets: how they are reached, and what limits them:", "",
    "- *compiled loader, `fast(*args)`*: the evaluation through the buffer (`fast()`) is "
    "well under 2 µs; the rest is numpy copying each argument into its bound buffer "
    "(~0.2 µs per argument, four arguments). Reaching 2 µs with margin: keep the inputs in "
    "`f.inputs` (write into them, call `f()`), or evaluate many samples per call "
    "(`casadi.Function.map`), as the fused simulation does.",
    "- *native `inverse_dynamics`* (a465 against four libm calls, PUMA 560 against "
    "SymPyBotics): the recursion computes `sin q_i, cos q_i` once per joint, and every C file "
    "servogen writes evaluates them with its inline kernels (`servogen/codegen/c_math.py`: "
    "fdlibm's polynomials after an exact reduction, the sine's and cosine's side by side in "
    "one SSE2 register, within 2 ulp of glibc): a joint's pair costs less than one libm call. "
    "Shared denominators are inverted once (`codegen/reciprocals.py`: the LDLᵀ pivots, the "
    "image model's `alpha_l`, the law's projections). `SERVOGEN_C_MATH=libm` (or "
    "`-DSERVOGEN_LIBM`) compiles the same C against libm.",
    "- *the 40 s run's loop alone* (issue 11): section 7 times 7 processes of `servogen "
    "simulate` and reports the median, with the range: on this shared machine the same "
    "process varies by up to 2× (a process runs fast or slow throughout; the minimum is "
    "the machine idle). In a warm process the loop is ~2.0 µs per 1 ms sample of C (the "
    "period in a plain C loop) and ~0.15 µs of per-chunk Python (one copy of a "
    "signal-major block into the record, running metrics and divergence checks over "
    "contiguous rows); a fresh process also touches the record's 7.7 MB for the first "
    "time (~5 ms, at times 20 ms, on this VM). What made it: the sincos quadrant by selects, not a table lookup through "
    "memory; `-fno-semantic-interposition` (the driver's call of the exported period was "
    "a PLT call, never inlined); the plant's `q''` in the base parameters (56 instead of "
    "65 operations per RK4 stage); the law's implicit `theta_hat` step by LDLᵀ instead of "
    "CasADi's symbolic QR, and its repeated subexpressions merged (2123 to 1507 "
    "operations per sample); the signal-major record (the Python per run 17 to ~6 ms).",
    "- *exported plant step* (issue 13): bound by its 40 RK4 stages in sequence and the "
    "friction's 80 `exp` calls (18 % of the fused loop's samples, `perf`); on a loaded "
    "machine its median rises (~2.1 µs at load 1.7, minimum 1.7 µs, instructions "
    "unchanged): compare the minima across loads.",
    "- *operation counts*: the arithmetic instructions of one SX function (input, output and "
    "constant loads left out — on that count SymPyBotics' `tau` has about the 921 operations "
    "the target was set against); the full `n_instructions` with dense outputs is in section 6.",
    "- *native against Pinocchio* (issue 25, section 12): one program, the same states, "
    "rounds interleaved, ratios of the fastest deciles. servogen's functions are the "
    "unrolled recursions with the arm's numbers folded in; Pinocchio's are its generic "
    "algorithms over the joint variant. The derivatives are Carpentier and Mansard's "
    "recursive algorithm (the one `computeRNEADerivatives` runs) derived as a program in "
    "the base parameters (`derive/rnea_derivatives.py`), its spatial vectors written in "
    "the frame of body 1 or 2 (whichever has fewer steps), where the proximal rotations "
    "keep the zeros of the fixed rotations: iiwa 4,074 operations (4.1x its "
    "`inverse_dynamics`; 7,251 by the forward-mode AD generated before), UR5 2,674, Panda"
    " 4,331; the forward-dynamics ones take `H` and the bias from the same composites and"
    " one LDLᵀ (iiwa 6,209, of which 1,274 are the two n x n products with `H^-1`). "
    "`computeRNEADerivatives` also fills `M`; servogen's `inertia` is a call of its own. "
    "Pinocchio's side compiles for about 20 minutes (its algorithms instantiated -O3, its"
    " faster variant here) and is cached.",
    "- *runtime step*: the `Controller` evaluates the one law graph through one buffer "
    "call; interpreted (`compile=False`) that call is ~13 µs of CasADi's SX interpreter, "
    "compiled (`compile=True`, the default when a C compiler is found) ~1 µs of C, and the "
    "rest is the Python checks and the state copy.",
    "",
]


def markdown(res, mach, elapsed, with_puma):
    L = ["# servogen benchmarks", "",
         "Written by `make bench` (`python benchmarks/run.py`); not part of `make test`. "
         "Timings are medians with the 10th–90th percentile spread in parentheses.", "",
         f"- machine: {mach['cpu']}, {mach['cores']} cores ({mach['platform']}); "
         f"load average at start {mach['loadavg_start']:.2f}",
         f"- versions: Python {mach['python']}, numpy {mach['numpy']}, casadi {mach['casadi']}, "
         f"sympy {mach['sympy']}, gcc {mach['gcc']}, pinocchio {mach['pinocchio']}",
         f"- date: {mach['date']}; the whole suite took {elapsed / 60:.1f} min", ""]
    L += ["## Targets", ""] + targets_table(res) + [""] + NOTES
    if mach["loadavg_start"] > mach["cores"] * 0.75 or mach.get("loadavg_end", 0) > mach["cores"] * 0.75:
        L += [f"**This run shared the machine** (load average {mach['loadavg_start']:.1f} at the start, "
              f"{mach.get('loadavg_end', float('nan')):.1f} at the end, on {mach['cores']} cores): "
              "per-call figures are inflated (about 2× against an idle machine, judging by "
              "`pin.rnea`, ~0.6 µs idle); rerun `make bench` on an idle machine for the "
              "reference figures.", ""]
    if "calls" in res:
        c = res["calls"]
        L += ["## 1. Per-call cost from Python (two-link `a465_planar`), µs", "",
              "Paths: (a) `f = m.fast(name); f()` — evaluate only, inputs already in the bound "
              "buffers (CasADi buffer interface; sympy: the lambdified call on the buffers); "
              "(b) `f(*args)` — copy the numpy arguments in, evaluate; (c) `m.<name>(*args)` — "
              "shape-checked, returns copies; (d) the backend's own callable with numpy "
              "arguments (`casadi.Function.__call__` of the external / deserialised SX function, "
              "the lambdified function).", "",
              "| backend | function | (a) `fast()` | (b) `fast(*args)` | (c) `m.<name>(*args)` | (d) plain call |",
              "|---|---|---:|---:|---:|---:|"]
        for r in c["rows"]:
            L.append(f"| {r['backend']} | {r['function']} | {fmt_t(r['fast'])} | "
                     f"{fmt_t(r['fast_args'])} | {fmt_t(r['call'])} | {fmt_t(r['plain'])} |")
        L += ["", "`inertia` + `coriolis` + `gravity` (sum of medians), µs: " + ", ".join(
            f"{b} {sum(r['fast_args'][0] for r in c['rows'] if r['backend'] == b and r['function'] in ('inertia', 'coriolis', 'gravity')) * 1e6:.2f} "
            f"(`fast(*args)`) / "
            f"{sum(r['fast'][0] for r in c['rows'] if r['backend'] == b and r['function'] in ('inertia', 'coriolis', 'gravity')) * 1e6:.2f} (`fast()`)"
            for b in ("compiled", "casadi", "sympy")), ""]
        p = c["pinocchio"]
        L += [f"Pinocchio `pin.rnea(model, data, q, v, a)` from Python: {fmt_t(p['rnea'])} µs; "
              f"with `+ D qd`: {fmt_t(p['rnea_D'])} µs (2-joint planar model built from "
              f"`a465_planar`: revolute-Z joints, links along x, `pin.Inertia(m, c, I_com)`, "
              f"gravity (0, -9.81, 0)); agrees with `inverse_dynamics` to {p['agree']:.1e} N m.", ""]
    if "native" in res:
        L += ["## 2. Native cost of the generated C, ns per call", "",
              "A C harness (written and compiled with gcc -O3 by the benchmark) links "
              f"`generated/{ROBOT}/{ROBOT}.c` compiled separately (-O3, no inlining across the "
              "call), cycles through 256 random input sets and adds `res[0][0]` to a volatile "
              "sink; 25 runs of ≥ 10 ms.", "",
              "| function | n_instructions | ns per call |", "|---|---:|---:|"]
        for r in res["native"]["rows"]:
            L.append(f"| {r['function']} | {r['n_instructions']} | {fmt_t(r['native'], 'ns')} |")
        L.append("")
    if "controller" in res:
        L += ["## 3. Controller step (adaptive law), µs per sample", "",
              "From Python: `ctrl.step(t, q, y)` on a recorded closed-loop `paper-circle` "
              "sequence (2 s), batches of 100 steps; the buffer row is the evaluation alone "
              "(`trigger()`, no Python checks, no state copy).", "",
              "| path | µs per step |", "|---|---:|"]
        for r in res["controller"]["rows"]:
            L.append(f"| {r['path']} | {fmt_t(r['step'])} |")
        L += ["", "Native (the same generated functions from a C loop over the recorded inputs):", "",
              "| function | ns per call |", "|---|---:|"]
        for r in res["controller"]["native"]:
            L.append(f"| {r['path']} | {fmt_t(r['step'], 'ns')} |")
        L.append("")
    if "simulation" in res:
        L += ["## 4. Simulation throughput: 40 s `paper-circle` (40 001 samples, plant RK4 at 0.1 ms)", "",
              "`loop` is the closed loop alone (`result.meta['wall_time_s']`); `total` adds "
              "building the controller and plant (and compiling, in a fresh build folder for the "
              "first compiled run). Δ: largest difference from the first row's torque (N m) and "
              "image (px).", "",
              "| path | loop, s | simulated s per wall s | total, s | Δtau | Δy |",
              "|---|---:|---:|---:|---:|---:|"]
        for r in res["simulation"]["rows"]:
            L.append(f"| {r['path']} | {r['wall']:.2f} | {r['rate']:.0f} | {r['total']:.2f} | "
                     f"{r.get('dtau', 0):.1e} | {r.get('dy', 0):.1e} |")
        L.append("")
    if "generation" in res:
        L += ["## 5. Generation scaling", "",
              "`servogen.model.generate.generate(robot, tmp, force=True)` (derive: SymPy; "
              "convert: SymPy → CasADi; write: serialise, C, manifest) and "
              "`compile_shared` (gcc -O3, fresh folder) for planar arms of n identical links "
              "(l = 0.3, m = 1, cx = 0.1, cy = 0.01, Izz = 0.01, fv = 0.1)"
              " — ops: SX operations (`n_instructions`; MX functions expanded to SX first:"
              " the manifest's count for puma560's composed `inverse_dynamics` is the number of"
              " calls)"
              + (" and `puma560` (measured once)." if with_puma else
                 "; `puma560` left out of this run (`--with-puma` adds it)."), "",
              "| robot | joints | base params | derive, s | convert, s | write, s | compile, s | total, s | ops: tau | ops: Y | ops: fd | C size |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in res["generation"]["rows"]:
            L.append(f"| {r['robot']} | {r['n']} | {r['n_theta']} | {r['derive']:.2f} | {r['convert']:.2f} | "
                     f"{r['write']:.2f} | {r['compile']:.2f} | {r['total']:.1f} | {r['tau_ops']} | "
                     f"{r['Y_ops']} | {r['fd_ops'] if r['fd_ops'] is not None else '— (linear-solve node)'} | "
                     f"{r['c_kB']:.0f} kB |")
        L += ["", "![generation scaling](benchmarks/generation_scaling.png)", ""]
    if "codegen" in res:
        L += section_codegen_markdown(res["codegen"])
    for number, spec in SCRIPTS.items():
        if spec[0] in res:
            L += section_script_markdown(number, res[spec[0]])
    absent = [f"{n} ({k})" for n, k in SECTION_KEYS.items() if k not in res]
    if absent:
        L += ["Sections not run in this report: " + ", ".join(absent) + ".", ""]
    return "\n".join(L) + "\n"


def section_codegen_markdown(cg):
    peer = cg["peer"]
    L = ["## 6. Generated code against its peer (PUMA 560), and the trig floor", "",
         "servogen's `generated/puma560/puma560.c` and SymPyBotics' generated C for the same "
         "arm (standard DH, same inertial values, viscous friction), each compiled `gcc -O3` "
         "into its own object, called in one C loop over the same 256 random states, cases "
         "interleaved, 41 runs of ≥ 5 ms each. SymPyBotics' `tau` takes its barycentric parameters "
         "(the standard parameters); servogen's `inverse_dynamics` takes the physical `pi`, "
         "`inverse_dynamics_theta` the 42 base parameters.", ""]
    if "skipped" in peer:
        L += [f"*Peer not run:* {peer['skipped']}.", ""]
    else:
        sec = peer["seconds"]
        L += [f"SymPyBotics (sympy {peer['versions']['sympy']}, numpy {peer['versions']['numpy']}): "
              f"{peer['n_base']} base parameters; derivation {sec['derive']:.1f} s, base parameters "
              f"{sec['base_parameters']:.1f} s, with C text {sec['total']:.1f} s (this run).", ""]
    L += ["| function (C loop) | ns per call |", "|---|---:|"]
    for r in cg["native"]:
        L.append(f"| {r['case']} | {fmt_t(r['t'], 'ns')} |")
    L += ["", "SX operations: `n_instructions` (dense outputs; input, output and constant "
          "instructions included) / arithmetic alone; the peer's code converted node by node "
          "and counted the same way:", "",
          "| function | servogen | SymPyBotics |", "|---|---:|---:|"]
    po = cg.get("peer_ops", {})
    ops, ar = cg["ops"], cg["arith"]

    def pc(k):
        return f"{po[k][0]} / {po[k][1]}" if k in po else "—"

    L.append(f"| inverse dynamics | {ops['inverse_dynamics']} / {ar['inverse_dynamics']} "
             f"(`_theta`: {ops['inverse_dynamics_theta']} / {ar['inverse_dynamics_theta']}) | {pc('tau')} |")
    L.append(f"| base regressor 6×42 | {ops['regressor']} / {ar['regressor']} | {pc('regressor')} |")
    L.append(f"| forward dynamics | {ops['forward_dynamics']} / {ar['forward_dynamics']} "
             f"(`_theta`: {ops['forward_dynamics_theta']} / {ar['forward_dynamics_theta']}) | — |")
    L += ["", f"servogen's whole `puma560.c` (every function): {cg['c_kB']:.0f} kB.", ""]
    a = cg["a465"]
    L += [f"`a465_planar` `inverse_dynamics` ({a['ops']} operations: two `sincos`) "
          f"{fmt_t(a['inverse_dynamics'], 'ns')} ns beside four separate libm calls "
          f"(`cos q1 + cos q2 + sin q2 + cos(q1+q2)`, its own object) {fmt_t(a['trig4'], 'ns')} ns, "
          "same loop.", ""]
    fd = cg["fd_python"]
    L += ["Forward dynamics of the PUMA 560 from Python, µs per call (compiled loader): "
          f"`fast()` {fmt_t(fd['servogen_fast'])}, `forward_dynamics_theta` `fast()` "
          f"{fmt_t(fd['servogen_theta_fast'])}, `fast(*args)` {fmt_t(fd['servogen_fast_args'])}; "
          f"Pinocchio `pin.aba` {fmt_t(fd['pinocchio_aba'])} (agree to {fd['agree']:.1e}).", ""]
    return L


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", nargs="*", type=int, default=list(SECTION_KEYS),
                    choices=list(SECTION_KEYS))
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: sections 7-12 run their scripts' quick variants")
    ap.add_argument("--peer-python", default=os.environ.get("SERVOGEN_PEER_PYTHON"),
                    help="a Python with numpy<2 and sympy for SymPyBotics (section 6)")
    ap.add_argument("--peer-path", default=os.environ.get("SERVOGEN_PEER_PATH"),
                    help="a SymPyBotics checkout (github cdsousa/SymPyBotics)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--with-puma", dest="puma", action="store_true", default=PUMA_DEFAULT)
    g.add_argument("--no-puma", dest="puma", action="store_false")
    ap.add_argument("--out", type=Path, default=REPO / "BENCHMARKS.md")
    ap.add_argument("--plot", type=Path, default=HERE / "generation_scaling.png")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--from-json", type=Path, default=None,
                    help="rewrite the report from a --json file of an earlier run (no measuring)")
    a = ap.parse_args(argv)
    if a.from_json:
        saved = json.loads(a.from_json.read_text())
        res, mach = saved["results"], saved["machine"]
        a.out.write_text(markdown(res, mach, saved.get("elapsed", 0.0), a.puma))
        return 0
    t_start = time.perf_counter()
    mach = machine()
    res, timings = {}, {}
    with tempfile.TemporaryDirectory(prefix="servogen-bench-") as work:
        os.environ.setdefault("SERVOGEN_BUILD_DIR", str(Path(work) / "build"))
        steps = {1: ("calls", section_calls), 2: ("native", lambda: section_native(work)),
                 3: ("controller", lambda: section_controller(work)),
                 4: ("simulation", lambda: section_simulation(work)),
                 5: ("generation", lambda: section_generation(work, a.puma)),
                 6: ("codegen", lambda: section_peer(work, a.peer_python, a.peer_path))}
        for n in SCRIPTS:
            steps[n] = (SCRIPTS[n][0], lambda n=n: section_script(n, work, a.quick))
        for s in a.sections:
            key, fn = steps[s]
            t0 = time.perf_counter()
            log(f"section {s} ({key}) ...")
            res[key] = fn()
            log(f"section {s} done in {time.perf_counter() - t0:.0f} s")
            timings[s] = time.perf_counter() - t0
    if "generation" in res:
        plot(res["generation"], a.plot)
    elapsed = time.perf_counter() - t_start
    mach["loadavg_end"] = os.getloadavg()[0]
    a.out.write_text(markdown(res, mach, elapsed, a.puma))
    log(f"wrote {a.out} in {elapsed:.0f} s; per section: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in timings.items()))
    if a.json:
        a.json.write_text(json.dumps({"machine": mach, "results": res, "elapsed": elapsed,
                                      "section_seconds": timings}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
