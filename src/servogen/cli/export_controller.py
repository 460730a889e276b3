"""The ``servogen export-controller`` command (wired into ``servogen.cli``).

``add_export_controller_parser(subparsers)`` declares the arguments;
``run_export_controller(args)`` writes the folder and, with ``--measure``, builds and
times it.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    import argparse


def add_export_controller_parser(
        subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Add the ``export-controller`` sub-command to an ``argparse`` sub-parsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-parsers.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser.
    """
    from servogen.cli.simulate import add_scenario_arguments

    p = subparsers.add_parser(
        "export-controller", help="write a scenario's controller as standalone C99",
        description="Write a scenario's controller (any law: the paper's observer, controller "
                    "and adaptive law, or a declared law's step) as standalone, "
                    "allocation-free C99 with a closed-loop harness, a Makefile, a "
                    "CMakeLists.txt and a README (docs/c-controller.md).")
    add_scenario_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write")
    p.add_argument("--name", default=None,
                   help="C prefix of every symbol (default: the robot's name)")
    p.add_argument("--measure", action="store_true",
                   help="build with make, run the benchmark and write the measured cost per "
                        "step into README.md (the README is then not reproducible)")
    p.set_defaults(func=run_export_controller)
    return p


def run_export_controller(args: argparse.Namespace, stream: TextIO | None = None) -> int:
    """Run ``servogen export-controller`` from parsed arguments; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    stream : file, optional
        Where the report goes.

    Returns
    -------
    int
        0.
    """
    from servogen.deploy.generator import export_controller, write_measured

    stream = stream or sys.stdout
    over = {"law": args.law, "phi": args.phi, "phi_nominal": args.phi_nominal}
    rep = export_controller(args.scenario, args.out, name=args.name,
                            **{k: v for k, v in over.items() if v is not None})
    print(rep.line(), file=stream)
    for note in rep.notes:
        print(f"  note: {note}", file=stream)
    if args.measure:
        from servogen.deploy.build import make, measured_text, run_bench

        make(rep.out, "all")
        res = run_bench(rep.out)
        write_measured(rep, measured_text(res))
        c, pl = res["controller_step_ns"], res["plant_step_ns"]
        print(f"  controller step {c[0]:.0f} ns, plant step {pl[0]:.0f} ns (medians; "
              f"CFLAGS={res['cflags']})", file=stream)
    return 0
