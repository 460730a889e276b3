"""``servogen excite``, ``servogen identify`` and ``servogen identify-demo``: the
command-line front of :mod:`servogen.identify` (docs/identification.md).

Wired into servogen's CLI by :func:`add_parsers` (``add_excite_parser`` and
``add_identify_parser``); every error is a :class:`~servogen.errors.ServogenError`,
which the CLI prints on one line with exit code 2.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from servogen.errors import IdentificationError

if TYPE_CHECKING:
    import argparse


def _excite(args) -> int:
    from servogen.identify.threads import single_threaded_blas

    with single_threaded_blas():
        return _run_excite(args)


def _run_excite(args) -> int:
    from servogen.identify.excitation import design_excitation, write_excitation
    from servogen.identify.limits import resolve_limits
    from servogen.model.loader import load

    model = load(args.robot)
    limits = resolve_limits(model, urdf=args.urdf, q_min=args.q_min, q_max=args.q_max,
                            qd_max=args.qd_max, qdd_max=args.qdd_max, tau_max=args.tau_max)
    t0 = time.perf_counter()
    exc = design_excitation(model, duration=args.duration, harmonics=args.harmonics,
                            base_frequency=args.base_frequency, criterion=args.criterion,
                            limits=limits, starts=args.starts, seed=args.seed, max_iter=args.max_iter)
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    write_excitation(exc, out, model.name)
    ref = exc.reference
    peak = {k: 100 * float(v.max()) for k, v in exc.peak.items()}
    print(f"{model.name}: excitation ({exc.criterion}) over {ref.duration:g} s, {ref.harmonics} harmonics of "
          f"{ref.base_frequency:g} Hz: condition number {exc.condition_number:.4g} "
          f"({exc.solver['n_check']} points per period), "
          + ", ".join(f"peak {k} {v:.1f} %" for k, v in peak.items())
          + f" of the limits; {time.perf_counter() - t0:.1f} s; wrote {out}")
    return 0


def add_excite_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``servogen excite ROBOT --out traj.toml``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers.
    """
    e = sub.add_parser("excite", help="design an excitation trajectory for identification",
                       description="Optimise a Fourier-series joint trajectory (Swevers et al. 1997) for the "
                                   "condition number (or D-optimality) of the base regressor, within joint "
                                   "limits, starting and ending at rest (docs/identification.md).")
    e.add_argument("robot", help="a generated model: preset name or generated/<robot> folder")
    e.add_argument("--duration", type=float, default=10.0, help="length, s (whole periods; default 10)")
    e.add_argument("--harmonics", type=int, default=5, help="harmonics per joint (default 5)")
    e.add_argument("--base-frequency", type=float, default=None, metavar="HZ",
                   help="base frequency (default 1/duration)")
    e.add_argument("--criterion", choices=("cond", "dopt"), default="cond",
                   help="condition number (default) or D-optimality (log det)")
    lim = e.add_argument_group("limits", "a number (every joint) or one per joint, comma-separated; defaults: "
                               "revolute [-pi, pi] rad, 2 rad/s, 10 rad/s^2; prismatic [-0.2, 0.2] m, 0.5 m/s, "
                               "2 m/s^2; no torque limit")
    for k, what in (("q-min", "lower position limit"), ("q-max", "upper position limit"),
                    ("qd-max", "speed limit"), ("qdd-max", "acceleration limit"),
                    ("tau-max", "torque limit at the nominal parameters")):
        lim.add_argument(f"--{k}", default=None, metavar="V", help=what)
    lim.add_argument("--urdf", default=None, metavar="FILE",
                     help="take <limit> values from this URDF (models generated from it)")
    e.add_argument("--starts", type=int, default=2, help="random starts of the optimiser (default 2)")
    e.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    e.add_argument("--max-iter", type=int, default=200, help="IPOPT iterations per start (default 200)")
    e.add_argument("--out", required=True, help="trajectory file to write (TOML)")
    e.set_defaults(func=_excite)


def _floats(text, what):
    if text is None:
        return None
    try:
        vals = [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise IdentificationError(f"{what} = {text!r}: expected numbers, comma-separated") from None
    return vals[0] if len(vals) == 1 else vals


def _identify(args) -> int:
    from servogen.identify.threads import single_threaded_blas

    with single_threaded_blas():
        return _run_identify(args)


def _run_identify(args) -> int:
    from servogen.identify.pipeline import format_summary, identify, write_outputs
    from servogen.model.loader import load

    model = load(args.robot)
    res = identify(model, args.data, method=args.method, friction=args.friction, v_s=args.v_s,
                   cutoff=args.cutoff, validate=args.validate, prior_weight=args.prior_weight,
                   mass_min=_floats(args.mass_min, "--mass-min"), mass_max=_floats(args.mass_max, "--mass-max"),
                   rotor=args.rotor_inertia, configurations=args.configurations)
    files = write_outputs(res, args.out, figures=not args.no_figures)
    for line in format_summary(res):
        print(line)
    print(f"  wrote {', '.join(str(f) for f in files)}")
    return 0


def add_identify_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``servogen identify ROBOT DATA --out DIR``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers.
    """
    i = sub.add_parser("identify", help="identify dynamic parameters from recorded joint data",
                       description="Fit the base parameters and friction of a generated model to recorded "
                                   "torques (least squares, or a physically consistent SDP), check the result "
                                   "and write identified.toml, theta.json and a report (docs/identification.md).")
    i.add_argument("robot", help="a generated model: preset name or generated/<robot> folder")
    i.add_argument("data", help="CSV, NPZ or Parquet with t, q_1..q_n, tau_1..tau_n [qd_*, qdd_*], "
                                "or a servogen result.npz (or its folder)")
    i.add_argument("--method", choices=("ols", "wls", "sdp"), default="sdp",
                   help="ordinary or weighted least squares, or the physically consistent SDP (default)")
    i.add_argument("--friction", default="viscous,coulomb",
                   help="friction terms among viscous, coulomb, offset (default viscous,coulomb; 'none')")
    i.add_argument("--v-s", type=float, default=None, metavar="V",
                   help="Coulomb smoothing velocity of tanh(qd/v_s) (default: the result's plant, else 0.01)")
    i.add_argument("--cutoff", type=float, default=None, metavar="HZ",
                   help="low-pass cut-off when qd/qdd are estimated (default 2 Hz)")
    i.add_argument("--validate", default=None, metavar="DATA2", help="held-out data to validate on")
    i.add_argument("--prior-weight", type=float, default=0.0, metavar="W",
                   help="SDP: weight of the CAD values (the model's description) as a prior (default 0)")
    i.add_argument("--mass-min", default=None, metavar="KG", help="SDP: lower mass bounds (one or per link)")
    i.add_argument("--mass-max", default=None, metavar="KG", help="SDP: upper mass bounds (one or per link)")
    i.add_argument("--rotor-inertia", action="store_true",
                   help="SDP: each link may also carry a rotor inertia >= 0 about its joint's axis (a geared "
                        "motor's Jm G^2, which no rigid body has)")
    i.add_argument("--configurations", type=int, default=10_000,
                   help="random configurations of the mass-matrix check (default 10000)")
    i.add_argument("--no-figures", action="store_true", help="skip the report figures")
    i.add_argument("--out", required=True, help="output folder")
    i.set_defaults(func=_identify)


def _identify_demo(args) -> int:
    from servogen.identify.demo import FULL, QUICK, format_summary, run_demo

    t0 = time.perf_counter()
    summary = run_demo(args.out, QUICK if args.quick else FULL, log=print)
    print()
    for line in format_summary(summary):
        print(line)
    print(f"\n{time.perf_counter() - t0:.1f} s; wrote {args.out}/ (summary.json, summary.md, timing.json, "
          "tracking.png, the trajectories, records, scenarios and identified_<method>/)")
    return 0


def add_identify_demo_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]
                             ) -> None:
    """``servogen identify-demo --out DIR``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers.
    """
    d = sub.add_parser("identify-demo", help="the end-to-end identification example on the PUMA 560",
                       description="Design two excitations for the PUMA 560, run them on the MuJoCo plant "
                                   "tracked by computed-torque, record q and tau with noise (0.001 rad, 1 %), "
                                   "identify (OLS, WLS, SDP), validate on the held-out record and start "
                                   "puma560-slotine-li from the identified parameters (docs/identification.md).")
    d.add_argument("--out", required=True, help="output folder (everything is written there)")
    d.add_argument("--quick", action="store_true",
                   help="shorter trajectories and adaptive runs (5 s and 6 s; the tests' size)")
    d.set_defaults(func=_identify_demo)


def add_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``excite``, ``identify`` and ``identify-demo``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers.
    """
    add_excite_parser(sub)
    add_identify_parser(sub)
    add_identify_demo_parser(sub)
