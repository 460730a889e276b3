"""``generated/<robot>/``: serialised functions, C source and header, and the manifest.

Generation is deterministic (same description and versions → same bytes: no
timestamps, sorted keys) and cached: a folder whose manifest records the same input key
is left alone unless ``force`` is set.

The README, C source and header say how to regenerate the model: the ``servogen
generate`` line that made it (a preset's name; a URDF's file, ``--base``, ``--tip``,
``--name``). With ``compile=True`` (what ``servogen generate`` does unless
``--no-compile``) the C is compiled into the per-user cache at generation, so the first
``servogen.load`` finds the library and compiles nothing. A step that takes more than a
second prints a progress line (``progress``).
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shlex
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import casadi as ca
import numpy as np

from servogen._version import __version__ as servogen_version
from servogen.camera_layout import CAMERA_NAMES
from servogen.codegen.c_code import c_identifier, c_symbol, compile_shared, generate_c
from servogen.codegen.derivatives import operation_count
from servogen.errors import CompilerError, OutputError
from servogen.model.functions import SIGNATURE, SIGNATURES, build_functions
from servogen.robots.angles import SNAP_TOLERANCE, check_tolerance, snap_option
from servogen.robots.chain import Chain
from servogen.util.atomic import pid_alive
from servogen.util.progress import step

if TYPE_CHECKING:
    from servogen.robots.description import PlanarArm, SpatialArm

GENERATOR_VERSION = 14  # bump when the generated output changes for the same input
CASADI_VERSION: str = ca.__version__  # type: ignore[attr-defined]  # (not in CasADi's stubs)
DERIVATIVE_FUNCTIONS = tuple(s.name for s in SIGNATURES if "_derivatives" in s.name)


def derivatives_stem(robot: str) -> str:
    """The C file (and helper prefix) of a robot's derivative functions.

    Parameters
    ----------
    robot : str
        The robot's name.

    Returns
    -------
    str
        ``<robot>_derivatives`` (a C identifier).
    """
    return f"{c_identifier(robot)}_derivatives"


@dataclass
class GenerationReport:
    """What :func:`generate` did, for the command line's report.

    Attributes
    ----------
    robot : str
        The robot's name.
    out_dir : pathlib.Path
        The model's folder.
    regenerated : bool
        Whether the files were written (False: the folder was up to date).
    timings : dict
        Seconds per step (derive, export, write, compile).
    library : pathlib.Path or None
        The compiled C in the per-user cache (None: not compiled).
    snap_tolerance : float or None
        The angle snapping applied (regenerated models).
    snapped : tuple of str
        The angles the snapping changed.
    """
    robot: str
    out_dir: Path
    regenerated: bool
    timings: dict[str, float] = field(default_factory=dict)
    library: Path | None = None          # the compiled C in the per-user cache (None: not compiled)
    snap_tolerance: float | None = None  # the angle snapping applied (regenerated models)
    snapped: tuple[str, ...] = ()

    def line(self) -> str:
        """The report in one line: generated (with the time of each step) or up to date, and
        where the C was compiled.

        Returns
        -------
        str
            The line ``servogen generate`` prints.
        """
        lib = (f"; C compiled into {self.library.parent}" if self.library is not None
               else "; C not compiled (the first servogen.load compiles it)")
        if not self.regenerated:
            return f"{self.robot}: up to date in {self.out_dir} (use --force to regenerate){lib}"
        t = ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())
        return f"{self.robot}: generated {self.out_dir} ({t}){lib}"

    def snap_line(self) -> str | None:
        """What the angle snapping did, in one line (``None``: nothing snapped).

        Returns
        -------
        str or None
            The line, or None.
        """
        if not self.snapped:
            return None
        what = "; ".join(self.snapped[:3]) + ("; ..." if len(self.snapped) > 3 else "")
        return (f"{self.robot}: {len(self.snapped)} angle(s) within {self.snap_tolerance:g} rad of a multiple "
                f"of pi/2 taken as that multiple ({what}; all in manifest.json; --no-snap keeps them as written)")


def _versions() -> dict:
    import sympy

    return {"servogen": servogen_version, "sympy": sympy.__version__, "casadi": CASADI_VERSION,
            "generator": GENERATOR_VERSION}


def input_key(robot: PlanarArm | SpatialArm | Chain, snap: float = SNAP_TOLERANCE) -> str:
    """What the generated files depend on: the description, the angle snapping tolerance
    (of a description; a chain has applied its own) and the tool versions.

    Parameters
    ----------
    robot : PlanarArm, SpatialArm or Chain
        The robot, loaded.
    snap : float
        The angle snapping tolerance (rad).

    Returns
    -------
    str
        A SHA-256 hexadecimal digest (the manifest's ``input_key``).
    """
    if isinstance(robot, Chain):
        snap = robot.snap_tolerance
    text = json.dumps({"description": robot.to_dict(), "snap_tolerance": float(snap), "versions": _versions()},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _is_preset(robot) -> bool:
    from servogen.robots import preset, preset_names

    return not isinstance(robot, Chain) and robot.name in preset_names() and robot == preset(robot.name)


_PYTHON_LINE = "generate(from_dict(<manifest.json's description>), <this folder>"


def regenerate_line(robot: PlanarArm | SpatialArm | Chain,
                    spec: str | Path | PlanarArm | SpatialArm | Chain,
                    snap: float = SNAP_TOLERANCE) -> str:
    """The ``servogen generate`` command that makes ``robot`` again (``spec``: what
    :func:`generate` was given): a preset's name, a TOML file's path, a URDF chain's
    recorded command (file, ``--base``, ``--tip``, ``--name``); for a chain or
    description built in Python, the Python call that rebuilds it from the manifest.

    Parameters
    ----------
    robot : PlanarArm, SpatialArm or Chain
        The robot, loaded.
    spec : str, Path, PlanarArm, SpatialArm or Chain
        What :func:`generate` was given.
    snap : float
        The angle snapping tolerance (rad): an option when it is not the default.

    Returns
    -------
    str
        The command (or Python call).
    """
    if isinstance(robot, Chain):
        if robot.command:
            return robot.command
        return _PYTHON_LINE + ")"                      # a chain built in Python
    opts = snap_option(snap)
    if _is_preset(robot):
        target = [robot.name]
    elif isinstance(spec, (str, Path)) and Path(spec).suffix.lower() == ".toml":
        target = [str(spec)]
    else:
        return _PYTHON_LINE + (f", snap={snap!r})" if opts else ")")
    return " ".join(["servogen generate", *map(shlex.quote, target), *opts])


def _fmt(x: float) -> float:
    return float(np.format_float_positional(x, precision=15, unique=True, trim="-")) if np.isfinite(x) else x


def _manifest(robot, model, funcs, key, command) -> dict:
    import sympy as sp

    n = robot.n
    pi_nom = np.asarray(robot.physical_vector(), float)
    beta = funcs["base_parameters"]
    theta_nom = np.asarray(beta(pi_nom)).ravel()
    theta_in_pi = [sp.sstr(e, order="lex") for e in model.beta]
    fn = {}
    for name, f in funcs.items():
        s = SIGNATURE[name]
        ops = operation_count(f)        # an MX function's: its SX parts' and products' (codegen/derivatives.py)
        fn[name] = {
            "doc": s.doc,
            "c_symbol": c_symbol(robot.name, name),
            "inputs": [{"name": f.name_in(i), "shape": [f.size1_in(i), f.size2_in(i)]} for i in range(f.n_in())],
            "outputs": [{"name": f.name_out(i), "shape": [f.size1_out(i), f.size2_out(i)]} for i in range(f.n_out())],
            "c_file": (derivatives_stem(robot.name) if name in DERIVATIVE_FUNCTIONS
                       else c_identifier(robot.name)) + ".c",
            "n_instructions": ops[0],
            "n_nodes": ops[1],
        }
    return {
        "what": "servogen generated model; do not edit by hand — regenerate with `servogen generate`",
        "regenerate": command,
        "angles": {"snap_tolerance": model.chain.snap_tolerance, "snapped": list(model.chain.snapped)},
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


def check_not_a_preset(robot: PlanarArm | SpatialArm | Chain) -> None:
    """Refuse a robot that takes a preset's name without being that preset: a model named
    ``a465_planar`` is always the packaged one (docs/robustness.md).

    Parameters
    ----------
    robot : PlanarArm, SpatialArm or Chain
        The robot, loaded.

    Raises
    ------
    DescriptionError
        When its name is a preset's and it differs from that preset.
    """
    from servogen.errors import DescriptionError
    from servogen.robots import preset, preset_names

    if robot.name in preset_names() and robot.digest() != preset(robot.name).digest():
        raise DescriptionError(
            f"robot name {robot.name!r} is the name of a packaged preset, and this description "
            "differs from it: give your robot another name (name = \"...\" in its TOML, or "
            "--name)")


def _json_text(manifest: dict, robot: str) -> str:
    """The manifest as standard JSON; a non-finite number anywhere (absurd inputs such as
    ``1e308`` inertias overflow when derived) is a :class:`DescriptionError` naming it."""
    from servogen.errors import DescriptionError

    for key in ("pi_nominal", "theta_nominal"):
        vals = manifest[key]
        bad = [i for i, v in enumerate(vals) if not np.isfinite(v)]
        if bad:
            names = manifest["layouts"]["pi" if key == "pi_nominal" else "theta"]
            raise DescriptionError(
                f"robot {robot!r}: derived parameter {names[bad[0]]} = {vals[bad[0]]} is not "
                "finite (the description's numbers are too large to compute with); use SI "
                "values of a real robot")
    try:
        return json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False) + "\n"
    except ValueError as e:
        raise DescriptionError(f"robot {robot!r}: a derived value is not finite ({e}); "
                               "use SI values of a real robot") from None


def _check_target(out_dir: Path) -> None:
    """Refuse to replace what is not a generated model: a symbolic link (never followed
    nor removed), a file, or a folder with files but no ``manifest.json``."""
    if out_dir.is_symlink():
        raise OutputError(f"{out_dir} is a symbolic link: servogen does not replace it; "
                          "remove the link or choose another --out")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir} is a file, not a model folder: servogen does not "
                          "replace it; remove it or choose another --out")
    if out_dir.is_dir() and not (out_dir / "manifest.json").is_file() and any(out_dir.iterdir()):
        raise OutputError(f"{out_dir} is a folder of other files (no manifest.json): servogen "
                          "does not replace it; choose another --out")


def _aside(out_dir: Path, kind: str) -> list[tuple[int, Path]]:
    """The ``.<robot>-<kind>-<pid>-*`` folders next to ``out_dir``, with their pids."""
    found = []
    for p in out_dir.parent.glob(f".{out_dir.name}-{kind}-*"):
        pid = p.name[len(out_dir.name) + len(kind) + 3:].split("-")[0]
        if pid.isdigit() and p.is_dir() and not p.is_symlink():
            found.append((int(pid), p))
    return found


def _recover(out_dir: Path) -> None:
    """What a killed :func:`generate` left: the old model moved aside but the new one not
    yet in (put back), and its unfinished or replaced folders (removed)."""
    if not out_dir.parent.is_dir():
        return
    for pid, p in _aside(out_dir, "old"):
        if pid != os.getpid() and not pid_alive(pid):
            if not os.path.lexists(out_dir) and (p / "manifest.json").is_file():
                os.rename(p, out_dir)
            else:
                shutil.rmtree(p, ignore_errors=True)
    for pid, p in _aside(out_dir, "new"):
        if pid != os.getpid() and not pid_alive(pid):
            shutil.rmtree(p, ignore_errors=True)


def _replace(new: Path, out_dir: Path) -> None:
    """Put the folder ``new`` at ``out_dir``: the old model renamed aside, the new one
    renamed in, then the old one deleted. A process killed at any moment leaves the old
    model or the new one at ``out_dir`` (or, between the two renames, the old one aside,
    which the next :func:`generate` puts back: :func:`_recover`)."""
    old = None
    try:
        if os.path.lexists(out_dir):
            old = out_dir.parent / f".{out_dir.name}-old-{os.getpid()}-{secrets.token_hex(4)}"
            os.rename(out_dir, old)
        os.rename(new, out_dir)
    except OSError as e:
        if old is not None and not os.path.lexists(out_dir):
            os.rename(old, out_dir)
        shutil.rmtree(new, ignore_errors=True)
        raise OutputError(f"cannot replace {out_dir}: {e.strerror or e}; choose another "
                          "--out") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def generate(robot: str | Path | PlanarArm | SpatialArm | Chain, out_dir: Path | str, *,
             force: bool = False, verbose: bool = False, snap: float = SNAP_TOLERANCE,
             compile: bool = False, command: str | None = None,
             progress: TextIO | None = None) -> GenerationReport:
    """Derive, convert and write the artifacts of ``robot`` (a preset name, TOML path,
    description or :class:`~servogen.robots.chain.Chain`) into ``out_dir``.

    Parameters
    ----------
    robot : str, Path, PlanarArm, SpatialArm or Chain
        What to generate; a chain is taken as it is (it has snapped its angles already).
    out_dir : Path or str
        The model's folder (replaced as a whole).
    force : bool
        Regenerate even when the folder's manifest records the same input.
    verbose : bool
        Print the report line.
    snap : float
        Angle snapping tolerance (rad) for a description's DH angles
        (:mod:`servogen.robots.angles`; 0: as written).
    compile : bool
        Compile the C into the per-user cache (:func:`servogen.model.loader.build_root`),
        also when the folder is up to date, so the first ``servogen.load`` compiles nothing
        (``servogen generate`` does, unless ``--no-compile``).
    command : str, optional
        The regenerate line written into the README, C source and header; default
        :func:`regenerate_line`.
    progress : file, optional
        Where a step that runs longer than a second says so (``None``: nowhere).

    Returns
    -------
    GenerationReport
        What was done (``regenerated`` False: the folder was up to date).

    Raises
    ------
    CompilerError
        The C could not be compiled (no compiler, or it failed); the model's folder is
        written and loads with ``backend="casadi"``; ``compile=False`` skips this step.
    """
    from servogen.derive.recursive import derive_recursive
    from servogen.robots import load_robot

    spec, snap = robot, check_tolerance(snap)
    robot = load_robot(robot)  # a chain as it is
    check_not_a_preset(robot)
    out_dir = Path(out_dir)
    _recover(out_dir)
    _check_target(out_dir)
    key = input_key(robot, snap)
    man_path = out_dir / "manifest.json"
    if not force and man_path.exists():
        try:
            if json.loads(man_path.read_text()).get("input_key") == key:
                return GenerationReport(robot.name, out_dir, False,
                                        library=_compile(robot, out_dir, progress) if compile else None)
        except json.JSONDecodeError:
            pass
    if command is None:
        command = regenerate_line(robot, spec, snap)
    timings = {}
    t0 = time.perf_counter()
    with step(f"{robot.name}: deriving the model ({robot.n} joints)", progress):
        model = derive_recursive(robot, snap=snap)
    timings["derive"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    with step(f"{robot.name}: building the CasADi functions", progress):
        funcs, _ = build_functions(model)
    timings["convert"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    preset = _is_preset(robot)
    manifest_text = _json_text(_manifest(robot, model, funcs, key, command), robot.name)
    with step(f"{robot.name}: writing {out_dir}", progress):
        try:
            out_dir.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-new-{os.getpid()}-",
                                        dir=out_dir.parent))
        except OSError as e:
            raise OutputError(f"cannot write into {out_dir.parent}: {e.strerror or e}; choose "
                              "another --out") from None
        try:
            tmp.chmod(0o755)
            for name, f in funcs.items():
                f.save(str(tmp / f"{name}.casadi"))
            info = {"version": servogen_version, "casadi": CASADI_VERSION, "digest": robot.digest(),
                    "regenerate": f"`{command}`" + (" (or `make generate`)" if preset else "")}
            # the derivatives (issue 25) in a C file of their own, compiled when first used:
            # they are most of the code, and the other functions should not wait for them
            deriv = {k: f for k, f in funcs.items() if k in DERIVATIVE_FUNCTIONS}
            generate_c({k: f for k, f in funcs.items() if k not in deriv}, robot.name, tmp, info)
            if deriv:
                generate_c(deriv, robot.name, tmp, info, stem=derivatives_stem(robot.name))
            (tmp / "manifest.json").write_text(manifest_text)
            (tmp / "README.md").write_text(
                f"# Generated model of `{robot.name}`\n\nMade by servogen {servogen_version} "
                f"(SymPy derivation, CasADi {CASADI_VERSION} export) from the description recorded in "
                f"`manifest.json`. Do not edit by hand; regenerate with `{command}`"
                + (" or `make generate`" if preset else "") + ".\n\n"
                "- `<function>.casadi`: serialised `casadi.Function` (load with "
                "`casadi.Function.load`)\n"
                f"- `{c_identifier(robot.name)}.c`, `{c_identifier(robot.name)}.h`: C code, "
                f"symbols `{c_identifier(robot.name)}_<function>`\n"
                f"- `{derivatives_stem(robot.name)}.c`, `{derivatives_stem(robot.name)}.h`: the "
                "derivative functions' C (same symbol names; compiled when first used)\n"
                "- `manifest.json`: signatures, operation counts, parameter layouts, base "
                "parameters\n"
            )
        except BaseException as e:  # a full disk, Ctrl-C: nothing half-written is left
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(e, OSError):
                raise OutputError(f"cannot write the model into {out_dir.parent}: "
                                  f"{e.strerror or e}; choose another --out") from None
            raise
        _replace(tmp, out_dir)
    timings["write"] = time.perf_counter() - t0
    library = None
    if compile:
        t0 = time.perf_counter()
        library = _compile(robot, out_dir, progress)
        timings["compile"] = time.perf_counter() - t0
    rep = GenerationReport(robot.name, out_dir, True, timings, library, model.chain.snap_tolerance,
                           model.chain.snapped)
    if verbose:
        print(rep.line())
    return rep


def _compile(robot, out_dir: Path, progress) -> Path:
    """The model's C compiled into the per-user cache (where ``servogen.load`` looks)."""
    from servogen.model.loader import build_root

    with step(f"{robot.name}: compiling the C into the per-user cache", progress):
        try:
            return compile_shared(out_dir / f"{c_identifier(robot.name)}.c", build_root())
        except CompilerError as e:
            raise CompilerError(f"{robot.name}: the model is written to {out_dir} (it loads with "
                                f"backend='casadi'), but its C did not compile: {e} — give --no-compile "
                                "(compile=False) to skip compiling") from None
