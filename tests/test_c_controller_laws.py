"""`servogen export-controller` for the declared laws (deploy/declared_law.py): for every
packaged law scenario, the exported step equals the law's Python step sample by sample
(bit for bit with libm's sin/cos, 1e-12 with servogen's inline ones), init equals the
law's initial state, the harness equals the fused Python loop, the params struct is the
law's parameter layout with the scenario's values (the reference too: changed in C, it
changes the step as a scenario with those values does), the law's pydantic ranges are
checked at run time; a law/robot mismatch is one line and exit 2 before any kernel is
built."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys

import numpy as np
import pytest

from servogen.deploy.build import STRICT_CFLAGS, make, run_harness
from servogen.deploy.generator import export_controller

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                                reason="needs gcc and make")

OK, NONFINITE, THETA_OUT_OF_BOUNDS, BAD_PARAMS, CLOCK, NOT_READY = 0, 2, 3, 5, 7, 8
SCENARIOS = [
    "pelican-pd-gravity",  # 2 joints, stateless, joint_sines: the fast case
    "a465-kelly-1996",     # image point reference, measures q, qd and y
    pytest.param("puma560-computed-torque", marks=pytest.mark.slow),
    pytest.param("puma560-slotine-li", marks=pytest.mark.slow),  # adaptive, torque limits
]


def _law_run(scenario, **overrides):
    from servogen.sim.law_scenario import LawScenario, make_law_run
    from servogen.sim.scenarios import load_scenario

    sc = scenario if isinstance(scenario, (dict, LawScenario)) else load_scenario(scenario)
    if isinstance(sc, dict):
        sc = LawScenario(sc)
    return make_law_run(sc, **overrides)


def _arr(a):
    return np.array(a, dtype=float)


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class Lib:
    """ctypes view of a shared build of a declared law's ``<name>_controller.c``, its
    structs mirrored from the generation-time layout."""

    def __init__(self, rep, so, measures):
        v = rep.values
        self.name, self.nx, self.npar, self.n_aux = rep.name, v["n_x"], v["n_params"], v["n_aux"]
        self.n, self.measures = rep.n, measures
        law = ctypes.c_double * self.nx

        class State(ctypes.Structure):
            _fields_ = [("x", law), ("x_next", law), ("ref", ctypes.c_double * self.n_aux),
                        ("t_last", ctypes.c_double), ("k", ctypes.c_long),
                        ("ready", ctypes.c_ulong), ("arg", ctypes.c_void_p * v["sz_arg"]),
                        ("res", ctypes.c_void_p * v["sz_res"]),
                        ("iw", ctypes.c_longlong * v["sz_iw"]), ("w", ctypes.c_double * v["sz_w"])]

        class Params(ctypes.Structure):
            _fields_ = [("v", ctypes.c_double * self.npar)]

        self.State, self.Params = State, Params
        self.lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        k = len(measures)
        for fn in ("init", "step"):
            f = getattr(self.lib, f"{self.name}_{fn}")
            f.restype = ctypes.c_int
            f.argtypes = ([ctypes.POINTER(State), ctypes.POINTER(Params), ctypes.c_double]
                          + [dp] * (k + (fn == "step")))
        self.default = getattr(self.lib, f"{self.name}_params_default")
        self.default.restype = Params
        self.prm = self.default()
        self.s = State()
        self.tau = np.zeros(self.n)

    def _parts(self, m):
        """The measurement vector ``m`` split into the C arguments (fresh arrays)."""
        out, i = [], 0
        for size in self.measures:
            out.append(_arr(m[i:i + size]))
            i += size
        return out

    def init(self, t0, m0):
        parts = self._parts(m0)
        return getattr(self.lib, f"{self.name}_init")(
            ctypes.byref(self.s), ctypes.byref(self.prm), float(t0), *map(_ptr, parts))

    def step(self, t, m):
        parts = self._parts(m)
        return getattr(self.lib, f"{self.name}_step")(
            ctypes.byref(self.s), ctypes.byref(self.prm), float(t), *map(_ptr, parts),
            _ptr(self.tau))

    @property
    def x(self):
        return np.ctypeslib.as_array(self.s.x)

    @property
    def params(self):
        return np.ctypeslib.as_array(self.prm.v)

    def committed(self):
        S, a = self.State, ctypes.addressof(self.s)
        end = S.ready.offset + S.ready.size
        return (ctypes.string_at(a + S.x.offset, S.x.size)
                + ctypes.string_at(a + S.ref.offset, end - S.ref.offset))


def _shared(rep, folder, extra=()):
    so = folder / f"lib{rep.name}_controller{'_libm' if extra else ''}.so"
    subprocess.run(["gcc", *STRICT_CFLAGS.split(), *extra, "-shared", "-fPIC", "-o", str(so),
                    str(rep.out / f"{rep.name}_controller.c"), "-lm"], check=True)
    return so


_CASES = {}


def _case(scenario, tmp_path_factory):
    """The export of one law scenario, its two shared builds (servogen's sin/cos, libm's),
    and a 0.5 s fused Python run of it (made once per module)."""
    if scenario not in _CASES:
        _CASES[scenario] = _make_case(scenario, tmp_path_factory)
    return _CASES[scenario]


@pytest.fixture(scope="module", params=SCENARIOS)
def case(request, tmp_path_factory):
    return _case(request.param, tmp_path_factory)


def _make_case(scenario, tmp_path_factory):
    from servogen.sim.law_loop import run_law

    d = tmp_path_factory.mktemp(scenario)
    rep = export_controller(scenario, d / "c")
    run = _law_run(scenario, duration=0.5)
    sizes = [int(run.n) if k != "y" else 2 for k in run.law.measures]
    res = run_law(run)
    assert res.status == "ok"
    return {"scenario": scenario, "rep": rep, "run": run, "result": res,
            "lib": Lib(rep, _shared(rep, d), sizes),
            "libm": Lib(rep, _shared(rep, d, ("-DSERVOGEN_LIBM",)), sizes)}


def _measurements(run, s):
    """Per sample, the law's measurement vector from a result's signals."""
    parts = {"q": s["q"], "qd": s["qd"]}
    if "y" in run.law.measures:
        parts["y"] = s["y"]
    return np.hstack([parts[k] for k in run.law.measures])


def _python_step(run, t, m, x, prm=None):
    """The law's own step, interpreted by CasADi: ``(tau, x_next, aux)``."""
    prm = run.prm if prm is None else prm
    return [np.asarray(v, float).ravel() for v in run.step(t, m, x, prm)]


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))) if a.size else 0.0


# ------------------------------------------------------------------------------ numbers
def test_params_are_the_laws_layout_with_the_scenarios_values(case):
    run, lib = case["run"], case["lib"]
    lay = run.law.param_layout(run.model, run.params, run.reference)
    c = lib.params
    if "T" not in lay:  # a T in front: the clock check's (the law does not read it)
        assert c[0] == run.T
        c = c[1:]
    assert np.array_equal(c, lay.defaults())
    fields = [f.name for f in case["rep"].values["param_blocks"]]
    assert fields[-len(lay.names):] == list(lay.names)


def test_init_equals_the_laws_initial_state(case):
    run, lib = case["run"], case["lib"]
    from servogen.deploy.declared_law import first_measurement

    m0 = first_measurement(run)
    assert lib.init(0.0, m0) == OK
    x0, _ = run.initial()
    assert np.array_equal(lib.x[:x0.size], x0)
    assert lib.s.k == 0 and lib.s.t_last == 0.0


@pytest.mark.parametrize("build, tol", [("libm", 0.0), ("lib", 1e-12)])
def test_step_equals_the_python_step_sample_by_sample(case, build, tol):
    """The C step with the Python run's state before each sample equals the law's step
    graph interpreted by CasADi: bit for bit with libm's sin/cos (the interpreter's), to
    1e-12 (relative, floor 1) with servogen's inline ones (within 2 ulp of glibc)."""
    run, lib, s = case["run"], case[build], case["result"].signals
    M = _measurements(run, s)
    assert lib.init(0.0, M[0]) == OK
    worst = 0.0
    for k in range(s["t"].size):
        x = s["x"][k] if run.n_x else np.zeros(0)
        lib.x[:run.n_x] = x
        assert lib.step(s["t"][k], M[k]) == OK, k
        tau, xn, aux = _python_step(run, s["t"][k], M[k], x)
        for got, want in ((lib.tau, tau), (lib.x[:run.n_x], xn),
                          (np.ctypeslib.as_array(lib.s.ref), aux)):
            worst = max(worst, _rel(got, want))
        assert worst <= tol, (k, worst)
    assert s["t"].size == 500


def test_free_running_c_step_follows_the_recorded_run(case):
    """Without re-seeding the state: the C controller's torque stays the Python run's
    (before the actuators' limits: the run records the clipped torque)."""
    run, lib, s = case["run"], case["lib"], case["result"].signals
    M = _measurements(run, s)
    assert lib.init(0.0, M[0]) == OK
    lim = run.torque_limits
    for k in range(s["t"].size):
        assert lib.step(s["t"][k], M[k]) == OK
        assert _rel(np.clip(lib.tau, -lim, lim), s["tau"][k]) <= 1e-10, k
    if run.n_x:
        assert _rel(lib.x[:run.n_x], _python_step(run, s["t"][-1], M[-1], s["x"][-1])[1]) <= 1e-10


@pytest.mark.parametrize("scenario", [  # the plant's C (RK4 substeps) takes the time
    "pelican-pd-gravity", *(pytest.param(s, marks=pytest.mark.slow) for s in
                            ("a465-kelly-1996", "puma560-computed-torque", "puma560-slotine-li"))])
def test_harness_equals_the_fused_python_loop(scenario, tmp_path_factory):
    """./harness 0.5 against run_law (the compiled fused loop) on the same sample grid: q,
    qd, y, ref, tau (after the limits) and the state; the harness prints one row more
    (t = 0.5, as the paper's harness)."""
    case = _case(scenario, tmp_path_factory)
    rep, run, s = case["rep"], case["run"], case["result"].signals
    make(rep.out, "harness", cflags=STRICT_CFLAGS, cc="gcc")
    lines = run_harness(rep.out, 0.5).splitlines()
    head = lines[0].split(",")
    d = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    assert d.shape[0] == s["t"].size + 1 == 501
    n = s["t"].size

    def cols(prefix, k):
        names = [prefix] if k == 1 else [f"{prefix}_{i + 1}" for i in range(k)]
        return [head.index(c) for c in names]

    ref = "y_d" if run.law.reference_kind == "image" else "q_d"
    assert np.array_equal(d[:n, 0], s["t"])
    pairs = [("q", "q", run.n), ("qd", "qd", run.n), (ref, "ref", run.n_aux),
             ("tau", "tau", run.n)]
    if "y" in run.law.measures:
        pairs.append(("y", "y", 2))
    if run.n_x:
        pairs.append(("theta_hat", "x", run.n_x))
    for col, sig, k in pairs:
        err = _rel(d[:n, cols(col, k)], np.reshape(s[sig], (n, -1)))
        assert err <= 1e-9, (col, err)
    assert np.max(np.abs(d[:, cols("tau", run.n)])) > 1e-3  # a loop that does something


def test_reference_and_gains_are_read_at_run_time(case):
    """The reference is data: changing its blocks (and a gain) in the C params changes
    the step as the law built from a scenario with those values does."""
    run, lib = case["run"], case["lib"]
    data = {k: (dict(v) if isinstance(v, dict) else v)
            for k, v in run.meta["scenario"]["data"].items()}
    ref = dict(data.get("reference") or {})
    if ref.get("kind", "joint_sines") == "joint_sines":
        ref.update(offset=0.1, amplitude=[0.05 * (i + 1) for i in range(run.n)], frequency=0.9)
    else:
        ref["y_d"] = [300.0, 170.0]
    data["reference"] = ref
    gain = next(k for k in ("K_p", "K_D") if k in run.law.params.model_fields)
    data["params"] = dict(data.get("params") or {}, **{gain: 3.0})
    other = _law_run(data, duration=0.5)
    t_extra = lib.params.size == other.prm.size + 1
    base = lib.params.copy()
    s = case["result"].signals
    M = _measurements(run, s)
    try:
        lib.params[int(t_extra):] = other.prm
        assert lib.init(0.0, M[0]) == OK
        k = 123
        x = s["x"][k] if run.n_x else np.zeros(0)
        lib.x[:run.n_x] = x
        assert lib.step(s["t"][k], M[k]) == OK
        tau, _, aux = _python_step(other, s["t"][k], M[k], x)
        assert _rel(lib.tau, tau) <= 1e-12 and _rel(np.ctypeslib.as_array(lib.s.ref), aux) <= 1e-12
        assert _rel(lib.tau, _python_step(run, s["t"][k], M[k], x)[0]) > 1e-6
    finally:
        lib.params[:] = base


# ------------------------------------------------------------------------------ checks
def _violations(law, blocks):
    """(field, element, a value its pydantic range refuses, a value on the edge it
    accepts) for every params field with a range."""
    from servogen.deploy.declared_law import T_DOC, _leaf_bounds

    out = []
    for b in blocks:
        f = law.params.model_fields.get(b.name)
        if b.name == "T" and b.doc == T_DOC:
            bounds = {("gt", 0.0)}
        elif f is None:
            continue
        else:
            leaves = _leaf_bounds(f.annotation, f.metadata)
            bounds = frozenset.intersection(*leaves) if leaves else set()
        for kind, c in bounds:
            bad = {"gt": c, "ge": np.nextafter(c, -np.inf), "lt": c,
                   "le": np.nextafter(c, np.inf)}[kind]
            edge = {"gt": np.nextafter(c, np.inf), "ge": c, "lt": np.nextafter(c, -np.inf),
                    "le": c}[kind]
            out.append((b.name, b.size - 1, bad, edge))
    return out


def test_the_laws_ranges_are_checked_by_init_and_step(case):
    run, lib, rep = case["run"], case["lib"], case["rep"]
    from pydantic import ValidationError

    blocks = rep.values["param_blocks"]
    off = {}
    i = 0
    for b in blocks:
        off[b.name] = i
        i += b.size
    cases = _violations(run.law, blocks)
    assert cases, "a law with gains has ranges"
    s = case["result"].signals
    M = _measurements(run, s)
    for name, j, bad, edge in cases:
        if name in run.law.params.model_fields:
            with pytest.raises(ValidationError):  # the Python side refuses it too
                run.law.parameters(run.model, **{**run.params.model_dump(), name: bad})
        try:
            lib.prm = lib.default()
            assert lib.init(0.0, M[0]) == OK
            before = lib.committed()
            lib.params[off[name] + j] = bad
            lib.tau[:] = 7.0
            assert lib.step(0.0, M[0]) == BAD_PARAMS, name
            assert not lib.tau.any() and lib.committed() == before
            assert lib.init(0.0, M[0]) == BAD_PARAMS, name
            lib.params[off[name] + j] = edge
            assert lib.init(0.0, M[0]) == OK and lib.step(0.0, M[0]) == OK, name
        finally:
            lib.prm = lib.default()
    for name in (b.name for b in blocks):  # every field: finite
        lib.params[off[name]] = np.nan
        assert lib.init(0.0, M[0]) == BAD_PARAMS, name
        lib.prm = lib.default()


@pytest.mark.slow
def test_an_empty_theta_box_stops_the_first_step(tmp_path_factory):
    """A law that clamps theta_hat into [theta_L, theta_U] (slotine-li) with theta_L >
    theta_U set at run time: the Python side refuses it in one line (test_laws.py); the C
    step's own bounds check finds the clamped theta_hat outside the box at the first step:
    THETA_OUT_OF_BOUNDS ("stop or re-init"; its torque is the initial estimate's). No extra
    rule in params_ok: 36 more comparisons per step, about 2 % of the PUMA 560's step."""
    case = _case("puma560-slotine-li", tmp_path_factory)
    run, lib, rep = case["run"], case["lib"], case["rep"]
    off, i = {}, 0
    for b in rep.values["param_blocks"]:
        off[b.name] = i
        i += b.size
    M = _measurements(run, case["result"].signals)
    try:
        lib.prm = lib.default()
        lib.params[off["theta_L"] + 2] = 1.0
        lib.params[off["theta_U"] + 2] = 1.0        # equal: a fixed value
        assert lib.init(0.0, M[0]) == OK and lib.step(0.0, M[0]) == OK
        lib.params[off["theta_L"] + 2] = 1.5
        assert lib.init(0.0, M[0]) == OK
        assert lib.step(0.0, M[0]) == THETA_OUT_OF_BOUNDS
    finally:
        lib.prm = lib.default()


def test_status_codes_for_bad_inputs_and_the_clock(case):
    run, lib = case["run"], case["lib"]
    s = case["result"].signals
    M = _measurements(run, s)
    ctypes.memset(ctypes.byref(lib.s), 0, ctypes.sizeof(lib.s))
    assert lib.step(0.0, M[0]) == NOT_READY
    assert lib.init(0.0, M[0]) == OK
    for i in range(M.shape[1]):
        m = M[1].copy()
        m[i] = np.inf if i % 2 else np.nan
        before = lib.committed()
        assert lib.step(1e-3, m) == NONFINITE and lib.committed() == before
        assert lib.init(0.0, m) == NONFINITE
    assert lib.step(1e-3, M[1]) == OK
    assert lib.step(0.0, M[1]) == CLOCK  # back
    assert lib.step(2e-3 + 1001 * run.T, M[1]) == CLOCK  # a jump of more than 1000 T


# ------------------------------------------------------------------------------ errors
MISMATCH = """
name = "mismatch"
robot = "puma560"
law = "kelly-1996"
q0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
[reference]
kind = "point"
y_d = [265.0, 185.0]
"""


def test_a_law_robot_mismatch_is_one_line_and_exit_2_before_any_kernel(tmp_path, capsys,
                                                                        monkeypatch):
    from servogen.cli import main
    from servogen.deploy import declared_law, generator

    def no_kernels(*a, **k):
        raise AssertionError("kernels built")

    for mod, fn in ((declared_law, "cse"), (declared_law, "plant_graphs"),
                    (generator, "kernels_c")):
        monkeypatch.setattr(mod, fn, no_kernels)
    f = tmp_path / "mismatch.toml"
    f.write_text(MISMATCH)
    assert main(["export-controller", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "kelly-1996" in err and "puma560" in err and "two-joint planar" in err
    assert not (tmp_path / "o").exists()
    assert main(["export-controller", "pelican-pd-gravity", "--law", "adaptive", "--out",
                 str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--law applies to the paper" in err


def test_a_mujoco_scenario_exports_its_controller_with_servogens_plant(tmp_path, capsys):
    """The harness needs the RK4 plant: the controller is exported anyway, and the CLI says
    that the harness's plant is servogen's."""
    from servogen.cli import main
    from servogen.sim.scenarios import load_scenario

    data = load_scenario("pelican-pd-gravity").data
    text = (tmp_path / "mj.toml")
    text.write_text("\n".join(
        ['name = "mj"', 'robot = "pelican"', 'law = "pd-gravity"', "duration = 1.0",
         f"q0 = {data['q0']}", "[params]", f"K_p = {data['params']['K_p']}",
         f"K_d = {data['params']['K_d']}", "[reference]", 'kind = "joint_sines"',
         f"offset = {data['reference']['offset']}", "amplitude = 0.1", "frequency = 0.5",
         "[plant]", 'engine = "mujoco"']) + "\n")
    assert main(["export-controller", str(text), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "note: the scenario's plant is 'mujoco'" in out and "servogen's RK4 plant" in out
    readme = " ".join((tmp_path / "c" / "README.md").read_text().split())
    assert "servogen's RK4 plant of the same robot" in readme


def test_a_law_export_is_deterministic_and_self_contained(tmp_path):
    a = export_controller("pelican-pd-gravity", tmp_path / "a")
    b = export_controller("pelican-pd-gravity", tmp_path / "b")
    for f in a.files:
        assert f.read_bytes() == (b.out / f.name).read_bytes(), f.name
    src = (a.out / f"{a.name}_controller.c").read_text()
    assert "malloc" not in src and "#include <stdlib.h>" not in src
    make(a.out, "all", cflags=STRICT_CFLAGS, cc="gcc")
    obj = a.out / f"{a.name}_controller.o"
    syms = [ln.split() for ln in subprocess.run(["nm", "-P", str(obj)], capture_output=True,
                                                 text=True, check=True).stdout.splitlines()]
    public = sorted(nm for nm, kind, *_ in syms if kind in "TDBRC")
    assert public == sorted(f"{a.name}_{f}" for f in
                            ("init", "step", "params_default", "status_string"))
    assert not [nm for nm, kind, *_ in syms if kind in "DdBbC"]


@pytest.mark.slow
def test_a_law_harness_runs_clean_under_the_sanitizers(tmp_path):
    rep = export_controller("a465-kelly-1996", tmp_path / "c")
    proc = subprocess.run(["make", "--no-print-directory", "sanitize", "CC=gcc"], cwd=rep.out,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
