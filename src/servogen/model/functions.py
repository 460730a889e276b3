"""The public contract: one named ``casadi.Function`` per model quantity.

Joint-space quantities are converted step by step from the recursive programs of
:mod:`servogen.derive.recursive` (numbers exact, ``sin q_i, cos q_i`` once per joint);
the image-space quantities (two-joint planar arms) are composed in
CasADi from them by (6)–(16), so the SymPy image-space expressions of
:mod:`servogen.derive.image` stay an independent second derivation that the tests compare
against.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import casadi as ca
import sympy as sp

from servogen.codegen.derivatives import (
    PARTS,
    at_base_parameters,
    forward_dynamics_parts,
    products,
    with_products,
)
from servogen.codegen.linalg import ldl_solve
from servogen.codegen.negations import fold_negations
from servogen.codegen.reciprocals import shared_reciprocals
from servogen.codegen.slotine_li import slotine_li_form
from servogen.codegen.sympy_to_casadi import Converter, linear_combinations, program_to_sx, symbol_inputs

if TYPE_CHECKING:
    from servogen.derive.recursive import RecursiveModel
    from servogen.derive.rnea_derivatives import DerivativePrograms


@dataclass(frozen=True)
class Signature:
    """One contract function: its name, its inputs' and outputs' names, what it computes, and
    whether it exists only for two-joint planar arms (the image-space functions).

    Attributes
    ----------
    name : str
        The function's name (its C symbol after the robot's prefix).
    inputs, outputs : tuple of str
        Their names, in order.
    doc : str
        What it computes.
    image : bool
        An image-space function.
    """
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
    Signature("regressor_sl", ("q", "qd", "v", "a"), ("Y",),
              "Slotine-Li regressor: Y(q, qd, v, a) theta = H a + C(q, qd) v + D v + g (C Christoffel)"),
    Signature("base_parameters", ("pi",), ("theta",), "theta = beta(pi)"),
    Signature("inverse_dynamics_theta", ("q", "qd", "qdd", "theta"), ("tau",),
              "tau = Y(q, qd, qdd) theta, by the recursion in the base parameters"),
    Signature("forward_dynamics_theta", ("q", "qd", "tau", "theta"), ("qdd",),
              "qdd = H(theta)^-1 (tau - bias(theta)), in the base parameters"),
    Signature("inverse_dynamics_derivatives", ("q", "qd", "qdd", "pi"), ("dtau_dq", "dtau_dqd"),
              "partial derivatives of inverse_dynamics (d tau/d qdd = H is inertia)"),
    Signature("inverse_dynamics_derivatives_theta", ("q", "qd", "qdd", "theta"), ("dtau_dq", "dtau_dqd"),
              "partial derivatives of inverse_dynamics_theta (d tau/d qdd = H(theta))"),
    Signature("forward_dynamics_derivatives", ("q", "qd", "tau", "pi"), ("dqdd_dq", "dqdd_dqd", "dqdd_dtau"),
              "partial derivatives of forward_dynamics: -H^-1 d tau/d q, -H^-1 d tau/d qd, H^-1"),
    Signature("forward_dynamics_derivatives_theta", ("q", "qd", "tau", "theta"), ("dqdd_dq", "dqdd_dqd", "dqdd_dtau"),
              "partial derivatives of forward_dynamics_theta, in the base parameters"),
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

COMPOSED = frozenset({"forward_dynamics_derivatives", "forward_dynamics_derivatives_theta"})
"""The functions built as a scalar graph and dense products
(:func:`servogen.codegen.derivatives.with_products`) on arms of :data:`PRODUCTS_FROM`
joints or more: MX functions; on shorter arms, and all others, SX."""

PRODUCTS_FROM = 7
"""The fewest joints for which the forward-dynamics derivatives' products are dense loops:
measured with ``benchmarks/bench_native.py`` (2-core AMD EPYC VM, ``-O3``), 5–9 % faster
on the 7-joint KUKA iiwa and Panda, no faster on the 6-joint UR5; below that the unrolled
scalar products are short and the MX function's buffer copies are not worth it."""


def signatures_for(model: RecursiveModel) -> list[Signature]:
    """The functions a robot has: image-space ones only for two-joint planar arms.

    Parameters
    ----------
    model : servogen.derive.recursive.RecursiveModel or description
        The robot.

    Returns
    -------
    list of Signature
        Its functions.
    """
    image = model.chain.planar and model.n == 2
    return [s for s in SIGNATURES if image or not s.image]


def R_phi(phi: Any) -> Any:
    """The camera rotation ``R_phi`` (3) in CasADi.

    Parameters
    ----------
    phi : casadi.SX
        The rotation (rad).

    Returns
    -------
    casadi.SX
        2 x 2.
    """
    c, s = ca.cos(phi), ca.sin(phi)
    return ca.vertcat(ca.horzcat(c, s), ca.horzcat(s, -c))


def _inv2(M):
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return ca.vertcat(ca.horzcat(M[1, 1], -M[0, 1]), ca.horzcat(-M[1, 0], M[0, 0])) / det


def christoffel(H: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """``C_kj = sum_i 1/2 (dH_kj/dq_i + dH_ki/dq_j - dH_ij/dq_k) qd_i`` (so ``H' - 2C`` is
    skew), by differentiating the recursive ``H``.

    Parameters
    ----------
    H : casadi.SX
        The inertia matrix.
    q, qd : casadi.SX
        Joint angles and velocities.

    Returns
    -------
    casadi.SX
        ``C``.
    """
    n = q.numel()
    dH = [ca.jacobian(H[:, j], q) for j in range(n)]        # dH[j][k, i] = dH_kj / dq_i
    C = ca.SX(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = 0.5 * sum(((dH[j][k, i] + dH[i][k, j] - dH[j][i, k]) * qd[i] for i in range(n)), ca.SX(0))
    return C


def _monomial_factors(f: sp.Expr) -> list | None:
    """The symbols of a monomial with their multiplicities (``c**2*m -> [c, c, m]``), or
    None when ``f`` is not a product of positive integer powers of symbols."""
    powers = f.as_powers_dict()
    if not all(s.is_Symbol and k.is_Integer and k > 0 for s, k in powers.items()):
        return None
    return [s for s, k in powers.items() for _ in range(int(k))]


def _std_of_pi_sx(exprs: list, pi: dict) -> list[ca.SX]:
    """The standard parameters of the physical ones (``sym.std_of_pi``: about each link
    frame's origin, from the mass, centre of mass and inertia about it) in CasADi, with
    each cubic term written as a shared quadratic times a symbol: ``m c_a c_b = (m c_a)
    c_b``, the pair chosen by how many cubic terms each symbol is in (the mass first,
    so ``m c_a`` is also the first moment ``MX``...). ``I_xx + m c_y^2 + m c_z^2``
    becomes ``I_xx + MY c_y + MZ c_z`` and ``I_xy - m c_x c_y`` becomes ``I_xy - MX c_y``
    (the KUKA iiwa's ``inertia``: 698 operations against 715 with the squares).

    Parameters
    ----------
    exprs : list of sympy.Expr
        The standard parameters as polynomials in the physical ones.
    pi : dict
        Physical symbol -> SX.

    Returns
    -------
    list of casadi.SX
        The standard parameters.
    """
    conv = Converter(pi)
    terms = [[t.as_coeff_Mul() for t in sp.Add.make_args(sp.expand(e))] for e in exprs]
    count: Counter = Counter()
    for ts in terms:
        for _, f in ts:
            fl = _monomial_factors(f)
            if fl is not None and len(fl) == 3:
                count.update(set(fl))
    out = []
    for ts in terms:
        acc = None
        for c, f in ts:
            fl = _monomial_factors(f)
            if fl is not None and len(fl) == 3:
                fl.sort(key=lambda s: (-count[s], sp.default_sort_key(s)))
                node = conv.node(fl[0] * fl[1]) * conv.node(fl[2])
            else:
                node = conv.node(f)
            if c == -1:
                acc = -node if acc is None else acc - node
            else:
                node = node if c == 1 else conv.node(c) * node
                acc = node if acc is None else acc + node
        out.append(ca.SX(0) if acc is None else acc)
    return out


def build_functions(model: RecursiveModel, *, cse: bool = True) -> tuple[dict[str, ca.Function], dict]:
    """All contract functions of a :class:`~servogen.derive.recursive.RecursiveModel`.

    Every function starts from ``sin q_i``, ``cos q_i`` computed once per joint; the
    recursive programs are converted step by step. ``inverse_dynamics`` is the
    Newton–Euler recursion, ``gravity`` the recursion at rest, ``inertia`` the
    composite-rigid-body recursion, ``coriolis`` its Christoffel form,
    ``forward_dynamics`` an LDL^T solve with the recursion's bias at ``qdd = 0``; the
    ``*_theta`` variants take the base parameters instead of ``pi`` (no per-call map).

    Returns the functions by name and the conversion timings.

    Parameters
    ----------
    model : servogen.derive.recursive.RecursiveModel
        The programs.
    cse : bool
        Merge repeated subexpressions.

    Returns
    -------
    tuple
        ``(functions, timings)``.
    """
    t0 = time.perf_counter()
    n, sym = model.n, model.sym
    npi, nth = len(sym.pi), len(model.base.names)
    q, qd, qdd, tau = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd", "tau"))
    pi = ca.SX.sym("pi", npi)
    theta = ca.SX.sym("theta", nth)
    trig = {}
    for i in range(n):
        trig[sym.s[i]] = ca.sin(q[i])   # once per joint
        trig[sym.c[i]] = ca.cos(q[i])
        trig[sym.q[i]] = q[i]
    zero = {s: ca.SX(0) for s in (*sym.qd, *sym.qdd)}
    rates = {**symbol_inputs(sym.qd, qd), **symbol_inputs(sym.qdd, qdd)}
    pis = symbol_inputs(sym.pi, pi)
    std_pi = dict(zip(sym.std, _std_of_pi_sx(list(sym.std_of_pi), pis)))
    std_th = {s: ca.SX(0) for s in sym.std}
    for j, k in enumerate(model.base.pivots):
        std_th[sym.std[k]] = theta[j]
    P = model.program

    def sx(outputs, *maps, shape=None):
        env = {**trig}
        for m in maps:
            env.update(m)
        flat = program_to_sx(P, list(outputs), env)
        if shape is None:
            return ca.vertcat(*flat) if flat else ca.SX(0, 1)
        r, c = shape
        return ca.reshape(ca.vertcat(*flat), c, r).T if flat else ca.SX(r, c)

    Hs = list(model.H)
    x = sx(model.x)
    J = ca.jacobian(x, q)
    Jd = ca.jtimes(J, q, qd)
    H = sx(Hs, std_pi, shape=(n, n))
    g = sx(model.tau_pi, pis, zero)
    tau_pi = sx(model.tau_pi, pis, rates)
    bias = sx(model.tau_pi, pis, rates, {s: ca.SX(0) for s in sym.qdd})
    C = christoffel(H, q, qd)
    fv = [std_pi.get(s, ca.SX(0)) for s in (sp.Symbol(f"FV{i}", real=True) for i in range(1, n + 1))]
    D = ca.diag(ca.vertcat(*fv))
    Y = sx(list(model.Y), rates, shape=model.Y.shape)
    v_sl, a_sl = ca.SX.sym("v", n), ca.SX.sym("a", n)
    Y_sl = slotine_li_form(lambda x, z: sx(list(model.Y), symbol_inputs(sym.qd, x),
                                           symbol_inputs(sym.qdd, z), shape=model.Y.shape),
                           qd, v_sl, a_sl)
    # theta = T std (T numbers) over the std of pi above: the products m c shared with it
    beta = ca.vertcat(*linear_combinations(list(model.base.theta_of_std), std_pi))
    H_th = sx(Hs, std_th, shape=(n, n))
    tau_th = sx(model.tau, std_th, rates)
    bias_th = sx(model.tau, std_th, rates, {s: ca.SX(0) for s in sym.qdd})
    t_convert = time.perf_counter() - t0

    t0 = time.perf_counter()
    exprs = {
        "fk": ([q], [x]),
        "jacobian": ([q], [J]),
        "jacobian_dot": ([q, qd], [Jd]),
        "inertia": ([q, pi], [H]),
        "coriolis": ([q, qd, pi], [C]),
        "gravity": ([q, pi], [g]),
        "inverse_dynamics": ([q, qd, qdd, pi], [tau_pi]),
        "forward_dynamics": ([q, qd, tau, pi], [ldl_solve(H, tau - bias)]),
        "regressor": ([q, qd, qdd], [Y]),
        "regressor_sl": ([q, qd, v_sl, a_sl], [Y_sl]),
        "base_parameters": ([pi], [beta]),
        "inverse_dynamics_theta": ([q, qd, qdd, theta], [tau_th]),
        "forward_dynamics_theta": ([q, qd, tau, theta], [ldl_solve(H_th, tau - bias_th)]),
    }
    if model.derivatives is not None:
        exprs.update(_derivative_exprs(cast("DerivativePrograms", model.derivatives), q, qd, tau, theta,
                                       {**trig, **std_th}, sym))
    if n == 2 and model.chain.planar:
        exprs.update(_image_exprs(q, qd, qdd, pi, x, J, Jd, H, C, D, g, Y, nth))
    def finish(name, i, o, names_in, names_out):
        o = [ca.densify(e) for e in o]
        if cse:  # across the outputs: a multi-output function computes sin q once
            o = ca.cse(o)
        # a denominator shared by several divisions (the LDL^T pivots, the image model's
        # alpha_l and det J) inverted once (codegen/reciprocals.py)
        # and the negations folded into the sums and products using them (codegen/negations.py)
        return fold_negations(shared_reciprocals(ca.Function(name, i, o, names_in, names_out)))

    # the forward-dynamics derivatives' products: dense (an MX function around the finished
    # scalar part, codegen/derivatives.with_products) on long arms, else unrolled in the SX
    dense = COMPOSED if n >= PRODUCTS_FROM else frozenset()

    def theta_exprs(s: Signature) -> tuple[list, list]:
        ins, outs = exprs[s.name]
        return ins, (list(products(*outs)) if s.name in COMPOSED and s.name not in dense else outs)

    def outputs(s):
        return list(PARTS) if s.name in dense else list(s.outputs)

    def contract(s, f):
        return with_products(f, s.name, list(s.inputs), list(s.outputs)) if s.name in dense else f

    funcs: dict[str, ca.Function] = {}
    theta_forms: dict[str, ca.Function | None] = {}
    for s in signatures_for(model):
        if s.name in exprs:
            f = theta_forms.pop(s.name, None) or finish(s.name, *theta_exprs(s), list(s.inputs), outputs(s))
            funcs[s.name] = contract(s, f)
            continue
        # a derivative's pi form (issue 25): its finished theta form at theta = beta(pi)
        th = SIGNATURE[s.name + "_theta"]
        theta_forms[th.name] = f = finish(th.name, *theta_exprs(th), list(th.inputs), outputs(th))
        funcs[s.name] = contract(s, finish(s.name, *at_base_parameters(f, funcs["base_parameters"]),
                                           list(s.inputs), outputs(s)))
    return funcs, {"convert": t_convert, "compose": time.perf_counter() - t0}


def _derivative_exprs(d: DerivativePrograms, q: ca.SX, qd: ca.SX, tau: ca.SX, theta: ca.SX, env: dict,
                      sym: Any) -> dict[str, tuple[list, list]]:
    """The ``_theta`` forms of the derivatives (issue 25) from the derivative recursion
    ``d`` (:class:`~servogen.derive.rnea_derivatives.DerivativePrograms`, in the base
    parameters), converted step by step; the forward dynamics' from its ``H``, bias and
    the inverse-dynamics derivatives at ``q'' = FD`` (:mod:`servogen.codegen.derivatives`):
    their scalar part (``PARTS``), which :func:`build_functions` completes with the
    products."""
    n = q.numel()
    env = {**env, **symbol_inputs(sym.qd, qd)}

    def mat(outs):
        return ca.reshape(ca.vertcat(*outs), n, n).T

    def at(qdd):
        outs = program_to_sx(d.program, [*d.dtau_dq, *d.dtau_dqd], {**env, **symbol_inputs(sym.qdd, qdd)})
        return mat(outs[:n * n]), mat(outs[n * n:])

    outs = program_to_sx(d.program, [*d.H, *d.bias], env)
    H, bias = mat(outs[:n * n]), ca.vertcat(*outs[n * n:])
    qdd = ca.SX.sym("qdd", n)
    return {"inverse_dynamics_derivatives_theta": ([q, qd, qdd, theta], list(at(qdd))),
            "forward_dynamics_derivatives_theta": ([q, qd, tau, theta],
                                                   list(forward_dynamics_parts(H, bias, tau, at)))}


def _image_exprs(q, qd, qdd, pi, x, J, Jd, H, C, D, g, Y, nth):
    """(3)–(16) composed from the joint-space SX graphs."""
    cam = ca.SX.sym("cam", 8)
    v, a, yd = ca.SX.sym("v", 2), ca.SX.sym("a", 2), ca.SX.sym("yd", 2)
    alpha, focal, o3, phi = cam[0], cam[1], cam[2], cam[3]
    al = alpha * focal / (o3 - focal)                                   # alpha_l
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
