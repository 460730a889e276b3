"""Write a scenario's controller as standalone, allocation-free C99 (and its plant, for a
closed-loop harness).

``export_controller(scenario, out)`` writes ``<name>_controller.{h,c}`` (the controller:
explicit state, runtime parameters, ``init``/``step`` returning a status),
``<name>_plant.{h,c}`` (the simulated robot: RK4 substeps and the camera), ``harness.c``,
``bench.c``, a ``Makefile``, a ``CMakeLists.txt`` and a ``README.md``. The CasADi-generated
kernels are embedded in the ``.c`` files, ``static``, their helpers prefixed, sized
work vectors in the state: no heap, no mutable globals.

The law itself is not written here: :func:`step_graph` is the one place that asks the
runtime for the graph of observer + controller + adaptive law, with the configuration
values as symbols, so that they become the C ``params``. This module knows nothing about
the CLI, SymPy or ``derive``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from servogen.camera_layout import CAMERA_NAMES
from servogen.codegen.c_code import renamed
from servogen.control.parametric import (  # the law's parameters: one definition
    offsets,
    param_block,
    param_fields,
    symbolic_configuration,
    symbols,
    values_of,
)
from servogen.errors import OutputError, ScenarioError, UnsupportedRobotError

TEMPLATE_FILES = {
    "controller.h.in": "{name}_controller.h",
    "controller.c.in": "{name}_controller.c",
    "plant.h.in": "{name}_plant.h",
    "plant.c.in": "{name}_plant.c",
    "harness.c.in": "harness.c",
    "bench.c.in": "bench.c",
    "Makefile.in": "Makefile",
    "CMakeLists.txt.in": "CMakeLists.txt",
    "README.md.in": "README.md",
}


NOT_MEASURED = ("Not measured at export: run `make bench` (or export with "
                "`servogen export-controller --measure`).")


class CTemplate(Template):
    """``{{name}}`` placeholders only: C, Make and CMake syntax (``$(X)``, ``${X}``) pass."""

    pattern = (r"\{\{(?:(?P<braced>[A-Za-z_][A-Za-z0-9_]*)|(?P<escaped>(?!))|"
               r"(?P<named>(?!))|(?P<invalid>(?!)))\}\}")


def render(template_name: str, values: dict) -> str:
    """The packaged template ``templates/<template_name>`` with ``values`` substituted.

    Parameters
    ----------
    template_name : str
        The template's file name in ``servogen/deploy/templates/``.
    values : dict
        Placeholder -> text.

    Returns
    -------
    str
        The text.
    """
    text = (resources.files(__package__) / "templates" / template_name).read_text()
    return CTemplate(text).substitute(values)


# ------------------------------------------------------------------------------ layouts
def law_state_fields(p):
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


# ------------------------------------------------------------------------------ graphs
def step_graph(run, prefix):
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
    prm, P = symbols(param_fields(config, run.trajectory, run.controller.singular_offset), "prm")
    cfg, traj = symbolic_configuration(config, P)
    f = law_function(run.model, cfg, traj, parameters={"prm": prm})
    return _cse(f, f"{prefix}k_step")


def init_graph(run, prefix):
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
    prm, P = symbols(param_fields(config, run.trajectory, run.controller.singular_offset), "prm")
    _, traj = symbolic_configuration(config, P)
    t0, y0 = ca.SX.sym("t0"), ca.SX.sym("y0", 2)
    yd, yd_d, _, _ = traj.symbolic(t0, ca.SX(0, 1), P["T"])
    s0 = -yd_d + P["Lambda_y"] * (y0 - yd)  # (26), robot at rest (law.s0_at_rest, in SX)
    parts = {"y_hat": y0, "theta_hat": P["theta_hat0"], "s0": s0, "t0": t0}
    x0 = ca.vertcat(*(parts.get(f.name, ca.SX(f.size, 1)) for f in law_state_fields(config.p)))
    return ca.Function(f"{prefix}k_init", [t0, y0, prm], [ca.densify(x0)],
                       ["t0", "y0", "prm"], ["x0"])


def plant_graphs(plant, prefix):
    """``<prefix>k_step(x, tau, pi, fc) -> x+`` (the plant's own RK4 substeps,
    ``plant.plant_step_sx``) and ``<prefix>k_image(q, cam) -> y`` (the true image).

    Parameters
    ----------
    plant : servogen.sim.rk4_plant.Plant
        The scenario's plant.
    prefix : str
        The C prefix.

    Returns
    -------
    list of casadi.Function
        The plant's step and the true image.
    """
    img = plant.model.casadi("image")
    return [_cse(plant.plant_step_sx, f"{prefix}k_step"), renamed(img, f"{prefix}k_image")]


def _cse(f, name):
    """``f`` renamed, common subexpressions merged (``ca.cse``: inlined model functions
    share their trigonometry)."""
    ins = f.sx_in()
    outs = [ca.densify(o) for o in f.call(ins)]
    merged = ca.cse(ca.vertcat(*(ca.vec(o) for o in outs)))  # one expression: merged across outputs
    parts = ca.vertsplit(merged, [0, *np.cumsum([o.numel() for o in outs]).tolist()])
    outs = [ca.reshape(v, o.size1(), o.size2()) for v, o in zip(parts, outs)]
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())


def kernels_c(funcs, prefix):
    """CasADi's C for ``funcs`` (one ``CodeGenerator``, helpers prefixed ``prefix``).

    Parameters
    ----------
    funcs : sequence of casadi.Function
        The kernels.
    prefix : str
        The prefix of CasADi's helpers.

    Returns
    -------
    str
        The C source.
    """
    cg = ca.CodeGenerator("kernels.c", {"with_header": False, "prefix": prefix,
                                        "casadi_real": "double",
                                        "casadi_int": "long long int"})
    for f in funcs:
        cg.add(f)
    tmp = Path(tempfile.mkdtemp(prefix="servogen-ccontroller-"))
    try:
        cg.generate(str(tmp) + os.sep)
        text = (tmp / "kernels.c").read_text()
    finally:
        shutil.rmtree(tmp)
    # the model's C gets the same treatment (codegen/c_code.py): each input pointer checked
    # once per function, every parameter marked used (-Wextra), the inline math kernels
    from servogen.codegen.c_code import polish, zeros_size

    text = polish(text, f"{prefix}zeros", zeros_size(funcs))
    # CasADi defines its math helpers (casadi_sq, casadi_sign, ...) with external linkage:
    # make them static like everything else (prefixed already; the tests check `nm`)
    text = _HELPER_DEF.sub(r"static \1 \2", text)
    return text.strip() + "\n"


_HELPER_DEF = re.compile(r"^(casadi_real|casadi_int|int|void) (casadi_\w+\()", re.MULTILINE)


def work_sizes(funcs):
    """The largest ``sz_arg, sz_res, sz_iw, sz_w`` over ``funcs`` (each at least 1).

    Parameters
    ----------
    funcs : sequence of casadi.Function
        The kernels.

    Returns
    -------
    tuple of int
        ``(sz_arg, sz_res, sz_iw, sz_w)``.
    """
    return tuple(max(1, max(int(getattr(f, a)()) for f in funcs))
                 for a in ("sz_arg", "sz_res", "sz_iw", "sz_w"))


# ------------------------------------------------------------------------------ text
def _c_double(x):
    x = float(x)
    if not math.isfinite(x):
        raise ScenarioError(f"parameter value {x!r} is not finite")
    return repr(x)


def _initializer(fields):
    lines = []
    for f in fields:
        v = ", ".join(_c_double(x) for x in f.value)
        lines.append(f"    p.{f.name} = {v};" if f.size == 1 else
                     "\n".join(f"    p.{f.name}[{i}] = {_c_double(x)};"
                               for i, x in enumerate(f.value)))
    return "\n".join(lines)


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


def param_checks(fields, adaptive):
    """The body of the controller's ``params_ok(p)`` and the same rules as a Markdown list.

    Each rule is a difference that must be > 0 (or >= 0): for finite doubles ``a - b > 0``
    exactly when ``a > b`` (gradual underflow; an overflow keeps the sign), so the C
    keeps the smallest of each kind (``pos0..3``, ``nonneg``: one ``minsd`` per value, no
    branch) and compares those once; every double is checked finite first.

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

    missing = [f.name for f in fields if f.name not in PARAM_RULES]
    if missing:
        raise ValueError(f"params field(s) {missing} have no rule in PARAM_RULES")
    c, md = [], ["- every field finite (no NaN or infinity);"]

    def rule(expr, op, why):  # "> 0" rules into four minima in turn: four short chains
        a = f"pos{sum(ln.lstrip().startswith('pos') for ln in c) % 4}" if op == ">" else "nonneg"
        c.append(f"    {a} = min2({a}, {expr});  /* {why} */")

    size, groups = {f.name: f.size for f in fields}, {}
    for f in fields:
        if PARAM_RULES[f.name] is None:
            continue
        text, parts = PARAM_RULES[f.name]
        for i in range(f.size):
            v = f"p->{f.name}" + (f"[{i}]" if f.size > 1 else "")
            for expr, op in parts:
                rule(expr.format(v=v), op, f"{f.name} {text}")
        groups.setdefault(text, []).append(f"`{f.name}`")
    md += [f"- {', '.join(names)} {text};" for text, names in groups.items()]
    # the bounds of (49): the law needs L < l < u < U; the non-adaptive law reads only
    # L and U (the THETA_OUT_OF_BOUNDS check), its stand-in bounds are -1e300, 1e300
    lt = "<" if adaptive else "<="
    outer = ">" if adaptive else ">="
    for i in range(size["theta_L"]):
        rule(f"p->theta_l[{i}] - p->theta_L[{i}]", outer, f"theta_L {lt} theta_l")
        rule(f"p->theta_u[{i}] - p->theta_l[{i}]", ">", "theta_l < theta_u")
        rule(f"p->theta_U[{i}] - p->theta_u[{i}]", outer, f"theta_u {lt} theta_U")
    md.append(f"- `theta_L {lt} theta_l < theta_u {lt} theta_U` element-wise;")
    a, fo, o3 = (CAMERA_INDEX[k] for k in ("alpha", "focal", "o3"))
    rule(f"p->cam[{a}]", ">", "camera alpha > 0")
    rule(f"p->cam[{fo}]", ">", "camera focal > 0")
    rule(f"p->cam[{o3}] - p->cam[{fo}]", ">", "camera o3 > focal")
    md.append(f"- the nominal camera: `alpha > 0`, `o3 > focal > 0` (`cam[{a}]`, "
              f"`cam[{o3}] > cam[{fo}] > 0`).")
    return "\n".join(c), "\n".join(md)


def _struct_body(fields):
    w = max(len(f.c_decl()) for f in fields)
    return "\n".join(f"    {f.c_decl():<{w}}  /* {f.doc} */" for f in fields)


def _md_table(fields, values=True):
    off, _ = offsets(fields)
    head = "| field | doubles | offset | meaning |" + (" default |" if values else "")
    rule = "|---|---|---|---|" + ("---|" if values else "")
    rows = [head, rule]
    for f in fields:
        row = f"| `{f.name}` | {f.size} | {off[f.name].start} | {f.doc} |"
        if values:
            v = ", ".join(f"{x:.6g}" for x in f.value)
            row += f" {v} |"
        rows.append(row)
    return "\n".join(rows)


def _ident(name):
    from servogen.codegen.c_code import c_identifier

    return c_identifier(name)


def _setup(scenario, overrides):
    """The scenario's run set-up (the simulator's own): controller, trajectory, plant."""
    from servogen.sim.run import make_run

    return make_run(scenario, **dict(overrides, backend="casadi", compile=False,
                                     path="runtime"))


@dataclass
class ExportReport:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    out : pathlib.Path
        The folder written.
    name : str
        The C prefix.
    files : list
        The files written.
    p, n : int
        The number of base parameters and of joints.
    values : dict
        The templates' values.
    """

    out: Path
    name: str
    files: list
    p: int
    n: int
    values: dict = field(default_factory=dict, repr=False)

    def line(self):
        """The report in one line.

        Returns
        -------
        str
            ``<name>: <k> files in <out>``.
        """
        return f"{self.name}: {len(self.files)} files in {self.out}"


def plant_fields(plant, q0):
    """Layout and default values of ``<name>_plant_params``.

    Parameters
    ----------
    plant : servogen.sim.rk4_plant.Plant
        The scenario's plant.
    q0 : array_like
        The start (rad).

    Returns
    -------
    list of servogen.layout.Block
        The fields.
    """
    n = plant.n
    return [
        param_block("pi", plant.model.n_pi, "true physical parameters (per link m, cx, cy, Izz, fv, "
              "fc)", values_of(plant.pi)),
        param_block("fc", n, "Coulomb coefficients tau_p = fc tanh(q'/v_s)", values_of(plant.fc)),
        param_block("cam", 8, f"true camera [{', '.join(CAMERA_NAMES)}]", values_of(plant.cam)),
        param_block("q0", n, "initial joint angles (rad), at rest", values_of(q0)),
    ]


def _check_exportable(run):
    from servogen.control.trajectories import Circle

    if type(run.trajectory) is not Circle:
        raise ScenarioError(
            f"scenario {run.meta['scenario']['name']!r} has a {type(run.trajectory).__name__}"
            " trajectory; only the circle (52) can be exported to C so far (its parameters "
            "are in the C params): use kind = \"circle\"")
    if getattr(run.plant, "plant_step_sx", None) is None:
        raise ScenarioError("the exported plant must be the model's RK4 plant "
                            "without a disturbance function (integrator = 'rk4')")
    if run.model.n != 2:
        raise UnsupportedRobotError(
            f"robot {run.model.name!r} has {run.model.n} joints; the image-space law "
            "exists for two-joint arms only")


def template_values(run, name):
    """Everything the templates need, for a run set-up and a C prefix ``name``.

    Parameters
    ----------
    run : servogen.sim.run.Run
        The scenario's run set-up.
    name : str
        The C prefix.

    Returns
    -------
    dict
        Placeholder -> text.
    """
    from servogen._version import __version__ as sg_version

    config, plant, model = run.controller.config, run.plant, run.model
    p, n = config.p, model.n
    kc = [step_graph(run, f"{name}_"), init_graph(run, f"{name}_")]
    kp = plant_graphs(plant, f"{name}_plant_")
    pf, sf = param_fields(config, run.trajectory, run.controller.singular_offset), law_state_fields(p)
    plf = plant_fields(plant, run.q0)
    checks, checks_md = param_checks(pf, config.adaptive)
    sz, psz = work_sizes(kc), work_sizes(kp)
    return {
        "name": name, "NAME": name.upper(), "p": p, "n": n,
        "scenario": run.meta["scenario"]["name"], "robot": model.name, "law": run.meta["law"],
        "servogen_version": sg_version, "casadi_version": ca.__version__,
        "n_params": offsets(pf)[1], "n_x": offsets(sf)[1],
        "sz_arg": sz[0], "sz_res": sz[1], "sz_iw": sz[2], "sz_w": sz[3],
        "psz_arg": psz[0], "psz_res": psz[1], "psz_iw": psz[2], "psz_w": psz[3],
        "params_struct": _struct_body(pf), "law_state_struct": _struct_body(sf),
        "params_default": _initializer(pf), "params_checks": checks,
        "params_checks_md": checks_md,
        "plant_params_struct": _struct_body(plf), "n_plant_params": offsets(plf)[1],
        "plant_params_default": _initializer(plf),
        "kernels": kernels_c(kc, f"{name}_"), "plant_kernels": kernels_c(kp, f"{name}_plant_"),
        "params_table": _md_table(pf), "state_table": _md_table(sf, values=False),
        "plant_params_table": _md_table(plf),
        "plant_T": _c_double(plant.T), "plant_substeps": plant.substeps,
        "plant_v_s": _c_double(plant.v_s), "duration": _c_double(run.duration),
        "theta_names": ", ".join(f"`{s}`" for s in model.theta_names),
        "csv_header": ",".join(
            ["t"] + [f"q_{i + 1}" for i in range(n)] + ["y_1", "y_2", "y_d_1", "y_d_2"]
            + [f"tau_{i + 1}" for i in range(n)] + [f"theta_hat_{i + 1}" for i in range(p)]),
        "measured": NOT_MEASURED,
    }


def export_controller(scenario, out, name=None, **overrides):
    """Write the standalone C controller of ``scenario`` into the folder ``out``.

    Parameters
    ----------
    scenario : str, path, dict or Scenario
        As for :func:`servogen.sim.simulate`; its trajectory must be a circle.
    out : path
        The folder to write (created; existing files of the same names replaced).
    name : str, optional
        C prefix of every symbol (default: the robot's name); two controllers with
        different names link into one program.
    **overrides
        As for :func:`servogen.sim.simulate` (``law``, ``phi``, ``gains``...).

    Returns
    -------
    ExportReport
    """
    if name is not None:  # the C prefix and the file names: one check (util/names.py)
        from servogen.errors import BadNameError
        from servogen.util.names import check_name

        check_name(name, "--name", error=BadNameError)
    run = _setup(scenario, overrides)
    _check_exportable(run)
    name = _ident(name if name is not None else run.model.name)
    values = template_values(run, name)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create the output folder {out}: {e.strerror or e}; choose another --out") from None
    files = []
    for tpl, fname in TEMPLATE_FILES.items():
        dst = out / fname.format(name=name)
        dst.write_text(render(tpl, values))
        files.append(dst)
    return ExportReport(out, name, files, values["p"], values["n"], values)


def write_measured(report, text):
    """Write ``README.md`` again with ``text`` as its "Cost per step" section.

    Parameters
    ----------
    report : ExportReport
        The export.
    text : str
        The section's text (:func:`servogen.deploy.build.measured_text`).
    """
    values = dict(report.values, measured=text.strip())
    (report.out / "README.md").write_text(render("README.md.in", values))
