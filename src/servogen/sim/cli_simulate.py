"""The ``servogen simulate`` and ``servogen demo`` commands (called by ``servogen.cli``).

``add_simulate_parser(subparsers)`` declares the arguments; ``run_simulate(args)`` runs
the scenario, writes ``result.npz``, ``summary.json`` and the figures, and prints the
metrics; ``run_demo(out_dir)`` runs the three paper scenarios.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

PAPER_SCENARIOS = ("paper-circle", "paper-circle-45", "paper-circle-misaligned")


def add_simulate_parser(subparsers):
    """Add the ``simulate`` sub-command to an ``argparse`` sub-parsers object."""
    p = subparsers.add_parser(
        "simulate", help="run a closed-loop scenario and write results and figures",
        description="Run a scenario (packaged name or TOML file); write result.npz, "
                    "summary.json and figures into --out.")
    p.add_argument("scenario", metavar="SCENARIO|FILE",
                   help="packaged scenario name (e.g. paper-circle) or a TOML file")
    p.add_argument("--phi", type=float, default=None, metavar="DEG", help="true camera angle")
    p.add_argument("--phi-nominal", type=float, default=None, metavar="DEG",
                   help="nominal camera angle phi' used by the controller")
    p.add_argument("--law", choices=("adaptive", "nonadaptive"), default=None)
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default results/<scenario>)")
    p.add_argument("--whole-step", action="store_true",
                   help="run the controller as one generated CasADi function per sample")
    p.add_argument("--compile", action="store_true",
                   help="with --whole-step: generate C and compile it (gcc -O3)")
    p.add_argument("--backend", choices=("compiled", "casadi", "sympy"), default=None,
                   help="model backend for servogen.load")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="write results only")
    p.set_defaults(func=run_simulate)
    return p


def _print_metrics(name, result, out, stream):
    m = result.metrics()
    fmt = lambda v: "n/a" if v is None else ", ".join(f"{x:.3f}" for x in v)  # noqa: E731
    print(f"{name}: status {result.status}" + (f" ({result.message})" if result.message else ""),
          file=stream)
    print(f"  after {m['settle_time']:g} s: max |y - y_d| = [{fmt(m['tracking_max_px'])}] px, "
          f"max |y - y_hat| = [{fmt(m['observation_max_px'])}] px", file=stream)
    print(f"  peak |tau| = [{fmt(m['peak_torque_Nm'])}] N m; theta_hat in bounds: "
          f"{m.get('theta_hat_in_bounds')}; wall time {m.get('wall_time_s', 0):.2f} s", file=stream)
    print(f"  results in {out}", file=stream)


def run_simulate(args, stream=None):
    """Run ``servogen simulate`` from parsed arguments; returns the process exit code."""
    from servogen.sim.runner import simulate

    stream = stream or sys.stdout
    name = Path(args.scenario).stem
    out = Path(args.out) if args.out else Path("results") / name
    result = simulate(args.scenario, phi=args.phi, phi_nominal=args.phi_nominal, law=args.law,
                      duration=args.duration, whole_step=args.whole_step or None,
                      compile=getattr(args, "compile", False) or None,
                      backend=getattr(args, "backend", None),
                      progress=False if getattr(args, "no_progress", False) else None,
                      build_dir=str(out / "build"))
    result.save(out)
    if not getattr(args, "no_figures", False):
        result.plot(out / "figures")
    _print_metrics(name, result, out, stream)
    return 0 if result.status == "ok" else 1


def run_demo(out_dir="results", stream=None, **overrides):
    """Run the three paper scenarios; write results and figures under ``out_dir``."""
    from servogen.sim.runner import simulate

    stream = stream or sys.stdout
    out_dir = Path(out_dir)
    summary = {}
    for name in PAPER_SCENARIOS:
        r = simulate(name, **overrides)
        d = out_dir / name
        r.save(d)
        r.plot(d / "figures")
        _print_metrics(name, r, d, stream)
        summary[name] = r.metrics()
    (out_dir / "demo-summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"figures: {', '.join(str(out_dir / n / 'figures') for n in PAPER_SCENARIOS)}",
          file=stream)
    return summary


def main(argv=None):
    """Stand-alone entry point: ``python -m servogen.sim.cli_simulate SCENARIO ...``."""
    parser = argparse.ArgumentParser(prog="servogen")
    sub = parser.add_subparsers(dest="command", required=True)
    add_simulate_parser(sub)
    args = parser.parse_args(["simulate", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
