"""servogen's command line: ``servogen list | generate | simulate | sweep | export-controller | demo``.

Each sub-command is declared by its module (``add_<cmd>_parser(subparsers)`` plus a run
function) and wired here in one line. Every error servogen raises on purpose
(:class:`~servogen.errors.ServogenError`) ends in one line on stderr and exit code 2;
anything else is a bug: one line saying so and how to report it, exit code 70, and the
traceback with ``--debug``. Nothing imports this module.

Ctrl-C (SIGINT) from the first line of servogen's code on is one line and exit code 130,
never a traceback: importing this module imports nothing that takes time (argparse, the
sub-commands and everything they use are imported inside :func:`main`'s handler), and
once the command is done, ``main()`` run as the process's command (no ``argv``: the
console script, ``python -m servogen.cli``) ignores SIGINT while Python exits.
"""

from __future__ import annotations

import errno
import sys

# for the type checker only (mypy takes `if MYPY:` as `if TYPE_CHECKING:`): importing typing
# here would cost this module's load the milliseconds the paragraph above keeps out of it
MYPY = False
if MYPY:
    import argparse
    from collections.abc import Sequence

try:
    import signal
except KeyboardInterrupt:  # Ctrl-C while this module loads (the one import that takes time)
    print("servogen: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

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
  servogen generate my-arm.toml          derive your robot description into generated/
  servogen simulate my-scenario.toml     a scenario file (its line robot = "my-arm.toml"
                                         names your robot; docs/scenarios.md)
  servogen demo                          the paper's experiment (three scenarios)

`servogen COMMAND --help` shows a command's options; --debug shows tracebacks."""

BUG_REPORT = ("this is a bug in servogen, not in your input: please report it (the command "
              "line and the output of the same command with --debug) to the servogen issue "
              "tracker")


def build_parser() -> argparse.ArgumentParser:
    """The ``argparse`` parser of every sub-command (their modules imported here).

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    import argparse

    from servogen.cli.export_controller import add_export_controller_parser
    from servogen.cli.generate import add_generate_parser
    from servogen.cli.identify import add_parsers as add_identify_parsers
    from servogen.cli.listing import add_list_parser
    from servogen.cli.simulate import add_demo_parser, add_simulate_parser
    from servogen.cli.sweep import add_sweep_parser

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
    add_identify_parsers(sub)
    return p


def _one_line(text):
    lines = [ln for ln in str(text).splitlines() if ln.strip()]
    if not lines:
        return ""
    return lines[0] + (" (more with --debug)" if len(lines) > 1 else "")


OUTPUT_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT,
                 errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR}
"""An ``OSError`` with one of these is the machine's answer to a write (a full disk, a
read-only file system, no permission), not a bug: one line and exit code 2."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the servogen command line ``argv`` (default ``sys.argv[1:]``, and then this is
    the process's command); returns the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``); ``--debug`` anywhere shows tracebacks.

    Returns
    -------
    int
        The exit code: 0 done, 1 a run that did not end ``ok``, 2 bad input, 130/143
        interrupted, 70 a bug.
    """
    as_process = argv is None
    try:
        try:
            return _run(sys.argv[1:] if argv is None else list(argv))
        except KeyboardInterrupt:  # while an error was being reported
            print("servogen: interrupted", file=sys.stderr)
            return 130
    finally:
        if as_process:  # done: a Ctrl-C while Python exits changes nothing
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(argv) -> int:
    debug = "--debug" in argv  # accepted anywhere on the line
    cmd = "servogen"
    try:  # Ctrl-C at any moment, the parser and the sub-commands' imports included
        args = build_parser().parse_args([a for a in argv if a != "--debug"])
        cmd = f"servogen {args.command}"
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{cmd}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 -- each kind reported in one line (_failed)
        return _failed(cmd, e, debug)


def _failed(cmd, e, debug) -> int:
    """The exit code and one line for the exception ``e`` that ended ``cmd``."""
    from servogen.errors import ServogenError

    if isinstance(e, ServogenError):
        if debug:
            _print_traceback()
            print(f"{cmd}: {type(e).__name__}: {e}", file=sys.stderr)
        else:
            print(f"{cmd}: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return 2
    if isinstance(e, OSError) and e.errno in OUTPUT_ERRNOS:
        if debug:
            _print_traceback()
        where = f"{e.filename}: " if e.filename else ""
        print(f"{cmd}: {type(e).__name__}: {where}{e.strerror or e}; check the disk and the "
              "permissions, or choose another --out", file=sys.stderr)
        return 2
    return _internal(cmd, e, debug)


def _print_traceback():
    import traceback

    traceback.print_exc()


def _internal(cmd, e, debug) -> int:
    """A bug: one line saying so and how to report it (the traceback with ``--debug``)."""
    if debug:
        _print_traceback()
    print(f"{cmd}: internal error {type(e).__name__}: {_one_line(e)} — {BUG_REPORT}",
          file=sys.stderr)
    return 70


if __name__ == "__main__":
    sys.exit(main())
