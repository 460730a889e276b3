"""The recursive programs (RNE, CRBA, chain kinematics) and the functions generated from
them, against the Euler–Lagrange derivation and Pinocchio on random states (fixed seeds),
for every preset, random arms and chains with prismatic joints; exact base parameters
(``Y theta = tau`` to 1e-14); trigonometry once per joint; warning-free C."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from test_derive_identities import horizontal2, modified_dh3, random_planar3

from servogen.derive.recursive import derive_recursive
from servogen.model.functions import build_functions
from servogen.robots import SpatialArm, SpatialLink, preset
from servogen.robots.chain import (
    SPATIAL_FIELDS,
    Chain,
    Inertial,
    Joint,
    Origin,
)
from servogen.robots.description import chain_from_description

pin = pytest.importorskip("pinocchio")

REL = 1e-12
REPO = Path(__file__).resolve().parents[1]


# ---- robots ---------------------------------------------------------------------------

def standard_dh4() -> SpatialArm:
    """Four joints in standard DH with twists 0, +-pi/2, offsets and full inertia tensors."""
    rng = np.random.default_rng(7)
    geo = [{"a": 0.1, "alpha": np.pi / 2, "d": 0.3, "offset": 0.0}, {"a": 0.4, "alpha": 0.0, "d": 0.05, "offset": np.pi / 2},
           {"a": 0.02, "alpha": -np.pi / 2, "d": 0.1, "offset": 0.0}, {"a": 0.0, "alpha": np.pi / 2, "d": 0.35, "offset": -np.pi}]
    links = []
    for g in geo:
        A = rng.normal(size=(3, 3)) * 0.05
        Ic = A @ A.T + 0.01 * np.eye(3)
        c = rng.uniform(-0.1, 0.1, 3)
        links.append(SpatialLink(**g, m=float(rng.uniform(0.5, 3)), cx=c[0], cy=c[1], cz=c[2],
                                 Ixx=Ic[0, 0], Ixy=Ic[0, 1], Ixz=Ic[0, 2], Iyy=Ic[1, 1],
                                 Iyz=Ic[1, 2], Izz=Ic[2, 2], fv=float(rng.uniform(0.1, 1))))
    return SpatialArm(name="sdh4", links=tuple(links), target=(0.0, 0.05, 0.1))


def _inertial(rng, frame=()):
    A = rng.normal(size=(3, 3)) * 0.05
    Ic = A @ A.T + 0.01 * np.eye(3)
    return Inertial(float(rng.uniform(0.5, 3)), tuple(rng.uniform(-0.1, 0.1, 3)),
                    (Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]), frame)


def prismatic_chain() -> Chain:
    """Revolute z, prismatic along an axis with a rotated origin, revolute about x with an
    offset, and a rotated inertial frame: the chain form directly (URDF-like)."""
    rng = np.random.default_rng(11)
    joints = (
        Joint("base", "revolute", Origin((0, 0, 0.2)), (0, 0, 1), _inertial(rng), fv=0.3),
        Joint("slide", "prismatic", Origin((0.1, 0, 0.05), (np.pi / 2, 0, 0)), (0, 0, 1), _inertial(rng),
              fv=0.5, offset=0.1),
        Joint("wrist", "revolute", Origin((0, 0.15, 0), (0, -np.pi / 2, 0)), (1, 0, 0),
              _inertial(rng, (Origin((0.02, 0, 0.03), (0, 0, np.pi / 2)),)), fv=0.2, offset=np.pi / 2),
    )
    return Chain("prism3", joints, (0, 0, -9.81), (Origin((0.05, 0, 0)),), SPATIAL_FIELDS)


def planar_slider() -> Chain:
    """A planar arm whose second joint slides along the first link's direction."""
    d = chain_from_description(preset("a465_planar"))
    j2 = d.joints[1]
    joints = (d.joints[0], Joint("slider", "prismatic", j2.origin, (1, 0, 0), j2.inertial, fv=0.4),
              Joint("elbow", "revolute", (Origin((0.2, 0, 0)),), (0, 0, 1), d.joints[1].inertial, fv=0.1))
    return Chain("planar_slider", joints, d.gravity, d.tip, d.fields, planar=True)


DESCRIPTIONS = {"a465_planar": lambda: preset("a465_planar"), "pelican": lambda: preset("pelican"),
                "puma560": lambda: preset("puma560"), "planar3_cy": random_planar3, "horizontal2": horizontal2,
                "mdh3": modified_dh3, "sdh4": standard_dh4}
CHAINS = {"prism3": prismatic_chain, "planar_slider": planar_slider}
ALL = [*DESCRIPTIONS, *CHAINS]


@pytest.fixture(scope="module")
def built():
    cache = {}

    def get(name):
        if name not in cache:
            src = DESCRIPTIONS[name]() if name in DESCRIPTIONS else CHAINS[name]()
            rm = derive_recursive(src)
            cache[name] = (src, rm, build_functions(rm)[0])
        return cache[name]
    return get


# ---- Pinocchio from the chain ------------------------------------------------------------

def _se3(origins):
    X = pin.SE3.Identity()
    for o in origins:
        X = X * pin.SE3(pin.rpy.rpyToMatrix(*o.rpy), np.array(o.xyz, float))
    return X


def chain_pinocchio(chain: Chain) -> pin.Model:
    model = pin.Model()
    parent = 0
    for j in chain.joints:
        ax = np.array(j.axis, float)
        jm = pin.JointModelRevoluteUnaligned(ax) if j.type == "revolute" else pin.JointModelPrismaticUnaligned(ax)
        jid = model.addJoint(parent, jm, _se3(j.origin), j.name)
        i = j.inertial
        ixx, ixy, ixz, iyy, iyz, izz = i.inertia
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if chain.planar:   # a planar body's Ixx, Iyy play no part; Pinocchio wants them > 0
            I = np.diag([izz, izz, izz])
        model.appendBodyToJoint(jid, _se3(i.frame).act(pin.Inertia(i.m, np.array(i.com), I)), pin.SE3.Identity())
        parent = jid
    model.gravity.linear = np.array(chain.gravity, float)
    return model


def _pin_reference(name, src, rm):
    """Pinocchio model and joint offsets. DH arms and planar descriptions: built from
    the description itself (tests/test_derive_pinocchio.py), not from the chain."""
    from test_derive_pinocchio import dh_pinocchio, planar_pinocchio

    if name in DESCRIPTIONS:
        pm = planar_pinocchio(src) if src.kind == "planar" else dh_pinocchio(src)
        return pm, np.zeros(rm.n), False   # its joint placements hold the DH offsets
    return chain_pinocchio(src), np.array([j.offset for j in src.joints]), True


def _states(rm, seed, count=12):
    rng = np.random.default_rng(seed)
    pi0 = np.array(rm.chain.physical_vector())
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, rm.n), rng.normal(size=rm.n) * 2, rng.normal(size=rm.n) * 3,
               pi0 * rng.uniform(0.8, 1.2, pi0.size))


def _pi_model(pm, src, pi, chain):
    """Pinocchio model with the inertias of ``pi`` (the physical vector)."""
    per = len(chain.fields)
    for i in range(chain.n):
        vals = dict(zip(chain.fields, pi[i * per:(i + 1) * per]))
        g = lambda k, vals=vals: vals.get(k, 0.0)
        I = np.array([[g("Ixx"), g("Ixy"), g("Ixz")], [g("Ixy"), g("Iyy"), g("Iyz")], [g("Ixz"), g("Iyz"), g("Izz")]])
        if chain.planar:
            I = np.diag([g("Izz")] * 3)
        base = pin.Inertia(g("m"), np.array([g("cx"), g("cy"), g("cz")]), I)
        if hasattr(src, "convention") and src.convention == "standard":
            L = src.links[i]
            X = pin.SE3(np.eye(3), np.array([0, 0, L.d])) * pin.SE3(np.eye(3), np.array([L.a, 0, 0])) \
                * pin.SE3(pin.rpy.rpyToMatrix(L.alpha, 0, 0), np.zeros(3))
            base = X.act(base)
        elif isinstance(src, Chain):
            base = _se3(chain.joints[i].inertial.frame).act(base)
        pm.inertias[i + 1] = base
    return pm


def _rel(a, b):
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12)


@pytest.mark.parametrize("name", ALL)
def test_functions_match_pinocchio(built, name):
    src, rm, F = built(name)
    pm, off, _ = _pin_reference(name, src, rm)
    n = rm.n
    for q, qd, qdd, pi in _states(rm, 1):
        pm = _pi_model(pm, src, pi, rm.chain)
        data = pm.createData()
        qp = q + off
        fv = np.array([pi[i * len(rm.chain.fields) + rm.chain.fields.index("fv")] for i in range(n)])
        tau = pin.rnea(pm, data, qp, qd, qdd) + fv * qd
        M = pin.crba(pm, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(pm, data, qp)
        Cqd = pin.rnea(pm, data, qp, qd, np.zeros(n)) - g
        qdd_aba = pin.aba(pm, data, qp, qd, tau - fv * qd)
        th = np.array(F["base_parameters"](pi)).ravel()
        assert _rel(F["inverse_dynamics"](q, qd, qdd, pi), tau) < REL, "inverse_dynamics"
        assert _rel(F["inertia"](q, pi), M) < REL, "inertia"
        assert _rel(F["gravity"](q, pi), g) < REL or np.linalg.norm(g) < 1e-12, "gravity"
        assert _rel(np.array(F["coriolis"](q, qd, pi)) @ qd, Cqd) < REL, "coriolis"
        assert _rel(F["forward_dynamics"](q, qd, tau, pi), qdd_aba) < 1e3 * REL, "forward_dynamics"
        assert _rel(F["forward_dynamics"](q, qd, tau, pi), qdd) < 1e3 * REL, "forward_dynamics(ID)"
        assert _rel(F["inverse_dynamics_theta"](q, qd, qdd, th), tau) < REL, "inverse_dynamics_theta"
        assert _rel(F["forward_dynamics_theta"](q, qd, tau, th), qdd) < 1e3 * REL, "forward_dynamics_theta"


@pytest.mark.parametrize("name", ["prism3", "planar_slider", "sdh4", "puma560"])
def test_target_position_matches_pinocchio(built, name):
    src, rm, F = built(name)
    pm, off, from_chain = _pin_reference(name, src, rm)
    data = pm.createData()
    for q, qd, _, _ in _states(rm, 2, 6):
        pin.forwardKinematics(pm, data, q + off)
        if from_chain:
            x = (data.oMi[rm.n] * _se3(src.tip)).translation
        else:  # standard DH: the target sits at Tz(d) Tx(a) Rx(alpha) Trans(target) of the last joint
            L = src.links[-1]
            X = pin.SE3(pin.rpy.rpyToMatrix(L.alpha, 0, 0), np.array([L.a, 0, L.d]))
            x = (data.oMi[rm.n] * X * pin.SE3(np.eye(3), np.array(src.target))).translation
        x = x[:2] if rm.chain.planar else x
        assert _rel(F["fk"](q), x) < REL
        # J and J' against central differences of fk and of J
        h = 1e-6
        Jfd = np.column_stack([(np.array(F["fk"](q + h * e)) - np.array(F["fk"](q - h * e))).ravel() / (2 * h)
                               for e in np.eye(rm.n)])
        assert _rel(F["jacobian"](q), Jfd) < 1e-8
        Jdfd = (np.array(F["jacobian"](q + h * qd)) - np.array(F["jacobian"](q - h * qd))) / (2 * h)
        assert _rel(F["jacobian_dot"](q, qd), Jdfd) < 1e-7


# ---- the Euler–Lagrange derivation ------------------------------------------------------

def _el_functions(m):
    s = m.sym
    lambdify = lambda args, M: sp.lambdify([list(a) for a in args], sp.Matrix(M), modules="numpy", cse=False)
    return {"inertia": lambdify([s.q, s.pi], m.in_pi(m.H)), "coriolis": lambdify([s.q, s.qd, s.pi], m.in_pi(m.C)),
            "gravity": lambdify([s.q, s.pi], m.in_pi(m.g)), "inverse_dynamics": lambdify([s.q, s.qd, s.qdd, s.pi], m.in_pi(m.tau)),
            "fk": lambdify([s.q], m.numeric(m.x)), "jacobian": lambdify([s.q], m.numeric(m.J)),
            "jacobian_dot": lambdify([s.q, s.qd], m.numeric(m.Jd)), "regressor": lambdify([s.q, s.qd, s.qdd], m.numeric(m.Y))}


def _compare_el(built, name, m):
    _, rm, F = built(name)
    E = _el_functions(m)
    assert rm.base.names == m.base.names          # same base parameters, same order
    for q, qd, qdd, pi in _states(rm, 3, 8):
        args = {"inertia": (q, pi), "coriolis": (q, qd, pi), "gravity": (q, pi),
                "inverse_dynamics": (q, qd, qdd, pi), "fk": (q,), "jacobian": (q,), "jacobian_dot": (q, qd),
                "regressor": (q, qd, qdd)}
        for k, a in args.items():
            assert _rel(F[k](*a), E[k](*a)) < REL, k


@pytest.mark.parametrize("name", ["a465_planar", "pelican", "planar3_cy", "horizontal2", "mdh3", "sdh4"])
def test_functions_match_euler_lagrange(built, name):
    from servogen.derive.model import derive

    _compare_el(built, name, derive(DESCRIPTIONS[name]()))


@pytest.mark.slow
def test_puma560_matches_euler_lagrange(built, derived_puma):  # the Lagrangian PUMA: ~25 s
    _compare_el(built, "puma560", derived_puma)


# ---- exact base parameters ---------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_regressor_times_theta_is_tau(built, name):
    _, rm, F = built(name)
    tol = 1e-14 if rm.exact else 1e-10   # mdh3 has a generic twist: regrouping found numerically
    for q, qd, qdd, pi in _states(rm, 4):
        th = np.array(F["base_parameters"](pi)).ravel()
        tau = np.array(F["inverse_dynamics"](q, qd, qdd, pi)).ravel()
        Yth = np.array(F["regressor"](q, qd, qdd)) @ th
        assert np.linalg.norm(Yth - tau) <= tol * np.linalg.norm(tau)


def test_base_parameters_are_exact_rationals(built):
    _, rm, _ = built("puma560")
    assert rm.exact and len(rm.base.names) == 42
    for e in rm.base.theta_of_std:
        for c in sp.Poly(e, *rm.sym.std).coeffs():
            assert c.is_Rational, f"{c!r} in {e}"
    # a textbook regrouping: XX2R = XX2 - YY2 + a2^2 (M2 + M3 + ...), a2 = 0.4318 exactly
    k = rm.base.names.index("XX2R")
    coeff = sp.Poly(rm.base.theta_of_std[k], *rm.sym.std).coeff_monomial(sp.Symbol("M3", real=True))
    assert coeff == sp.Rational("0.4318") ** 2


@pytest.mark.parametrize("name", ["a465_planar", "pelican"])
def test_base_parameters_match_the_exact_lagrangian_ones(built, name):
    """Planar arms: the Lagrangian reduction over QQ(l, g0) and the sampled one over QQ
    give the same combinations once the lengths are numbers."""
    from servogen.derive.model import derive

    m = derive(name)
    _, rm, _ = built(name)
    el = [sp.expand(m.numeric(sp.Matrix([e]))[0]) for e in m.base.theta_of_std]
    mine = [sp.expand(e) for e in rm.base.theta_of_std.xreplace({s: sp.Symbol(str(s), real=True) for s in rm.sym.std})]
    el = [e.xreplace({s: sp.Symbol(str(s), real=True) for s in e.free_symbols}) for e in el]
    assert [sp.expand(a - b) for a, b in zip(mine, el)] == [0] * len(el)


# ---- trigonometry once per joint ---------------------------------------------------------

def trig_calls(f: ca.Function) -> list[tuple[str, int, int]]:
    """``(op, input index, element)`` of every sin/cos instruction of an SX function;
    the input index is -1 when the argument is computed (e.g. ``q1 + q2``)."""
    origin = {}
    out = []
    for k in range(f.n_instructions()):
        op, ins, res = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            origin[res[0]] = (ins[0], ins[1])
            continue
        if op == ca.OP_OUTPUT:   # its "output" is (output index, element), not a register
            continue
        if op in (ca.OP_SIN, ca.OP_COS):
            src = origin.get(ins[0], (-1, -1))
            out.append(("sin" if op == ca.OP_SIN else "cos", *src))
        for r in res:
            origin.pop(r, None)
    return out


@pytest.mark.parametrize("name", ["a465_planar", "pelican", "puma560", "prism3"])
def test_every_function_computes_sin_and_cos_of_each_joint_once(built, name):
    _, rm, F = built(name)
    for fname, f in F.items():
        calls = trig_calls(f)
        assert all(i >= 0 for _, i, _ in calls), f"{fname}: sin/cos of a computed angle: {calls}"
        assert len(calls) == len(set(calls)), f"{fname}: a sin/cos evaluated twice: {calls}"
        q_calls = [c for c in calls if f.name_in(c[1]) == "q"]
        assert len(q_calls) <= 2 * rm.n
        assert all(f.name_in(i) in ("q", "cam") for _, i, _ in calls), fname


def _gcc():
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("gcc not available")
    return cc


@pytest.mark.parametrize("name", ["a465_planar", "pelican", "puma560"])
@pytest.mark.parametrize("part", ["", "_derivatives"])
def test_generated_c_compiles_warning_free(name, part, tmp_path):
    c = REPO / "generated" / name / f"{name}{part}.c"
    cmd = [_gcc(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-c", str(c), "-o",
           str(tmp_path / "x.o")]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[:4000]


def test_generated_c_pairs_sin_and_cos(tmp_path):
    """gcc merges the sin and cos of one joint angle into one sincos call."""
    c = REPO / "generated" / "a465_planar" / "a465_planar.c"
    asm = tmp_path / "x.s"
    subprocess.run([_gcc(), "-std=c99", "-O2", "-S", str(c), "-o", str(asm)], check=True)
    text = asm.read_text()
    assert "sincos" in text


def test_a_chain_generates_and_loads(tmp_path, built):
    """A Chain given directly (as a URDF conversion gives it) generates, caches and loads;
    the loaded functions are the ones checked against Pinocchio above."""
    import servogen
    from servogen.model.generate import generate

    rep = generate(prismatic_chain(), tmp_path / "prism3")
    assert rep.regenerated and not generate(prismatic_chain(), tmp_path / "prism3").regenerated
    m = servogen.load(tmp_path / "prism3", backend="casadi")
    _, rm, F = built("prism3")
    for q, qd, qdd, pi in _states(rm, 9, 3):
        assert _rel(m.inverse_dynamics(q, qd, qdd, pi), F["inverse_dynamics"](q, qd, qdd, pi)) < 1e-15
    assert m.n_theta == len(rm.base.names) and m.n_pi == len(rm.chain.physical_vector())
