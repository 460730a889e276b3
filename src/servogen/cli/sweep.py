"""The ``servogen sweep`` command: ``add_sweep_parser(subparsers)`` and ``run_sweep(args)``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from servogen.util.interrupt import interruptible

if TYPE_CHECKING:
    import argparse


def add_sweep_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
                     ) -> argparse.ArgumentParser:
    """Add the ``sweep`` sub-command to an ``argparse`` sub-parsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-parsers.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser.
    """
    p = subparsers.add_parser(
        "sweep", help="run a sweep of scenarios on Dask (this machine or a cluster)",
        description="Run every point of a sweep spec (packaged name or TOML file) and write "
                    "DIR/runs.parquet, DIR/sweep.json and DIR/figures/.")
    p.add_argument("spec", metavar="SWEEP|FILE",
                   help="packaged sweep name (e.g. paper-gamma) or a sweep TOML file")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, tcp://HOST:PORT or tls://HOST:PORT "
                        "(default: a LocalCluster on 127.0.0.1)")
    p.add_argument("--security", default=None, metavar="FILE",
                   help="TLS certificates for tls:// (a TOML file, see docs/sweeps.md; "
                        "default: Dask's distributed.comm.tls configuration)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster worker processes, 1 to 4 per core (default: one per "
                        "core)")
    p.add_argument("--yes", action="store_true",
                   help="run a sweep of more than 100,000 runs (never more than 1,000,000)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default results/sweeps/<name>)")
    p.add_argument("--resume", action="store_true", help="run only the runs missing from DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="write results only")
    p.set_defaults(func=run_sweep)
    return p


def run_sweep(args: argparse.Namespace, stream: TextIO | None = None) -> int:
    """Run ``servogen sweep`` from parsed arguments; returns the process exit code.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    stream : file, optional
        Where the report goes.

    Returns
    -------
    int
        0, or 130/143 interrupted.
    """
    from servogen.sweep.results import WORST, read_sweep_json, worst_column
    from servogen.sweep.run import sweep
    from servogen.sweep.spec import load_sweep

    stream = stream or sys.stdout
    spec = load_sweep(args.spec)
    out = Path(args.out) if args.out else Path("results") / "sweeps" / spec.name
    with interruptible() as stop:  # Ctrl-C, SIGTERM: the rows so far kept, one line
        df = sweep(spec, out=out, resume=args.resume, workers=args.workers,
                   scheduler=args.scheduler, progress=False if args.no_progress else None,
                   figures=not args.no_figures, stop=stop, yes=args.yes,
                   security=args.security)
    if df.attrs.get("state") == "interrupted":
        print(f"servogen sweep: interrupted by {stop.signame or 'a stop request'}: "
              f"{len(df)} of {df.attrs.get('runs', '?')} runs kept in {out}; run the same "
              "command with --resume to complete it", file=sys.stderr)
        return stop.exit_code or 130
    doc = read_sweep_json(out) or {}
    tot = doc.get("totals", {})
    tim = doc.get("timings", {})
    print(f"{spec.name}: {len(df)} runs — " + ", ".join(
        f"{k} {v}" for k, v in tot.items() if k != "total" and v), file=stream)
    if tim.get("runs_s"):
        print(f"  {tim.get('runs_this_session', 0)} runs in {tim['runs_s']:.1f} s "
              f"({tim.get('runs_per_s', 0):.2f} runs/s), total {tim.get('total_s', 0):.1f} s",
              file=stream)
    ok = df[df["status"] == "ok"] if len(df) else df
    col = worst_column(df.columns)
    if len(ok) and col in ok:
        what = WORST[col]  # "worst |y - y_d| after settling (px)"
        name, unit = what[:what.rfind(" (")], what[what.rfind("(") + 1:-1]
        print(f"  {name}: median {ok[col].median():.3g} {unit}, max {ok[col].max():.3g} {unit} "
              "(runs with status ok)", file=stream)
    print(f"  results in {out}", file=stream)
    return 0
