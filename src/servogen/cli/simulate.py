"""The ``servogen simulate`` and ``servogen demo`` commands (called by ``servogen.cli``).

``add_simulate_parser(subparsers)`` declares the arguments; ``run_simulate(args)`` checks
them (finite numbers in range, the scenario) before it creates anything, holds the
output folder's lock (:func:`output_folder`: a second writer gets one line and exit
code 2), runs the scenario under :func:`servogen.util.interrupt.interruptible`
(SIGINT/SIGTERM end the run with status ``interrupted``, its partial result written, exit
code 130/143), writes ``result.npz``, the figures, ``model.xml``, the video and
``summary.json`` as one set (:func:`servogen.util.atomic.file_set`, ``summary.json``
last), and prints the metrics. Compiled code goes to the per-user cache, never into the
output folder. ``add_demo_parser`` / ``run_demo(out_dir)`` run the three paper scenarios.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from servogen.errors import ServogenError
from servogen.util.atomic import file_set, writable_folder, write_text
from servogen.util.interrupt import interruptible
from servogen.util.json_text import dumps
from servogen.util.lock import LOCK_NAME, folder_lock

if TYPE_CHECKING:
    import argparse

    from servogen.util.interrupt import StopRequest
    from servogen.util.prefork import Prefork

PAPER_SCENARIOS = ("paper-circle", "paper-circle-45", "paper-circle-misaligned")


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The scenario and the overrides every scenario command takes: ``SCENARIO|FILE``,
    ``--phi``, ``--phi-nominal``, ``--law`` (checked later by the run set-up).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The sub-command's parser.
    """
    p.add_argument("scenario", metavar="SCENARIO|FILE",
                   help="packaged scenario name (see `servogen list`) or a TOML file")
    p.add_argument("--phi", type=float, default=None, metavar="DEG", help="true camera angle")
    p.add_argument("--phi-nominal", type=float, default=None, metavar="DEG",
                   help="nominal camera angle phi' used by the controller")
    p.add_argument("--law", choices=("adaptive", "nonadaptive"), default=None)


def add_simulate_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
                        ) -> argparse.ArgumentParser:
    """Add the ``simulate`` sub-command to an ``argparse`` sub-parsers object.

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
        "simulate", help="run a closed-loop scenario and write results and figures",
        description="Run a scenario (packaged name or TOML file); write result.npz, "
                    "summary.json and figures into --out. By default the fused loop runs, "
                    "compiled to C when a C compiler is found.")
    add_scenario_arguments(p)
    p.add_argument("--duration", type=float, default=None, metavar="S", help="seconds, > 0")
    p.add_argument("--record-every", type=int, default=None, metavar="N",
                   help="keep every N-th sample in result.npz (metrics still use every "
                        "sample); for long runs")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default results/<scenario>)")
    p.add_argument("--path", choices=("fused", "per-sample", "runtime"), default=None,
                   help="fused (default): many samples per generated call; per-sample: the "
                        "Controller, one sample per call (runtime: its former name)")
    c = p.add_mutually_exclusive_group()
    c.add_argument("--compile", dest="compile", action="store_true", default=None,
                   help="compile the generated code to C (default: when a compiler is found)")
    c.add_argument("--no-compile", dest="compile", action="store_false",
                   help="evaluate in CasADi's interpreter")
    p.add_argument("--backend", choices=("compiled", "casadi", "sympy"), default=None,
                   help="model backend for servogen.load (default: compiled)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="write results only")
    p.add_argument("--pdf", action="store_true",
                   help="also write each figure as PDF (vector, for reports; PNG always)")
    p.add_argument("--plant", choices=("servogen", "mujoco"), default=None,
                   help="plant engine ([plant] engine; mujoco also writes model.xml)")
    p.add_argument("--camera", choices=("model", "rendered"), default=None,
                   help="measurement ([measurement] camera; rendered: MuJoCo frames, OpenCV)")
    p.add_argument("--video", action="store_true",
                   help="write video.mp4 (or video.gif) of the rendered view")
    p.set_defaults(func=run_simulate)
    return p


def add_demo_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]
                    ) -> argparse.ArgumentParser:
    """Add the ``demo`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The sub-parsers.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser.
    """
    d = subparsers.add_parser(
        "demo", help="the paper's experiment: paper-circle at 0 and 45 degrees, misaligned camera")
    d.add_argument("--out", default="results", help="output folder (default: results)")
    d.add_argument("--duration", type=float, default=None, metavar="S",
                   help="override the 40 s runs")
    d.add_argument("--pdf", action="store_true", help="also write the figures as PDF")
    d.set_defaults(func=run_demo_command)
    return d


@contextlib.contextmanager
def output_folder(out: Path | str, what: str) -> Iterator[Path]:
    """Create the output folder ``out`` (and its missing parents) and hold its lock
    (:func:`servogen.util.lock.folder_lock`, the owner ``what``) for the block.

    The folders it created are removed again when the block leaves nothing in them but
    the lock file (a failed or interrupted set-up leaves no empty ``results/<name>/``).

    Parameters
    ----------
    out : path
        The folder.
    what : str
        Who holds the lock (for another process's message).

    Yields
    ------
    pathlib.Path
        The folder.

    Raises
    ------
    OutputError
        When the folder cannot be created or written (the message names it), or another
        process holds its lock.
    """
    out = Path(out)
    created, p = [], out
    while not p.exists() and p != p.parent:
        created.append(p)
        p = p.parent
    try:
        writable_folder(out)  # a file in the way, a read-only file system: one line
        with folder_lock(out, what):
            yield out
    finally:
        if created:
            _remove_if_empty(out, created)


def _remove_if_empty(out, created):
    """Remove the folders ``created`` (innermost first) if ``out`` holds nothing but its
    lock file."""
    with contextlib.suppress(OSError):
        if any(q.name != LOCK_NAME for q in out.iterdir()):
            return
        (out / LOCK_NAME).unlink(missing_ok=True)
        for q in created:
            q.rmdir()


def _print_metrics(name, result, out, stream):
    m = result.metrics()
    fmt = lambda v: "n/a" if v is None else ", ".join(f"{x:.3f}" for x in v)
    print(f"{name}: status {result.status}" + (f" ({result.message})" if result.message else ""),
          file=stream)
    print(f"  after {m['settle_time']:g} s: max |y - y_d| = [{fmt(m['tracking_max_px'])}] px, "
          f"max |y - y_hat| = [{fmt(m['observation_max_px'])}] px", file=stream)
    print(f"  peak |tau| = [{fmt(m['peak_torque_Nm'])}] N m; theta_hat in bounds: "
          f"{m.get('theta_hat_in_bounds')}; wall time {m.get('wall_time_s', 0):.2f} s "
          f"({m.get('path', '?')} path)", file=stream)
    print(f"  results in {out}", file=stream)


FIGURES_WARM_UP = "servogen.sim.figures:warm_up"


def figure_helper(wanted: bool = True) -> contextlib.AbstractContextManager[Prefork | None]:
    """A helper process forked now that imports matplotlib while the run is set up and
    simulated, then draws the figures two at a time (:mod:`servogen.util.prefork`; where
    it cannot help, everything stays in this process). Without figures: no helper (None).

    Parameters
    ----------
    wanted : bool
        Whether figures will be drawn.

    Returns
    -------
    contextlib.AbstractContextManager
        A :class:`~servogen.util.prefork.Prefork` (a context manager), or a null context.
    """
    if not wanted:
        return contextlib.nullcontext()
    import numpy  # noqa: F401 -- imported once, before the fork: the helper shares it

    from servogen.util import prefork

    return prefork.start(FIGURES_WARM_UP)


def run_simulate(args: argparse.Namespace, stream: TextIO | None = None) -> int:
    """Run ``servogen simulate`` from parsed arguments; returns the process exit code.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.
    stream : file, optional
        Where the report goes (default stdout).

    Returns
    -------
    int
        0 for a run that ended ``ok``, 1 otherwise, 130/143 interrupted.
    """
    with figure_helper(not getattr(args, "no_figures", False)) as helper:
        return _simulate(args, stream, helper)


def _simulate(args, stream, helper):
    from servogen.sim.run import check_overrides, make_run
    from servogen.sim.simulation import execute

    stream = stream or sys.stdout
    path = getattr(args, "path", None)
    path = "per-sample" if path == "runtime" else path  # the documented former name
    over = dict(phi=args.phi, phi_nominal=args.phi_nominal, law=args.law,
                duration=args.duration, path=path, compile=getattr(args, "compile", None),
                backend=getattr(args, "backend", None),
                record_every=getattr(args, "record_every", None))
    check_overrides({k: v for k, v in over.items() if v is not None}, where="command line",
                    option_names=True)
    scenario = _with_engines(args)  # a typo ends here, before any folder is made
    name = Path(args.scenario).stem
    out = Path(args.out) if args.out else Path("results") / name
    from servogen.sim.law_scenario import LawScenario

    if isinstance(scenario, LawScenario):
        return _run_law_scenario(args, scenario, name, out, stream)
    with output_folder(out, f"servogen simulate {args.scenario}"), interruptible() as stop:
        try:
            run = make_run(scenario, progress=False if getattr(args, "no_progress",
                                                              False) else None, **over)
            result = execute(run, stop=stop)
        except ServogenError:
            if stop.requested:  # e.g. Ctrl-C also stopped the C compiler during set-up
                print(f"servogen simulate: interrupted by {stop.signame} during set-up; "
                      "nothing written", file=sys.stderr)
                return stop.exit_code
            raise
        video = _write_run(result, run, out, figures=not getattr(args, "no_figures", False),
                           video=getattr(args, "video", False),
                           pdf=getattr(args, "pdf", False), helper=helper)
        if result.status == "interrupted":  # partial results saved: no figures
            print(f"servogen simulate: {result.message}; partial results in {out}",
                  file=sys.stderr)
            return stop.exit_code or 130
        if video:
            print(f"  video: {video}", file=stream)
    _print_metrics(name, result, out, stream)
    return 0 if result.status == "ok" else 1


def _run_law_scenario(args, scenario, name, out, stream):
    """``servogen simulate`` of a declared law's scenario (:mod:`servogen.sim.law_scenario`):
    the fused compiled loop of :mod:`servogen.sim.law_loop`, the result and its joint-space
    figures written as one set."""
    from servogen.sim.law_loop import run_law
    from servogen.sim.law_scenario import make_law_run
    from servogen.sim.result import MANIFEST

    with output_folder(out, f"servogen simulate {args.scenario}"), interruptible() as stop:
        run = make_law_run(scenario, duration=args.duration)
        result = run_law(run, compile=getattr(args, "compile", None) is not False, stop=stop)
        with file_set(out, MANIFEST) as files:
            result.write(files)
            if not getattr(args, "no_figures", False) and result.status != "interrupted":
                result.plot(files=files)
        if result.status == "interrupted":
            print(f"servogen simulate: {result.message}; partial results in {out}",
                  file=sys.stderr)
            return stop.exit_code or 130
    m = result.metrics()
    fmt = lambda v: "n/a" if v is None else ", ".join(f"{x:.3g}" for x in v)
    print(f"{name}: status {result.status}" + (f" ({result.message})" if result.message else ""),
          f"(law {run.law.name}, robot {run.model.name})", file=stream)
    err = (f"max |y - y_d| = [{fmt(m['image_error_max_px'])}] px" if "image_error_max_px" in m
           else f"max |q - q_d| = [{fmt(m.get('joint_error_max'))}]")
    print(f"  after {m['settle_time']:g} s: {err}", file=stream)
    print(f"  peak |tau| = [{fmt(m['peak_torque'])}]; saturated {100 * m['saturated_fraction']:.2f} "
          f"% of samples; wall time {m.get('wall_time_s', 0):.2f} s ({m.get('path')} path)",
          file=stream)
    if "theta_hat_error_end" in m:
        print(f"  |theta_hat - theta| / |theta| = {m['theta_hat_error_start']:.3g} at the start, "
              f"{m['theta_hat_error_end']:.3g} at the end", file=stream)
    print(f"  results in {out}", file=stream)
    return 0 if result.status == "ok" else 1


def _write_run(result, run, out, figures=True, video=False, pdf=False, helper=None):
    """Write a run's files into ``out`` as one set, ``summary.json`` last: ``result.npz``,
    ``model.xml`` (the MuJoCo plant's MJCF), and unless the run was interrupted the
    figures (PNG, and PDF with ``pdf``; drawn by ``helper``, :func:`figure_helper`, when
    given) and the video. Returns the video's path (or None)."""
    from servogen.sim.result import MANIFEST

    done = result.status != "interrupted"
    path = None
    with file_set(out, MANIFEST) as files:
        result.write(files)
        if hasattr(run.plant, "write_model"):
            run.plant.write_model(files.path("model.xml"))
        if figures and done:
            result.plot(files=files, formats=("png", "pdf") if pdf else ("png",),
                        helper=helper)
        if video and done:
            from servogen.sim.video import write_video

            staged = write_video(result, run.model, run.camera, files.path(MANIFEST).parent,
                                 pi_true=getattr(run.plant, "pi", None))
            files.path(staged.name)
            path = out / staged.name
    return path


def _with_engines(args):
    """The scenario (loaded and validated), with ``--plant`` / ``--camera`` put into
    ``[plant] engine`` and ``[measurement] camera`` when given."""
    from servogen.sim.scenarios import Scenario, load_scenario

    sc = load_scenario(args.scenario)
    plant, camera = getattr(args, "plant", None), getattr(args, "camera", None)
    if (plant is None and camera is None) or not isinstance(sc, Scenario):
        return sc
    data = sc.copy().data
    if plant is not None:
        data.setdefault("plant", {})["engine"] = plant
    if camera is not None:
        data.setdefault("measurement", {})["camera"] = camera
    return Scenario(data, sc.source)


def run_demo(out_dir: Path | str = "results", stream: TextIO | None = None,
             stop: StopRequest | None = None, pdf: bool = False, helper: Prefork | None = None,
             **overrides: Any) -> dict[str, dict[str, Any]]:
    """Run the three paper scenarios; write results and figures under ``out_dir``.

    ``stop`` (a :class:`servogen.util.interrupt.StopRequest`): a stop ends the current run as
    ``interrupted`` (saved, no figures) and skips the others. ``out_dir`` and each run's
    folder are locked for the whole demo (:func:`output_folder`); each run's files are
    written as one set (:func:`_write_run`; the figures drawn by ``helper`` when given).

    Parameters
    ----------
    out_dir : path
        The results' root.
    stream : file, optional
        Where the report goes.
    stop : servogen.util.interrupt.StopRequest, optional
        A stop request.
    pdf : bool
        Write PDF figures too.
    helper : servogen.util.prefork.Prefork, optional
        The process that draws the figures.
    **overrides
        Scenario overrides for every run.

    Returns
    -------
    dict
        Scenario -> its metrics.
    """
    from servogen.sim.run import make_run
    from servogen.sim.simulation import execute

    stream = stream or sys.stdout
    out_dir = Path(out_dir)
    summary = {}
    with contextlib.ExitStack() as held:
        held.enter_context(output_folder(out_dir, "servogen demo"))
        for name in PAPER_SCENARIOS:
            held.enter_context(output_folder(out_dir / name, "servogen demo"))
        for name in PAPER_SCENARIOS:
            run = make_run(name, **overrides)
            r = execute(run, stop=stop)
            d = out_dir / name
            _write_run(r, run, d, pdf=pdf, helper=helper)
            summary[name] = r.metrics()
            if r.status == "interrupted":
                print(f"servogen demo: {name}: {r.message}; partial results in {d}",
                      file=sys.stderr)
                break
            _print_metrics(name, r, d, stream)
        write_text(out_dir / "demo-summary.json", dumps(summary, indent=2) + "\n")
    if len(summary) == len(PAPER_SCENARIOS) and not (stop and stop.requested):
        print(f"figures: {', '.join(str(out_dir / n / 'figures') for n in PAPER_SCENARIOS)}",
              file=stream)
    return summary


def run_demo_command(args: argparse.Namespace) -> int:
    """``servogen demo`` from parsed arguments; returns the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        0 when every run ended ``ok``, 1 otherwise, 130/143 interrupted.
    """
    from servogen.sim.run import check_overrides

    over = {"duration": args.duration} if args.duration is not None else {}
    check_overrides(over, where="command line", option_names=True)
    with figure_helper() as helper, interruptible() as stop:
        summary = run_demo(args.out, stop=stop, pdf=getattr(args, "pdf", False),
                           helper=helper, **over)
    if any(m.get("status") == "interrupted" for m in summary.values()):
        return stop.exit_code or 130
    return 0 if all(m.get("status", "ok") == "ok" for m in summary.values()) else 1
