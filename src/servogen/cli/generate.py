"""``servogen generate``: derive and export robot models into a folder per robot."""

from __future__ import annotations

import sys
from pathlib import Path

from servogen.errors import InputFileError


def _generate(args) -> int:
    from servogen.cli.targets import robot_from_target
    from servogen.model.generate import generate
    from servogen.robots import preset_names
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
        writable_folder(out)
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
    from servogen.cli.targets import add_generate_arguments

    add_generate_arguments(g)
    g.set_defaults(func=_generate)
