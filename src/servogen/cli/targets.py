"""What ``servogen generate`` accepts as a robot: a preset name, a TOML description, or a
URDF file with ``--base LINK --tip LINK [--name NAME]``.

The command line wires :func:`add_generate_arguments` and :func:`robot_from_target` into
its ``generate`` subcommand; this module knows nothing else of the CLI.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from servogen.errors import DescriptionError

if TYPE_CHECKING:
    from servogen.robots.chain import Chain
    from servogen.robots.description import PlanarArm, SpatialArm


def add_generate_arguments(parser: argparse.ArgumentParser) -> None:
    """The URDF options of ``servogen generate``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``generate`` parser.
    """
    u = parser.add_argument_group("URDF input", "for a robot.urdf: the chain from --base to --tip")
    u.add_argument("--base", metavar="LINK", help="URDF: the fixed base link")
    u.add_argument("--tip", metavar="LINK", help="URDF: the last link (its frame is the target)")
    u.add_argument("--name", metavar="NAME", help="model name (a C identifier); default: the robot's name")


def is_urdf(target: str | Path) -> bool:
    """Whether a command-line target is a URDF file (``.urdf`` or ``.xml``).

    Parameters
    ----------
    target : str or path
        The target.

    Returns
    -------
    bool
        True for a URDF.
    """
    return Path(str(target)).suffix.lower() in (".urdf", ".xml")


def robot_from_target(target: str | Path, args: argparse.Namespace | None = None
                      ) -> PlanarArm | SpatialArm | Chain:
    """The description (or URDF chain) to generate for one command-line ``target``.

    Parameters
    ----------
    target : str
        A preset, a TOML file or a URDF file.
    args : argparse.Namespace, optional
        The parsed options (``--base``, ``--tip``, ``--name``, ``--snap``).

    Returns
    -------
    description or Chain
        The robot.

    Raises
    ------
    DescriptionError
        ``--base``/``--tip`` missing for a URDF, or given for something else.
    """
    base, tip, name = (getattr(args, k, None) for k in ("base", "tip", "name"))
    if is_urdf(target):
        if not base or not tip:
            raise DescriptionError(f"{target}: a URDF needs --base LINK and --tip LINK (the chain to model)")
        from servogen.robots.angles import SNAP_TOLERANCE
        from servogen.robots.urdf import load_urdf

        return load_urdf(target, base=base, tip=tip, name=name, snap=getattr(args, "snap", SNAP_TOLERANCE))
    if base or tip:
        raise DescriptionError(f"{target}: --base and --tip apply to URDF files only")
    from servogen.robots.loading import load_robot  # here: `servogen simulate` never needs it

    robot = load_robot(target)
    return robot.replace(name=name) if name else robot
