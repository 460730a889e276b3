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
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeGuard

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.camera_layout import CAMERA_NAMES
from servogen.codegen.compile import source_hash as _source_hash
from servogen.layout import Block, Layout

if TYPE_CHECKING:
    from servogen.control.law import LawConfig
    from servogen.control.trajectories import Circle, Trajectory
    from servogen.model.loader import Model


# ------------------------------------------------------------------ the layout of prm
def param_block(name: str, size: int, doc: str, value: Sequence[float] = ()) -> Block:
    """One member of a C struct of doubles, ``double name[size]`` (``size == 1``: a scalar),
    as a :class:`~servogen.layout.Block`.

    Parameters
    ----------
    name : str
        The member's name.
    size : int
        Its number of doubles.
    doc : str
        What it is.
    value : sequence of float
        Its default value.

    Returns
    -------
    servogen.layout.Block
        The block.
    """
    return Block(name, () if size == 1 else (int(size),), doc, tuple(value))


def offsets(blocks: Sequence[Block]) -> tuple[dict[str, slice], int]:
    """``(slices, size)`` of a list of blocks packed in order (:class:`~servogen.layout.Layout`).

    Parameters
    ----------
    blocks : sequence of servogen.layout.Block
        The blocks.

    Returns
    -------
    tuple
        ``(slices, size)``.
    """
    lay = Layout(tuple(blocks))
    return lay.slices, lay.size


_UNBOUNDED = 1e300  # |theta_hat| never reaches it; finite, so it prints as a C literal


def values_of(v: ArrayLike) -> tuple[float, ...]:
    """The floats of a number or an array, flattened.

    Parameters
    ----------
    v : float or array_like
        The value.

    Returns
    -------
    tuple of float
        The values.
    """
    return tuple(float(x) for x in np.ravel(np.asarray(v, float)))


def param_fields(config: LawConfig, trajectory: Circle, singular_offset: float = 0.0
                 ) -> list[Block]:
    """Layout and default values of ``<name>_params`` for a controller configuration
    (:class:`~servogen.control.state.ControllerConfig`) and its circle trajectory;
    ``singular_offset`` is ``delta`` of ``det J = l1 r sin(q2 + delta)``
    (:func:`servogen.control.singularity.arm_geometry`: the target's offset angle).

    Parameters
    ----------
    config : servogen.control.state.ControllerConfig
        The configuration.
    trajectory : servogen.control.trajectories.Circle
        The circle.
    singular_offset : float
        ``delta`` (rad).

    Returns
    -------
    list of servogen.layout.Block
        The fields, in order.
    """
    g, p, b, tr = config.gains, config.p, config.bounds, trajectory
    if b is None:  # the non-adaptive law has no estimate to bound: bounds that never bite
        wide = np.full(p, _UNBOUNDED)
        b = types.SimpleNamespace(L=-wide, l=-wide, u=wide, U=wide)
    return [
        param_block("T", 1, "sample time (s)", (config.T,)),
        param_block("singular_tol", 1, "fabs(sin(q_2 + singular_offset)) = |det J| / (l1 r) below "
              "this: singular configuration", (config.singular_tol,)),
        param_block("singular_offset", 1, "delta of det J = l1 r sin(q_2 + delta) (rad)",
              (float(singular_offset),)),
        param_block("Lambda_z", 2, "observer gain (18), (20)", values_of(g.diag("Lambda_z"))),
        param_block("Lambda_y", 2, "sliding-surface gain (24)", values_of(g.diag("Lambda_y"))),
        param_block("k_d", 1, "observer gain (19)", (g.k_d,)),
        param_block("K_beta", 2, "integral sliding gain (29)", values_of(g.diag("K_beta"))),
        param_block("K_gamma", 2, "integral sliding gain (22)", values_of(g.diag("K_gamma"))),
        param_block("K_p", 2, "feedback gain (30), (33)", values_of(g.diag("K_p"))),
        param_block("k", 1, "decay rate of s_d (26) (1/s)", (g.k,)),
        param_block("lambda_f", 1, "filter pole of W(s) (1/s)", (g.lambda_f,)),
        param_block("forgetting", 1, "forgetting rate of Z, b (46) (1/s)", (g.forgetting,)),
        param_block("zeta_0", 1, "prediction-error weight (45)-(48)", (g.zeta_0,)),
        param_block("zeta_2", 1, "prediction-error weight (46)", (g.zeta_2,)),
        param_block("alpha_1", 1, "zeta_1 rule (48)", (g.alpha_1,)),
        param_block("alpha_2", 1, "zeta_1 rule (48)", (g.alpha_2,)),
        param_block("eps_1", 1, "zeta_1 rule (48)", (g.eps_1,)),
        param_block("eps_2", 1, "zeta_1 rule (48)", (g.eps_2,)),
        param_block("Gamma", p, "adaptation gain (44), diagonal", values_of(g.diag("Gamma", p))),
        param_block("rho", p, "bounding-term gain (49)", values_of(g.diag("rho", p))),
        param_block("theta_L", p, "outer lower bound L of theta_hat", values_of(b.L)),
        param_block("theta_l", p, "inner lower bound l (49)", values_of(b.l)),
        param_block("theta_u", p, "inner upper bound u (49)", values_of(b.u)),
        param_block("theta_U", p, "outer upper bound U of theta_hat", values_of(b.U)),
        param_block("theta_hat0", p, "theta_hat at init", values_of(config.theta_hat0)),
        param_block("cam", 8, f"nominal camera [{', '.join(CAMERA_NAMES)}] (phi = phi')",
              values_of(config.camera)),
        param_block("traj_center", 2, "circle (52) centre (px)", values_of(tr.center)),
        param_block("traj_radius", 1, "circle (52) radius (px)", (float(tr.radius),)),
        param_block("traj_omega", 1, "circle (52) angular rate (rad/s)", (float(tr.omega),)),
    ]


def symbols(fields: Sequence[Block], name: str) -> tuple[Any, dict[str, Any]]:
    """An SX vector for ``fields`` and a dict of its slices by field name.

    Parameters
    ----------
    fields : sequence of servogen.layout.Block
        The fields.
    name : str
        The symbol's name.

    Returns
    -------
    tuple
        ``(casadi.SX, dict)``.
    """
    return Layout(tuple(fields)).symbol(name)


_SCALAR_GAINS = ("k", "k_d", "lambda_f", "forgetting", "zeta_0", "zeta_2", "alpha_1",
                 "alpha_2", "eps_1", "eps_2")


class _SymbolicGains:
    """:class:`~servogen.control.gains.Gains` whose values are the symbols ``P``."""

    def __init__(self, P: Mapping[str, Any]) -> None:
        self._P = P
        for key in _SCALAR_GAINS:
            setattr(self, key, P[key])

    def diag(self, name: str, n: int = 2) -> Any:
        return self._P[name]


def symbolic_configuration(config: LawConfig, P: Mapping[str, Any]
                           ) -> tuple[LawConfig, Circle]:
    """A stand-in for ``config`` (a ControllerConfig) whose values are the symbols ``P``,
    and the circle trajectory with symbolic parameters.

    Parameters
    ----------
    config : servogen.control.state.ControllerConfig
        The configuration.
    P : dict
        Field name -> its symbols.

    Returns
    -------
    tuple
        ``(config, trajectory)``.
    """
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
def source_hash(modules: Sequence[str] | None = None) -> str:
    """servogen's code hash (:func:`servogen.codegen.compile.source_hash`: the whole
    package by default).

    Parameters
    ----------
    modules : sequence of str, optional
        The modules to hash (default the whole package).

    Returns
    -------
    str
        The hash.
    """
    return _source_hash(modules)


def model_hash(model: Model) -> str:
    """Hash of the generated model's manifest (its folder when it has none).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    str
        The hash (or the folder's path).
    """
    folder = Path(getattr(model, "path", "") or ".")
    man = folder / "manifest.json"
    return hashlib.sha256(man.read_bytes()).hexdigest() if man.is_file() else str(folder)


def _config_view(config: LawConfig) -> LawConfig:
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


def is_circle(trajectory: Trajectory) -> TypeGuard[Circle]:
    """Whether ``trajectory`` is exactly a :class:`~servogen.control.trajectories.Circle`.

    Parameters
    ----------
    trajectory : servogen.control.trajectories.Trajectory
        The trajectory.

    Returns
    -------
    bool
        True for a circle.
    """
    from servogen.control.trajectories import Circle

    return type(trajectory) is Circle


def law_fields(config: LawConfig, trajectory: Trajectory) -> list[Block]:
    """The layout (and values) of ``prm``: a list of fields ``name, size, doc, value``.

    Parameters
    ----------
    config : servogen.control.state.ControllerConfig
        The configuration.
    trajectory : servogen.control.trajectories.Trajectory
        The trajectory (a circle's parameters are fields; any other: the default circle's).

    Returns
    -------
    list of servogen.layout.Block
        The fields.
    """
    from servogen.control.trajectories import Circle

    return param_fields(_config_view(config), trajectory if is_circle(trajectory) else Circle())


def law_parameters(config: LawConfig, trajectory: Trajectory) -> np.ndarray:
    """The values of ``prm`` for ``config`` (a ControllerConfig) and ``trajectory``.

    Parameters
    ----------
    config : servogen.control.state.ControllerConfig
        The configuration.
    trajectory : servogen.control.trajectories.Trajectory
        The trajectory.

    Returns
    -------
    numpy.ndarray
        ``prm``.
    """
    return np.array([v for f in law_fields(config, trajectory) for v in f.value], float)


def _trajectory_text(trajectory: Trajectory) -> str:
    """A non-circle trajectory's type and every attribute (its values are constants of
    the code)."""
    items = sorted((k, np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                   for k, v in vars(trajectory).items())
    return f"{type(trajectory).__module__}.{type(trajectory).__qualname__}{items!r}"


def law_key(model: Model, config: LawConfig, trajectory: Trajectory) -> dict[str, Any]:
    """A dict of what the parametric law's code depends on (JSON-serialisable).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    config : servogen.control.state.ControllerConfig
        The configuration.
    trajectory : servogen.control.trajectories.Trajectory
        The trajectory.

    Returns
    -------
    dict
        The key.
    """

    return {"robot": getattr(model, "name", "robot"), "manifest": model_hash(model),
            "p": int(config.p), "adaptive": bool(config.adaptive),
            "theta_update": config.theta_update,
            "trajectory": "circle" if is_circle(trajectory) else _trajectory_text(trajectory),
            # casadi's __init__.pyi does not declare the __version__ its __init__.py sets
            "casadi": ca.__version__,  # type: ignore[attr-defined]
            "source": source_hash()}


def digest(d: Mapping[str, Any]) -> str:
    """A short hash of the JSON of ``d``.

    Parameters
    ----------
    d : dict
        JSON-serialisable.

    Returns
    -------
    str
        16 hexadecimal digits.
    """
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def parametric_law(model: Model, config: LawConfig, trajectory: Trajectory,
                   name: str = "law") -> tuple[Any, int]:
    """``law(t, q, y, x, prm) -> (tau, x_next, aux)``: the law of one sample with
    ``prm`` (:func:`law_parameters`) as its configuration.

    Returns ``(function, n_prm)``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    config : servogen.control.state.ControllerConfig
        The configuration (its values: the defaults of ``prm``).
    trajectory : servogen.control.trajectories.Trajectory
        The trajectory.
    name : str
        The function's name.

    Returns
    -------
    tuple
        ``(casadi.Function, int)``.
    """
    from servogen.control.law import law_function

    prm, P = symbols(law_fields(config, trajectory), "prm")
    cfg, circle = symbolic_configuration(_config_view(config), P)
    traj = circle if is_circle(trajectory) else trajectory
    return law_function(model, cfg, traj, name=name, parameters={"prm": prm}), prm.numel()
