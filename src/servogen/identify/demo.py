"""The packaged end-to-end identification example on the PUMA 560:
``servogen identify-demo --out DIR`` (``make identify-demo``; docs/identification.md,
"End to end on the PUMA 560").

1. **design** two excitations with ``servogen excite``'s optimiser for ``puma560``: the
   identification trajectory (seed 0) and a held-out one (seed 1), ``DIR/excitation.toml``
   and ``DIR/held_out.toml``;
2. **run** each on the MuJoCo plant of ``puma560_motors`` (the PUMA 560 with its motors'
   reflected inertias, the arm the joint-space laws run at 1 kHz: the same kinematics,
   hence the same regressor and the same optimal excitation), tracked by the registry's
   ``computed-torque`` law: a declared-law scenario whose ``[reference] kind = "fourier"``
   names the trajectory file (``DIR/run_excitation.toml``, ``DIR/run_held_out.toml``);
3. **record** ``t, q, tau`` of each run (the torque at the sample instants,
   :func:`sample_instant_torque`) with sensor noise, 0.001 rad on ``q`` and 1 % of
   each joint's RMS torque on ``tau`` (:func:`~servogen.identify.synthetic.sensor_noise`,
   fixed seeds): ``DIR/excitation.csv``, ``DIR/held_out.csv`` (no rates: the
   identification estimates them with its zero-phase filter);
4. **identify** by OLS, WLS and the SDP (with a rotor inertia per joint, ``rotor=True``:
   the plant's links carry their motors' ``Jm G^2``, which no rigid body has), validated on
   the held-out record
   (``DIR/identified_<method>/``: ``theta.json``, ``identified.toml`` when consistent,
   ``report.png``, ``validation.png``);
5. **check**, per joint, the held-out RMS of measured minus predicted torque (states from
   the filter, torque not filtered) against the injected noise, and against the
   noise-free torque; the base parameters against the plant's;
6. **adapt**: ``puma560-slotine-li`` started from ``theta_hat(0)`` = the SDP's parameters
   (``DIR/slotine_li_identified.toml``) and from its packaged start ``0.5 theta``.

``DIR/summary.json`` and ``DIR/summary.md`` hold the numbers (deterministic: fixed seeds),
``DIR/timing.json`` the wall times, ``DIR/tracking.png`` the two Slotine–Li runs' joint
errors. Compiled libraries go to servogen's build cache, as for every command.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import IdentificationError, OutputError

if TYPE_CHECKING:
    from servogen.identify.data import JointData
    from servogen.identify.solve import Solution
    from servogen.model.loader import Model

EXCITE_ROBOT = "puma560"        # the excitation is designed for the PUMA 560 ...
PLANT_ROBOT = "puma560_motors"  # ... and run on it with its motors (what the laws control)
FRICTION = ("viscous", "coulomb")
METHODS = ("ols", "wls", "sdp")


@dataclass(frozen=True)
class DemoSettings:
    """What the example does; :data:`FULL` is the documented run, :data:`QUICK` the test's.

    ``duration`` and ``harmonics`` are the excitations' (one period each); the filter's
    cut-off is 4 times their highest frequency; ``slotine_duration`` / ``slotine_settle``
    (None: the packaged scenario's 20 s / 10 s) the adaptive runs'.

    Attributes
    ----------
    duration : float
        The excitations' length (s).
    harmonics : int
        Their number of harmonics.
    starts : int
        Random starts of the excitation design.
    T : float
        The control period of the recorded runs (s).
    noise_q : float
        Standard deviation of the position noise (rad).
    noise_tau : float
        The torque noise relative to each joint's RMS torque.
    noise_seeds, excitation_seeds : tuple of int
        The seeds of the two records.
    K_p, K_d : float
        The computed-torque gains of the recorded runs.
    configurations : int
        Random configurations of the mass-matrix check.
    slotine_duration, slotine_settle : float or None
        The adaptive runs' length and settling time (None: the packaged scenario's).
    """

    duration: float = 10.0
    harmonics: int = 5
    starts: int = 2
    T: float = 1e-3
    noise_q: float = 1e-3
    noise_tau: float = 0.01
    noise_seeds: tuple[int, ...] = (11, 12)
    excitation_seeds: tuple[int, ...] = (0, 1)
    K_p: float = 400.0
    K_d: float = 40.0
    configurations: int = 10_000
    slotine_duration: float | None = None
    slotine_settle: float | None = None

    @property
    def cutoff(self) -> float:
        return 4.0 * self.harmonics / self.duration


FULL = DemoSettings()
QUICK = DemoSettings(duration=5.0, harmonics=4, starts=1, slotine_duration=6.0, slotine_settle=3.0)


def _log(log, text):
    if log is not None:
        log(text)


def _write_toml(path, doc, header) -> Path:
    from servogen.identify.tomlwrite import dumps
    from servogen.util.atomic import write_text

    return Path(write_text(path, dumps(doc, header)))


def _run(sc):
    """Run a declared-law scenario (a :class:`~servogen.sim.law_scenario.LawScenario`)."""
    from servogen.sim.law_loop import run_law
    from servogen.sim.law_scenario import make_law_run

    res = run_law(make_law_run(sc))
    if res.status != "ok":
        raise IdentificationError(f"identify-demo: the run of {sc.source} ended {res.status}: {res.message}")
    return res


def _record(out, name, s: DemoSettings, seed_noise, log):
    """Run the trajectory ``out/name.toml`` on the MuJoCo plant; write the noisy record."""
    from servogen.identify.data import write_csv
    from servogen.identify.synthetic import sensor_noise

    scen = {"name": f"{PLANT_ROBOT}-track-{name}",
            "description": f"computed-torque tracking of the excitation {name}.toml on the MuJoCo plant "
                           "(servogen identify-demo)",
            "robot": PLANT_ROBOT, "law": "computed-torque", "duration": s.duration, "T": s.T,
            "params": {"K_p": s.K_p, "K_d": s.K_d},
            "reference": {"kind": "fourier", "file": f"{name}.toml"},
            "plant": {"engine": "mujoco", "substeps": 2}}
    from servogen.sim.scenarios import load_scenario

    path = _write_toml(out / f"run_{name}.toml", scen,
                       f"A declared-law scenario: `servogen simulate run_{name}.toml` runs it alone.")
    res = _run(load_scenario(str(path)))
    sig = res.signals
    t, q, tau = sig["t"], sig["q"], sample_instant_torque(sig["tau"])
    qn, taun, sigma = sensor_noise(q, tau, s.noise_q, s.noise_tau, seed_noise)
    write_csv(out / f"{name}.csv", t, qn, taun)
    track = np.abs(q - sig["ref"]).max(axis=0)
    _log(log, f"  {name}: {len(t)} samples on the MuJoCo plant, max |q - q_d| "
              f"{track.max():.2g} rad, peak |tau| {np.abs(tau).max():.3g} N m; wrote {name}.csv")
    return {"t": t, "tau_true": tau, "sigma_tau": sigma, "tracking_max": track}


def sample_instant_torque(tau_held: ArrayLike) -> np.ndarray:
    """The torque at each sample instant ``t_k`` of a loop that holds ``tau_k`` over
    ``[t_k, t_k + T)``: the mean of the two held values around ``t_k`` (the first sample
    as it is). A held torque acts, smoothed, half a sample late; paired with the states at
    ``t_k`` it leaves a model error of 0.07-0.22 times the 1 % noise on the PUMA's records,
    centred 0.003-0.019 times.

    Parameters
    ----------
    tau_held : array_like
        ``(N, n)`` held torques.

    Returns
    -------
    numpy.ndarray
        ``(N, n)`` torques at the sample instants.
    """
    tau = np.array(tau_held, float)
    tau[1:] = 0.5 * (tau[1:] + tau[:-1])
    return tau


def held_out_errors(model: Model, solution: Solution, data: JointData, tau_true: np.ndarray,
                    sigma_tau: np.ndarray, friction: str | Sequence[str] = FRICTION,
                    v_s: float | None = None) -> dict[str, list[float]]:
    """Per joint, the RMS of measured minus predicted torque on held-out ``data`` (a
    :class:`~servogen.identify.data.JointData`: filtered states, torque *not* filtered)
    over the injected noise ``sigma_tau``, and the same against the noise-free torque
    ``tau_true`` (all samples; the filter's trimmed ends dropped).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    solution : servogen.identify.solve.Solution
        The fit.
    data : servogen.identify.data.JointData
        The held-out samples.
    tau_true : numpy.ndarray
        The noise-free torques.
    sigma_tau : numpy.ndarray
        The injected noise's standard deviation per joint.
    friction : sequence of str
        The friction kinds of the fit.
    v_s : float, optional
        Coulomb smoothing velocity.

    Returns
    -------
    dict
        Per joint, the two RMS ratios.
    """
    from servogen.identify.regressor import DEFAULT_V_S, build_regression

    reg = build_regression(model, data.q, data.qd, data.qdd, data.tau, friction,
                           DEFAULT_V_S if v_s is None else v_s)
    pred = reg.predict(solution.x)
    trim = int((data.filter or {}).get("trimmed_samples_per_end", 0))
    true = tau_true[trim:len(tau_true) - trim]
    rms = lambda r: np.sqrt((r * r).mean(axis=0))
    return {"ratio_measured": (rms(data.tau - pred) / sigma_tau).tolist(),
            "ratio_true": (rms(true - pred) / sigma_tau).tolist()}


def _parameter_errors(res, theta_true):
    """The base parameters against the plant's: the largest error in standard deviations,
    and the relative error of the parameters larger than 1 % of the largest."""
    sol, reg = res.solution, res.regression
    th = np.asarray(theta_true, float)[reg.keep]
    x, sd = sol.x[:reg.n_base], sol.std[:reg.n_base]
    z = np.abs(x - th) / np.maximum(sd, 1e-300)
    big = np.abs(th) > 0.01 * np.abs(th).max()
    rel = np.abs(x - th)[big] / np.abs(th[big])
    names = [n for n, b in zip(sol.names[:reg.n_base], big) if b]
    return {"max_error_in_std": float(z.max()), "worst": sol.names[int(np.argmax(z))],
            "max_relative_error_large": float(rel.max()), "worst_large": names[int(np.argmax(rel))],
            "large_parameters": int(big.sum()), "base_parameters": int(reg.n_base)}


def _slotine(out, s: DemoSettings, theta, theta_true, log):
    """``puma560-slotine-li`` from its packaged start and from ``theta``."""
    from servogen.sim.law_scenario import LawScenario
    from servogen.sim.scenarios import load_scenario

    packaged = load_scenario("puma560-slotine-li")
    base = copy.deepcopy(packaged.data)
    if s.slotine_duration is not None:
        base["duration"] = s.slotine_duration
    if s.slotine_settle is not None:
        base["settle"] = s.slotine_settle
    ident = copy.deepcopy(base)
    ident["name"] = "puma560-slotine-li-identified"
    ident["description"] = ("puma560-slotine-li started from theta_hat(0) = the SDP-identified base "
                            "parameters (servogen identify-demo)")
    ident["params"].pop("theta_hat0_factor", None)
    ident["params"]["theta_hat0"] = [float(v) for v in theta]
    path = _write_toml(out / "slotine_li_identified.toml", ident,
                       "puma560-slotine-li from the identified parameters: "
                       "`servogen simulate slotine_li_identified.toml`")
    runs = {"packaged": _run(LawScenario(base, packaged.source)),
            "identified": _run(LawScenario(ident, str(path)))}
    norm = float(np.linalg.norm(theta_true))
    summary = {}
    for key, res in runs.items():
        sig, m = res.signals, res.metrics()
        e, t = np.abs(sig["q"] - sig["ref"]), sig["t"]
        first = e[t < 1.0].max(axis=0)
        summary[key] = {
            "theta_hat0": "0.5 theta (packaged)" if key == "packaged" else "identified (SDP)",
            "joint_error_max_after_settle": m["joint_error_max"],
            "joint_error_max_first_second": first.tolist(),
            "joint_error_max": e.max(axis=0).tolist(),
            "joint_error_rms": np.sqrt((e * e).mean(axis=0)).tolist(),
            "settle_time": m["settle_time"], "duration": float(res.meta["duration"]),
            "saturated_fraction": m["saturated_fraction"],
            "theta_error_start": float(np.linalg.norm(sig["x"][0] - theta_true)) / norm,
            "theta_error_end": float(np.linalg.norm(sig["x"][-1] - theta_true)) / norm}
        _log(log, f"  slotine-li from {summary[key]['theta_hat0']}: max |q - q_d| in the first second "
                  f"{first.max():.3g} rad, after {m['settle_time']:g} s {max(m['joint_error_max']):.3g} rad")
    _plot_tracking(out / "tracking.png", runs)
    return summary


def _plot_tracking(path, runs):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from servogen.util.atomic import atomic_path

    n = runs["packaged"].signals["q"].shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.5 * n + 1.2), sharex=True)
    for key, style in (("packaged", "-"), ("identified", "--")):
        sig = runs[key].signals
        e = np.abs(sig["q"] - sig["ref"])
        step = max(1, len(sig["t"]) // 4000)
        for i, ax in enumerate(axes):
            ax.semilogy(sig["t"][::step], np.maximum(e[::step, i], 1e-9), style, lw=0.9,
                        label=f"theta_hat(0) = {'0.5 theta' if key == 'packaged' else 'identified'}")
            ax.set_ylabel(f"|e_{i + 1}| (rad)", fontsize=8)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("puma560-slotine-li: joint tracking error, packaged vs identified start")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def run_demo(out: str | Path, settings: DemoSettings = FULL,
             log: Callable[[str], object] | None = print) -> dict[str, Any]:
    """Run the example into the folder ``out``; returns the summary (also ``summary.json``).

    Parameters
    ----------
    out : str or Path
        Output folder (created; files of a previous run are replaced).
    settings : DemoSettings
        :data:`FULL` (the documented numbers) or :data:`QUICK`.
    log : callable or None
        Receives one line per step.

    Returns
    -------
    dict
        The summary.
    """
    from servogen.identify.data import load_data
    from servogen.identify.excitation import design_excitation, write_excitation
    from servogen.identify.pipeline import identify, write_outputs
    from servogen.identify.report import write_json
    from servogen.identify.threads import single_threaded_blas
    from servogen.model.loader import load

    s = settings
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"identify-demo: cannot create the output folder {out}: {e.strerror or e}") from None
    times, t_all = {}, time.perf_counter()

    # 1. design
    t0 = time.perf_counter()
    m_exc = load(EXCITE_ROBOT)
    excitations = {}
    for name, seed in zip(("excitation", "held_out"), s.excitation_seeds):
        exc = design_excitation(m_exc, duration=s.duration, harmonics=s.harmonics, starts=s.starts, seed=seed)
        write_excitation(exc, out / f"{name}.toml", EXCITE_ROBOT)
        excitations[name] = exc
        _log(log, f"  {name}.toml: condition number {exc.condition_number:.4g} ({s.duration:g} s, "
                  f"{s.harmonics} harmonics, seed {seed})")
    times["excite_s"] = time.perf_counter() - t0

    # 2-3. run on the MuJoCo plant, record with noise
    t0 = time.perf_counter()
    records = {name: _record(out, name, s, seed, log)
               for name, seed in zip(("excitation", "held_out"), s.noise_seeds)}
    times["mujoco_runs_s"] = time.perf_counter() - t0

    # 4-5. identify, validate, check
    t0 = time.perf_counter()
    model = load(PLANT_ROBOT)
    theta_true = np.asarray(model.theta_nominal, float)   # the plant: pi_scale 1
    with single_threaded_blas():
        data = load_data(out / "excitation.csv", model.n, s.cutoff)
        held = load_data(out / "held_out.csv", model.n, s.cutoff)
        methods = {}
        for method in METHODS:
            t1 = time.perf_counter()
            res = identify(model, data, method=method, friction=FRICTION, validate=held, rotor=True,
                           configurations=s.configurations)
            write_outputs(res, out / f"identified_{method}")
            times[f"identify_{method}_s"] = time.perf_counter() - t1
            mm = res.consistency["mass_matrix"]
            err = held_out_errors(model, res.solution, held, records["held_out"]["tau_true"],
                                  records["held_out"]["sigma_tau"])
            methods[method] = {
                "held_out_rms_over_noise": err["ratio_measured"],
                "held_out_rms_over_noise_vs_noise_free_torque": err["ratio_true"],
                "mass_matrix_positive_definite_share": mm["positive_definite_share"],
                "configurations": mm["configurations"],
                "non_psd_links": res.consistency.get("pseudo_inertia", {}).get("non_psd_links"),
                "condition_number": res.solution.cond,
                "condition_number_scaled": res.solution.cond_scaled,
                "parameters": _parameter_errors(res, theta_true),
                "rotor_inertia": None if res.solution.rotor is None else res.solution.rotor.tolist(),
                "description_written": res.description is not None,
                "theta": res.theta.tolist()}
            _log(log, f"  {method.upper()}: held-out torque rms / noise "
                      + ", ".join(f"{v:.2f}" for v in err["ratio_measured"])
                      + f"; mass matrix positive definite at {100 * mm['positive_definite_share']:.2f} % "
                        f"of {mm['configurations']}")
    times["identify_s"] = time.perf_counter() - t0

    # 6. adapt from the identified parameters
    t0 = time.perf_counter()
    slotine = _slotine(out, s, methods["sdp"]["theta"], theta_true, log)
    times["slotine_li_s"] = time.perf_counter() - t0
    times["total_s"] = time.perf_counter() - t_all

    summary = {
        "settings": {**asdict(s), "cutoff_hz": s.cutoff, "excite_robot": EXCITE_ROBOT,
                     "plant_robot": PLANT_ROBOT, "plant": "mujoco", "law": "computed-torque",
                     "friction": list(FRICTION)},
        "excitation": {name: {"condition_number": e.condition_number,
                              "peak_fraction_of_limit": {k: [float(x) for x in v] for k, v in e.peak.items()}}
                       for name, e in excitations.items()},
        "records": {name: {"samples": int(len(r["t"])), "sigma_tau": r["sigma_tau"].tolist(),
                           "tracking_error_max": r["tracking_max"].tolist()} for name, r in records.items()},
        "theta_true": theta_true.tolist(), "theta_names": list(model.theta_names),
        "methods": methods, "slotine_li": slotine}
    write_json(out / "summary.json", summary)
    write_json(out / "timing.json", {**times, "note": "wall times of this run (machine-dependent)"})
    from servogen.util.atomic import write_text

    write_text(out / "summary.md", "\n".join(format_summary(summary)) + "\n")
    return {**summary, "timing": times}


def format_summary(summary: dict[str, Any]) -> list[str]:
    """The summary as a Markdown table (what ``servogen identify-demo`` prints).

    Parameters
    ----------
    summary : dict
        :func:`run_demo`'s summary.

    Returns
    -------
    list of str
        The table's lines.
    """
    f2 = lambda v: ", ".join(f"{x:.2f}" for x in v)
    g2 = lambda v: ", ".join(f"{x:.2g}" for x in v)
    me, sl, st = summary["methods"], summary["slotine_li"], summary["settings"]
    rows = [("excitation condition number (design, held-out)",
             f"{summary['excitation']['excitation']['condition_number']:.4g}, "
             f"{summary['excitation']['held_out']['condition_number']:.4g}", ""),
            ("identification regressor condition number (unit columns)",
             f"{me['sdp']['condition_number']:.4g} ({me['sdp']['condition_number_scaled']:.4g})", "")]
    for meth in METHODS:
        rows.append((f"held-out torque RMS error / injected noise, {meth.upper()} (joints 1-6)",
                     f2(me[meth]["held_out_rms_over_noise"]), "<= 1.2"))
    rows.append(("same against the noise-free torque, SDP",
                 f2(me["sdp"]["held_out_rms_over_noise_vs_noise_free_torque"]), ""))
    for meth in METHODS:
        rows.append((f"mass matrix positive definite, {me[meth]['configurations']} configurations, "
                     f"{meth.upper()}", f"{100 * me[meth]['mass_matrix_positive_definite_share']:.2f} %",
                     "100 %" if meth == "sdp" else ""))
    p = me["sdp"]["parameters"]
    rows.append(("SDP base parameters vs the plant's: largest error in standard deviations",
                 f"{p['max_error_in_std']:.2f} ({p['worst']})", ""))
    rows.append((f"same, largest relative error of the {p['large_parameters']} parameters above 1 % "
                 "of the largest", f"{p['max_relative_error_large']:.2g} ({p['worst_large']})", ""))
    for key in ("packaged", "identified"):
        r = sl[key]
        rows.append((f"puma560-slotine-li from {r['theta_hat0']}: max \\|q - q_d\\| in the first second (rad)",
                     g2(r["joint_error_max_first_second"]), ""))
        rows.append((f"same, after {r['settle_time']:g} s of {r['duration']:g} s (rad)",
                     g2(r["joint_error_max_after_settle"]), ""))
        rows.append(("same, RMS over the whole run (rad)", g2(r["joint_error_rms"]), ""))
        rows.append(("same, \\|theta_hat - theta\\| / \\|theta\\| at the start, at the end",
                     f"{r['theta_error_start']:.3g}, {r['theta_error_end']:.3g}", ""))
    lines = [f"End-to-end identification: {st['excite_robot']} excitation ({st['duration']:g} s, "
             f"{st['harmonics']} harmonics) on the MuJoCo plant of {st['plant_robot']} "
             f"({st['law']}), noise {st['noise_q']:g} rad and {100 * st['noise_tau']:g} % torque",
             "", "| measurement | value | target |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return lines
