"""The three backends of every generated model agree; the generated functions agree with
the model engine's own SymPy numbers; forward dynamics inverts inverse dynamics; the
committed artifacts load in a fresh process (and the casadi backend never imports SymPy).

puma560: its sympy backend lambdifies everything (about 3 minutes), so puma's compiled
and casadi backends are compared on every function, and SymPy (a session derivation with
only the cheaper quantities lambdified) on a subset; all marked slow.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import servogen
from servogen.model.loader import generated_root

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"  # the packaged presets
TWO_LINK = ("a465_planar", "pelican")
CAM = (72727.0, 0.008, 1.2, 0.0, 0.413, 0.137, 320.0, 240.0)
RTOL = 1e-12


def manifest(name):
    return json.loads((GENERATED / name / "manifest.json").read_text())


def function_names(name):
    return sorted(manifest(name)["functions"])


def sample(m, name, rng):
    """Random inputs of ``m.<name>``: q away from singularities, pi near nominal (positive
    masses), cam with a random phi, other vectors uniform in [-1, 1]."""
    args = []
    for d in m.manifest["functions"][name]["inputs"]:
        r, k = d["shape"][0], d["name"]
        if k == "q":
            v = rng.uniform(-np.pi, np.pi, r)
            if m.n == 2:  # |sin q2| > 0.2: J invertible
                v[1] = rng.choice([-1.0, 1.0]) * rng.uniform(0.25, np.pi - 0.25)
            else:  # puma: keep the elbow and wrist out of their singular poses
                v[2] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, np.pi - 0.3)
                v[4] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, np.pi - 0.3)
        elif k == "pi":
            v = m.pi_nominal * rng.uniform(0.7, 1.3, r)
        elif k == "cam":
            v = np.array(CAM)
            v[3] = rng.uniform(-np.pi, np.pi)
        else:
            v = rng.uniform(-1.0, 1.0, r)
        args.append(v)
    return args


def assert_close(got, ref, what):
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape, f"{what}: shape {got.shape} != {ref.shape}"
    scale = max(np.max(np.abs(ref)), 1e-300) if ref.size else 1.0
    err = np.max(np.abs(got - ref)) / scale if ref.size else 0.0
    assert err <= RTOL, f"{what}: relative error {err:.3g} > {RTOL:g}\n got {got}\n ref {ref}"


@pytest.fixture(scope="module")
def models():
    """{(robot, backend): Model} for the two-link presets (sympy: ~10 s each, once)."""
    return {(r, b): servogen.load(r, backend=b) for r in TWO_LINK for b in ("compiled", "casadi", "sympy")}


@pytest.mark.parametrize("robot", TWO_LINK)
def test_every_function_agrees_across_backends(models, robot):
    ref_model = models[robot, "casadi"]
    assert sorted(ref_model.function_names) == function_names(robot)
    rng = np.random.default_rng(20240611)
    for name in ref_model.function_names:
        for trial in range(5):
            args = sample(ref_model, name, rng)
            ref = ref_model.call(name, *args)
            for b in ("compiled", "sympy"):
                got = getattr(models[robot, b], name)(*args)
                assert_close(got, ref, f"{robot}.{name} {b} vs casadi (trial {trial})")
            # and the serialised function itself (the m.casadi escape hatch)
            f = ref_model.casadi(name)
            outs = f(*args) if f.n_out() > 1 else (f(*args),)
            refs = ref if f.n_out() > 1 else (ref,)
            for o, r in zip(outs, refs):
                plain = np.asarray(o).reshape(r.shape if r.ndim == 2 else (-1,), order="F")
                assert_close(plain.reshape(r.shape), r, f"{robot}.{name} casadi.Function vs Model.call")


@pytest.mark.parametrize("robot", TWO_LINK)
def test_fast_path_matches_convenient_call(models, robot):
    rng = np.random.default_rng(7)
    for b in ("compiled", "casadi", "sympy"):
        m = models[robot, b]
        for name in m.function_names:
            args = sample(m, name, rng)
            f = m.fast(name)
            out = f(*args)
            assert out is f.outputs[0]
            want = m.call(name, *args)
            first = want[0] if len(f.outputs) > 1 else want   # f(*args) returns the first output
            assert_close(out, first, f"{robot}.{name} {b}: fast(*args)")
            for dst, a in zip(f.inputs, args):
                dst[:] = a
            for o in f.outputs:
                o[...] = np.nan
            assert f() is None
            assert_close(f.outputs if len(f.outputs) > 1 else f.outputs[0], want, f"{robot}.{name} {b}: f()")
            # lists go through the general copy
            assert_close(f(*[list(a) for a in args]), first, f"{robot}.{name} {b}: lists")


@pytest.mark.parametrize("robot", TWO_LINK)
def test_theta_nominal_is_base_parameters_of_pi_nominal(models, robot):
    m = models[robot, "compiled"]
    assert_close(m.theta_nominal, m.base_parameters(m.pi_nominal), "theta_nominal")
    assert m.n_theta == len(m.theta_names) == len(m.theta_expressions) == m.theta_nominal.size
    assert m.n_pi == len(m.pi_names) == m.pi_nominal.size
    # the regressor reproduces inverse dynamics with theta = beta(pi)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, qdd, _pi = sample(m, "inverse_dynamics", rng)
        pi = m.pi_nominal * rng.uniform(0.7, 1.3, m.n_pi)
        assert_close(m.regressor(q, qd, qdd) @ m.base_parameters(pi), m.inverse_dynamics(q, qd, qdd, pi),
                     f"{robot} Y theta")


# ---- the model engine's own numbers ---------------------------------------------------


@pytest.fixture(scope="module")
def a465_engine():
    from servogen.derive.model import derive

    return derive("a465_planar")


def _engine_value(M, values):
    """Evaluate a SymPy matrix by exact substitution of the numbers, then evalf."""
    import sympy as sp

    sub = {s: sp.Float(float(v), 30) for s, v in values.items()}
    out = sp.Matrix(M).xreplace(sub).evalf(30)
    assert not out.free_symbols, f"unsubstituted symbols {out.free_symbols}"
    return np.array(out.tolist(), dtype=float)


def test_a465_matches_the_model_engine(models, a465_engine):
    m, e = models["a465_planar", "compiled"], a465_engine
    s = e.sym
    rng = np.random.default_rng(11)
    for trial in range(4):
        q, qd, qdd, _ = sample(m, "inverse_dynamics", rng)
        pi = m.pi_nominal * rng.uniform(0.7, 1.3, m.n_pi)
        vals = {**dict(zip(s.q, q)), **dict(zip(s.qd, qd)), **dict(zip(s.qdd, qdd)), **dict(zip(s.pi, pi))}
        checks = {
            "fk": (m.fk(q), e.numeric(e.x)),
            "jacobian": (m.jacobian(q), e.numeric(e.J)),
            "jacobian_dot": (m.jacobian_dot(q, qd), e.numeric(e.Jd)),
            "inertia": (m.inertia(q, pi), e.in_pi(e.H)),
            "coriolis": (m.coriolis(q, qd, pi), e.in_pi(e.C)),
            "gravity": (m.gravity(q, pi), e.in_pi(e.g)),
            "inverse_dynamics": (m.inverse_dynamics(q, qd, qdd, pi), e.in_pi(e.tau)),
            "regressor": (m.regressor(q, qd, qdd), e.numeric(e.Y)),
            "base_parameters": (m.base_parameters(pi), e.beta),
        }
        for name, (got, M) in checks.items():
            ref = _engine_value(M, vals)
            assert_close(got, ref.reshape(np.shape(got)), f"a465 {name} vs engine (trial {trial})")
    assert list(m.theta_names) == list(e.base.names)
    assert list(m.pi_names) == [str(p) for p in s.pi]


def test_a465_theta_layout_is_the_documented_one(models):
    m = models["a465_planar", "casadi"]
    l1 = 0.305
    pi = dict(zip(m.pi_names, m.pi_nominal))
    want = [pi["Izz1"] + pi["m1"] * pi["cx1"] ** 2 + l1**2 * pi["m2"], pi["m1"] * pi["cx1"] + l1 * pi["m2"],
            pi["fv1"], pi["Izz2"] + pi["m2"] * pi["cx2"] ** 2, pi["m2"] * pi["cx2"], pi["fv2"]]
    assert_close(m.theta_nominal, np.array(want), "a465 theta (docs/model-api.md)")


# ---- forward dynamics inverts inverse dynamics ------------------------------------------


@pytest.mark.parametrize("robot", TWO_LINK)
def test_forward_dynamics_inverts_inverse_dynamics(models, robot):
    rng = np.random.default_rng(5)
    for b in ("compiled", "casadi", "sympy"):
        m = models[robot, b]
        for _ in range(10):
            q, qd, qdd, pi = sample(m, "inverse_dynamics", rng)
            tau = m.inverse_dynamics(q, qd, qdd, pi)
            assert_close(m.forward_dynamics(q, qd, tau, pi), qdd, f"{robot} {b} FD(ID)")
            tau2 = rng.uniform(-5, 5, m.n)
            assert_close(m.inverse_dynamics(q, qd, m.forward_dynamics(q, qd, tau2, pi), pi), tau2,
                         f"{robot} {b} ID(FD)")


# ---- puma560 (slow) ----------------------------------------------------------------------

PUMA_SYMPY_SUBSET = ("fk", "jacobian", "jacobian_dot", "gravity", "base_parameters", "inertia")


@pytest.mark.slow
def test_puma_compiled_and_casadi_agree_on_every_function():
    # compiled: the repository's build/ cache; a cold build of puma560.c takes minutes
    c, k = servogen.load("puma560", backend="compiled"), servogen.load("puma560", backend="casadi")
    assert sorted(c.function_names) == function_names("puma560")
    rng = np.random.default_rng(560)
    for name in c.function_names:
        for trial in range(3):
            args = sample(k, name, rng)
            assert_close(c.call(name, *args), k.call(name, *args), f"puma560.{name} compiled vs casadi")
    for _ in range(5):
        q, qd, qdd, pi = sample(c, "inverse_dynamics", rng)
        tau = c.inverse_dynamics(q, qd, qdd, pi)
        H = c.inertia(q, pi)
        assert np.all(np.linalg.eigvalsh(H) > 0)
        qdd2 = c.forward_dynamics(q, qd, tau, pi)
        # H is ill-conditioned (wrist inertias): the error scales with cond(H)
        err = np.max(np.abs(qdd2 - qdd)) / np.max(np.abs(qdd))
        assert err < 1e-12 * np.linalg.cond(H), f"puma FD(ID) {err:.3g}"
        assert_close(c.regressor(q, qd, qdd) @ c.base_parameters(pi), tau, "puma Y theta")


@pytest.mark.slow
def test_puma_sympy_subset_agrees():
    from servogen.derive.model import derive
    from servogen.model.sympy_backend import _lam

    e = derive("puma560")
    s = e.sym
    lambdified = {
        "fk": _lam([s.q], e.numeric(e.x)),
        "jacobian": _lam([s.q], e.numeric(e.J)),
        "jacobian_dot": _lam([s.q, s.qd], e.numeric(e.Jd)),
        "gravity": _lam([s.q, s.pi], e.in_pi(e.g)),
        "base_parameters": _lam([s.pi], e.beta),
        "inertia": _lam([s.q, s.pi], e.in_pi(e.H)),
    }
    assert set(lambdified) == set(PUMA_SYMPY_SUBSET)
    k = servogen.load("puma560", backend="casadi")
    rng = np.random.default_rng(561)
    for name, f in lambdified.items():
        for trial in range(3):
            args = sample(k, name, rng)
            ref = k.call(name, *args)
            assert_close(f(*args).reshape(ref.shape), ref, f"puma560.{name} sympy vs casadi")


# ---- fresh process, committed artifacts only -------------------------------------------

FRESH = r"""
import sys, numpy as np
import servogen
m = servogen.load(sys.argv[1], backend=sys.argv[2])
q, qd, qdd = np.array([0.3, -0.9]), np.array([0.2, 0.1]), np.array([1.0, -0.5])
tau = m.inverse_dynamics(q, qd, qdd, m.pi_nominal)
print(repr(tau.tolist()))
print("sympy imported:", "sympy" in sys.modules)
print("library:", getattr(m, "library", None))
"""


@pytest.mark.parametrize("backend", ["casadi", "compiled"])
def test_fresh_process_from_committed_artifacts(tmp_path, backend):
    # a copy of the committed folder, found through $SERVOGEN_GENERATED, compiled into a
    # fresh $SERVOGEN_BUILD_DIR: nothing but the artifacts and the package is used
    root = tmp_path / "generated"
    shutil.copytree(GENERATED / "a465_planar", root / "a465_planar")
    build = tmp_path / "build"
    env = {**os.environ, "SERVOGEN_BUILD_DIR": str(build), "SERVOGEN_GENERATED": str(root)}
    proc = subprocess.run([sys.executable, "-c", FRESH, "a465_planar", backend], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    tau = np.array(eval(lines[0]))  # noqa: S307 - our own repr of a list of floats
    ref = servogen.load("a465_planar", backend="casadi").inverse_dynamics(
        [0.3, -0.9], [0.2, 0.1], [1.0, -0.5], servogen.load("a465_planar", backend="casadi").pi_nominal)
    assert_close(tau, ref, "fresh process tau")
    if backend == "casadi":
        assert lines[1] == "sympy imported: False", "servogen.load(..., backend='casadi') imported sympy"
    else:
        lib = Path(lines[2].split(": ", 1)[1])
        assert lib.is_file() and build in lib.parents, f"library {lib} not under {build}"


def test_generated_root_is_the_repository_folder():
    if "SERVOGEN_GENERATED" not in os.environ:
        assert generated_root() == GENERATED
