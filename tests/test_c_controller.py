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
OK, SINGULAR, NONFINITE, OUT_OF_BOUNDS, WORKSPACE = 0, 1, 2, 3, 4
BAD_PARAMS, NONFINITE_RESULT, CLOCK, NOT_READY = 5, 6, 7, 8
MAX_CLOCK_GAP = 1000.0  # samples: the header's default


def _run(**overrides):
    """The scenario's set-up with the per-sample Python controller (the law graph,
    interpreted)."""
    from servogen.sim.run import make_run

    return make_run(SCENARIO, backend="casadi", compile=False, path="per-sample", **overrides)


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
                        ("zeta_1", ctypes.c_double), ("t_last", ctypes.c_double),
                        ("k", ctypes.c_long), ("ready", ctypes.c_ulong),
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
        self.status_string = getattr(self.lib, f"{self.name}_status_string")
        self.status_string.restype = ctypes.c_char_p
        self.status_string.argtypes = [ctypes.c_int]
        self.default = default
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

    def committed(self):
        """The bytes of what init and step may change on success (x, y_d, zeta_1, t_last,
        k, ready); x_next and the work vectors are scratch."""
        S, a = self.State, ctypes.addressof(self.s)
        end = S.ready.offset + S.ready.size
        return (ctypes.string_at(a + S.x.offset, S.x.size)
                + ctypes.string_at(a + S.y_d.offset, end - S.y_d.offset))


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
    for path in ("per-sample", "fused"):
        r = simulate(SCENARIO, duration=5.0, path=path, progress=False)
        s = r.signals
        assert r.status == "ok"
        assert d.shape[0] == s["t"].size == 5001
        assert np.array_equal(d[:, 0], s["t"])
        assert np.max(np.abs(d[:, 7:9] - s["tau"])) <= 1e-9
        assert np.max(np.abs(d[:, 1:3] - s["q"])) <= 1e-9
        assert np.max(np.abs(d[:, 5:7] - s["y_d"])) <= 1e-9
        assert np.max(np.abs(d[:, 9:] - s["theta_hat"])) <= 1e-9


FAULTS = r"""
#include <math.h>
#include <stdio.h>
#include "NAME_controller.h"
#include "NAME_plant.h"
/* the controller under the faults of issue 28, built with the sanitizers: prints statuses */
int main(void) {
    NAME_params prm = NAME_params_default();
    NAME_plant_params pp = NAME_plant_params_default();
    NAME_plant_state ps;
    NAME_state s = {0};
    double y[2], yb[2], q[2], tau[2];
    const double huge[] = {1e300, -1e300, 1e19, 4e9, -2147483648.0 * 1.6, 823549.7, 1e308};
    unsigned i;
    NAME_plant_reset(&ps, pp.q0, NULL);
    NAME_plant_image(&ps, &pp, y);
    printf("%d\n", NAME_step(&s, &prm, 0.0, ps.x, y, tau));
    if (NAME_init(&s, &prm, 0.0, ps.x, y) != UNAME_OK) return 1;
    for (i = 0; i < sizeof huge / sizeof huge[0]; ++i) {
        int st;
        q[0] = huge[i]; q[1] = ps.x[1];
        st = NAME_step(&s, &prm, 0.0, q, y, tau);      /* huge q_1: the kernels' sincos */
        printf("%d %d\n", st, isfinite(tau[0]) && isfinite(tau[1]));
        q[0] = ps.x[0]; q[1] = huge[i];
        st = NAME_step(&s, &prm, 0.0, q, y, tau);      /* huge q_2: the singularity test too */
        printf("%d %d\n", st, isfinite(tau[0]) && isfinite(tau[1]));
        NAME_init(&s, &prm, 0.0, ps.x, y);
    }
    yb[0] = 1e308; yb[1] = y[1];
    printf("%d\n", NAME_step(&s, &prm, 0.0, ps.x, yb, tau));
    printf("%d\n", NAME_init(&s, &prm, 0.0, ps.x, yb));
    printf("%d\n", NAME_step(&s, &prm, -1000.0, ps.x, y, tau));
    printf("%d\n", NAME_step(&s, &prm, 1e308, ps.x, y, tau));
    prm.K_p[0] = INFINITY;
    printf("%d\n", NAME_step(&s, &prm, 0.0, ps.x, y, tau));
    return 0;
}
"""


def _sanitize_flags(folder):
    """The Makefile's SANITIZE flags."""
    for line in (folder / "Makefile").read_text().splitlines():
        if line.startswith("SANITIZE ="):
            return line.split("=", 1)[1].split()
    raise AssertionError("no SANITIZE in the Makefile")


def test_harness_runs_clean_under_address_and_undefined_sanitizers(exported, tmp_path):
    """address, undefined and float-cast-overflow (not part of gcc's "undefined"): the
    closed loop, a huge DURATION, and the controller at huge q, y and t."""
    c = tmp_path / "c"
    shutil.copytree(exported.out, c, ignore=shutil.ignore_patterns("*.o", "*.a", "harness"))
    flags = _sanitize_flags(c)
    assert any("float-cast-overflow" in f and "address" in f and "undefined" in f for f in flags)
    proc = subprocess.run(["make", "--no-print-directory", "harness_sanitize", "CC=gcc"],
                          cwd=c, capture_output=True, text=True, check=False)
    if proc.returncode != 0 and "asan" in (proc.stdout + proc.stderr).lower():
        pytest.skip("the compiler cannot link the sanitizers here")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = subprocess.run(["./harness_sanitize", "2"], cwd=c, capture_output=True,
                         text=True, check=False)
    assert run.returncode == 0, run.stderr
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    assert len(run.stdout.splitlines()) == 1 + 2001
    for arg in ("1e19", "1e300", "", "-1e19"):  # (long)(1e19 / T) was undefined
        code, out, err = _harness(c, arg, exe="./harness_sanitize")
        assert code == 2 and out == "" and "runtime error" not in err, (arg, err)
    # the controller at huge inputs: the sincos kernel's reduction casted x 2/pi to int
    _check_faults(c, exported.name, [*flags, "-Wall", "-Wextra"])


def test_checks_without_sse2(exported, tmp_path):
    """The portable C path of the checks (and of the math kernels): same statuses, and the
    harness the same numbers."""
    c = tmp_path / "c"
    shutil.copytree(exported.out, c, ignore=shutil.ignore_patterns("*.o", "*.a", "harness"))
    _check_faults(c, exported.name, [*STRICT_CFLAGS.split(), "-U__SSE2__"])
    subprocess.run(["gcc", *STRICT_CFLAGS.split(), "-U__SSE2__", "-o", "harness", "harness.c",
                    f"{exported.name}_controller.c", f"{exported.name}_plant.c", "-lm"],
                   cwd=c, check=True)
    assert run_harness(c, 0.5) == run_harness(exported.out, 0.5)


def _check_faults(c, name, flags):
    (c / "faults.c").write_text(FAULTS.replace("UNAME", name.upper()).replace("NAME", name))
    subprocess.run(["gcc", *flags, "-o", "faults", "faults.c", f"{name}_controller.c",
                    f"{name}_plant.c", "-lm"], cwd=c, check=True)
    run = subprocess.run(["./faults"], cwd=c, capture_output=True, text=True, check=False)
    assert run.returncode == 0 and "runtime error" not in run.stderr, run.stderr
    rows = run.stdout.splitlines()
    assert int(rows[0]) == NOT_READY and len(rows) == 20
    pairs = [tuple(int(v) for v in r.split()) for r in rows[1:15]]
    assert all(fin == 1 for _, fin in pairs), pairs  # tau finite whatever the status
    assert all(st in (OK, OUT_OF_BOUNDS, SINGULAR, NONFINITE_RESULT) for st, _ in pairs), pairs
    assert [int(v) for v in rows[15:20]] == [NONFINITE_RESULT, NONFINITE_RESULT, CLOCK, CLOCK,
                                            BAD_PARAMS]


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
    configuration moves to q2 = -delta, as in control/singularity.py."""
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


# ------------------------------------------------------------------------------ faults
def _gains_reject(name, value):
    from servogen.errors import GainsError
    from servogen.control.gains import Gains

    def check():
        with pytest.raises(GainsError):
            Gains(**{name: value})
    return check


def _T_rejects(value):
    from servogen.errors import GainsError
    from servogen.control.gains import check_sample_time

    def check():
        with pytest.raises(GainsError):
            check_sample_time(value)
    return check


def _bounds_reject(field, value):
    """Bounds with ``field`` set to ``value`` (the exported params' bounds otherwise)."""
    from servogen.errors import BoundsError
    from servogen.control.bounds import Bounds

    def check(lib):
        b = {k: lib.params[_param_offset(lib, f"theta_{k}")].copy() for k in "LluU"}
        b[field[-1]][0] = value
        mid = 0.5 * (b["l"] + b["u"])
        with pytest.raises(BoundsError):
            Bounds(L=b["L"], l=b["l"], m=mid, M=mid, u=b["u"], U=b["U"])
    return check


def _camera_rejects(index, value):
    from servogen.camera_layout import CAMERA_NAMES, camera_problem

    def check(lib):
        cam = lib.params[_param_offset(lib, "cam")].tolist()
        cam[index] = value
        assert camera_problem(dict(zip(CAMERA_NAMES, cam)))
    return check


BAD = [  # field, index, value, the Python side's check that refuses it too (or None)
    ("T", 0, 0.0, _T_rejects(0.0)), ("T", 0, -1e-3, _T_rejects(-1e-3)),
    ("T", 0, math.nan, _T_rejects(math.nan)), ("T", 0, math.inf, _T_rejects(math.inf)),
    ("singular_tol", 0, 1.0, None), ("singular_tol", 0, -0.01, None),
    ("singular_offset", 0, math.inf, None),
    ("K_p", 0, math.inf, _gains_reject("K_p", math.inf)), ("K_p", 1, 0.0, _gains_reject("K_p", 0.0)),
    ("Lambda_z", 1, -1.0, _gains_reject("Lambda_z", -1.0)),
    ("Lambda_y", 0, math.nan, _gains_reject("Lambda_y", math.nan)),
    ("K_beta", 0, 0.0, _gains_reject("K_beta", 0.0)), ("K_gamma", 1, -2.0, _gains_reject("K_gamma", -2.0)),
    ("k_d", 0, -1.0, _gains_reject("k_d", -1.0)), ("k", 0, 0.0, _gains_reject("k", 0.0)),
    ("lambda_f", 0, -20.0, _gains_reject("lambda_f", -20.0)),
    ("forgetting", 0, 0.0, _gains_reject("forgetting", 0.0)),
    ("zeta_0", 0, 0.0, _gains_reject("zeta_0", 0.0)), ("zeta_2", 0, -1.0, _gains_reject("zeta_2", -1.0)),
    ("alpha_1", 0, 2.0, _gains_reject("alpha_1", 2.0)), ("alpha_2", 0, 0.0, _gains_reject("alpha_2", 0.0)),
    ("eps_1", 0, 0.0, _gains_reject("eps_1", 0.0)), ("eps_2", 0, -1.0, _gains_reject("eps_2", -1.0)),
    ("Gamma", 3, 0.0, _gains_reject("Gamma", 0.0)), ("rho", 2, 1.0, _gains_reject("rho", 1.0)),
    ("theta_l", 0, -1e9, _bounds_reject("theta_l", -1e9)),  # below L
    ("theta_u", 0, 1e9, _bounds_reject("theta_u", 1e9)),  # above U
    ("theta_L", 0, math.nan, _bounds_reject("theta_L", math.nan)),
    ("theta_hat0", 1, math.inf, None),
    ("cam", 0, 0.0, _camera_rejects(0, 0.0)), ("cam", 1, -0.008, _camera_rejects(1, -0.008)),
    ("cam", 2, 0.008, _camera_rejects(2, 0.008)), ("cam", 3, math.nan, _camera_rejects(3, math.nan)),
    ("traj_center", 1, math.inf, None), ("traj_radius", 0, 0.0, None),
    ("traj_omega", 0, math.nan, None),
]


@pytest.mark.parametrize("field, index, value, python", BAD,
                         ids=[f"{f}[{i}]={v}" for f, i, v, _ in BAD])
def test_bad_params_are_refused_by_init_and_step(lib, recorded, field, index, value, python):
    """Every params field is checked (finite, and the range the Python side requires):
    init and step refuse with BAD_PARAMS, tau = 0 and the state unchanged; a fresh state
    that init refused stays unusable."""
    if python is not None:  # the C rule is the Python rule
        python(lib) if python.__code__.co_argcount else python()
    q0, y0 = recorded["q"][0], recorded["y"][0]
    sl = _param_offset(lib, field)
    try:
        ctypes.memset(ctypes.byref(lib.s), 0, ctypes.sizeof(lib.s))  # a fresh (static) state
        lib.params[sl.start + index] = value
        assert lib.init(0.0, q0, y0) == BAD_PARAMS
        assert lib.s.ready == 0 and not lib.x.any()
        lib.tau[:] = 7.0
        assert lib.step(0.0, q0, y0) == NOT_READY and np.array_equal(lib.tau, [0.0, 0.0])
        lib.prm = lib.default()
        assert lib.init(0.0, q0, y0) == OK
        before = lib.committed()
        lib.params[sl.start + index] = value  # changed between steps
        lib.tau[:] = 7.0
        assert lib.step(0.0, q0, y0) == BAD_PARAMS
        assert np.array_equal(lib.tau, [0.0, 0.0]) and lib.committed() == before
        assert lib.init(0.0, recorded["q"][5], recorded["y"][5]) == BAD_PARAMS
        assert lib.committed() == before
    finally:
        lib.prm = lib.default()


def test_params_on_the_edge_of_their_range_are_accepted(lib, recorded):
    q0, y0 = recorded["q"][0], recorded["y"][0]
    try:
        for field, v in (("k_d", 0.0), ("singular_tol", 0.0), ("traj_omega", 0.0),
                         ("alpha_1", 2.0000001), ("singular_offset", -0.3)):
            lib.prm = lib.default()
            lib.params[_param_offset(lib, field)] = v
            assert lib.init(0.0, q0, y0) == OK, field
            assert lib.step(0.0, q0, y0) == OK, field
    finally:
        lib.prm = lib.default()


def test_bounds_must_be_strictly_ordered_for_the_adaptive_law_only(lib, recorded):
    """The non-adaptive law's bounds (-1e300, -1e300, 1e300, 1e300: never read by the law)
    pass its checks (its harness runs: test_harness_equals_python_run_for_other_cameras_and_laws);
    the adaptive law needs L < l < u < U, as control/bounds.py."""
    from servogen.deploy.generator import param_checks, param_fields

    run = _run(duration=0.1, law="nonadaptive")
    c, md = param_checks(param_fields(run.controller.config, run.trajectory), False)
    assert "nonneg = min2(nonneg, p->theta_l[0] - p->theta_L[0]);" in c
    assert "min2(pos" in c and "p->theta_u[0] - p->theta_l[0]);" in c and "theta_L <= theta_l" in md
    q0, y0 = recorded["q"][0], recorded["y"][0]
    for lo, hi in (("theta_L", "theta_l"), ("theta_l", "theta_u"), ("theta_u", "theta_U")):
        try:
            lib.params[_param_offset(lib, hi).start + 4] = lib.params[_param_offset(lib, lo).start + 4]
            assert lib.init(0.0, q0, y0) == BAD_PARAMS, (lo, hi)
            lib.params[_param_offset(lib, hi).start + 4] = np.nextafter(
                lib.params[_param_offset(lib, lo).start + 4], np.inf)  # one ulp above: ordered
            assert lib.init(0.0, q0, y0) == OK, (lo, hi)
        finally:
            lib.prm = lib.default()


def test_step_before_init_is_refused(lib, recorded):
    ctypes.memset(ctypes.byref(lib.s), 0, ctypes.sizeof(lib.s))
    lib.tau[:] = 7.0
    assert lib.step(0.0, recorded["q"][0], recorded["y"][0]) == NOT_READY
    assert np.array_equal(lib.tau, [0.0, 0.0]) and not lib.x.any() and lib.s.k == 0
    codes = {lib.status_string(c).decode() for c in range(9)}
    assert len(codes) == 9 and "unknown status" not in codes
    assert lib.status_string(9).decode() == "unknown status"


def test_extreme_finite_inputs_leave_tau_zero_and_the_state(lib, recorded):
    """The issue's cases: y = 1e308 gave status 3 with a NaN torque and a NaN state;
    init(y0 = 1e308) gave OK with a NaN state."""
    q, y, t = recorded["q"][10], recorded["y"][10], recorded["t"][10]
    assert lib.init(0.0, recorded["q"][0], recorded["y"][0]) == OK
    lib.x[:] = recorded["x"][10]
    before = lib.committed()
    for bad in ([1e308, y[1]], [y[0], -1e308]):
        lib.tau[:] = 7.0
        assert lib.step(t, q, bad) == NONFINITE_RESULT
        assert np.array_equal(lib.tau, [0.0, 0.0]) and lib.committed() == before
    # the state really is the one before: the next step is the Python controller's
    assert lib.step(t, q, y) == OK
    assert np.all(np.abs(lib.tau - recorded["tau"][10]) <= 1e-12 * np.maximum(1, np.abs(recorded["tau"][10])))
    before = lib.committed()
    assert lib.init(0.0, recorded["q"][0], [1e308, recorded["y"][0][1]]) == NONFINITE_RESULT
    assert lib.committed() == before
    # a huge joint angle: sin/cos of it through libm, a finite torque (or a refusal), no UB
    st = lib.step(t + 1e-3, [q[0], 1e300], y)
    assert st in (OK, OUT_OF_BOUNDS, SINGULAR, NONFINITE_RESULT) and np.all(np.isfinite(lib.tau))


def test_clock_going_back_or_jumping_is_refused(lib, recorded):
    q, y, T = recorded["q"][0], recorded["y"][0], lib.params[_param_offset(lib, "T")][0]
    assert lib.init(0.0, q, y) == OK
    before = lib.committed()
    for t in (-1000.0, -1e-12, MAX_CLOCK_GAP * T * 1.5, 1e308):
        lib.tau[:] = 7.0
        assert lib.step(t, q, y) == CLOCK, t
        assert np.array_equal(lib.tau, [0.0, 0.0]) and lib.committed() == before
    assert lib.step(0.0, q, y) == OK and lib.s.t_last == 0.0
    assert lib.step(0.0, q, y) == OK  # the same t again: not backwards
    assert lib.step(0.5 * MAX_CLOCK_GAP * T, q, y) == OK  # samples skipped, within the gap
    assert lib.s.t_last == 0.5 * MAX_CLOCK_GAP * T
    assert lib.step(0.5 * MAX_CLOCK_GAP * T - T, q, y) == CLOCK
    # after a refused step the next sample is fine
    assert lib.step(0.5 * MAX_CLOCK_GAP * T + T, q, y) == OK and lib.s.k == 4


@pytest.mark.parametrize("args", [[""], ["abc"], ["5s"], [" "], ["inf"], ["nan"], ["-1"],
                                  ["0"], ["-0"], ["1e19"], ["1e400"], ["1", "2"]])
def test_harness_rejects_bad_arguments(exported, args):
    code, out, err = _harness(exported.out, *args)
    assert code == 2, (args, code, out[:200])
    assert out == ""
    assert len(err.splitlines()) == 1 and err.startswith("harness: ")


def test_harness_duration_cap_is_checked_before_the_cast(exported):
    """1e8 samples is the cap: just above it is refused, with no run."""
    T = float(exported.values["plant_T"])
    code, out, err = _harness(exported.out, repr(1.0000001e8 * T))
    assert code == 2 and out == "" and "HARNESS_MAX_SAMPLES" in err
    code, out, err = _harness(exported.out, repr(2.5 * T))
    assert code == 0 and len(out.splitlines()) == 1 + 3 and err == ""  # round(2.5) = 2


def _harness(folder, *args, exe="./harness"):
    """``./harness ARGS``: exit code, stdout (its first 64 kB: a harness that accepts a huge
    DURATION is killed there, not left to run for hours) and stderr."""
    proc = subprocess.Popen([exe, *args], cwd=folder, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    out = proc.stdout.read(65536)
    if len(out) == 65536:
        proc.kill()
    _, err = proc.communicate(timeout=120)
    return proc.returncode, out.decode(), err.decode()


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
    r = simulate(scenario, duration=2.0, path="per-sample", progress=False, **overrides)
    s = r.signals
    assert r.status == "ok" and d.shape[0] == s["t"].size == 2001
    assert np.max(np.abs(d[:, 7:9] - s["tau"])) <= 1e-9
    assert np.max(np.abs(d[:, 3:5] - s["y"])) <= 1e-9
    assert np.max(np.abs(d[:, 9:] - s["theta_hat"])) <= 1e-9
    assert np.max(np.abs(d[:, 7:9])) > 0.1  # a loop that does something
