"""The exported files' CasADi kernels as C: :func:`kernels_c` (one ``CodeGenerator`` per
file, helpers prefixed and ``static``), :func:`cse` (subexpressions merged across a
function's outputs), :func:`work_sizes`, and the harness plant's graphs
(:func:`plant_graphs`).

Knows CasADi and servogen's C clean-up (:mod:`servogen.codegen.c_code`); nothing of laws,
templates or files.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from servogen.codegen.c_code import renamed

if TYPE_CHECKING:
    from servogen.sim.rk4_plant import Plant


def cse(f: ca.Function, name: str) -> ca.Function:
    """``f`` renamed, common subexpressions merged (``ca.cse``: inlined model functions
    share their trigonometry).

    Parameters
    ----------
    f : casadi.Function
        The function.
    name : str
        The new name.

    Returns
    -------
    casadi.Function
        The function.
    """
    ins = f.sx_in()
    outs = [ca.densify(o) for o in f.call(ins)]
    merged = ca.cse(ca.vertcat(*(ca.vec(o) for o in outs)))  # one expression: merged across outputs
    parts = ca.vertsplit(merged, [0, *np.cumsum([o.numel() for o in outs]).tolist()])
    outs = [ca.reshape(v, o.size1(), o.size2()) for v, o in zip(parts, outs)]
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())


def plant_graphs(plant: Plant, prefix: str, image: bool = True) -> list[ca.Function]:
    """``<prefix>k_step(x, tau, pi, fc) -> x+`` (the plant's own RK4 substeps,
    ``plant.plant_step_sx``) and, with ``image``, ``<prefix>k_image(q, cam) -> y`` (the
    true image).

    Parameters
    ----------
    plant : servogen.sim.rk4_plant.Plant
        The scenario's plant.
    prefix : str
        The C prefix.
    image : bool
        Add the true image.

    Returns
    -------
    list of casadi.Function
        The plant's step and the true image.
    """
    funcs = [cse(plant.plant_step_sx, f"{prefix}k_step")]
    if image:
        funcs.append(renamed(plant.model.casadi("image"), f"{prefix}k_image"))
    return funcs


def kernels_c(funcs: Sequence[ca.Function], prefix: str) -> str:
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


def work_sizes(funcs: Sequence[ca.Function]) -> tuple[int, int, int, int]:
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
    sz_arg, sz_res, sz_iw, sz_w = (max(1, max(int(getattr(f, a)()) for f in funcs))
                                   for a in ("sz_arg", "sz_res", "sz_iw", "sz_w"))
    return sz_arg, sz_res, sz_iw, sz_w
