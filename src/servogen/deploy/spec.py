"""What one exported controller consists of: :class:`ExportSpec`, and the C and Markdown
pieces of the templates that follow from it (:func:`law_pieces`).

A spec is made for the paper's laws by :mod:`servogen.deploy.paper_law` and for any
declared law by :mod:`servogen.deploy.declared_law`; :mod:`servogen.deploy.generator`
writes the folder from it. The pieces that depend on the law — the measurement
arguments of ``init``/``step`` (``q``, ``qd``, ``y``, as the law measures), their
finiteness check, the kernel calls, the last step's ``aux`` in the state, the harness's
columns and the benchmark's recorded rows — are made here from the spec's lists, the same
way for every law.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from servogen.camera_layout import CAMERA_NAMES
from servogen.control.parametric import param_block, values_of
from servogen.deploy.c_text import offset_text, printf_columns
from servogen.layout import Block

if TYPE_CHECKING:
    from servogen.sim.rk4_plant import Plant

NO_LIMIT = 1e300
"""``tau_max`` of a joint without an actuator limit (finite: it prints as a C literal)."""


@dataclass(frozen=True)
class Measure:
    """One measured input of ``step`` (``q``, ``qd`` or ``y``): its C name, its length
    (``"N"``: one per joint, or a number), what it is (``joint angles q (rad)``), and the
    harness's C for it: a pointer (``ps.x``) and element ``{i}`` (``ps.x[{i}]``).

    Attributes
    ----------
    name : str
        The C argument's name.
    count : int or str
        Its length (``"N"``: one per joint).
    doc : str
        What it is.
    ptr : str
        The harness's C pointer to it.
    elem : str
        The harness's C element ``{i}``.
    """

    name: str
    count: object
    doc: str
    ptr: str
    elem: str


@dataclass(frozen=True)
class Aux:
    """One member of the state that keeps the last step's ``aux`` output.

    Attributes
    ----------
    name : str
        The member's name.
    size : int
        Its number of doubles.
    doc : str
        What it is.
    """

    name: str
    size: int
    doc: str


@dataclass
class ExportSpec:
    """A controller to export: the kernels, the layouts and the law-dependent texts.

    ``kernels`` are ``<name>_k_step(t, <measures>, x, prm) -> (tau, x_next, aux)`` and
    ``<name>_k_init(t0, <init_measures>0, prm) -> x0``; ``params`` and ``state`` the
    blocks of ``<name>_params`` and ``<name>_law_state``; ``plant_funcs`` and
    ``plant_params`` the harness's plant. Text fields hold ``{{name}}``/``{{NAME}}``
    placeholders (filled by the generator).

    Attributes
    ----------
    name : str
        The C prefix.
    scenario, robot, law : str
        What is exported.
    n, p : int
        The number of joints and of the law's parameters (``<name>_P``).
    p_doc : str
        What the ``p`` values are.
    kernels : list of casadi.Function
        ``k_step`` and ``k_init``.
    params, state : list of servogen.layout.Block
        The blocks of ``<name>_params`` and ``<name>_law_state``.
    checks : tuple of str
        The parameter checks: C body and Markdown list.
    checks_source : str
        Where the checks' rules come from.
    measures, init_measures : list of Measure
        The measured inputs of ``step`` and of ``init``.
    aux : list of Aux
        The members keeping the last ``aux`` output.
    aux_doc : str
        What ``aux`` is.
    plant : object
        The scenario's plant.
    plant_funcs : list of casadi.Function
        The harness's plant kernels.
    plant_params : list of servogen.layout.Block
        The blocks of ``<name>_plant_params``.
    duration : float
        The harness's default run length (s).
    theta_names : list of str
        The base parameters' names.
    h_title, params_what, readme_what, plant_files_doc, plant_tail : str
        Texts of the header and the README.
    init_doc, step_doc : str
        The comments of ``init`` and ``step``.
    readme_call, readme_reference : str
        The README's example call and its reference paragraph.
    harness_doc, harness_columns_doc : str
        The harness's comment and the README's description of its CSV columns.
    keep : list of str
        C that keeps the recorded state in the harness.
    csv_columns : list of tuple
        The harness's CSV columns (:func:`servogen.deploy.c_text.printf_columns`).
    csv_header : list of str
        Their names.
    harness_vars, bench_vars : str
        C declarations of the harness's and the benchmark's variables.
    singular : bool
        The law reports singular configurations.
    overrides : dict
        Template values that replace the derived ones.
    bounds : bool
        The law checks its estimate's bounds.
    image : bool
        The law measures the image.
    saturate : bool
        The torques are clipped at the actuators' limits.
    notes : list of str
        Remarks for the README.
    extreme_input : str
        The input the extreme-value test feeds.
    """

    name: str
    scenario: str
    robot: str
    law: str
    n: int
    p: int
    p_doc: str
    kernels: list
    params: list
    state: list
    checks: tuple
    checks_source: str
    measures: list
    init_measures: list
    aux: list
    aux_doc: str
    plant: Plant
    plant_funcs: list
    plant_params: list
    duration: float
    theta_names: list
    h_title: str
    params_what: str
    readme_what: str
    plant_files_doc: str
    plant_tail: str
    init_doc: str
    step_doc: str
    readme_call: str
    harness_doc: str
    harness_columns_doc: str
    keep: list
    csv_columns: list
    csv_header: list
    harness_vars: str
    bench_vars: str
    readme_reference: str = ""
    singular: bool = False
    overrides: dict = field(default_factory=dict)
    bounds: bool = False
    image: bool = True
    saturate: bool = False
    notes: list = field(default_factory=list)
    extreme_input: str = "y"


def _or(names, md=False):
    q = [f"`{n}`" if md else n for n in names]
    return q[0] if len(q) == 1 else f"{', '.join(q[:-1])} or {q[-1]}"


def _arr(m, suffix=""):
    size = "{{NAME}}_N" if m.count == "N" else str(m.count)
    return f"const double {m.name}{suffix}[{size}]"


def _finite_inputs(measures):
    fixed = [f"!isfinite({m.name}[{j}])" for m in measures if m.count != "N"
             for j in range(m.count)]
    loop = [f"!isfinite({m.name}[i])" for m in measures if m.count == "N"]
    lines = ["static int finite_inputs(double t, " + ", ".join(_arr(m) for m in measures) + ")",
             "{", "    int i;", "    if (" + " || ".join(["!isfinite(t)", *fixed]) + ")",
             "        return 0;", "    for (i = 0; i < {{NAME}}_N; ++i)",
             "        if (" + " || ".join(loop) + ")", "            return 0;", "    return 1;",
             "}"]
    return "\n".join(lines)


def _signature(fn, t, measures, suffix, tail=""):
    head = f"int {{{{name}}}}_{fn}({{{{name}}}}_state *s, const {{{{name}}}}_params *prm, double {t},"
    args = [_arr(m, suffix) for m in measures] + ([tail] if tail else [])
    pad = " " * len("int {{name}}_step(")
    if len(measures) <= 2:
        return f"{head}\n{pad}" + ", ".join(args) + ")"
    return f"{head}\n{pad}" + ", ".join(args[:-1]) + f",\n{pad}{args[-1]})"


def _args(items, indent):
    return "".join(f"{indent}s->arg[{i}] = {a};\n" for i, a in enumerate(items))


def _rows(measures, NAME="{{NAME}}"):
    """The benchmark's recorded row: ``t``, the measures, ``tau``; offsets as C."""
    c, k, off = 1, 0, {}
    for m in measures:
        off[m.name] = (c, k)
        if m.count == "N":
            k += 1
        else:
            c += m.count
    return off, offset_text(c, k, NAME)


def law_pieces(spec: ExportSpec) -> dict:
    """The template values that follow from the spec's measures, aux, state and checks
    (``{{name}}``/``{{NAME}}`` left in: the generator fills them).

    Parameters
    ----------
    spec : ExportSpec
        The controller to export.

    Returns
    -------
    dict
        Placeholder -> text.
    """
    ms, aux = spec.measures, spec.aux
    n_aux = sum(a.size for a in aux)
    names = [m.name for m in ms]
    aux_names = [a.name for a in aux]
    off, tau_off = _rows(ms)
    fixed_aux = len(aux) > 1 or aux[0].size <= 3
    if fixed_aux:
        els = [f"s->{a.name}" + (f"[{j}]" if a.size > 1 else "") for a in aux
               for j in range(a.size)]
        aux_reset = "    " + " = ".join(els) + " = 0.0;\n"
        aux_copy = "".join(f"    {e} = aux[{j}];\n" for j, e in enumerate(els))
    else:
        a = aux[0]
        aux_reset = f"    memset(s->{a.name}, 0, sizeof s->{a.name});\n"
        aux_copy = f"    for (i = 0; i < {a.size}; ++i)\n        s->{a.name}[i] = aux[i];\n"
    measure0 = ("        if (k)\n            {{name}}_plant_image(&ps, &pp, y);\n"
                if spec.image else "")
    bench_record = []
    for m in ms:
        c, k = off[m.name]
        if m.count == "N":
            bench_record.append(f"        for (i = 0; i < {{{{NAME}}}}_N; ++i)\n"
                                f"            row[{offset_text(c, k, '{{NAME}}')} + i] = "
                                f"{m.elem.replace('{i}', 'i')};\n")
        else:
            bench_record += [f"        row[{offset_text(c + j, k, '{{NAME}}')}] = "
                             f"{m.elem.replace('{i}', str(j))};\n" for j in range(m.count)]
    sizes = ["1"] + ["{{NAME}}_N" if m.count == "N" else str(m.count) for m in ms] + ["{{NAME}}_N"]
    harness_m = ", ".join(m.ptr for m in ms)
    pieces = {
        "state_names": (f"x, {', '.join(aux_names)}, t_last, k,\n * ready; x_next and the work "
                        "vectors are scratch"),
        "singular_doc": "not returned by this law (it has no singularity test)",
        "singular_string": "singular configuration (not returned by this law)",
        "singular_row": "not returned by this law (no singularity test) | — | —",
        "init_singular": "", "step_singular": "",
        "inputs_or": _or(["t", *names]), "inputs_md": _or(["t", *names], md=True),
        "oob_doc": ("tau written, state advanced, but the new theta_hat\n"
                    "                                       left [theta_L, theta_U]: stop or "
                    "re-init" if spec.bounds else
                    "not returned by this law (no bounds on its state)"),
        "oob_row": ("the new `theta_hat` left `[theta_L, theta_U]` | written | advanced"
                    if spec.bounds else "not returned by this law (no bounds on its state) | — | —"),
        "bounds_check": (
            "    for (i = 0; i < {{NAME}}_P; ++i)\n"
            "        if (!(s->x.theta_hat[i] >= prm->theta_L[i] && s->x.theta_hat[i] <= "
            "prm->theta_U[i]))\n            return {{NAME}}_THETA_OUT_OF_BOUNDS;\n"
            if spec.bounds else ""),
        "init_codes": ("0, 1, 2, 4, 5 or 6" if spec.singular else "0, 2, 4, 5 or 6"),
        "aux_or": " or ".join([""] + aux_names) if len(aux) == 1 else (
            ", " + " or ".join(aux_names)),
        "aux_or_md": (f" or `{aux_names[0]}`" if len(aux) == 1 else
                      ", " + " or ".join(f"`{a}`" for a in aux_names)),
        "aux_state_md": ", ".join(f"`{a}`" for a in aux_names),
        "aux_last_md": " and ".join(f"`{a}`" for a in aux_names),
        "aux_members": "".join(
            f"    {f'double {a.name}' + (f'[{a.size}]' if a.size > 1 else '') + ';':<33}"
            f"/* {a.doc} */\n" for a in aux),
        "n_aux": n_aux, "aux_reset": aux_reset, "aux_copy": aux_copy,
        "finite_inputs": _finite_inputs(ms),
        "init_signature": _signature("init", "t0", ms, "0"),
        "step_signature": _signature("step", "t", ms, "", "double tau[{{NAME}}_N]"),
        "init_decl": spec.init_doc + _signature("init", "t0", ms, "0") + ";",
        "step_decl": spec.step_doc + _signature("step", "t", ms, "", "double tau[{{NAME}}_N]") + ";",
        "init_inputs": ", ".join(["t0", *(f"{n}0" for n in names)]),
        "step_inputs": ", ".join(["t", *names]),
        "init_args": _args(["&t0", *(f"{n}0" for n in spec.init_measures),
                            "(const double *)prm"], "    "),
        "step_args": _args(["&t", *names, "(const double *)&s->x", "(const double *)prm"],
                           "        "),
        "kernel_doc": (f" * {{{{name}}}}_k_step(t, {', '.join(names)}, x, prm) -> (tau, x_next, "
                       f"aux = {spec.aux_doc})\n * {{{{name}}}}_k_init(t0, "
                       + "".join(f"{n}0, " for n in spec.init_measures) + "prm) -> x0\n"),
        "harness_m": harness_m,
        "harness_measure0": ("    {{name}}_plant_image(&ps, &pp, y);\n" if spec.image else ""),
        "harness_measure": measure0,
        "harness_keep": "".join(spec.keep),
        "harness_vars": spec.harness_vars, "bench_vars": spec.bench_vars,
        "harness_print": printf_columns(spec.csv_columns, "{{NAME}}"),
        "harness_saturate": ("        {{name}}_plant_saturate(&pp, tau);\n" if spec.saturate
                             else ""),
        "bench_saturate": ("        {{name}}_plant_saturate(&pp, tau);\n" if spec.saturate
                           else ""),
        "bench_inputs": ", ".join(["t", *names]),
        "bench_width": " + ".join(sizes),
        "bench_row": ", ".join(["t", *names, "tau"]),
        "bench_record": "".join(bench_record),
        "bench_tau": tau_off,
        "bench_m0": ", ".join(f"rec + {offset_text(off[n][0], off[n][1], '{{NAME}}')}" for n in names),
        "bench_m": ", ".join(f"row + {offset_text(off[n][0], off[n][1], '{{NAME}}')}" for n in names),
        "extreme_input": spec.extreme_input,
    }
    return {**pieces, **spec.overrides}


PI_DOC = "true physical parameters (per link m, cx, cy, Izz, fv, fc)"


def plant_fields(plant: Plant, q0: ArrayLike, image: bool = True, tau_max: ArrayLike | None = None,
                 pi_doc: str = PI_DOC) -> list[Block]:
    """Layout and default values of ``<name>_plant_params``: the true parameters, the
    Coulomb coefficients, the true camera (``image``), the start and, when given, the
    actuators' limits (``inf``: none, written :data:`NO_LIMIT`).

    Parameters
    ----------
    plant : servogen.sim.rk4_plant.Plant
        The scenario's plant.
    q0 : array_like
        The start (rad).
    image : bool
        Include the true camera.
    tau_max : array_like, optional
        The actuators' limits.
    pi_doc : str
        What the true parameters are.

    Returns
    -------
    list of servogen.layout.Block
        The fields.
    """
    n = plant.n
    fields = [
        param_block("pi", plant.model.n_pi, pi_doc, values_of(plant.pi)),
        param_block("fc", n, "Coulomb coefficients tau_p = fc tanh(q'/v_s)", values_of(plant.fc))]
    if image:
        fields.append(param_block("cam", 8, f"true camera [{', '.join(CAMERA_NAMES)}]",
                                  values_of(plant.cam)))
    fields.append(param_block("q0", n, "initial joint angles (rad), at rest", values_of(q0)))
    if tau_max is not None:
        lim = np.where(np.isfinite(tau_max), np.asarray(tau_max, float), NO_LIMIT)
        fields.append(param_block("tau_max", n, "actuator limits: tau clipped to [-tau_max, "
                                  f"tau_max] (N m or N; {NO_LIMIT:g}: none)", values_of(lim)))
    return fields
