"""servogen's command line: ``servogen list | generate | simulate | demo | notebooks | bench``.

Each sub-command is declared by its module (``add_<cmd>_parser(subparsers)`` plus a run
function) and wired here in one line. Every error servogen raises on purpose
(:class:`~servogen.errors.ServogenError`) ends in one line on stderr and exit code 2;
anything else is a bug: one line saying so and how to report it, exit code 70, and the
traceback with ``--debug``. Nothing imports this module.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from servogen.errors import InputFileError, ServogenError

DESCRIPTION = """\
servogen turns the mathematics of robot-control papers into fast, checked numeric code:
it derives a robot's model with SymPy, exports it as CasADi functions and compiled C,
and runs the adaptive image-based visual servoing controller (observer, controller and
adaptive law) in closed-loop simulations."""

EPILOG = """\
common commands:
  servogen list                          robot presets, scenarios and sweeps
  servogen generate a465_planar          derive and export a preset into generated/
  servogen simulate paper-circle         run a scenario; results in results/paper-circle/
  servogen simulate my.toml --duration 5 --path runtime
  servogen demo                          the paper's experiment (three scenarios)

`servogen COMMAND --help` shows a command's options; --debug shows tracebacks."""

BUG_REPORT = ("this is a bug in servogen, not in your input: please report it (the command "
              "line and the output of the same command with --debug) to the servogen issue "
              "tracker")


def _generate(args) -> int:
    from servogen.export.generate import generate
    from servogen.robots import preset_names
    from servogen.robots.targets import robot_from_target

    targets = list(args.robots)
    if args.all:
        targets = preset_names() + targets
    if not targets:
        print("servogen generate: name a preset, a TOML file, or --all", file=sys.stderr)
        return 2
    out = Path(args.out)
    for t in targets:
        try:
            robot = robot_from_target(t, args)
        except UnicodeDecodeError as e:  # a binary file given as a description
            raise InputFileError(f"{t}: not a UTF-8 text file (byte {e.start}); a robot "
                                 "description is a TOML or URDF file") from None
        rep = generate(robot, out / robot.name, force=args.force)
        print(rep.line(), flush=True)
    return 0


def add_generate_parser(sub):
    g = sub.add_parser("generate", help="derive and export robot models into generated/")
    g.add_argument("robots", nargs="*", help="preset names, TOML robot descriptions or URDF files")
    g.add_argument("--all", action="store_true", help="every preset")
    g.add_argument("--out", default="generated",
                   help="output root (default: generated); one folder per robot")
    g.add_argument("--force", action="store_true", help="regenerate even if the input is unchanged")
    from servogen.robots.targets import add_generate_arguments

    add_generate_arguments(g)
    g.set_defaults(func=_generate)


def _notebooks(args) -> int:
    from servogen.notebooks import run_notebooks

    return run_notebooks(html=not args.no_html, names=args.names)


def add_notebooks_parser(sub):
    nb = sub.add_parser("notebooks", help="execute the notebooks and render HTML")
    nb.add_argument("names", nargs="*", help="notebook names (default: all)")
    nb.add_argument("--no-html", action="store_true", help="execute only")
    nb.set_defaults(func=_notebooks)


def _bench(args) -> int:
    import runpy

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "run.py"
    if not script.exists():
        print(f"servogen bench: benchmarks not found at {script} (they live in the source "
              "repository)", file=sys.stderr)
        return 2
    sys.argv = [str(script), *args.rest]
    runpy.run_path(str(script), run_name="__main__")
    return 0


def add_bench_parser(sub):
    b = sub.add_parser("bench", help="run the benchmarks (writes BENCHMARKS.md)")
    b.add_argument("rest", nargs=argparse.REMAINDER)
    b.set_defaults(func=_bench)


def build_parser() -> argparse.ArgumentParser:
    from servogen.export.c_controller.cli import add_export_controller_parser
    from servogen.identify.cli import add_parsers as add_identify_parsers
    from servogen.sim.cli_list import add_list_parser
    from servogen.sim.cli_simulate import add_demo_parser, add_simulate_parser
    from servogen.sweep.cli import add_sweep_parser

    p = argparse.ArgumentParser(prog="servogen", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true",
                   help="show the full traceback of any error")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_list_parser(sub)
    add_generate_parser(sub)
    add_simulate_parser(sub)
    add_sweep_parser(sub)
    add_export_controller_parser(sub)
    add_demo_parser(sub)
    add_notebooks_parser(sub)
    add_bench_parser(sub)
    add_identify_parsers(sub)
    return p


def _one_line(text):
    lines = [ln for ln in str(text).splitlines() if ln.strip()]
    if not lines:
        return ""
    return lines[0] + (" (more with --debug)" if len(lines) > 1 else "")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv  # accepted anywhere on the line
    args = build_parser().parse_args([a for a in argv if a != "--debug"])
    cmd = f"servogen {args.command}"
    try:
        return int(args.func(args) or 0)
    except ServogenError as e:
        if debug:
            traceback.print_exc()
            print(f"{cmd}: {type(e).__name__}: {e}", file=sys.stderr)
        else:
            print(f"{cmd}: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{cmd}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 -- a bug: say so, and how to report it
        if debug:
            traceback.print_exc()
        print(f"{cmd}: internal error {type(e).__name__}: {_one_line(e)} — {BUG_REPORT}",
              file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
