"""Command line: ``servogen generate | simulate | demo | notebooks | bench``.

Nothing imports this module; it only wires the package's functions to arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _generate(args) -> int:
    from servogen.export.generate import generate
    from servogen.robots import load_robot, preset_names

    targets = list(args.robots)
    if args.all:
        targets = preset_names() + targets
    if not targets:
        print("servogen generate: name a preset, a TOML file, or --all", file=sys.stderr)
        return 2
    out = Path(args.out)
    for t in targets:
        robot = load_robot(t)
        rep = generate(robot, out / robot.name, force=args.force)
        print(rep.line(), flush=True)
    return 0


def _demo(args) -> int:
    from servogen.sim.cli_simulate import run_demo

    over = {"duration": args.duration} if args.duration else {}
    summary = run_demo(args.out, **over)
    return 0 if all(m.get("status", "ok") == "ok" for m in summary.values()) else 1


def _notebooks(args) -> int:
    from servogen.notebooks import run_notebooks

    return run_notebooks(html=not args.no_html, names=args.names)


def _bench(args) -> int:
    import runpy

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "run.py"
    if not script.exists():
        print(f"benchmarks not found at {script} (they live in the source repository)", file=sys.stderr)
        return 2
    sys.argv = [str(script), *args.rest]
    runpy.run_path(str(script), run_name="__main__")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="servogen", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="derive and export robot models into generated/")
    g.add_argument("robots", nargs="*", help="preset names or TOML robot descriptions")
    g.add_argument("--all", action="store_true", help="every preset")
    g.add_argument("--out", default="generated", help="output root (default: generated); one folder per robot")
    g.add_argument("--force", action="store_true", help="regenerate even if the input is unchanged")
    g.set_defaults(func=_generate)

    from servogen.export.c_controller.cli import add_export_controller_parser
    from servogen.sim.cli_simulate import add_simulate_parser

    add_simulate_parser(sub)
    add_export_controller_parser(sub)
    d = sub.add_parser("demo", help="the paper's experiment: paper-circle at 0 and 45 degrees, misaligned camera")
    d.add_argument("--out", default="results", help="output folder (default: results)")
    d.add_argument("--duration", type=float, default=None, metavar="S", help="override the 40 s runs")
    d.set_defaults(func=_demo)

    nb = sub.add_parser("notebooks", help="execute the notebooks and render HTML")
    nb.add_argument("names", nargs="*", help="notebook names (default: all)")
    nb.add_argument("--no-html", action="store_true", help="execute only")
    nb.set_defaults(func=_notebooks)

    b = sub.add_parser("bench", help="run the benchmarks (writes BENCHMARKS.md)")
    b.add_argument("rest", nargs=argparse.REMAINDER)
    b.set_defaults(func=_bench)
    return p


def _user_errors() -> tuple[type, ...]:
    """Errors that describe bad input or a broken environment: shown as one message."""
    from servogen.export.c_code import CompilerError
    from servogen.export.loader import InputError, ModelNotFound
    from servogen.export.sympy_to_casadi import ConversionError
    from servogen.robots.description import DescriptionError
    from servogen.errors import ServogenError

    return (CompilerError, ConversionError, DescriptionError, InputError, ModelNotFound, ServogenError)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _user_errors() as e:
        print(f"servogen {args.command}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
