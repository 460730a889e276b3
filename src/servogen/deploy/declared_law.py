"""The export of any declared law (:mod:`servogen.control.laws`) on its scenario
(:mod:`servogen.sim.law_scenario`): :func:`declared_spec`.

Everything comes from the law's declaration, the same way for every law:

- ``<name>_params`` is the law's parameter :class:`~servogen.layout.Layout` (names,
  sizes, descriptions, the scenario's values), so the reference is data too: its blocks
  (``qd0``, ``qd_amp``, ``qd_freq`` of ``joint_sines``, ``y_d`` of an image ``point``, or
  any other kind's) are fields, changeable between steps like the gains. A law without a
  ``T`` block gets one in front (the clock check's sample time; the law does not read it).
- the checks are the ranges of the law's pydantic parameter model (``gt``, ``ge``, ``lt``,
  ``le`` on the field of the block's name, :func:`param_rules`), every field finite;
- ``<name>_law_state`` is the law's state layout (a stateless law: one unused member,
  C has no empty struct);
- ``<name>_k_step(t, q, qd, y, x, prm)`` (the measures the law declares) is the law's own
  step graph (``Law.step_function``, the graph the simulator runs) with the measurement
  split into the C arguments; ``<name>_k_init`` the law's initial state with every block
  that has a ``params`` block of its name + ``0`` (``theta_hat0``) taken from there
  (:func:`init_graph`);
- the harness plant is servogen's RK4 plant of the scenario (a MuJoCo scenario's plant
  is exported as servogen's, said in a note) with the actuators' limits.
"""

from __future__ import annotations

import copy
import textwrap
import types
import typing
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from servogen.deploy.c_text import Checks, Rule, bound_rule
from servogen.deploy.kernels import cse, plant_graphs
from servogen.deploy.spec import Aux, ExportSpec, Measure, plant_fields
from servogen.errors import ScenarioError
from servogen.layout import Block, Layout

if TYPE_CHECKING:
    from servogen.control.laws.base import Law
    from servogen.sim.law_loop import LawRun
    from servogen.sim.law_scenario import LawScenario

_MEASURES = {
    "q": lambda: Measure("q", "N", "joint positions q (rad or m)", "ps.x", "ps.x[{i}]"),
    "qd": lambda: Measure("qd", "N", "joint velocities qd (rad/s or m/s)", "ps.x + {{NAME}}_N",
                          "ps.x[{{NAME}}_N + {i}]"),
    "y": lambda: Measure("y", 2, "image y (px)", "y", "y[{i}]"),
}

T_DOC = "sample time (s): the clock check's step (the law itself does not read it)"
UNUSED = Block("unused", (), "a stateless law: no state (C has no empty struct)", (0.0,))


# ------------------------------------------------------------------------------ checks
def _leaf_bounds(ann, meta=()):
    """The bounds (``gt``, ``ge``, ``lt``, ``le``) of each number a pydantic annotation
    admits (a scalar, a list element, a union member), one frozenset per number."""
    from pydantic.fields import FieldInfo

    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Annotated:
        extra = list(meta)
        for e in args[1:]:
            extra += list(e.metadata) if isinstance(e, FieldInfo) else [e]
        return _leaf_bounds(args[0], extra)
    if origin in (typing.Union, types.UnionType, list, tuple):
        return [b for a in args if a not in (type(None), Ellipsis) for b in _leaf_bounds(a, meta)]
    if ann in (float, int):
        return [frozenset((k, float(getattr(m, k))) for m in meta for k in ("gt", "ge", "lt", "le")
                          if getattr(m, k, None) is not None)]
    return []


def param_rules(law: Law, blocks: Sequence[Block]) -> dict[str, Rule | None]:
    """``PARAM_RULES`` of a declared law: per ``params`` block, the bounds every value of
    the pydantic field of the same name must keep (those common to all its forms), in
    :class:`~servogen.deploy.c_text.Checks`'s form; ``None``: finite only.

    Parameters
    ----------
    law : servogen.control.laws.base.Law
        The law.
    blocks : sequence of servogen.layout.Block
        Its ``prm`` blocks.

    Returns
    -------
    dict
        Block name -> rules, or None.
    """
    fields = law.params.model_fields
    rules: dict[str, Rule | None] = {}
    for b in blocks:
        if b.name == "T" and b.doc == T_DOC:
            rules[b.name] = bound_rule("gt", 0.0)
            continue
        f = fields.get(b.name)
        leaves = _leaf_bounds(f.annotation, f.metadata) if f is not None else []
        common = sorted(frozenset.intersection(*leaves)) if leaves else []
        if not common:
            rules[b.name] = None
            continue
        parts = [bound_rule(k, c) for k, c in common]
        rules[b.name] = (" and ".join(t for t, _ in parts), [r for _, rs in parts for r in rs])
    return rules


# ------------------------------------------------------------------------------ graphs
def _symbols(measures, n, suffix=""):
    return [ca.SX.sym(m.name + suffix, n if m.count == "N" else m.count) for m in measures]


def step_graph(run: LawRun, measures: Sequence[Measure], n_c: int, t_extra: bool, state_c: int,
               prefix: str) -> ca.Function:
    """``<prefix>k_step(t, <measures>, x, prm) -> (tau, x_next, aux)``: the law's step
    (``run.step``) with its measurement vector split into the C arguments, ``x`` and
    ``prm`` the C structs (a stateless law's unused member, a ``T`` in front).

    Parameters
    ----------
    run : servogen.sim.law_loop.LawRun
        The scenario's run.
    measures : sequence of servogen.deploy.spec.Measure
        The step's measured inputs.
    n_c : int
        The C parameters' size.
    t_extra : bool
        The C parameters start with ``T``.
    state_c : int
        The C state's size.
    prefix : str
        The C prefix.

    Returns
    -------
    casadi.Function
        ``<prefix>k_step``.
    """
    n, nx = run.n, run.n_x
    t, parts = ca.SX.sym("t"), _symbols(measures, n)
    x, prm = ca.SX.sym("x", state_c), ca.SX.sym("prm", n_c)
    law_prm = prm[1:] if t_extra else prm
    tau, xn, aux = run.step(t, ca.vertcat(*parts), x[:nx] if nx else ca.SX(0, 1), law_prm)
    f = ca.Function("k", [t, *parts, x, prm], [tau, xn if nx else ca.SX.zeros(1), aux],
                    ["t", *(m.name for m in measures), "x", "prm"], ["tau", "x_next", "aux"])
    return cse(f, f"{prefix}k_step")


def first_measurement(run: LawRun) -> np.ndarray:
    """The measurement at the scenario's first sample (plant at rest at ``q0``).

    Parameters
    ----------
    run : servogen.sim.law_loop.LawRun
        The scenario's run.

    Returns
    -------
    numpy.ndarray
        The measurement vector ``m``.
    """
    parts = {"q": run.q0, "qd": np.zeros(run.n)}
    if "y" in run.law.measures:
        parts["y"] = np.asarray(run.model.image(run.q0, run.plant.cam), float)
    return np.concatenate([parts[s] for s in run.law.measures])


def init_graph(run: LawRun, measures: Sequence[Measure], layout_c: Layout, t_extra: bool,
               state_c: int, prefix: str) -> ca.Function:
    """``<prefix>k_init(t0, <measures>0, prm) -> x0``: the law's initial state, each state
    block ``b`` from the ``params`` block ``b0`` when there is one (``theta_hat0``), else
    the constant the law's ``init_state`` gives — refused (a
    :class:`~servogen.errors.ScenarioError`) when that block changes with the first time
    or measurement, or when a ``b0`` block's default differs from ``init_state``.

    Parameters
    ----------
    run : servogen.sim.law_loop.LawRun
        The scenario's run.
    measures : sequence of servogen.deploy.spec.Measure
        The initialiser's measured inputs.
    layout_c : servogen.layout.Layout
        The C state's layout.
    t_extra : bool
        The C parameters start with ``T``.
    state_c : int
        The C state's size.
    prefix : str
        The C prefix.

    Returns
    -------
    casadi.Function
        ``<prefix>k_init``.
    """
    law, model = run.law, run.model
    slay = law.state_layout(model, run.params)
    t0, parts = ca.SX.sym("t0"), _symbols(measures, run.n, "0")
    prm, P = layout_c.symbol("prm")
    m0 = first_measurement(run)
    x0 = np.asarray(law.init_state(model, run.params, run.reference, 0.0, m0), float).ravel()
    moved = np.asarray(law.init_state(model, run.params, run.reference, 0.37,
                                      m0 + 0.01 * (1.0 + np.abs(m0))), float).ravel()
    defaults = layout_c.unpack(layout_c.defaults())
    out = []
    for b, sl in zip(slay.blocks, slay.slices.values()):
        src = f"{b.name}0"
        if src in P and layout_c[src].size == b.size:
            if not np.array_equal(np.ravel(defaults[src], order="F"), x0[sl]):
                raise ScenarioError(
                    f"law {law.name!r}: its initial {b.name} differs from its parameter {src}; "
                    "the C init takes it from params: make init_state return params' value")
            out.append(ca.vec(P[src]))
        elif np.array_equal(x0[sl], moved[sl]):
            out.append(ca.DM(x0[sl]))
        else:
            raise ScenarioError(
                f"law {law.name!r} cannot be exported to C: its initial state {b.name!r} "
                "depends on the first time or measurement, which the C init does not know "
                f"how to compute; give it a parameter {src!r} (the C init copies it)")
    x = ca.vertcat(*out) if out else ca.DM.zeros(state_c)
    f = ca.Function(f"{prefix}k_init", [t0, *parts, prm], [ca.densify(ca.SX(x))],
                    ["t0", *(f"{m.name}0" for m in measures), "prm"], ["x0"])
    return f


# ------------------------------------------------------------------------------ texts
def _comment(text, first="/* "):
    """``text`` as the lines of a C comment (no closing ``*/``), 92 columns."""
    lines = textwrap.wrap(text, 89)
    return "\n".join([first + lines[0]] + [" * " + ln for ln in lines[1:]])


def _para(text):
    """A Markdown paragraph, wrapped at 90 columns."""
    return "\n".join(textwrap.wrap(text, 90, break_on_hyphens=False))


def _names(prefix, n):
    return [prefix] if n == 1 else [f"{prefix}_{i + 1}" for i in range(n)]


def _texts(law, run, measures, image, saturate, notes):
    docs = ", ".join(m.doc for m in measures)
    docs0 = ", ".join(m.doc.replace(f" {m.name} ", f" {m.name}0 ") for m in measures)
    unit = "px" if law.reference_kind == "image" else "rad or m"
    ref_blocks = [b.name for b in law.param_layout(run.model, run.params, run.reference).blocks
                  if b.name in ("qd0", "qd_amp", "qd_freq", "y_d") or b.name.startswith("ref")]
    args = ", ".join(m.name for m in measures)
    reads = {"q": "read_joints(q);                                 /* rad (m) */",
             "qd": "read_joint_velocities(qd);                      /* rad/s (m/s) */",
             "y": "read_camera(y);                                 /* px */"}
    init = f"int st = {{{{name}}}}_init(&s, &prm, t0, {', '.join(m.name + '0' for m in measures)});"
    step = f"    st = {{{{name}}}}_step(&s, &prm, t, {args}, tau);"
    return dict(
        h_title=_comment(f"{{{{name}}}}_controller.h: the controller of law '{{{{law}}}}' "
                         f"({law.description}), one sample per call, for robot "
                         f"'{{{{robot}}}}', scenario '{{{{scenario}}}}'."),
        p_doc="base parameters theta of the model",
        params_what=("the law's gains and its reference (the law's parameter layout), "
                     "the sample time"),
        readme_what=_para(f"The controller of law `{{{{law}}}}` ({law.description}; "
                     f"{law.reference}) for scenario `{{{{scenario}}}}` (robot "
                     f"`{{{{robot}}}}`): one sample per call"),
        readme_reference=_para(
            f"`{{{{name}}}}_params` is the law's parameter layout with the scenario's values; "
            f"its reference ({law.reference_kind}-space) is data there too"
            + (f" ({', '.join(f'`{r}`' for r in ref_blocks)})" if ref_blocks else "")
            + ", read at every step like the gains. The step's `aux` output, kept in "
            f"`s.ref`, is the law's reference at the sample ({unit}).") + "\n\n"
            + "".join(_para(f"Note: {t}") + "\n\n" for t in notes),
        plant_files_doc=("the simulated robot (servogen's RK4 plant" + (" and camera" if image
                         else "") + (", the actuators' limits" if saturate else "")
                         + "), for the harness"),
        plant_tail=((", the true camera" if image else "")
                    + (" and the actuators' limits" if saturate else "")) or "",
        init_doc=_comment(f"Start at time t0 from the first measurement ({docs0}). "
                          "Checks the params (BAD_PARAMS), the inputs and the initial state "
                          "it computes; on failure the state is left as it was (a fresh one "
                          "stays unusable: step says NOT_READY).") + " */\n",
        step_doc=_comment(f"One sample at time t (s) with {docs}: tau (N m or N), then the "
                          "state advances to t + T. Checks the params again (they may change "
                          "between steps), the inputs, the clock (t_last <= t <= t_last + "
                          "MAX_CLOCK_GAP T) and every value it computes before writing tau or "
                          "the state.") + " */\n",
        readme_call=(f"{init:<52}/* the first measurement */\n"
                     "for (;;) {                                          /* every T = prm.T seconds */\n"
                     + "".join(f"    {reads[m.name]}\n" for m in measures)
                     + f"{step:<52}/* N m (N) */\n"),
        harness_doc=_comment(
            "harness.c: the exported controller in closed loop with the exported plant of "
            f"scenario '{{{{scenario}}}}' (servogen's RK4 plant{', ideal camera' if image else ''}"
            "). `./harness [DURATION]` prints CSV, one row per sample t_k = k T, k = "
            "0..round(DURATION / T) (the sample grid of `servogen simulate`): t, "
            f"{args}, ref, tau (after the actuators' limits), the law's state (at the start "
            "of the sample)."),
        harness_columns_doc=_para(
            ("The state columns are the law's state at the start of the sample; " if run.n_x
             else "") + "`ref` (the law's reference, its `aux`) and `tau` are those computed "
            "at the sample" + (", `tau` after the plant's actuator limits `tau_max` (as "
                               "servogen's plants apply them)" if saturate else "") + "."
            + (" The camera is ideal (no noise, no latency)." if image else "")),
        checks_source=(f"the ranges of law `{law.name}`'s parameter model "
                       f"`{law.params.__module__}.{law.params.__qualname__}`"),
    )


# ------------------------------------------------------------------------------ spec
def _run(sc, overrides):
    """The scenario's :class:`~servogen.sim.law_loop.LawRun` (the law checked against the
    robot first) on servogen's RK4 plant, and the notes of what the export changed."""
    from servogen.sim.law_scenario import LawScenario, make_law_run

    bad = sorted(k for k, v in overrides.items() if v is not None and k not in ("duration", "T"))
    if bad:
        opt = "--" + bad[0].replace("_", "-")
        raise ScenarioError(f"{sc.source}: {opt} applies to the paper's scenarios only; the "
                            f"scenario of law {sc.model.law!r} gives its own [params] and "
                            "[camera]: edit those")
    notes, data = [], sc.data
    plant = dict(data.get("plant") or {})
    if plant.get("engine", "servogen") != "servogen":
        notes.append(f"the scenario's plant is {plant['engine']!r}; the harness runs "
                     "servogen's RK4 plant of the same robot instead (the controller is the "
                     "same)")
        data = copy.deepcopy(data)
        data["plant"]["engine"] = "servogen"
        sc = LawScenario(data, sc.source)
    if plant.get("noise_q"):
        notes.append(f"the scenario adds noise ({plant['noise_q']} rad) to the measured q; "
                     "the harness measures without noise")
    return make_law_run(sc, **{k: v for k, v in overrides.items() if v is not None}), notes


def declared_spec(sc: LawScenario, overrides: Mapping[str, Any], name: str | None = None
                  ) -> ExportSpec:
    """The :class:`~servogen.deploy.spec.ExportSpec` of a declared law's scenario ``sc``
    (a :class:`~servogen.sim.law_scenario.LawScenario`; ``overrides``: ``duration``,
    ``T``), C prefix ``name`` (default: the robot's name).

    Parameters
    ----------
    sc : servogen.sim.law_scenario.LawScenario
        The scenario.
    overrides : dict
        ``duration``, ``T``.
    name : str, optional
        The C prefix.

    Returns
    -------
    servogen.deploy.spec.ExportSpec
        The controller to export.
    """
    from servogen.codegen.c_code import c_identifier

    run, notes = _run(sc, overrides)
    law, model, n = run.law, run.model, run.n
    name = c_identifier(name if name is not None else model.name)
    prefix = f"{name}_"
    lay = law.param_layout(model, run.params, run.reference)
    t_extra = "T" not in lay
    blocks = ([Block("T", (), T_DOC, (run.T,))] if t_extra else []) + list(lay.blocks)
    layout_c = Layout(tuple(blocks))
    slay = law.state_layout(model, run.params)
    state = list(slay.blocks) or [UNUSED]
    state_c = sum(b.size for b in state)
    measures = [_MEASURES[k]() for k in law.measures]
    image = "y" in law.measures
    lim = run.torque_limits
    saturate = bool(np.any(np.isfinite(lim)))
    bounds = ("theta_hat" in slay and "theta_L" in lay and "theta_U" in lay
              and slay["theta_hat"].size == lay["theta_L"].size == lay["theta_U"].size)
    p = slay["theta_hat"].size if bounds else int(model.n_theta)
    checks = Checks()
    checks.fields(blocks, param_rules(law, blocks), where=f"law {law.name!r}'s parameter model")
    n_aux, n_x = run.n_aux, run.n_x
    ref_name = "y_d" if law.reference_kind == "image" else "q_d"
    unit = "px" if law.reference_kind == "image" else "rad or m"
    kernels = [step_graph(run, measures, layout_c.size, t_extra, state_c, prefix),
               init_graph(run, measures, layout_c, t_extra, state_c, prefix)]
    columns = ([(m.elem, m.count) for m in measures] + [("cs.ref[{i}]", n_aux), ("tau[{i}]", "N")]
               + ([("xk[{i}]", n_x)] if n_x else []))
    header = ["t"] + [c for m in measures for c in _names(m.name, n if m.count == "N" else m.count)]
    header += _names(ref_name, n_aux) + _names("tau", n)
    header += [c for b in slay.blocks for c in _names(b.name, b.size)]
    texts = _texts(law, run, measures, image, saturate, notes)
    return ExportSpec(
        name=name, scenario=run.meta["scenario"]["name"], robot=model.name, law=law.name, n=n,
        p=p, kernels=kernels, params=blocks, state=state, checks=checks.text(),
        measures=measures, init_measures=[m.name for m in measures],
        aux=[Aux("ref", n_aux, f"aux of the last step: the law's reference {ref_name} ({unit})")],
        aux_doc=f"ref = {ref_name}", plant=run.plant,
        plant_funcs=plant_graphs(run.plant, f"{prefix}plant_", image=image),
        plant_params=plant_fields(run.plant, run.q0, image=image,
                                  tau_max=lim if saturate else None,
                                  pi_doc=f"true physical parameters ({', '.join(model.pi_names[:4])}, ...)"),
        duration=run.duration, theta_names=list(model.theta_names),
        keep=(["        for (i = 0; i < " + str(n_x) + "; ++i)\n"
               "            xk[i] = ((const double *)&cs.x)[i];\n"] if n_x else []),
        csv_columns=columns, csv_header=header,
        harness_vars=(", y[2]" if image else "") + ", tau[{{NAME}}_N]"
                     + (f", xk[{n_x}]" if n_x else ""),
        bench_vars=", y[2]" if image else "",
        singular=False, bounds=bounds, image=image, saturate=saturate, notes=notes,
        extreme_input="y" if image else "q", **texts)
