"""The ``"sympy"`` backend: every contract function by ``lambdify`` of a fresh derivation.

It re-derives the model from the description recorded in the manifest, and takes the
image-space functions from the SymPy image model (:mod:`servogen.derive.image`) — a
derivation independent of the CasADi composition in :mod:`servogen.model.functions`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp

from servogen.derive.image import ImageModel
from servogen.derive.model import derive
from servogen.errors import BackendMismatchError, InputError
from servogen.robots import from_dict


def _lam(args, expr):
    f = sp.lambdify([list(a) for a in args], sp.Matrix(expr), modules="numpy", cse=True)
    return lambda *x: np.asarray(f(*x), float)


def lambdified(manifest: dict[str, Any]) -> dict[str, Callable[..., np.ndarray]]:
    """The ``"sympy"`` backend's functions: the model derived again from the manifest's
    description and ``lambdify``-ed.

    Parameters
    ----------
    manifest : dict
        A generated model's manifest.

    Returns
    -------
    dict
        Function name -> callable.

    Raises
    ------
    InputError
        A chain-built (URDF) or prismatic robot, which the Lagrangian derivation does not cover.
    """
    if "chain" in manifest["description"]:
        raise InputError(
            f"robot {manifest['robot']!r} was generated from a chain (e.g. URDF): the sympy backend "
            "re-derives DH and planar descriptions only; use backend='compiled' or 'casadi'")
    robot = from_dict(manifest["description"], origin=f"manifest of {manifest['robot']!r}")
    if any(getattr(L, "joint", "revolute") != "revolute" for L in robot.links):
        raise InputError(
            f"robot {manifest['robot']!r} has a prismatic joint: the sympy backend's Lagrangian "
            "derivation covers revolute arms only; use backend='compiled' or 'casadi'")
    m = derive(robot)
    if tuple(m.base.names) != tuple(manifest["layouts"]["theta"]):
        raise BackendMismatchError(
            f"sympy backend: base parameters {m.base.names} differ from the manifest's "
            f"{manifest['layouts']['theta']}: regenerate the model (servogen generate)")
    s = m.sym
    q, qd, qdd, pi = s.q, s.qd, s.qdd, s.pi
    H = _lam([q, pi], m.in_pi(m.H))
    bias = _lam([q, qd, pi], m.in_pi(m.C * qd + m.D * qd + m.g))
    out = {
        "fk": _lam([q], m.numeric(m.x)),
        "jacobian": _lam([q], m.numeric(m.J)),
        "jacobian_dot": _lam([q, qd], m.numeric(m.Jd)),
        "inertia": H,
        "coriolis": _lam([q, qd, pi], m.in_pi(m.C)),
        "gravity": _lam([q, pi], m.in_pi(m.g)),
        "inverse_dynamics": _lam([q, qd, qdd, pi], m.in_pi(m.tau)),
        "forward_dynamics": lambda q_, qd_, tau_, pi_: np.linalg.solve(
            H(q_, pi_), np.ravel(tau_) - bias(q_, qd_, pi_).ravel()
        ),
        "regressor": _lam([q, qd, qdd], m.numeric(m.Y)),
        "regressor_sl": _lazy(lambda: _slotine_li(m)),
        "base_parameters": _lam([pi], m.beta),
    }
    # the *_theta variants: the model at the standard parameters that put theta on the
    # base columns and zero elsewhere (Y_std std' = Y theta = tau)
    th = sp.Matrix(sp.symbols(f"_theta1:{len(m.base.names) + 1}", real=True))
    emb = {p: 0 for p in s.std}
    for j, k in enumerate(m.base.pivots):
        emb[s.std[k]] = th[j]
    H_th = _lam([q, th], m.numeric(m.H).xreplace(emb))
    bias_th = _lam([q, qd, th], m.numeric(m.C * qd + m.D * qd + m.g).xreplace(emb))
    out["inverse_dynamics_theta"] = _lam([q, qd, qdd, th], m.numeric(m.Y) * th)
    out["forward_dynamics_theta"] = lambda q_, qd_, tau_, th_: np.linalg.solve(
        H_th(q_, th_), np.ravel(tau_) - bias_th(q_, qd_, th_).ravel())
    out.update(_derivatives(m, th, out, H_th))
    if "image" in manifest["functions"]:
        im = ImageModel(m)
        cam, v, a = im.cam, im.v, im.a
        out.update({
            "image": _lam([q, cam], m.numeric(im.y)),
            "image_jacobian": _lam([q, cam], m.numeric(im.image_jacobian)),
            "inertia_y": _lam([q, pi, cam], m.in_pi(im.H_y)),
            "coriolis_y": _lam([q, v, pi, cam], m.in_pi(im.C_y)),
            "damping_y": _lam([q, pi, cam], m.in_pi(im.D_y)),
            "gravity_y": _lam([q, pi, cam], m.in_pi(im.g_y)),
            "regressor_y": _lam([q, v, a, cam], m.numeric(im.Y_y)),
            "momentum_regressor_y": _lam([q, v, cam], m.numeric(im.Y_P)),
            "regressor_n_y": _lam([q, v, cam], m.numeric(im.Y_N)),
        })
    missing = set(manifest["functions"]) - set(out)
    if missing:
        raise BackendMismatchError(
            f"sympy backend lacks {sorted(missing)} of the manifest: use backend='compiled' "
            "or 'casadi'")
    return out


def _lazy(build):
    """A callable that builds its function on the first call."""
    f = None

    def call(*x):
        nonlocal f
        if f is None:
            f = build()
        return f(*x)

    return call


def _slotine_li(m):
    """``Y(q, q', v, a)`` of the Euler-Lagrange model: ``Y(q, 0, a)`` plus half the
    directional derivative in ``q'`` of ``Y(q, q', 0)`` along ``v``, at ``q'`` and at 0
    (model/functions.py gives the reasoning)."""
    s, n = m.sym, len(m.sym.q)
    v = sp.Matrix(sp.symbols(f"_v1:{n + 1}", real=True))
    a = sp.Matrix(sp.symbols(f"_a1:{n + 1}", real=True))
    Y = m.numeric(m.Y)
    Y0 = Y.xreplace(dict.fromkeys(s.qdd, 0))
    dY = sum((Y0.diff(s.qd[i]) * v[i] for i in range(n)), sp.zeros(*Y.shape))
    at_rest = dY.xreplace(dict.fromkeys(s.qd, 0))
    Ya = Y.xreplace({**dict.fromkeys(s.qd, 0), **dict(zip(s.qdd, a))})
    return _lam([s.q, s.qd, v, a], Ya + (dY + at_rest) / 2)


def _derivatives(m, th, out, H_th) -> dict:
    """``*_derivatives`` and their ``_theta`` forms: ``d tau/d q``, ``d tau/d q'`` by SymPy
    differentiation of the Lagrangian ``tau``; the forward dynamics' from them,
    ``-H^-1 d tau/d x`` at ``q'' = FD(q, q', tau)`` and ``H^-1``, by NumPy (``out`` holds
    the lambdified ``forward_dynamics``, ``forward_dynamics_theta`` and ``inertia``)."""
    s = m.sym
    q, qd, qdd = s.q, s.qd, s.qdd

    def id_derivatives(tau, p):
        def build():
            dq = _lam([q, qd, qdd, p], tau.jacobian(q))
            dqd = _lam([q, qd, qdd, p], tau.jacobian(qd))
            return lambda *x: (dq(*x), dqd(*x))
        return _lazy(build)

    def fd_derivatives(did, fd, H):
        def f(q_, qd_, tau_, p_):
            dq, dqd = did(q_, qd_, fd(q_, qd_, tau_, p_), p_)
            Hi = np.linalg.inv(H(q_, p_))
            return -Hi @ dq, -Hi @ dqd, Hi
        return f

    d = {"inverse_dynamics_derivatives": id_derivatives(m.in_pi(m.tau), s.pi),
         "inverse_dynamics_derivatives_theta": id_derivatives(m.numeric(m.Y) * th, th)}
    d["forward_dynamics_derivatives"] = fd_derivatives(
        d["inverse_dynamics_derivatives"], out["forward_dynamics"], out["inertia"])
    d["forward_dynamics_derivatives_theta"] = fd_derivatives(
        d["inverse_dynamics_derivatives_theta"], out["forward_dynamics_theta"], H_th)
    return d
