"""The law with every per-run value as an input: one compiled library for many runs.

:func:`parametric_law` is :func:`servogen.control.law.law_function` with the
configuration's values (gains incl. ``Gamma``, bounds, nominal camera, ``T``, the
circle's centre, radius and rate) as one input ``prm`` after ``x`` — the layout and the
symbolic configuration of the exported C controller's ``params``
(:func:`param_fields`, which :mod:`servogen.deploy` uses), so the law is
written once. :func:`law_parameters` gives the values of ``prm`` for a configuration and
:func:`law_key` what the generated code still depends on (the model, adaptive or not, the
theta update, the trajectory's kind: a non-circle trajectory's values stay constants).

Knows nothing of plants, simulation or compiling.
"""

from __future__ import annotations

import hashlib
import json
import types
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from servogen.camera_layout import CAMERA_NAMES
from servogen.codegen.compile import source_hash as _source_hash


# ------------------------------------------------------------------ the layout of prm
@dataclass(frozen=True)
class Field:
    """One member of a C struct of doubles: ``double name[size]`` (``size == 1``: scalar)."""

    name: str
    size: int
    doc: str
    value: tuple = ()

    def c_decl(self):
        return f"double {self.name};" if self.size == 1 else f"double {self.name}[{self.size}];"


def _offsets(fields):
    out, i = {}, 0
    for f in fields:
        out[f.name] = slice(i, i + f.size)
        i += f.size
    return out, i


_UNBOUNDED = 1e300  # |theta_hat| never reaches it; finite, so it prints as a C literal


def _vals(v):
    return tuple(float(x) for x in np.ravel(np.asarray(v, float)))


def param_fields(config, trajectory, singular_offset=0.0):
    """Layout and default values of ``<name>_params`` for a controller configuration
    (:class:`~servogen.control.state.ControllerConfig`) and its circle trajectory;
    ``singular_offset`` is ``delta`` of ``det J = l1 r sin(q2 + delta)``
    (:func:`servogen.control.singularity.arm_geometry`: the target's offset angle)."""
    g, p, b, tr = config.gains, config.p, config.bounds, trajectory
    if b is None:  # the non-adaptive law has no estimate to bound: bounds that never bite
        wide = np.full(p, _UNBOUNDED)
        b = types.SimpleNamespace(L=-wide, l=-wide, u=wide, U=wide)
    return [
        Field("T", 1, "sample time (s)", (config.T,)),
        Field("singular_tol", 1, "fabs(sin(q_2 + singular_offset)) = |det J| / (l1 r) below "
              "this: singular configuration", (config.singular_tol,)),
        Field("singular_offset", 1, "delta of det J = l1 r sin(q_2 + delta) (rad)",
              (float(singular_offset),)),
        Field("Lambda_z", 2, "observer gain (18), (20)", _vals(g.diag("Lambda_z"))),
        Field("Lambda_y", 2, "sliding-surface gain (24)", _vals(g.diag("Lambda_y"))),
        Field("k_d", 1, "observer gain (19)", (g.k_d,)),
        Field("K_beta", 2, "integral sliding gain (29)", _vals(g.diag("K_beta"))),
        Field("K_gamma", 2, "integral sliding gain (22)", _vals(g.diag("K_gamma"))),
        Field("K_p", 2, "feedback gain (30), (33)", _vals(g.diag("K_p"))),
        Field("k", 1, "decay rate of s_d (26) (1/s)", (g.k,)),
        Field("lambda_f", 1, "filter pole of W(s) (1/s)", (g.lambda_f,)),
        Field("forgetting", 1, "forgetting rate of Z, b (46) (1/s)", (g.forgetting,)),
        Field("zeta_0", 1, "prediction-error weight (45)-(48)", (g.zeta_0,)),
        Field("zeta_2", 1, "prediction-error weight (46)", (g.zeta_2,)),
        Field("alpha_1", 1, "zeta_1 rule (48)", (g.alpha_1,)),
        Field("alpha_2", 1, "zeta_1 rule (48)", (g.alpha_2,)),
        Field("eps_1", 1, "zeta_1 rule (48)", (g.eps_1,)),
        Field("eps_2", 1, "zeta_1 rule (48)", (g.eps_2,)),
        Field("Gamma", p, "adaptation gain (44), diagonal", _vals(g.diag("Gamma", p))),
        Field("rho", p, "bounding-term gain (49)", _vals(g.diag("rho", p))),
        Field("theta_L", p, "outer lower bound L of theta_hat", _vals(b.L)),
        Field("theta_l", p, "inner lower bound l (49)", _vals(b.l)),
        Field("theta_u", p, "inner upper bound u (49)", _vals(b.u)),
        Field("theta_U", p, "outer upper bound U of theta_hat", _vals(b.U)),
        Field("theta_hat0", p, "theta_hat at init", _vals(config.theta_hat0)),
        Field("cam", 8, f"nominal camera [{', '.join(CAMERA_NAMES)}] (phi = phi')",
              _vals(config.camera)),
        Field("traj_center", 2, "circle (52) centre (px)", _vals(tr.center)),
        Field("traj_radius", 1, "circle (52) radius (px)", (float(tr.radius),)),
        Field("traj_omega", 1, "circle (52) angular rate (rad/s)", (float(tr.omega),)),
    ]


def _symbols(fields, name):
    """An SX vector for ``fields`` and a dict of its slices by field name."""
    off, n = _offsets(fields)
    v = ca.SX.sym(name, n)
    return v, {f.name: v[off[f.name]] for f in fields}


_SCALAR_GAINS = ("k", "k_d", "lambda_f", "forgetting", "zeta_0", "zeta_2", "alpha_1",
                 "alpha_2", "eps_1", "eps_2")


class _SymbolicGains:
    """:class:`~servogen.control.gains.Gains` whose values are the symbols ``P``."""

    def __init__(self, P):
        self._P = P
        for key in _SCALAR_GAINS:
            setattr(self, key, P[key])

    def diag(self, name, n=2):
        return self._P[name]


def _symbolic_configuration(config, P):
    """A stand-in for ``config`` (a ControllerConfig) whose values are the symbols ``P``,
    and the circle trajectory with symbolic parameters."""
    from servogen.control.trajectories import Circle

    bounds = types.SimpleNamespace(n=config.p, L=P["theta_L"], l=P["theta_l"],
                                   u=P["theta_u"], U=P["theta_U"])
    cfg = types.SimpleNamespace(
        camera=P["cam"], gains=_SymbolicGains(P), bounds=bounds, T=P["T"], p=config.p,
        theta_hat0=P["theta_hat0"], adaptive=config.adaptive,
        theta_update=config.theta_update, singular_tol=P["singular_tol"])
    c = P["traj_center"]
    traj = Circle(center=(c[0], c[1]), radius=P["traj_radius"], omega=P["traj_omega"])
    return cfg, traj



# ------------------------------------------------------------------ keys
SOURCES = ("servogen.control.law", "servogen.control.state", "servogen.control.trajectories",
           "servogen.control.parametric", "servogen.camera_layout", "servogen.codegen.c_code",
           "servogen.codegen.compile", "servogen.codegen.linalg", "servogen.codegen.reciprocals")
"""Modules whose code shapes the parametric law's C (their text is part of the key)."""



def source_hash(modules=SOURCES):
    """SHA-256 of the text of ``modules`` (:func:`servogen.codegen.compile.source_hash`)."""
    return _source_hash(modules)


def model_hash(model):
    """Hash of the generated model's manifest (its folder when it has none)."""
    folder = Path(getattr(model, "path", "") or ".")
    man = folder / "manifest.json"
    return hashlib.sha256(man.read_bytes()).hexdigest() if man.is_file() else str(folder)


def _config_view(config):
    """``config`` with stand-in bounds when it has none (the non-adaptive law never
    reads them)."""
    if config.bounds is not None:
        return config
    z = np.zeros(config.p)
    return types.SimpleNamespace(
        camera=config.camera, gains=config.gains, T=config.T, p=config.p,
        theta_hat0=config.theta_hat0, adaptive=config.adaptive,
        theta_update=config.theta_update, singular_tol=config.singular_tol,
        bounds=types.SimpleNamespace(n=config.p, L=z, l=z, u=z, U=z))


def is_circle(trajectory):
    from servogen.control.trajectories import Circle

    return type(trajectory) is Circle


def law_fields(config, trajectory):
    """The layout (and values) of ``prm``: a list of fields ``name, size, doc, value``."""
    from servogen.control.trajectories import Circle

    return param_fields(_config_view(config), trajectory if is_circle(trajectory) else Circle())


def law_parameters(config, trajectory):
    """The values of ``prm`` for ``config`` (a ControllerConfig) and ``trajectory``."""
    return np.array([v for f in law_fields(config, trajectory) for v in f.value], float)


def _trajectory_text(trajectory):
    """A non-circle trajectory's type and every attribute (its values are constants of
    the code)."""
    items = sorted((k, np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                   for k, v in vars(trajectory).items())
    return f"{type(trajectory).__module__}.{type(trajectory).__qualname__}{items!r}"


def law_key(model, config, trajectory):
    """A dict of what the parametric law's code depends on (JSON-serialisable)."""
    import casadi as ca

    return {"robot": getattr(model, "name", "robot"), "manifest": model_hash(model),
            "p": int(config.p), "adaptive": bool(config.adaptive),
            "theta_update": config.theta_update,
            "trajectory": "circle" if is_circle(trajectory) else _trajectory_text(trajectory),
            "casadi": ca.__version__, "source": source_hash()}


def digest(d):
    """A short hash of the JSON of ``d``."""
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def parametric_law(model, config, trajectory, name="law"):
    """``law(t, q, y, x, prm) -> (tau, x_next, aux)``: the law of one sample with
    ``prm`` (:func:`law_parameters`) as its configuration.

    Returns ``(function, n_prm)``.
    """
    from servogen.control.law import law_function

    prm, P = _symbols(law_fields(config, trajectory), "prm")
    cfg, circle = _symbolic_configuration(_config_view(config), P)
    traj = circle if is_circle(trajectory) else trajectory
    return law_function(model, cfg, traj, name=name, parameters={"prm": prm}), prm.numel()
