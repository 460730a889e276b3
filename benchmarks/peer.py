"""The PUMA 560 against its peer (SymPyBotics), for `make bench` (section 6).

- ``run_peer``: SymPyBotics' derivation + base parameters + C text, run by a separate
  Python (``--peer-python``, ``$SERVOGEN_PEER_PYTHON``) with SymPyBotics on its path
  (``--peer-path``, ``$SERVOGEN_PEER_PATH``); skipped with a note when they are not given;
- ``peer_ops``: its code converted to CasADi SX, counted like servogen's (``n_instructions``
  of one function with dense outputs);
- ``native``: servogen's generated C and the peer's C, each compiled -O3 into its own
  object, timed in the *same* C loop over the same random states, interleaved; plus
  ``a465_planar``'s inverse dynamics beside four separate libm trig calls;
- Pinocchio's ABA from Python beside servogen's ``forward_dynamics``.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def puma_dh_strings():
    """PUMA 560 standard DH as SymPyBotics wants it: (alpha, a, d, theta offset) strings."""
    from servogen.robots import preset

    def ang(x):
        k = round(x / (np.pi / 2))
        if abs(x - k * np.pi / 2) < 1e-12:
            return {0: "0", 1: "pi/2", -1: "-pi/2", 2: "pi", -2: "-pi"}[k]
        return repr(x)

    return [[ang(L.alpha), repr(L.a), repr(L.d), ang(L.offset)] for L in preset("puma560").links]


def run_peer(python: str | None, path: str | None):
    if not python or not path or not Path(python).exists() or not Path(path).exists():
        return {"skipped": "peer not available: give --peer-python (numpy<2, sympy) and --peer-path "
                           "(a SymPyBotics checkout), or $SERVOGEN_PEER_PYTHON / $SERVOGEN_PEER_PATH"}
    env = {**os.environ, "PYTHONPATH": str(path)}
    t0 = time.perf_counter()
    proc = subprocess.run([python, str(HERE / "peer_sympybotics.py"), json.dumps(puma_dh_strings())],
                          capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        return {"skipped": f"peer failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}"}
    out = json.loads(proc.stdout)
    out["wall"] = time.perf_counter() - t0
    return out


def arithmetic(f) -> int:
    """Instructions of an SX function that compute (no input, output or constant loads)."""
    import casadi as ca

    skip = (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST)
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in skip)


def peer_ops(code: dict, names: dict) -> tuple[int, int]:
    """``n_instructions`` of the peer's code as one SX function (dense outputs), and its
    arithmetic instructions alone."""
    import casadi as ca
    import sympy as sp

    from servogen.codegen.sympy_to_casadi import Converter

    steps = [(sp.sympify(eval(s, vars(sp))), eval(e, vars(sp))) for s, e in code["steps"]]
    outs = [eval(e, vars(sp)) for e in code["outputs"]]
    free = set().union(*(e.free_symbols for _, e in steps), *(e.free_symbols for e in outs)) - {s for s, _ in steps}
    sx = {s: ca.SX.sym(str(s)) for s in sorted(free, key=str)}
    conv = Converter(sx)
    for s, e in steps:
        conv.define(s, e)
    y = [conv.node(e) for e in outs]
    f = ca.Function("peer", [ca.vertcat(*sx.values())], [ca.cse(ca.densify(ca.vertcat(*y)))])
    return int(f.n_instructions()), arithmetic(f)


def std_of_pi_numbers(robot) -> dict:
    """Standard (barycentric) parameters of a spatial description, by name, as numbers."""
    out = {}
    for i, L in enumerate(robot.links, 1):
        c = np.array([L.cx, L.cy, L.cz])
        Ic = np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]])
        Io = Ic + L.m * (c @ c * np.eye(3) - np.outer(c, c))
        vals = {"L_{i}xx": Io[0, 0], "L_{i}xy": Io[0, 1], "L_{i}xz": Io[0, 2], "L_{i}yy": Io[1, 1],
                "L_{i}yz": Io[1, 2], "L_{i}zz": Io[2, 2], "l_{i}x": L.m * c[0], "l_{i}y": L.m * c[1],
                "l_{i}z": L.m * c[2], "m_{i}": L.m, "fv_{i}": L.fv, "fc_{i}": L.fc}
        out.update({k.format(i=i): v for k, v in vals.items()})
    return out


HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#define casadi_real double
#define casadi_int long long int
DECLS
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts);
                          return ts.tv_sec + 1e-9 * ts.tv_nsec; }
#define S 256
int main(int argc, char** argv) {
  FILE* fp = fopen(argv[1], "rb");
  static double X[S][NX];
  if (fread(X, sizeof(double), S * NX, fp) != (size_t)(S * NX)) return 3;
  fclose(fp);
  long runs = atol(argv[2]); double target = atof(argv[3]);
  static double out[64 * 64];
  const casadi_real* arg[8]; casadi_real* res[4] = {out, 0, 0, 0};
  static casadi_int iw[4096]; static casadi_real w[65536];
  volatile double sink = 0.0;
  (void)arg; (void)res; (void)iw; (void)w;
  for (int k = 0; k < NK; k++) {
    long iters = 1;
    for (;;) {
      double t0 = now();
      for (long it = 0; it < iters; it++) { double* x = X[it % S]; CALL(k); sink += out[0]; }
      if (now() - t0 > target) break;
      iters *= 2;
    }
    ITERS[k] = iters;
  }
  for (long r = 0; r < runs; r++)
    for (int k = 0; k < NK; k++) {   /* interleaved: every case sees the same machine */
      long iters = ITERS[k]; double t0 = now();
      for (long it = 0; it < iters; it++) { double* x = X[it % S]; CALL(k); sink += out[0]; }
      printf("%d %.6e\n", k, (now() - t0) / iters);
    }
  fprintf(stderr, "sink %g\n", (double)sink);
  return 0;
}
"""


def c_loop(work: Path, objects, decls: str, cases: list[str], X: np.ndarray, runs=41, target=0.005):
    """Time ``cases`` (C statements using ``x``, the current state row, writing ``out``) in
    one C loop; returns per-case (median, p10, p90) seconds per call."""
    src = (HARNESS.replace("DECLS", decls + f"\nstatic long ITERS[{len(cases)}];\n"
                                            "#define CALL(k) switch (k) {\\\n" +
                           "".join(f"  case {k}: {{ {c}; }} break;\\\n" for k, c in enumerate(cases)) + "}")
           .replace("NX", str(X.shape[1])).replace("NK", str(len(cases))))
    c = work / "peer_harness.c"
    c.write_text(src)
    exe = work / "peer_harness"
    subprocess.run(["gcc", "-O3", "-o", str(exe), str(c), *map(str, objects), "-lm"], check=True)
    data = work / "peer_data.bin"
    data.write_bytes(np.ascontiguousarray(X, float).tobytes())
    out = subprocess.run([str(exe), str(data), str(runs), str(target)], capture_output=True, text=True,
                         check=True).stdout
    per = {k: [] for k in range(len(cases))}
    for line in out.split("\n"):
        if line.strip():
            k, t = line.split()
            per[int(k)].append(float(t))
    return [tuple(np.percentile(per[k], [50, 10, 90])) for k in range(len(cases))]


TRIG4 = r"""
#include <math.h>
/* the four separate libm calls the earlier two-link code made: cos q1, cos q2, sin q2, cos(q1+q2) */
void trig4(const double* q, double* out) { out[0] = cos(q[0]) + cos(q[1]) + sin(q[1]) + cos(q[0] + q[1]); }
"""


def section_peer(work, peer_python=None, peer_path=None):
    """Section 6: PUMA 560 beside SymPyBotics; a465_planar beside four libm calls;
    forward dynamics beside Pinocchio's ABA."""
    import servogen

    work = Path(work)
    res = {}
    peer = run_peer(peer_python, peer_path)
    res["peer"] = {k: v for k, v in peer.items() if k not in ("tau_c", "regressor_c", "tau_code", "regressor_code")}
    m = servogen.load("puma560", backend="casadi")
    rng = np.random.default_rng(6)
    S = 256
    n = m.n
    q, qd, qdd = rng.uniform(-np.pi, np.pi, (S, n)), rng.normal(size=(S, n)), rng.normal(size=(S, n))
    pi = np.tile(m.pi_nominal, (S, 1))
    th = np.tile(m.theta_nominal, (S, 1))
    tau = np.array([m.inverse_dynamics(q[k], qd[k], qdd[k], m.pi_nominal) for k in range(S)])
    blocks = {"q": q, "qd": qd, "qdd": qdd, "pi": pi, "theta": th, "tau": tau}
    decl = ["int puma560_inverse_dynamics(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
            "int puma560_inverse_dynamics_theta(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
            "int puma560_regressor(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
            "int puma560_forward_dynamics(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
            "int puma560_forward_dynamics_theta(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);"]
    objs = [_object(m.path / "puma560.c", work)]
    off = {}
    cols = []
    for k, v in blocks.items():
        off[k] = sum(c.shape[1] for c in cols)
        cols.append(v)
    if "tau_c" in peer:
        from servogen.robots import preset

        pvals = std_of_pi_numbers(preset("puma560"))
        parms = np.array([pvals[p] for p in peer["dynparms"]])
        off["parms"] = sum(c.shape[1] for c in cols)
        cols.append(np.tile(parms, (S, 1)))
        pc = work / "peer_puma.c"
        pc.write_text("#include <math.h>\n" + peer["tau_c"] + "\n" + peer["regressor_c"] + "\n")
        objs.append(_object(pc, work))
        decl += ["void peer_tau(double*, const double*, const double*, const double*, const double*);",
                 "void peer_regressor(double*, const double*, const double*, const double*);"]
    X = np.hstack(cols)

    def ptr(*names):
        return "; ".join(f"arg[{i}] = x + {off[nm]}" for i, nm in enumerate(names))

    cases = [("servogen inverse_dynamics (q, qd, qdd, pi)", f"{ptr('q', 'qd', 'qdd', 'pi')}; puma560_inverse_dynamics(arg, res, iw, w, 0)"),
             ("servogen inverse_dynamics_theta (q, qd, qdd, theta)", f"{ptr('q', 'qd', 'qdd', 'theta')}; puma560_inverse_dynamics_theta(arg, res, iw, w, 0)"),
             ("servogen regressor (6x42)", f"{ptr('q', 'qd', 'qdd')}; puma560_regressor(arg, res, iw, w, 0)"),
             ("servogen forward_dynamics (q, qd, tau, pi)", f"{ptr('q', 'qd', 'tau', 'pi')}; puma560_forward_dynamics(arg, res, iw, w, 0)"),
             ("servogen forward_dynamics_theta", f"{ptr('q', 'qd', 'tau', 'theta')}; puma560_forward_dynamics_theta(arg, res, iw, w, 0)")]
    if "tau_c" in peer:
        cases += [("SymPyBotics tau (q, dq, ddq, barycentric parms)",
                   f"peer_tau(out, x + {off['parms']}, x + {off['q']}, x + {off['qd']}, x + {off['qdd']})"),
                  ("SymPyBotics base regressor (6x42)",
                   f"peer_regressor(out, x + {off['q']}, x + {off['qd']}, x + {off['qdd']})")]
    times = c_loop(work, objs, "\n".join(decl), [c for _, c in cases], X)
    res["native"] = [{"case": nm, "t": t} for (nm, _), t in zip(cases, times)]
    # agreement of the peer's tau with servogen's at the same state
    if "tau_c" in peer:
        res["peer_ops"] = {"tau": peer_ops(peer["tau_code"], {}), "regressor": peer_ops(peer["regressor_code"], {})}
    res["ops"] = {k: int(m.manifest["functions"][k]["n_instructions"])
                  for k in ("inverse_dynamics", "inverse_dynamics_theta", "regressor", "forward_dynamics",
                            "forward_dynamics_theta")}
    res["arith"] = {k: arithmetic(m.casadi(k)) for k in res["ops"]}
    res["c_kB"] = (m.path / "puma560.c").stat().st_size / 1e3

    # a465_planar inverse dynamics beside four libm trig calls, same loop
    a = servogen.load("a465_planar", backend="casadi")
    t4 = work / "trig4.c"
    t4.write_text(TRIG4)
    qa, qda, qdda = rng.uniform(-np.pi, np.pi, (S, 2)), rng.normal(size=(S, 2)), rng.normal(size=(S, 2))
    Xa = np.hstack([qa, qda, qdda, np.tile(a.pi_nominal, (S, 1))])
    decl = ("int a465_planar_inverse_dynamics(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);\n"
            "void trig4(const double*, double*);")
    ta = c_loop(work, [_object(a.path / "a465_planar.c", work), _object(t4, work)], decl,
                [("arg[0] = x; arg[1] = x + 2; arg[2] = x + 4; arg[3] = x + 6; "
                 "a465_planar_inverse_dynamics(arg, res, iw, w, 0)"), "trig4(x, out)"], Xa)
    res["a465"] = {"inverse_dynamics": ta[0], "trig4": ta[1],
                   "ops": int(a.manifest["functions"]["inverse_dynamics"]["n_instructions"])}

    # forward dynamics from Python: servogen (compiled, fast()) beside Pinocchio's ABA
    res["fd_python"] = _fd_python(rng)
    return res


def _object(c_file, work):
    obj = Path(work) / (Path(c_file).stem + ".o")
    subprocess.run(["gcc", "-O3", "-fPIC", "-c", "-o", str(obj), str(c_file)], check=True)
    return obj


def dh_pinocchio(name):
    """Pinocchio model of a standard-DH preset: joint i's frame is link frame i-1 turned
    by the offset; the link inertia sits at Tz(d) Tx(a) Rx(alpha) from it."""
    import pinocchio as pin

    from servogen.robots import preset

    r = preset(name)

    def rot(axis, t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) if axis == "z" else \
            np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])

    model, parent, after = pin.Model(), 0, pin.SE3.Identity()
    for i, L in enumerate(r.links):
        I = np.array([[L.Ixx, L.Ixy, L.Ixz], [L.Ixy, L.Iyy, L.Iyz], [L.Ixz, L.Iyz, L.Izz]])
        jid = model.addJoint(parent, pin.JointModelRZ(), after * pin.SE3(rot("z", L.offset), np.zeros(3)), f"j{i + 1}")
        X = pin.SE3(rot("x", L.alpha), np.array([L.a, 0.0, L.d]))
        model.appendBodyToJoint(jid, X.act(pin.Inertia(L.m, np.array([L.cx, L.cy, L.cz]), I)), pin.SE3.Identity())
        parent, after = jid, X
    model.gravity.linear = np.array([0, 0, -r.g0])
    return model


def _fd_python(rng):
    import pinocchio as pin
    from run import spread

    import servogen

    m = servogen.load("puma560", backend="compiled")
    pm = dh_pinocchio("puma560")
    data = pm.createData()
    q, qd, tau = rng.uniform(-np.pi, np.pi, 6), rng.normal(size=6), rng.normal(size=6)
    f = m.fast("forward_dynamics")
    for dst, v in zip(f.inputs, (q, qd, tau, m.pi_nominal)):
        dst[:] = v
    ft = m.fast("forward_dynamics_theta")
    for dst, v in zip(ft.inputs, (q, qd, tau, m.theta_nominal)):
        dst[:] = v
    f()
    ref = pin.aba(pm, data, q, qd, tau)
    return {"servogen_fast": spread(f), "servogen_theta_fast": spread(ft),
            "servogen_fast_args": spread(lambda: f(q, qd, tau, m.pi_nominal)),
            "pinocchio_aba": spread(lambda: pin.aba(pm, data, q, qd, tau)),
            "agree": float(np.max(np.abs(f.outputs[0] - ref)))}
