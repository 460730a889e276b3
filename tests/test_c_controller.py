"""The exported C controller (servogen export-controller): compiles warning-free, equals
the Python controller (the same law graph) sample by sample, the harness reproduces the Python
closed loop, status codes, sanitizers, two controllers in one program, the CLI."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

from servogen.deploy.build import STRICT_CFLAGS, make, run_harness
from servogen.deploy.generator import export_controller

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                                reason="needs gcc and make")

SCENARIO = "paper-circle"
OK, SINGULAR, NONFINITE, OUT_OF_BOUNDS = 0, 1, 2, 3


def _run(**overrides):
    """The scenario's set-up with the per-sample Python controller (the law graph,
    interpreted)."""
    from servogen.sim.run import make_run

    return make_run(SCENARIO, backend="casadi", compile=False, path="runtime", **overrides)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("ccontroller") / "a465"
    rep = export_controller(SCENARIO, out)
    make(out, "all", cflags=STRICT_CFLAGS, cc="gcc")
    return rep


class Lib:
    """ctypes view of a shared build of ``<name>_controller.c``, its structs mirrored
    from the generation-time layout (the header's)."""

    def __init__(self, rep, so):
        v = rep.values
        self.name, self.p, self.nx, self.npar = rep.name, rep.p, v["n_x"], v["n_params"]
        law = ctypes.c_double * self.nx

        class State(ctypes.Structure):
            _fields_ = [("x", law), ("x_next", law), ("y_d", ctypes.c_double * 2),
                        ("zeta_1", ctypes.c_double), ("k", ctypes.c_long),
                        ("arg", ctypes.c_void_p * v["sz_arg"]),
                        ("res", ctypes.c_void_p * v["sz_res"]),
                        ("iw", ctypes.c_longlong * v["sz_iw"]),
                        ("w", ctypes.c_double * v["sz_w"])]

        class Params(ctypes.Structure):
            _fields_ = [("v", ctypes.c_double * self.npar)]

        self.State, self.Params = State, Params
        self.lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        for fn in ("init", "step"):
            f = getattr(self.lib, f"{self.name}_{fn}")
            f.restype = ctypes.c_int
            f.argtypes = ([ctypes.POINTER(State), ctypes.POINTER(Params), ctypes.c_double, dp,
                           dp] + ([dp] if fn == "step" else []))
        default = getattr(self.lib, f"{self.name}_params_default")
        default.restype = Params
        self.prm = default()
        self.s = State()
        self.tau = np.zeros(2)

    def init(self, t0, q0, y0):
        q0, y0 = _arr(q0), _arr(y0)
        return getattr(self.lib, f"{self.name}_init")(
            ctypes.byref(self.s), ctypes.byref(self.prm), float(t0), _ptr(q0), _ptr(y0))

    def step(self, t, q, y):
        q, y = _arr(q), _arr(y)
        return getattr(self.lib, f"{self.name}_step")(
            ctypes.byref(self.s), ctypes.byref(self.prm), float(t), _ptr(q), _ptr(y),
            _ptr(self.tau))

    @property
    def x(self):
        return np.ctypeslib.as_array(self.s.x)

    @property
    def params(self):
        return np.ctypeslib.as_array(self.prm.v)


def _arr(a):
    return np.array(a, dtype=float)  # a fresh contiguous copy, alive in the caller


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@pytest.fixture(scope="module")
def lib(exported, tmp_path_factory):
    d = tmp_path_factory.mktemp("so")
    so = d / f"lib{exported.name}_controller.so"
    src = exported.out / f"{exported.name}_controller.c"
    subprocess.run(["gcc", *STRICT_CFLAGS.split(), "-shared", "-fPIC", "-o", str(so), str(src),
                    "-lm"], check=True)
    return Lib(exported, so)


@pytest.fixture(scope="module")
def recorded():
    """A 1 s closed loop of the Python controller: per sample the inputs, the state before
    and after, tau, y_d and zeta_1."""
    run = _run(duration=1.0)
    ctrl, plant, T = run.controller, run.plant, run.T
    plant.reset(run.q0)
    y = plant.image()
    ctrl.reset(0.0, plant.q.copy(), y)
    rec = {k: [] for k in ("t", "q", "y", "x", "x_next", "tau", "aux")}
    x0 = ctrl.x.copy()
    for k in range(round(1.0 / T) + 1):
        t = k * T
        y = plant.image()
        rec["t"].append(t)
        rec["q"].append(plant.q.copy())
        rec["y"].append(y)
        rec["x"].append(ctrl.x.copy())
        tau = ctrl.step(t, plant.q.copy(), y).copy()
        rec["tau"].append(tau)
        rec["x_next"].append(ctrl.x.copy())
        rec["aux"].append(np.r_[ctrl.y_d, ctrl.zeta_1])
        plant.step(t, tau)
    out = {k: np.array(v) for k, v in rec.items()}
    out["x0"] = x0
    return out


def _close(a, b, tol):
    a, b = np.asarray(a), np.asarray(b)
    return np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b)))


# ------------------------------------------------------------------------------ build
def test_exported_folder_is_self_contained(exported):
    names = sorted(p.name for p in exported.out.iterdir() if p.is_file())
    for f in (f"{exported.name}_controller.h", f"{exported.name}_controller.c",
              f"{exported.name}_plant.c", "harness.c", "Makefile", "CMakeLists.txt",
              "README.md", f"lib{exported.name}_controller.a", "harness"):
        assert f in names
    src = (exported.out / f"{exported.name}_controller.c").read_text()
    assert "malloc" not in src and "calloc" not in src and "#include <stdlib.h>" not in src
    # every CasADi entry point and helper of the kernels is static; no mutable globals
    obj = exported.out / f"{exported.name}_controller.o"
    syms = [ln.split() for ln in subprocess.run(["nm", "-P", str(obj)], capture_output=True,
                                                 text=True, check=True).stdout.splitlines()]
    public = sorted(name for name, kind, *_ in syms if kind in "TDBRC")
    assert public == sorted(f"{exported.name}_{f}" for f in
                            ("init", "step", "params_default", "status_string")), public
    writable = [name for name, kind, *_ in syms if kind in "DdBbC"]
    assert not writable, writable


def test_export_is_deterministic(exported, tmp_path):
    rep = export_controller(SCENARIO, tmp_path / "again")
    for f in rep.files:
        assert f.read_bytes() == (exported.out / f.name).read_bytes(), f.name


@pytest.mark.skipif(shutil.which("clang") is None, reason="clang not installed")
def test_compiles_warning_free_with_clang(exported, tmp_path):
    shutil.copytree(exported.out, tmp_path / "c", ignore=shutil.ignore_patterns("*.o", "*.a",
                                                                               "harness"))
    make(tmp_path / "c", "all", cflags=STRICT_CFLAGS, cc="clang")


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_cmake_builds_library_and_harness(exported, tmp_path):
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(exported.out), "-B", str(b)], check=True,
                   capture_output=True)
    subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True)
    out = subprocess.run([str(b / "harness"), "0.01"], check=True, capture_output=True,
                         text=True).stdout
    assert len(out.splitlines()) == 1 + 11


# ------------------------------------------------------------------------------ numbers
def test_init_equals_python_reset(lib, recorded):
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    assert _close(lib.x, recorded["x0"], 1e-15)


def test_step_equals_python_controller_sample_by_sample(lib, recorded):
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    n = len(recorded["t"])
    worst = 0.0
    for k in range(n):
        lib.x[:] = recorded["x"][k]  # the Python state before this sample
        st = lib.step(recorded["t"][k], recorded["q"][k], recorded["y"][k])
        assert st == OK, (k, st)
        for got, want in ((lib.tau, recorded["tau"][k]), (lib.x, recorded["x_next"][k]),
                          (np.r_[lib.s.y_d[0], lib.s.y_d[1], lib.s.zeta_1], recorded["aux"][k])):
            err = np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want)))
            worst = max(worst, err)
            assert err <= 1e-12, (k, got, want)
    assert n == 1001


def test_free_running_c_step_tracks_python(lib, recorded):
    """Without re-seeding the state: C and Python stay together over the whole run."""
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    for k in range(len(recorded["t"])):
        assert lib.step(recorded["t"][k], recorded["q"][k], recorded["y"][k]) == OK
        assert _close(lib.tau, recorded["tau"][k], 1e-10), k
    assert _close(lib.x, recorded["x_next"][-1], 1e-10)


def test_parameters_are_read_at_run_time(lib, recorded):
    """Changed parameters change the step as the Python controller built with them does."""
    from servogen.deploy.generator import offsets, param_fields

    k = 50
    q, y, t, x = recorded["q"][k], recorded["y"][k], recorded["t"][k], recorded["x"][k]
    base = lib.params.copy()
    changes = {"K_p": [0.2, 0.1], "T": 2e-3, "lambda_f": 35.0, "forgetting": 3.0,
               "Gamma": 700.0}
    gains = {key: v for key, v in changes.items() if key != "T"}
    run = _run(duration=1.0, T=changes["T"], gains=gains)
    ctrl = run.controller
    off, _ = offsets(param_fields(ctrl.config, run.trajectory))
    try:
        assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
        for key, v in changes.items():
            lib.params[off[key]] = v
        lib.x[:] = x
        assert lib.step(t, q, y) == OK
        ctrl.reset(0.0, recorded["q"][0], recorded["y"][0])
        ctrl.x[:] = x
        want = ctrl.step(t, q, y)
        assert _close(lib.tau, want, 1e-12) and _close(lib.x, ctrl.x, 1e-12)
        assert not _close(lib.tau, recorded["tau"][k], 1e-6)
    finally:
        lib.params[:] = base


def test_harness_equals_python_run_over_5s(exported):
    from servogen.sim.simulation import simulate

    csv = run_harness(exported.out, 5.0)
    lines = csv.splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    assert header == (["t", "q_1", "q_2", "y_1", "y_2", "y_d_1", "y_d_2", "tau_1", "tau_2"]
                      + [f"theta_hat_{i + 1}" for i in range(exported.p)])
    d = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    for path in ("runtime", "fused"):
        r = simulate(SCENARIO, duration=5.0, path=path, progress=False)
        s = r.signals
        assert r.status == "ok"
        assert d.shape[0] == s["t"].size == 5001
        assert np.array_equal(d[:, 0], s["t"])
        assert np.max(np.abs(d[:, 7:9] - s["tau"])) <= 1e-9
        assert np.max(np.abs(d[:, 1:3] - s["q"])) <= 1e-9
        assert np.max(np.abs(d[:, 5:7] - s["y_d"])) <= 1e-9
        assert np.max(np.abs(d[:, 9:] - s["theta_hat"])) <= 1e-9


def test_harness_runs_clean_under_address_and_undefined_sanitizers(exported, tmp_path):
    shutil.copytree(exported.out, tmp_path / "c", ignore=shutil.ignore_patterns("*.o", "*.a",
                                                                               "harness"))
    proc = subprocess.run(["make", "--no-print-directory", "harness_sanitize", "CC=gcc"],
                          cwd=tmp_path / "c", capture_output=True, text=True, check=False)
    if proc.returncode != 0 and "asan" in (proc.stdout + proc.stderr).lower():
        pytest.skip("the compiler cannot link the sanitizers here")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = subprocess.run(["./harness_sanitize", "2"], cwd=tmp_path / "c", capture_output=True,
                         text=True, check=False)
    assert run.returncode == 0, run.stderr
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    assert len(run.stdout.splitlines()) == 1 + 2001


# ------------------------------------------------------------------------------ status
def test_init_status_for_bad_inputs(lib, recorded):
    q0, y0 = recorded["q"][0], recorded["y"][0]
    nan = float("nan")
    assert lib.init(0.0, [nan, q0[1]], y0) == NONFINITE
    assert lib.init(0.0, q0, [y0[0], nan]) == NONFINITE
    assert lib.init(float("inf"), q0, y0) == NONFINITE
    assert lib.init(0.0, [q0[0], 0.0], y0) == SINGULAR  # stretched arm
    assert lib.init(0.0, [q0[0], math.pi], y0) == SINGULAR  # folded arm
    assert lib.init(0.0, q0, y0) == OK


def test_singular_status_follows_the_target_offset(lib, recorded):
    """det J = l1 r sin(q2 + delta): with the target off the link's axis the singular
    configuration moves to q2 = -delta, as in runtime/singularity.py."""
    from servogen.deploy.generator import offsets, param_fields

    run = _run(duration=0.1)
    off, _ = offsets(param_fields(run.controller.config, run.trajectory))
    q0, y0 = recorded["q"][0], recorded["y"][0]
    assert lib.params[off["singular_offset"]] == pytest.approx(run.controller.singular_offset)
    saved = lib.params[off["singular_offset"]].copy()
    try:
        lib.params[off["singular_offset"]] = 0.3
        assert lib.init(0.0, [q0[0], -0.3], y0) == SINGULAR  # sin(q2 + delta) = 0
        assert lib.init(0.0, [q0[0], 0.0], y0) == OK  # |sin(0.3)| well above singular_tol
    finally:
        lib.params[off["singular_offset"]] = saved


def test_step_status_for_bad_inputs_leaves_state(lib, recorded):
    q, y, t = recorded["q"][10], recorded["y"][10], recorded["t"][10]
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    lib.x[:] = recorded["x"][10]
    before = lib.x.copy()
    lib.tau[:] = 7.0
    assert lib.step(t, [q[0], float("nan")], y) == NONFINITE
    assert np.array_equal(lib.tau, [0.0, 0.0]) and np.array_equal(lib.x, before)
    assert lib.step(t, q, [float("inf"), y[1]]) == NONFINITE
    assert lib.step(float("nan"), q, y) == NONFINITE
    assert np.array_equal(lib.x, before) and lib.s.k == 0
    lib.tau[:] = 7.0
    assert lib.step(t, [q[0], 0.01], y) == SINGULAR  # |sin q2| < 0.02
    assert np.array_equal(lib.tau, [0.0, 0.0]) and np.array_equal(lib.x, before)
    assert lib.step(t, q, y) == OK and lib.s.k == 1


def test_step_status_when_theta_hat_leaves_outer_bounds(lib, recorded):
    from servogen.deploy.generator import law_state_fields, offsets

    off, _ = offsets(law_state_fields(lib.p))
    q, y, t = recorded["q"][10], recorded["y"][10], recorded["t"][10]
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    lib.x[:] = recorded["x"][10]
    U = lib.params[_param_offset(lib, "theta_U")]
    th = lib.x[off["theta_hat"]]
    th[2] = 1.5 * U[2]
    assert lib.step(t, q, y) == OUT_OF_BOUNDS
    assert np.all(np.isfinite(lib.tau)) and lib.s.k == 1  # tau written, state advanced
    lib.x[:] = recorded["x"][10]
    assert lib.step(t, q, y) == OK


def _param_offset(lib, name):
    from servogen.deploy.generator import offsets, param_fields

    run = _run(duration=1.0)
    off, _ = offsets(param_fields(run.controller.config, run.trajectory))
    return off[name]


# ------------------------------------------------------------------------------ linking
TWO = r"""
#include <math.h>
#include <stdio.h>
#include "ca_controller.h"
#include "ca_plant.h"
#include "cb_controller.h"
#include "cb_plant.h"
int main(void) {
    ca_params pa = ca_params_default(); ca_plant_params qa = ca_plant_params_default();
    cb_params pb = cb_params_default(); cb_plant_params qb = cb_plant_params_default();
    ca_state sa; cb_state sb; ca_plant_state xa; cb_plant_state xb;
    double ya[2], yb[2], ta[2], tb[2];
    long k;
    ca_plant_reset(&xa, qa.q0, NULL); cb_plant_reset(&xb, qb.q0, NULL);
    ca_plant_image(&xa, &qa, ya); cb_plant_image(&xb, &qb, yb);
    if (ca_init(&sa, &pa, 0.0, xa.x, ya) || cb_init(&sb, &pb, 0.0, xb.x, yb)) return 1;
    for (k = 0; k <= 100; ++k) {
        double t = (double)k * pa.T;
        if (k) { ca_plant_image(&xa, &qa, ya); cb_plant_image(&xb, &qb, yb); }
        if (ca_step(&sa, &pa, t, xa.x, ya, ta) || cb_step(&sb, &pb, t, xb.x, yb, tb)) return 1;
        printf("%.17g,%.17g,%.17g,%.17g\n", ta[0], ta[1], tb[0], tb[1]);
        ca_plant_step(&xa, &qa, ta); cb_plant_step(&xb, &qb, tb);
    }
    return 0;
}
"""


def test_two_exported_controllers_link_into_one_program(tmp_path):
    a = export_controller(SCENARIO, tmp_path / "a", name="ca")
    b = export_controller(SCENARIO, tmp_path / "b", name="cb", law="nonadaptive")
    (tmp_path / "two.c").write_text(TWO)
    exe = tmp_path / "two"
    srcs = [str(a.out / "ca_controller.c"), str(a.out / "ca_plant.c"),
            str(b.out / "cb_controller.c"), str(b.out / "cb_plant.c")]
    subprocess.run(["gcc", *STRICT_CFLAGS.split(), "-I", str(a.out), "-I", str(b.out), "-o",
                    str(exe), str(tmp_path / "two.c"), *srcs, "-lm"], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    d = np.array([[float(v) for v in ln.split(",")] for ln in out.splitlines()])
    # each controller is the one its harness runs
    for rep, cols in ((a, slice(0, 2)), (b, slice(2, 4))):
        make(rep.out, "harness", cflags=STRICT_CFLAGS, cc="gcc")
        h = np.array([[float(v) for v in ln.split(",")]
                      for ln in run_harness(rep.out, 0.1).splitlines()[1:]])
        assert np.array_equal(d[:, cols], h[:, 7:9])
    assert not np.allclose(d[:, 0:2], d[:, 2:4])  # two different laws


# ------------------------------------------------------------------------------ CLI
def test_cli_exports_and_reports_bad_input(tmp_path, capsys):
    from servogen.cli import main

    assert main(["export-controller", SCENARIO, "--out", str(tmp_path / "x"), "--name",
                 "my_arm"]) == 0
    assert (tmp_path / "x" / "my_arm_controller.h").is_file()
    assert main(["export-controller", "no-such-scenario", "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "no-such-scenario" in err and "Traceback" not in err


def test_only_circle_trajectories_are_exported(tmp_path):
    from servogen.errors import ScenarioError
    from servogen.sim.scenarios import load_scenario

    data = load_scenario(SCENARIO).data
    data["trajectory"] = {"kind": "quintic", "y_f": [300.0, 200.0], "t_f": 5.0,
                          "y_start": [265.0, 125.0]}
    with pytest.raises(ScenarioError, match="Quintic"):
        export_controller(data, tmp_path / "q")


def test_measure_writes_the_cost_into_the_readme(exported, tmp_path):
    from servogen.deploy.build import measured_text, run_bench
    from servogen.deploy.generator import NOT_MEASURED, write_measured

    assert NOT_MEASURED in (exported.out / "README.md").read_text()
    shutil.copytree(exported.out, tmp_path / "c", ignore=shutil.ignore_patterns("*.o", "*.a",
                                                                               "harness"))
    res = run_bench(tmp_path / "c", samples=200, repeats=1)
    assert res["controller_step_ns"][0] > 0 and res["plant_step_ns"][0] > 0
    rep = type(exported)(tmp_path / "c", exported.name, exported.files, exported.p,
                         exported.n, exported.values)
    write_measured(rep, measured_text(res))
    text = (tmp_path / "c" / "README.md").read_text()
    assert NOT_MEASURED not in text and "| `_step` (controller) |" in text
    assert res["cflags"] in text


@pytest.mark.parametrize("scenario, overrides", [
    ("paper-circle-misaligned", {}),  # phi = 45 deg, phi' = phi - 0.5 rad: R_phi' and cam
    ("paper-circle", {"law": "nonadaptive"}),
])
def test_harness_equals_python_run_for_other_cameras_and_laws(tmp_path, scenario, overrides):
    from servogen.sim.simulation import simulate

    rep = export_controller(scenario, tmp_path / "c", **overrides)
    make(rep.out, "harness", cflags=STRICT_CFLAGS, cc="gcc")
    d = np.array([[float(v) for v in ln.split(",")]
                  for ln in run_harness(rep.out, 2.0).splitlines()[1:]])
    r = simulate(scenario, duration=2.0, path="runtime", progress=False, **overrides)
    s = r.signals
    assert r.status == "ok" and d.shape[0] == s["t"].size == 2001
    assert np.max(np.abs(d[:, 7:9] - s["tau"])) <= 1e-9
    assert np.max(np.abs(d[:, 3:5] - s["y"])) <= 1e-9
    assert np.max(np.abs(d[:, 9:] - s["theta_hat"])) <= 1e-9
    assert np.max(np.abs(d[:, 7:9])) > 0.1  # a loop that does something
