"""The law with every per-run value as an input: one compiled library for many runs.

:func:`parametric_law` is :func:`servogen.runtime.law.law_function` with the
configuration's values (gains incl. ``Gamma``, bounds, nominal camera, ``T``, the
circle's centre, radius and rate) as one input ``prm`` after ``x`` — the layout and the
symbolic configuration of the exported C controller's ``params``
(:func:`servogen.export.c_controller.generator.param_fields`), so the law is written
once. :func:`law_parameters` gives the values of ``prm`` for a configuration and
:func:`law_key` what the generated code still depends on (the model, adaptive or not, the
theta update, the trajectory's kind: a non-circle trajectory's values stay constants).

Knows nothing of plants, simulation or compiling.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import types
from pathlib import Path

import numpy as np

SOURCES = ("servogen.runtime.law", "servogen.runtime.state", "servogen.runtime.trajectories",
           "servogen.runtime.parametric", "servogen.camera_layout",
           "servogen.export.c_controller.generator", "servogen.export.c_code",
           "servogen.export.compile")
"""Modules whose code shapes the parametric law's C (their text is part of the key)."""

_HASHES = {}


def source_hash(modules=SOURCES):
    """SHA-256 of the text of ``modules`` (computed once per process)."""
    modules = tuple(modules)
    if modules not in _HASHES:
        h = hashlib.sha256()
        for mod in modules:
            h.update(Path(importlib.util.find_spec(mod).origin).read_bytes())
        _HASHES[modules] = h.hexdigest()
    return _HASHES[modules]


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
    from servogen.runtime.trajectories import Circle

    return type(trajectory) is Circle


def law_fields(config, trajectory):
    """The layout (and values) of ``prm``: a list of fields ``name, size, doc, value``."""
    from servogen.export.c_controller.generator import param_fields
    from servogen.runtime.trajectories import Circle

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
    from servogen.export.c_controller.generator import _symbolic_configuration, _symbols
    from servogen.runtime.law import law_function

    prm, P = _symbols(law_fields(config, trajectory), "prm")
    cfg, circle = _symbolic_configuration(_config_view(config), P)
    traj = circle if is_circle(trajectory) else trajectory
    return law_function(model, cfg, traj, name=name, parameters={"prm": prm}), prm.numel()
