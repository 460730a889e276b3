"""``generated/<robot>/``: serialised functions, C source and header, and the manifest.

Generation is deterministic (same description and versions → same bytes: no
timestamps, sorted keys) and cached: a folder whose manifest records the same input key
is left alone unless ``force`` is set.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from servogen._version import __version__ as servogen_version
from servogen.camera_layout import CAMERA_NAMES
from servogen.export.c_code import c_identifier, c_symbol, generate_c
from servogen.export.functions import SIGNATURE, SIGNATURES, build_functions

GENERATOR_VERSION = 9  # bump when the generated output changes for the same input
DERIVATIVE_FUNCTIONS = tuple(s.name for s in SIGNATURES if "_derivatives" in s.name)


def derivatives_stem(robot: str) -> str:
    """The C file (and helper prefix) of a robot's derivative functions."""
    return f"{c_identifier(robot)}_derivatives"


@dataclass
class GenerationReport:
    robot: str
    out_dir: Path
    regenerated: bool
    timings: dict = field(default_factory=dict)

    def line(self) -> str:
        if not self.regenerated:
            return f"{self.robot}: up to date in {self.out_dir} (use --force to regenerate)"
        t = ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())
        return f"{self.robot}: generated {self.out_dir} ({t})"


def _versions() -> dict:
    import sympy

    return {"servogen": servogen_version, "sympy": sympy.__version__, "casadi": ca.__version__,
            "generator": GENERATOR_VERSION}


class _ChainSource:
    """A :class:`~servogen.robots.chain.Chain` given directly (e.g. converted from URDF),
    with the few description methods generation needs."""

    def __init__(self, chain):
        from dataclasses import asdict

        self.chain, self.name, self.n = chain, chain.name, chain.n
        self.kind = "planar" if chain.planar else "spatial"
        self.field_names = chain.fields
        self._dict = {"chain": asdict(chain)}

    def physical_vector(self):
        return np.array(self.chain.physical_vector(), float)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(self._dict))

    def digest(self) -> str:
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def input_key(robot) -> str:
    """What the generated files depend on: the description and the tool versions."""
    text = json.dumps({"description": robot.to_dict(), "versions": _versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _fmt(x: float) -> float:
    return float(np.format_float_positional(x, precision=15, unique=True, trim="-")) if np.isfinite(x) else x


def _manifest(robot, model, funcs, key) -> dict:
    import sympy as sp

    n = robot.n
    pi_nom = robot.physical_vector()
    beta = funcs["base_parameters"]
    theta_nom = np.asarray(beta(pi_nom)).ravel()
    theta_in_pi = [sp.sstr(e, order="lex") for e in model.beta]
    fn = {}
    for name, f in funcs.items():
        s = SIGNATURE[name]
        fn[name] = {
            "doc": s.doc,
            "c_symbol": c_symbol(robot.name, name),
            "inputs": [{"name": f.name_in(i), "shape": [f.size1_in(i), f.size2_in(i)]} for i in range(f.n_in())],
            "outputs": [{"name": f.name_out(i), "shape": [f.size1_out(i), f.size2_out(i)]} for i in range(f.n_out())],
            "c_file": (derivatives_stem(robot.name) if name in DERIVATIVE_FUNCTIONS
                       else c_identifier(robot.name)) + ".c",
            "n_instructions": int(f.n_instructions()),
            "n_nodes": int(f.n_nodes()),
        }
    return {
        "what": "servogen generated model; do not edit by hand — regenerate with `servogen generate`",
        "robot": robot.name,
        "kind": robot.kind,
        "n": n,
        "description": robot.to_dict(),
        "description_hash": robot.digest(),
        "input_key": key,
        "versions": _versions(),
        "layouts": {
            "pi": list(model.sym.pi_names),
            "pi_fields_per_link": list(robot.field_names),
            "structural_zeros": sorted(str(s) for s in model.sym.zero_pi),
            "standard": list(model.sym.std_names),
            "theta": list(model.base.names),
            "theta_of_standard": list(model.base.descriptions),
            "theta_of_pi": theta_in_pi,
            "cam": list(CAMERA_NAMES) if "image" in funcs else [],
        },
        "pi_nominal": [_fmt(v) for v in pi_nom],
        "theta_nominal": [_fmt(v) for v in theta_nom],
        "functions": fn,
    }


def generate(robot, out_dir: Path | str, *, force: bool = False, verbose: bool = False) -> GenerationReport:
    """Derive, convert and write the artifacts of ``robot`` (a preset name, TOML path,
    description or :class:`~servogen.robots.chain.Chain`) into ``out_dir``."""
    from servogen.derive.recursive import derive_recursive
    from servogen.robots import load_robot
    from servogen.robots.chain import Chain

    robot = _ChainSource(robot) if isinstance(robot, Chain) else load_robot(robot)
    out_dir = Path(out_dir)
    key = input_key(robot)
    man_path = out_dir / "manifest.json"
    if not force and man_path.exists():
        try:
            if json.loads(man_path.read_text()).get("input_key") == key:
                return GenerationReport(robot.name, out_dir, False)
        except json.JSONDecodeError:
            pass
    timings = {}
    t0 = time.perf_counter()
    model = derive_recursive(robot.chain if isinstance(robot, _ChainSource) else robot)
    timings["derive"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    funcs, _ = build_functions(model)
    timings["convert"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    tmp.chmod(0o755)
    for name, f in funcs.items():
        f.save(str(tmp / f"{name}.casadi"))
    info = {"version": servogen_version, "casadi": ca.__version__, "digest": robot.digest()}
    # the derivatives (issue 25) in a C file of their own, compiled when first used: they
    # are most of the code, and the other functions should not wait for them
    deriv = {k: f for k, f in funcs.items() if k in DERIVATIVE_FUNCTIONS}
    generate_c({k: f for k, f in funcs.items() if k not in deriv}, robot.name, tmp, info)
    if deriv:
        generate_c(deriv, robot.name, tmp, info, stem=derivatives_stem(robot.name))
    manifest = _manifest(robot, model, funcs, key)
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    (tmp / "README.md").write_text(
        f"# Generated model of `{robot.name}`\n\nMade by servogen {servogen_version} "
        f"(SymPy derivation, CasADi {ca.__version__} export) from the description recorded in "
        "`manifest.json`. Do not edit by hand; regenerate with "
        f"`servogen generate {robot.name}` or `make generate`.\n\n"
        "- `<function>.casadi`: serialised `casadi.Function` (load with `casadi.Function.load`)\n"
        f"- `{c_identifier(robot.name)}.c`, `{c_identifier(robot.name)}.h`: C code, symbols "
        f"`{c_identifier(robot.name)}_<function>`\n"
        f"- `{derivatives_stem(robot.name)}.c`, `{derivatives_stem(robot.name)}.h`: the "
        "derivative functions' C (same symbol names; compiled when first used)\n"
        "- `manifest.json`: signatures, operation counts, parameter layouts, base parameters\n"
    )
    if out_dir.exists():
        shutil.rmtree(out_dir)
    tmp.rename(out_dir)
    timings["write"] = time.perf_counter() - t0
    rep = GenerationReport(robot.name, out_dir, True, timings)
    if verbose:
        print(rep.line())
    return rep
