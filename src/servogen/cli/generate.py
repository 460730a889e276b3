"""``servogen generate``: derive and export robot models into a folder per robot."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from servogen.errors import InputFileError

if TYPE_CHECKING:
    import argparse


def _command(target, args, robot) -> str:
    """The command line that makes ``robot`` again (the generated files' regenerate line;
    not ``--out``, so the C does not depend on where it was written)."""
    from servogen.cli.targets import is_urdf
    from servogen.robots.angles import snap_option

    if is_urdf(target) and robot.command:       # file, --base, --tip, --name, snapping
        return robot.command
    parts = [str(target)] + (["--name", args.name] if args.name else []) + list(snap_option(args.snap))
    return " ".join(["servogen generate", *map(shlex.quote, parts)])


def _generate(args) -> int:
    from servogen.cli.targets import robot_from_target
    from servogen.model.generate import check_not_a_preset, generate
    from servogen.robots import preset_names
    from servogen.robots.chain import Chain
    from servogen.util.atomic import writable_folder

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
        if not isinstance(robot, Chain):
            check_not_a_preset(robot)  # before any folder is made
        writable_folder(out)
        rep = generate(robot, out / robot.name, force=args.force, snap=args.snap,
                       compile=not args.no_compile, command=_command(t, args, robot), progress=sys.stdout)
        print(rep.line(), flush=True)
        if rep.snap_line():
            print(rep.snap_line(), flush=True)
    return 0


def add_generate_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``generate`` sub-command.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers.
    """
    from servogen.robots.angles import SNAP_TOLERANCE

    g = sub.add_parser("generate", help="derive and export robot models into generated/")
    g.add_argument("robots", nargs="*", help="preset names, TOML robot descriptions or URDF files")
    g.add_argument("--all", action="store_true", help="every preset")
    g.add_argument("--out", default="generated",
                   help="output root (default: generated); one folder per robot")
    g.add_argument("--force", action="store_true", help="regenerate even if the input is unchanged")
    g.add_argument("--no-compile", action="store_true",
                   help="do not compile the C into the per-user cache (a machine without a C compiler; "
                        "servogen.load(..., backend='compiled') then compiles on first use)")
    s = g.add_mutually_exclusive_group()
    s.add_argument("--snap-tolerance", dest="snap", type=float, default=SNAP_TOLERANCE, metavar="RAD",
                   help=f"fixed angles (URDF rpy, DH alpha/theta/offset) within RAD of a multiple of pi/2 "
                        f"are that multiple (default {SNAP_TOLERANCE:g}; docs/robots.md)")
    s.add_argument("--no-snap", dest="snap", action="store_const", const=0.0,
                   help="take every angle as written (same as --snap-tolerance 0)")
    from servogen.cli.targets import add_generate_arguments

    add_generate_arguments(g)
    g.set_defaults(func=_generate)
