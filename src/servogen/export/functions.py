"""The public contract: one named ``casadi.Function`` per model quantity.

Joint-space quantities are converted from the SymPy derivation with the description's
numbers substituted; the image-space quantities (two-joint planar arms) are composed in
CasADi from them by (6)–(16), so the SymPy image-space expressions of
:mod:`servogen.derive.image` stay an independent second derivation that the tests compare
against.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from servogen.export.sympy_to_casadi import Converter, symbol_inputs


@dataclass(frozen=True)
class Signature:
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    doc: str
    image: bool = False


SIGNATURES: tuple[Signature, ...] = (
    Signature("fk", ("q",), ("x",), "target position x(q) in the robot frame"),
    Signature("jacobian", ("q",), ("J",), "J = dx/dq"),
    Signature("jacobian_dot", ("q", "qd"), ("Jd",), "J' = sum_i dJ/dq_i qd_i"),
    Signature("inertia", ("q", "pi"), ("H",), "inertia matrix H(q)"),
    Signature("coriolis", ("q", "qd", "pi"), ("C",), "Coriolis matrix C(q, qd) (Christoffel)"),
    Signature("gravity", ("q", "pi"), ("g",), "gravity vector g(q)"),
    Signature("inverse_dynamics", ("q", "qd", "qdd", "pi"), ("tau",), "tau = H qdd + C qd + D qd + g"),
    Signature("forward_dynamics", ("q", "qd", "tau", "pi"), ("qdd",), "qdd = H^-1 (tau - C qd - D qd - g)"),
    Signature("regressor", ("q", "qd", "qdd"), ("Y",), "Y(q, qd, qdd) theta = H qdd + C qd + D qd + g"),
    Signature("base_parameters", ("pi",), ("theta",), "theta = beta(pi)"),
    Signature("image", ("q", "cam"), ("y",), "(3) y = alpha_l R_phi (x - o) + [u0, v0]", True),
    Signature("image_jacobian", ("q", "cam"), ("J_img",), "(6) alpha_l R_phi J", True),
    Signature("inertia_y", ("q", "pi", "cam"), ("H_y",), "(12) H_y", True),
    Signature("coriolis_y", ("q", "yd", "pi", "cam"), ("C_y",), "(13) C_y(q, y')", True),
    Signature("damping_y", ("q", "pi", "cam"), ("D_y",), "(14) D_y", True),
    Signature("gravity_y", ("q", "pi", "cam"), ("g_y",), "(15) g_y", True),
    Signature("regressor_y", ("q", "v", "a", "cam"), ("Y_y",), "Y_y(q,v,a) theta = H_y a + C_y(q,v) v + D_y v + g_y", True),
    Signature("momentum_regressor_y", ("q", "v", "cam"), ("Y_P",), "Y_P(q,v) theta = H_y v", True),
    Signature("regressor_n_y", ("q", "v", "cam"), ("Y_N",), "Y_N theta = (C_y - H_y') v + D_y v + g_y", True),
)
SIGNATURE = {s.name: s for s in SIGNATURES}


def signatures_for(model) -> list[Signature]:
    """The functions a robot has: image-space ones only for two-joint planar arms."""
    image = model.robot.kind == "planar" and model.robot.n == 2
    return [s for s in SIGNATURES if image or not s.image]


def R_phi(phi):
    c, s = ca.cos(phi), ca.sin(phi)
    return ca.vertcat(ca.horzcat(c, s), ca.horzcat(s, -c))


def _inv2(M):
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return ca.vertcat(ca.horzcat(M[1, 1], -M[0, 1]), ca.horzcat(-M[1, 0], M[0, 0])) / det


INLINE_LIMIT = 5000  # instructions of inertia + coriolis above which dynamics call them


def build_functions(model, *, cse: bool = True, inline_limit: int = INLINE_LIMIT
                    ) -> tuple[dict[str, ca.Function], dict]:
    """All contract functions of a derived :class:`~servogen.derive.model.JointModel`.

    ``inverse_dynamics`` and ``forward_dynamics`` inline ``H``, ``C`` and ``g`` unless
    those exceed ``inline_limit`` instructions together; then they call them.

    Returns the functions by name and the conversion timings.
    """
    t0 = time.perf_counter()
    n, sym = model.n, model.sym
    npi, nth = len(sym.pi), len(model.base.names)
    q, qd, qdd, tau = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd", "tau"))
    pi = ca.SX.sym("pi", npi)
    ins = {**symbol_inputs(sym.q, q), **symbol_inputs(sym.qd, qd), **symbol_inputs(sym.qdd, qdd),
           **symbol_inputs(sym.pi, pi)}
    conv = Converter(ins)

    def sx(M):
        M = sp.Matrix(M)
        flat = conv.convert(list(M))
        return ca.reshape(ca.vertcat(*flat), M.shape[1], M.shape[0]).T if flat else ca.SX(*M.shape)

    x = sx(model.numeric(model.x))
    J = sx(model.numeric(model.J))
    Jd = sx(model.numeric(model.Jd))
    H = sx(model.in_pi(model.H))
    C = sx(model.in_pi(model.C))
    g = sx(model.in_pi(model.g))
    D = sx(model.in_pi(model.D))
    Y = sx(model.numeric(model.Y))
    theta = sx(model.beta)
    t_convert = time.perf_counter() - t0

    t0 = time.perf_counter()
    exprs = {
        "fk": ([q], [x]),
        "jacobian": ([q], [J]),
        "jacobian_dot": ([q, qd], [Jd]),
        "inertia": ([q, pi], [H]),
        "coriolis": ([q, qd, pi], [C]),
        "gravity": ([q, pi], [g]),
        "inverse_dynamics": ([q, qd, qdd, pi], [H @ qdd + C @ qd + D @ qd + g]),
        "forward_dynamics": ([q, qd, tau, pi], [ca.solve(H, tau - C @ qd - D @ qd - g)]),
        "regressor": ([q, qd, qdd], [Y]),
        "base_parameters": ([pi], [theta]),
    }
    if n == 2 and model.robot.kind == "planar":
        exprs.update(_image_exprs(q, qd, qdd, pi, x, J, Jd, H, C, D, g, Y, nth))
    funcs = {}
    for s in signatures_for(model):
        i, o = exprs[s.name]
        o = [ca.densify(e) for e in o]
        if cse:
            o = [ca.cse(e) for e in o]
        funcs[s.name] = ca.Function(s.name, i, o, list(s.inputs), list(s.outputs))
    if funcs["inertia"].n_instructions() + funcs["coriolis"].n_instructions() > inline_limit:
        _call_instead_of_inline(funcs, D, q, qd, pi)
    return funcs, {"convert": t_convert, "compose": time.perf_counter() - t0}


def _call_instead_of_inline(funcs, D, q, qd, pi):
    """Large models: ``inverse_dynamics`` and ``forward_dynamics`` *call* ``inertia``,
    ``coriolis`` and ``gravity`` instead of inlining copies of them, so the generated C
    holds each big expression once (a PUMA 560's C shrinks about 2x, and so does its
    compile time) at the cost of a few function calls."""
    n, npi = q.numel(), pi.numel()
    damping = ca.Function("joint_damping", [qd, pi], [ca.densify(D @ qd)], ["qd", "pi"], ["D_qd"])
    Q, QD, QDD, TAU, PI = (ca.MX.sym(k, m) for k, m in (("q", n), ("qd", n), ("qdd", n), ("tau", n), ("pi", npi)))
    H = funcs["inertia"](Q, PI)
    bias = funcs["coriolis"](Q, QD, PI) @ QD + damping(QD, PI) + funcs["gravity"](Q, PI)
    funcs["inverse_dynamics"] = ca.Function(
        "inverse_dynamics", [Q, QD, QDD, PI], [H @ QDD + bias], ["q", "qd", "qdd", "pi"], ["tau"])
    funcs["forward_dynamics"] = ca.Function(
        "forward_dynamics", [Q, QD, TAU, PI], [ca.solve(H, TAU - bias)], ["q", "qd", "tau", "pi"], ["qdd"])


def _image_exprs(q, qd, qdd, pi, x, J, Jd, H, C, D, g, Y, nth):
    """(3)–(16) composed from the joint-space SX graphs."""
    cam = ca.SX.sym("cam", 8)
    v, a, yd = ca.SX.sym("v", 2), ca.SX.sym("a", 2), ca.SX.sym("yd", 2)
    alpha, lam, o3, phi = cam[0], cam[1], cam[2], cam[3]
    al = alpha * lam / (o3 - lam)                                   # alpha_l
    R = R_phi(phi)
    Ji = _inv2(J)
    left = R @ Ji.T                                                 # R_phi J^-T

    def at(expr, qd_val=None, qdd_val=None):
        old, new = [], []
        if qd_val is not None:
            old.append(qd), new.append(qd_val)
        if qdd_val is not None:
            old.append(qdd), new.append(qdd_val)
        return ca.substitute([expr], old, new)[0] if old else expr

    def rate(w):                                                    # (64)
        return Ji @ R @ w / al

    def Ji_dot(qd_val):                                             # d/dt J^-1
        return -Ji @ at(Jd, qd_val) @ Ji

    def accel(w, acc):
        qdv = rate(w)
        return (Ji @ R @ acc + Ji_dot(qdv) @ R @ w) / al

    y = al * R @ (x - cam[4:6]) + cam[6:8]                          # (3)
    H_y = left @ H @ Ji @ R / al                                    # (12)
    qd_y = rate(yd)
    C_y = left @ (at(C, qd_y) @ Ji + H @ Ji_dot(qd_y)) @ R / al     # (13), §9 sign
    D_y = left @ D @ Ji @ R / al                                    # (14)
    g_y = left @ g                                                  # (15)
    qdv = rate(v)
    Y_y = left @ at(Y, qdv, accel(v, a))
    zero = ca.SX.zeros(2, 1)
    Y_P = left @ (at(Y, zero, rate(v)) - at(Y, zero, zero))         # H_y v
    Y_y0 = left @ at(Y, qdv, accel(v, zero))                        # C_y v + D_y v + g_y
    dYP = ca.reshape(ca.jtimes(ca.vec(Y_P), q, qdv), 2, nth)        # H_y' v, v held
    Y_N = Y_y0 - dYP
    return {
        "image": ([q, cam], [y]),
        "image_jacobian": ([q, cam], [al * R @ J]),
        "inertia_y": ([q, pi, cam], [H_y]),
        "coriolis_y": ([q, yd, pi, cam], [C_y]),
        "damping_y": ([q, pi, cam], [D_y]),
        "gravity_y": ([q, pi, cam], [g_y]),
        "regressor_y": ([q, v, a, cam], [Y_y]),
        "momentum_regressor_y": ([q, v, cam], [Y_P]),
        "regressor_n_y": ([q, v, cam], [Y_N]),
    }
