"""Write a scenario's controller as standalone, allocation-free C99 (and its plant, for a
closed-loop harness): any law — the paper's two and every declared law.

``export_controller(scenario, out)`` writes ``<name>_controller.{h,c}`` (the controller:
explicit state, runtime parameters, ``init``/``step`` returning a status),
``<name>_plant.{h,c}`` (the simulated robot: RK4 substeps, the camera of an image-space
law, the actuators' limits), ``harness.c``, ``bench.c``, a ``Makefile``, a
``CMakeLists.txt`` and a ``README.md``. The CasADi-generated kernels are embedded in the
``.c`` files, ``static``, their helpers prefixed, sized work vectors in the state: no heap,
no mutable globals.

One writer for every law: what a law's export consists of is an
:class:`~servogen.deploy.spec.ExportSpec`, made by :mod:`servogen.deploy.paper_law` for a
paper-format scenario and by :mod:`servogen.deploy.declared_law` for a declared law's
scenario (the law's step graph, its parameter and state layouts, its reference as
``params`` blocks); the templates are filled from it here. This module knows nothing
about the CLI, SymPy or ``derive``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from string import Template
from typing import TYPE_CHECKING, Any

import casadi as ca

from servogen.control.parametric import offsets, param_fields  # noqa: F401  (re-exported)
from servogen.deploy.c_text import c_double, initializer, md_table, struct_body
from servogen.deploy.kernels import kernels_c, plant_graphs, work_sizes  # noqa: F401
from servogen.deploy.paper_law import (  # noqa: F401  (re-exported: the paper law's pieces)
    PARAM_RULES,
    init_graph,
    law_state_fields,
    param_checks,
    step_graph,
)
from servogen.deploy.spec import ExportSpec, law_pieces, plant_fields  # noqa: F401
from servogen.errors import OutputError
from servogen.util.atomic import write_text

if TYPE_CHECKING:
    from servogen.sim.law_scenario import LawScenario
    from servogen.sim.scenarios import Scenario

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
               r"(?P<named>(?!))|(?P<invalid>(?!)))\}\}")  # type: ignore[assignment]  # a str, as string.Template documents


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
    files: list[Path]
    p: int
    n: int
    values: dict[str, Any] = field(default_factory=dict, repr=False)
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        """The report in one line.

        Returns
        -------
        str
            ``<name>: <k> files in <out>``.
        """
        return f"{self.name}: {len(self.files)} files in {self.out}"


_TEXTS = ("h_title", "p_doc", "params_what", "readme_what", "plant_files_doc", "plant_tail",
          "readme_call", "harness_doc", "harness_columns_doc", "checks_source",
          "readme_reference")


def _plant_pieces(spec):
    """The plant's optional functions: the true image (an image-space law) and the
    actuators' limits (a declared law's plant)."""
    decl, defs, doc = "", "", ""
    if spec.image:
        doc = " ; {{name}}_plant_k_image(q, cam) -> y"
        decl += """
/* The true image y (px) of the target at the current state. */
void {{name}}_plant_image({{name}}_plant_state *s, const {{name}}_plant_params *prm,
                          double y[2]);
"""
        defs += """
void {{name}}_plant_image({{name}}_plant_state *s, const {{name}}_plant_params *prm,
                          double y[2])
{
    s->arg[0] = s->x;
    s->arg[1] = prm->cam;
    s->res[0] = y;
    {{name}}_plant_k_image(s->arg, s->res, s->iw, s->w, 0);
}
"""
    if spec.saturate:
        decl += """
/* The actuators: tau clipped to [-tau_max, tau_max] in place (as both of servogen's plants
 * do); returns how many elements were clipped. */
int {{name}}_plant_saturate(const {{name}}_plant_params *prm, double tau[{{NAME}}_PLANT_N]);
"""
        defs += """
int {{name}}_plant_saturate(const {{name}}_plant_params *prm, double tau[{{NAME}}_PLANT_N])
{
    int i, clipped = 0;
    for (i = 0; i < {{NAME}}_PLANT_N; ++i) {
        if (tau[i] > prm->tau_max[i]) {
            tau[i] = prm->tau_max[i];
            clipped += 1;
        } else if (tau[i] < -prm->tau_max[i]) {
            tau[i] = -prm->tau_max[i];
            clipped += 1;
        }
    }
    return clipped;
}
"""
    return {"plant_extra_decl": decl, "plant_extra_def": defs, "plant_kernel_doc": doc}


def template_values(spec: ExportSpec, name: str | None = None) -> dict[str, Any]:
    """Everything the templates need, for an :class:`~servogen.deploy.spec.ExportSpec`
    (C prefix ``spec.name``).

    Parameters
    ----------
    spec : servogen.deploy.spec.ExportSpec
        The controller to export.
    name : str, optional
        The C prefix (default ``spec.name``).

    Returns
    -------
    dict
        Placeholder -> text.
    """
    from servogen._version import __version__ as sg_version

    name = spec.name if name is None else name
    NAME = name.upper()
    kc, kp = spec.kernels, spec.plant_funcs
    pf, sf, plf = spec.params, spec.state, spec.plant_params
    plant = spec.plant
    sz, psz = work_sizes(kc), work_sizes(kp)
    names = {"name": name, "NAME": NAME, "robot": spec.robot, "scenario": spec.scenario,
             "law": spec.law}

    def fill(text):
        return CTemplate(text).substitute(names)

    pieces = {k: getattr(spec, k) for k in _TEXTS}
    pieces.update(law_pieces(spec))
    pieces.update(_plant_pieces(spec))
    checks, checks_md = spec.checks
    return {
        **names, "p": spec.p, "n": spec.n,
        **{k: fill(v) if isinstance(v, str) else v for k, v in pieces.items()},
        # casadi's __init__.pyi does not declare the __version__ its __init__.py sets
        "servogen_version": sg_version, "casadi_version": ca.__version__,  # type: ignore[attr-defined]
        "n_params": offsets(pf)[1], "n_x": offsets(sf)[1],
        "sz_arg": sz[0], "sz_res": sz[1], "sz_iw": sz[2], "sz_w": sz[3],
        "psz_arg": psz[0], "psz_res": psz[1], "psz_iw": psz[2], "psz_w": psz[3],
        "params_struct": struct_body(pf), "law_state_struct": struct_body(sf),
        "params_default": initializer(pf), "params_checks": checks,
        "params_checks_md": checks_md,
        "plant_params_struct": struct_body(plf), "n_plant_params": offsets(plf)[1],
        "plant_params_default": initializer(plf),
        "kernels": kernels_c(kc, f"{name}_"), "plant_kernels": kernels_c(kp, f"{name}_plant_"),
        "params_table": md_table(pf), "state_table": md_table(sf, values=False),
        "plant_params_table": md_table(plf),
        "plant_T": c_double(plant.T), "plant_substeps": plant.substeps,
        "plant_v_s": c_double(plant.v_s), "duration": c_double(spec.duration),
        "theta_names": ", ".join(f"`{s}`" for s in spec.theta_names),
        "csv_header": ",".join(spec.csv_header),
        "measured": NOT_MEASURED, "param_blocks": list(pf),
    }


def export_controller(scenario: str | Path | dict[str, Any] | Scenario | LawScenario,
                      out: Path | str, name: str | None = None,
                      **overrides: Any) -> ExportReport:
    """Write the standalone C controller of ``scenario`` into the folder ``out``.

    Parameters
    ----------
    scenario : str, path, dict, Scenario or LawScenario
        As for :func:`servogen.sim.simulate`: a paper-format scenario (its trajectory must
        be the circle) or a declared law's scenario (any reference kind its law accepts).
    out : path
        The folder to write (created; existing files of the same names replaced).
    name : str, optional
        C prefix of every symbol (default: the robot's name); two controllers with
        different names link into one program.
    **overrides : as for :func:`servogen.sim.simulate` (``law``, ``phi``, ``gains``...;
        a declared law's scenario takes ``duration`` and ``T`` only)

    Returns
    -------
    ExportReport
        ``notes``: what the export changed of the scenario (a MuJoCo plant exported as
        servogen's RK4 plant), one line each.
    """
    if name is not None:  # the C prefix and the file names: one check (util/names.py)
        from servogen.errors import BadNameError
        from servogen.util.names import check_name

        check_name(name, "--name", error=BadNameError)
    spec = make_spec(scenario, name, overrides)
    values = template_values(spec)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create the output folder {out}: {e.strerror or e}; choose another --out") from None
    files = []
    for tpl, fname in TEMPLATE_FILES.items():
        dst = out / fname.format(name=spec.name)
        write_text(dst, render(tpl, values))
        files.append(dst)
    return ExportReport(out, spec.name, files, values["p"], values["n"], values,
                        notes=list(spec.notes))


def make_spec(scenario: str | Path | dict[str, Any] | Scenario | LawScenario,
              name: str | None = None, overrides: Mapping[str, Any] | None = None
              ) -> ExportSpec:
    """The :class:`~servogen.deploy.spec.ExportSpec` of ``scenario``: a declared law's
    scenario through :mod:`servogen.deploy.declared_law`, a paper-format one through
    :mod:`servogen.deploy.paper_law`. Everything is checked before any kernel is built.

    Parameters
    ----------
    scenario : str, path, dict or scenario
        The scenario.
    name : str, optional
        The C prefix.
    overrides : dict, optional
        Scenario overrides.

    Returns
    -------
    servogen.deploy.spec.ExportSpec
        The controller to export.
    """
    from servogen.sim.law_scenario import LawScenario, is_law_scenario

    overrides = dict(overrides or {})
    sc = scenario
    if not isinstance(sc, LawScenario):
        if isinstance(sc, dict):
            sc = LawScenario(sc) if is_law_scenario(sc) else sc
        elif isinstance(sc, (str, Path)):
            from servogen.sim.scenarios import load_scenario

            sc = load_scenario(sc)
    if isinstance(sc, LawScenario):
        from servogen.deploy.declared_law import declared_spec

        return declared_spec(sc, overrides, name)
    from servogen.deploy.paper_law import paper_spec

    return paper_spec(sc, overrides, name)


def write_measured(report: ExportReport, text: str) -> None:
    """Write ``README.md`` again with ``text`` as its "Cost per step" section.

    Parameters
    ----------
    report : ExportReport
        The export.
    text : str
        The section's text (:func:`servogen.deploy.build.measured_text`).
    """
    values = dict(report.values, measured=text.strip())
    write_text(report.out / "README.md", render("README.md.in", values))
