"""The export of the paper's laws (``arteaga-adaptive``, ``arteaga-nonadaptive``) on a
paper-format scenario: :func:`paper_spec`.

The law itself is not written here: :func:`step_graph` is the one place that asks the
runtime for the graph of observer + controller + adaptive law, with the configuration
values as symbols, so that they become the C ``params``; :func:`init_graph` is
``Controller.reset``. The rest is what only this law has: the singularity test
``|sin(q_2 + delta)| < singular_tol``, the rules of its gains, bounds and camera
(:data:`PARAM_RULES`, :func:`param_checks`), ``aux = [y_d, zeta_1]``, and its texts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

import casadi as ca
import numpy as np

from servogen.control.parametric import (  # the law's parameters: one definition
    is_circle,
    param_fields,
    symbolic_configuration,
    symbols,
)
from servogen.deploy.c_text import Checks
from servogen.deploy.kernels import cse, plant_graphs
from servogen.deploy.spec import Aux, ExportSpec, Measure, plant_fields
from servogen.errors import ScenarioError, UnsupportedRobotError
from servogen.layout import Block

if TYPE_CHECKING:
    from servogen.control.controller import Controller
    from servogen.control.trajectories import Circle, Trajectory
    from servogen.model.loader import Model
    from servogen.sim.rk4_plant import Plant
    from servogen.sim.scenarios import Scenario
    from servogen.sim.specs import SimPlant


class PaperRun(Protocol):
    """What the export reads of a paper-format run (:class:`servogen.sim.run.Run`)."""

    @property
    def model(self) -> Model: ...

    @property
    def controller(self) -> Controller: ...

    @property
    def trajectory(self) -> Trajectory: ...

    @property
    def plant(self) -> SimPlant: ...  # the RK4 Plant when exportable (check_exportable)

    @property
    def q0(self) -> np.ndarray: ...

    @property
    def duration(self) -> float: ...

    @property
    def meta(self) -> dict[str, Any]: ...


def law_state_fields(p: int) -> list[Block]:
    """Layout of ``<name>_law_state``: the law's ``x``
    (:func:`servogen.control.state.state_layout`, matrices column-major).

    Parameters
    ----------
    p : int
        The number of base parameters.

    Returns
    -------
    list of servogen.layout.Block
        The fields.
    """
    from servogen.control.state import state_layout

    return list(state_layout(p).blocks)


def step_graph(run: PaperRun, prefix: str) -> ca.Function:
    """``<prefix>k_step(t, q, y, x, prm) -> (tau, x_next, aux)``: the runtime's law graph
    (:func:`servogen.control.law.law_function`) with the configuration's values as the
    input ``prm``. The only coupling to the law's definition.

    Parameters
    ----------
    run : servogen.sim.run.Run
        The scenario's run set-up.
    prefix : str
        The C prefix.

    Returns
    -------
    casadi.Function
        The step.
    """
    from servogen.control.law import law_function

    config = run.controller.config
    prm, P = symbols(param_fields(config, _circle(run), run.controller.singular_offset), "prm")
    cfg, traj = symbolic_configuration(config, P)
    f = law_function(run.model, cfg, traj, parameters={"prm": prm})
    return cse(f, f"{prefix}k_step")


def init_graph(run: PaperRun, prefix: str) -> ca.Function:
    """``<prefix>k_init(t0, y0, prm) -> x0``: the state of ``Controller.reset(t0, q0, y0)``
    (docs/runtime.md): ``y_hat = y0``, ``theta_hat = theta_hat0``, ``t0``, ``s0`` of (26)
    with the robot at rest, everything else 0.

    Parameters
    ----------
    run : servogen.sim.run.Run
        The scenario's run set-up.
    prefix : str
        The C prefix.

    Returns
    -------
    casadi.Function
        The initialiser.
    """
    config = run.controller.config
    prm, P = symbols(param_fields(config, _circle(run), run.controller.singular_offset), "prm")
    _, traj = symbolic_configuration(config, P)
    t0, y0 = ca.SX.sym("t0"), ca.SX.sym("y0", 2)
    yd, yd_d, _, _ = traj.symbolic(t0, ca.SX(0, 1), P["T"])
    s0 = -yd_d + P["Lambda_y"] * (y0 - yd)  # (26), robot at rest (law.s0_at_rest, in SX)
    parts = {"y_hat": y0, "theta_hat": P["theta_hat0"], "s0": s0, "t0": t0}
    x0 = ca.vertcat(*(parts.get(f.name, ca.SX(f.size, 1)) for f in law_state_fields(config.p)))
    return ca.Function(f"{prefix}k_init", [t0, y0, prm], [ca.densify(x0)],
                       ["t0", "y0", "prm"], ["x0"])


#: What ``init`` and ``step`` require of each ``params`` field besides being finite (the
#: Python side's rules: control/gains.py, bounds.py, state.py, camera_layout.py, the
#: scenario schema's circle), as ``(text, [(C difference of one element {v}, ">" or ">="),
#: ...])`` against 0; ``None``: finite only. The bounds' order and the camera are checked
#: across fields (:func:`param_checks`).
_POS = ("> 0", [("{v}", ">")])
PARAM_RULES = {
    "T": _POS, "singular_tol": ("in [0, 1)", [("{v}", ">="), ("1.0 - {v}", ">")]),
    "singular_offset": None,
    **{g: _POS for g in ("Lambda_z", "Lambda_y", "K_beta", "K_gamma", "K_p", "k", "lambda_f",
                         "forgetting", "zeta_0", "zeta_2", "alpha_2", "eps_1", "eps_2",
                         "Gamma")},
    "k_d": (">= 0", [("{v}", ">=")]), "alpha_1": ("> 2", [("{v} - 2.0", ">")]),
    "rho": ("> 1", [("{v} - 1.0", ">")]),
    "theta_L": None, "theta_l": None, "theta_u": None, "theta_U": None, "theta_hat0": None,
    "cam": None, "traj_center": None, "traj_radius": _POS, "traj_omega": None,
}


def param_checks(fields: Sequence[Block], adaptive: bool) -> tuple[str, str]:
    """The body of the controller's ``params_ok(p)`` and the same rules as a Markdown list
    (:class:`~servogen.deploy.c_text.Checks`): :data:`PARAM_RULES`, then the order of the
    bounds of (49) and the nominal camera.

    Parameters
    ----------
    fields : sequence of servogen.layout.Block
        The parameters' fields.
    adaptive : bool
        The adaptive law (its bounds are checked too).

    Returns
    -------
    tuple of str
        ``(c_body, markdown)``.
    """
    from servogen.camera_layout import CAMERA_INDEX

    ch = Checks()
    ch.fields(fields, PARAM_RULES)
    size = {f.name: f.size for f in fields}
    # the bounds of (49): the law needs L < l < u < U; the non-adaptive law reads only
    # L and U (the THETA_OUT_OF_BOUNDS check), its stand-in bounds are -1e300, 1e300
    lt = "<" if adaptive else "<="
    outer = ">" if adaptive else ">="
    for i in range(size["theta_L"]):
        ch.rule(f"p->theta_l[{i}] - p->theta_L[{i}]", outer, f"theta_L {lt} theta_l")
        ch.rule(f"p->theta_u[{i}] - p->theta_l[{i}]", ">", "theta_l < theta_u")
        ch.rule(f"p->theta_U[{i}] - p->theta_u[{i}]", outer, f"theta_u {lt} theta_U")
    ch.md.append(f"- `theta_L {lt} theta_l < theta_u {lt} theta_U` element-wise;")
    a, fo, o3 = (CAMERA_INDEX[k] for k in ("alpha", "focal", "o3"))
    ch.rule(f"p->cam[{a}]", ">", "camera alpha > 0")
    ch.rule(f"p->cam[{fo}]", ">", "camera focal > 0")
    ch.rule(f"p->cam[{o3}] - p->cam[{fo}]", ">", "camera o3 > focal")
    ch.md.append(f"- the nominal camera: `alpha > 0`, `o3 > focal > 0` (`cam[{a}]`, "
                 f"`cam[{o3}] > cam[{fo}] > 0`).")
    return ch.text()


def _circle(run: PaperRun) -> Circle:
    """The run's trajectory: a :class:`~servogen.control.trajectories.Circle`, else a
    :class:`~servogen.errors.ScenarioError`."""
    tr = run.trajectory
    if not is_circle(tr):
        raise ScenarioError(
            f"scenario {run.meta['scenario']['name']!r} has a {type(tr).__name__}"
            " trajectory; only the circle (52) can be exported to C so far (its parameters "
            "are in the C params): use kind = \"circle\"")
    return tr


def check_exportable(run: PaperRun) -> None:
    """A :class:`~servogen.errors.ScenarioError` (or ``UnsupportedRobotError``) unless the
    paper-format run can be exported: the circle trajectory, the RK4 plant, two joints.

    Parameters
    ----------
    run : servogen.sim.run.Run
        The scenario's run set-up.
    """
    _circle(run)
    if getattr(run.plant, "plant_step_sx", None) is None:
        raise ScenarioError("the exported plant must be the model's RK4 plant "
                            "without a disturbance function (integrator = 'rk4')")
    if run.model.n != 2:
        raise UnsupportedRobotError(
            f"robot {run.model.name!r} has {run.model.n} joints; the image-space law "
            "exists for two-joint arms only")


def setup(scenario: str | Path | dict[str, Any] | Scenario,
          overrides: Mapping[str, Any]) -> PaperRun:
    """The scenario's run set-up (the simulator's own): controller, trajectory, plant.

    Parameters
    ----------
    scenario : str, path, dict or Scenario
        The scenario.
    overrides : dict
        Scenario overrides.

    Returns
    -------
    servogen.sim.run.Run
        The run set-up.
    """
    from servogen.sim.run import make_run

    return make_run(scenario, **dict(overrides, backend="casadi", compile=False,
                                     path="per-sample"))


_TEXTS: dict[str, Any] = dict(
    h_title="""/* {{name}}_controller.h: adaptive image-based visual servoing controller (observer,
 * controller and adaptive law, one sample per call) for robot '{{robot}}', scenario
 * '{{scenario}}', law '{{law}}'.""",
    p_doc="base parameters (theta_hat)",
    params_what="gains, bounds, nominal camera, sample time, trajectory",
    readme_what="""The adaptive image-based visual servoing controller of scenario `{{scenario}}` (robot
`{{robot}}`, law `{{law}}`): velocity observer, controller and adaptive law, one sample per
call""",
    plant_files_doc="the simulated robot and camera, for the harness",
    plant_tail=", and the true camera",
    init_doc="""/* Start at time t0 from the measured joint angles q0 (robot at rest) and image y0 (px).
 * Checks the params (BAD_PARAMS), the inputs and the initial state it computes; on
 * failure the state is left as it was (a fresh one stays unusable: step says NOT_READY). */
""",
    step_doc="""/* One sample at time t (s) with joint angles q (rad) and image y (px): tau (N m), then
 * the state advances to t + T. Checks the params again (they may change between steps),
 * the inputs, the clock (t_last <= t <= t_last + MAX_CLOCK_GAP T) and every value it
 * computes before writing tau or the state. */
""",
    readme_call="""int st = {{name}}_init(&s, &prm, t0, q0, y0);       /* robot at rest at q0, image y0 (px) */
for (;;) {                                          /* every T = prm.T seconds */
    read_joints(q);                                 /* rad */
    read_camera(y);                                 /* px */
    st = {{name}}_step(&s, &prm, t, q, y, tau);     /* N m */
""",
    harness_doc="""/* harness.c: the exported controller in closed loop with the exported plant of scenario
 * '{{scenario}}' (ideal camera: no noise, no latency). `./harness [DURATION]` prints CSV,
 * one row per sample t_k = k T, k = 0..round(DURATION / T) (the sample grid of
 * `servogen simulate`): t, q, y, y_d, tau, theta_hat (theta_hat at the start of the
 * sample).""",
    harness_columns_doc="""`theta_hat` is the estimate at the start of the sample, `y_d` and `tau` those computed
at the sample. The camera is ideal (no noise, no latency).""",
    checks_source="servogen's gains, bounds, camera and circle checks",
)

_OVERRIDES = {
    "state_names": ("x, y_d,\n * zeta_1, t_last, k, ready; x_next and the work vectors are "
                    "scratch"),
    "aux_state_md": "`y_d`,\n`zeta_1`",
    "singular_doc": "|sin(q_2 + singular_offset)| < singular_tol: tau = 0, state unchanged",
    "singular_string": "singular configuration (|sin(q_2 + singular_offset)| < singular_tol)",
    "singular_row": ("`fabs(sin(q[1] + singular_offset)) < singular_tol` (`det J = l1 r "
                     "sin(q_2 + delta) ~ 0`) | 0 | unchanged"),
    "init_singular": ("    if (!(fabs(sin(q0[1] + prm->singular_offset)) >= prm->singular_tol))\n"
                      "        return {{NAME}}_SINGULAR;\n"),
    "step_singular": ("    else if (!(fabs(sin(q[1] + prm->singular_offset)) >= prm->singular_tol))\n"
                      "        st = {{NAME}}_SINGULAR;\n"),
}


def paper_spec(scenario: str | Path | dict[str, Any] | Scenario,
               overrides: Mapping[str, Any], name: str | None = None) -> ExportSpec:
    """The :class:`~servogen.deploy.spec.ExportSpec` of a paper-format scenario (its law
    ``adaptive`` or ``nonadaptive``, ``overrides`` as for :func:`servogen.sim.simulate`),
    C prefix ``name`` (default: the robot's name); checked exportable first.

    Parameters
    ----------
    scenario : str, path, dict or Scenario
        The scenario.
    overrides : dict
        As for :func:`servogen.sim.simulation.simulate`.
    name : str, optional
        The C prefix.

    Returns
    -------
    servogen.deploy.spec.ExportSpec
        The controller to export.
    """
    from servogen.codegen.c_code import c_identifier

    run = setup(scenario, overrides)
    check_exportable(run)
    config, model = run.controller.config, run.model
    plant = cast("Plant", run.plant)  # check_exportable: the model's RK4 plant
    name = c_identifier(name if name is not None else model.name)
    name_prefix = f"{name}_"
    p, n = config.p, model.n
    pf = param_fields(config, _circle(run), run.controller.singular_offset)
    return ExportSpec(
        name=name, scenario=run.meta["scenario"]["name"], robot=model.name, law=run.meta["law"], n=n,
        p=p, kernels=[step_graph(run, name_prefix), init_graph(run, name_prefix)],
        params=pf, state=law_state_fields(p), checks=param_checks(pf, config.adaptive),
        measures=[Measure("q", "N", "joint angles q (rad)", "ps.x", "ps.x[{i}]"),
                  Measure("y", 2, "image y (px)", "y", "y[{i}]")],
        init_measures=["y"],
        aux=[Aux("y_d", 2, "y_d of the last step (px)"),
             Aux("zeta_1", 1, "zeta_1 (48) of the last step")],
        aux_doc="[y_d, zeta_1]", plant=plant,
        plant_funcs=plant_graphs(plant, f"{name_prefix}plant_"),
        plant_params=plant_fields(plant, run.q0), duration=run.duration,
        theta_names=list(model.theta_names),
        keep=["        for (i = 0; i < {{NAME}}_P; ++i)\n            th[i] = cs.x.theta_hat[i];\n"],
        csv_columns=[("ps.x[{i}]", "N"), ("y[{i}]", 2), ("cs.y_d[{i}]", 2), ("tau[{i}]", "N"),
                     ("th[{i}]", "P")],
        csv_header=(["t"] + [f"q_{i + 1}" for i in range(n)] + ["y_1", "y_2", "y_d_1", "y_d_2"]
                    + [f"tau_{i + 1}" for i in range(n)]
                    + [f"theta_hat_{i + 1}" for i in range(p)]),
        harness_vars=", y[2], tau[{{NAME}}_N], th[{{NAME}}_P]", bench_vars=", y[2]",
        singular=True, bounds=True, image=True, overrides=dict(_OVERRIDES), **_TEXTS)
