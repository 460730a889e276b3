"""The sampled-data loop: sample, control, zero-order hold, integrate; record a Result.

Knows the controller only through ``reset(t0, q0, y0)``, ``step(t, q, y) -> tau`` and the
read-only views ``y_hat``, ``theta_hat``, ``sigma``, ``zeta_1``, ``y_d``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from servogen.runtime.errors import DivergenceError, ServogenError, SingularConfigurationError
from servogen.sim.result import Result


def _progress(enabled, total, desc):
    if enabled is None:
        enabled = sys.stderr.isatty() and total > 5000
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sample", unit_scale=True, leave=False)


def run_closed_loop(controller, plant, measurement, q0, duration, T, t0=0.0, progress=None,
                    y_bound=1e4, meta=None, desc="simulate"):
    """Run the closed loop from rest at ``q0`` for ``duration`` seconds.

    Parameters
    ----------
    controller : Controller or WholeStepController
    plant : servogen.sim.plant.Plant
    measurement : servogen.sim.camera.Measurement
    q0 : (n,) initial joint angles (at rest)
    duration, T : s
    progress : bool or None; None shows a tqdm bar on a terminal for long runs
    y_bound : px; ``|y - (u0, v0)|`` beyond this (or a non-finite torque) stops the run
        as diverged, keeping the samples so far

    Returns
    -------
    Result
    """
    N = int(round(duration / T))
    n, p = plant.n, controller.p
    sig = {
        "t": np.zeros(N + 1), "q": np.zeros((N + 1, n)), "qd": np.zeros((N + 1, n)),
        "y": np.zeros((N + 1, 2)), "y_meas": np.zeros((N + 1, 2)), "y_d": np.zeros((N + 1, 2)),
        "y_hat": np.zeros((N + 1, 2)), "tau": np.zeros((N + 1, n)),
        "theta_hat": np.zeros((N + 1, p)), "sigma": np.zeros((N + 1, 2)),
        "zeta_1": np.zeros(N + 1),
    }
    t_, q_, qd_, y_, ym_, yd_, yh_, tau_, th_, sg_, z1_ = (sig[k] for k in (
        "t", "q", "qd", "y", "y_meas", "y_d", "y_hat", "tau", "theta_hat", "sigma", "zeta_1"))
    plant.reset(q0)
    measurement.reset(T, N)
    center = plant.cam[6:8]
    y_true = np.zeros(2)
    status, message = "ok", ""
    bar = _progress(progress, N + 1, desc)
    wall0 = time.perf_counter()
    k = -1
    try:
        plant.image(y_true)
        y_meas = measurement.measure(0, y_true)
        controller.reset(t0, plant.q.copy(), y_meas.copy())
        for k in range(N + 1):
            t = t0 + k * T
            if k:
                plant.image(y_true)
                y_meas = measurement.measure(k, y_true)
            t_[k] = t
            q_[k] = plant.q
            qd_[k] = plant.qd
            y_[k] = y_true
            ym_[k] = y_meas
            yh_[k] = controller.y_hat
            th_[k] = controller.theta_hat
            sg_[k] = controller.sigma
            dy0, dy1 = y_true[0] - center[0], y_true[1] - center[1]
            if not (dy0 * dy0 + dy1 * dy1 <= y_bound * y_bound):
                raise DivergenceError(
                    f"diverged at sample {k} (t = {t:.4f} s): image y = {y_true.tolist()} px is "
                    f"more than {y_bound:g} px from the image centre")
            tau = controller.step(t, q_[k], y_meas)
            if not (math.isfinite(tau[0]) and math.isfinite(tau[-1]) and np.all(np.isfinite(tau))):
                raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): torque {tau.tolist()}"
                                      " is not finite")
            tau_[k] = tau
            yd_[k] = controller.y_d
            z1_[k] = controller.zeta_1
            if k < N:
                plant.step(t, tau)
                if not np.all(np.isfinite(plant.x)):
                    raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): plant state "
                                          f"{plant.x.tolist()} is not finite")
            if bar is not None and k % 1000 == 0:
                bar.update(min(1000, N + 1 - k))
        k = N + 1
    except DivergenceError as e:
        status, message = "diverged", str(e)
    except SingularConfigurationError as e:
        if k <= 0:
            raise
        status, message = "diverged", f"diverged into the singularity: {e}"
    except ServogenError as e:
        # bad input (NaN measurement, singular configuration...): raise, results attached
        status, message = "error", f"{type(e).__name__}: {e}"
        e.result = _result(sig, max(k, 0), meta, duration, T, controller, status, message,
                           time.perf_counter() - wall0)
        raise
    finally:
        if bar is not None:
            bar.close()
    return _result(sig, max(k, 0), meta, duration, T, controller, status, message,
                   time.perf_counter() - wall0)


def _result(sig, kept, meta, duration, T, controller, status, message, wall):
    signals = {key: v[:kept] for key, v in sig.items()}
    meta = dict(meta or {})
    meta.setdefault("duration", duration)
    meta["T"] = T
    meta["wall_time_s"] = wall
    meta["bounds"] = {k2: getattr(controller.bounds, k2).tolist() for k2 in "LlmMuU"}
    return Result(signals, meta, status, message)


# ---------------------------------------------------------------------------- simulate
_MODEL_CACHE = {}

_OVERRIDES = ("phi", "phi_nominal", "law", "duration", "whole_step", "compile", "build_dir",
              "progress", "backend", "T", "substeps", "integrator", "gains", "measurement",
              "elbow", "theta_hat0_factor", "disturbance", "pi_true", "model", "trajectory",
              "check_workspace", "y_bound", "core")


def _load_model(robot, backend):
    key = (robot, backend)
    if key not in _MODEL_CACHE:
        import servogen

        _MODEL_CACHE[key] = servogen.load(robot, backend=backend)
    return _MODEL_CACHE[key]


def _camera(section, base=None):
    from servogen.sim.camera import Camera

    sec = dict(section)
    offset = sec.pop("phi_offset", None)
    if "phi_deg" in sec:
        sec["phi"] = math.radians(sec.pop("phi_deg"))
    cam = (base or Camera()).replace(**sec)
    if offset is not None:
        cam = cam.replace(phi=cam.phi + offset)
    return cam


def build(scenario, **overrides):
    """Everything a run needs, from a scenario and overrides (see :func:`simulate`).

    Returns a dict with ``model, camera, camera_nominal, trajectory, controller, plant,
    measurement, q0, duration, T, meta``.
    """
    from servogen.runtime.bounds import Bounds
    from servogen.runtime.controller import Controller
    from servogen.runtime.gains import Gains, check_camera_alignment
    from servogen.runtime.trajectories import make_trajectory
    from servogen.runtime.whole_step import WholeStepController
    from servogen.sim.camera import Measurement
    from servogen.sim.ik import check_trajectory_workspace, ik_image
    from servogen.sim.plant import Plant
    from servogen.sim.scenarios import load_scenario

    bad = set(overrides) - set(_OVERRIDES)
    if bad:
        raise TypeError(f"simulate: unknown override(s) {sorted(bad)}; known: {list(_OVERRIDES)}")
    sc = load_scenario(scenario)
    ov = {k: v for k, v in overrides.items() if v is not None}
    get = lambda k: ov.get(k, sc.get(k))  # noqa: E731
    model = ov.get("model") or _load_model(sc.get("robot", "a465_planar"), get("backend"))
    cam_sec = sc.section("camera")
    if "phi" in ov:
        cam_sec.pop("phi", None)
        cam_sec["phi_deg"] = float(ov["phi"])
    cam_true = _camera(cam_sec)
    nom_sec = sc.section("camera_nominal")
    if "phi_nominal" in ov:
        nom_sec.pop("phi_offset", None)
        nom_sec.pop("phi", None)
        nom_sec["phi_deg"] = float(ov["phi_nominal"])
    cam_nom = _camera(nom_sec, base=cam_true)
    check_camera_alignment(cam_true.phi, cam_nom.phi)
    traj = ov.get("trajectory") or make_trajectory(sc.section("trajectory") or {"kind": "circle"})
    gains_kw = sc.section("gains")
    gains_kw.update(ov.get("gains", {}) or {})
    gains = Gains().replace(**gains_kw)
    bounds = Bounds.from_nominal(model.theta_nominal, factors=sc.section("bounds") or None,
                                 names=tuple(model.theta_names))
    T = float(get("T"))
    duration = float(get("duration"))
    singular_tol = float(sc.get("singular_tol"))
    y0 = sc.get("y0")
    y_start = traj.initial(0.0) if y0 is None else y0
    q0 = ik_image(model, cam_true, y_start, elbow=get("elbow"), singular_tol=singular_tol)
    if ov.get("check_workspace", True):
        check_trajectory_workspace(model, cam_true, traj, 0.0, duration, y_start,
                                   singular_tol=singular_tol)
    law = get("law")
    kw = dict(gains=gains, bounds=bounds, T=T, theta_hat0_factor=float(get("theta_hat0_factor")),
              adaptive=(law == "adaptive"), singular_tol=singular_tol)
    if get("whole_step"):
        ctrl = WholeStepController(model, cam_nom, traj, compile=bool(get("compile")),
                                   build_dir=ov.get("build_dir", "build/whole_step"), **kw)
    else:
        ctrl = Controller(model, cam_nom, traj, core=ov.get("core", "generated"), **kw)
    psec = sc.section("plant")
    pi_true = ov.get("pi_true", psec.get("pi_true"))
    if pi_true is None and "pi_scale" in psec:
        pi_true = [v * psec["pi_scale"] for v in model.pi_nominal]
    plant = Plant(model, cam_true, pi_true=pi_true, v_s=psec.get("v_s", 0.01),
                  disturbance=ov.get("disturbance"), T=T, substeps=int(get("substeps")),
                  integrator=get("integrator"), compile=bool(get("compile")),
                  build_dir=str(Path(ov.get("build_dir", "build/whole_step")) / "plant"))
    msec = sc.section("measurement")
    msec.update(ov.get("measurement", {}) or {})
    meas = Measurement(**msec)
    meta = {"scenario": {"name": sc.name, "source": sc.source, "data": sc.data},
            "law": law, "path": "whole_step" if get("whole_step") else "runtime",
            "duration": duration, "camera": cam_true.vector().tolist(),
            "camera_nominal": cam_nom.vector().tolist(), "phi_deg": math.degrees(cam_true.phi),
            "phi_nominal_deg": math.degrees(cam_nom.phi), "gains": gains.__dict__,
            "theta_names": list(model.theta_names),
            "theta_nominal": [float(v) for v in model.theta_nominal], "q0": q0.tolist(),
            "robot": model.name}
    return {"model": model, "camera": cam_true, "camera_nominal": cam_nom, "trajectory": traj,
            "controller": ctrl, "plant": plant, "measurement": meas, "q0": q0,
            "duration": duration, "T": T, "meta": meta, "y_bound": float(get("y_bound")),
            "progress": ov.get("progress")}


def simulate(scenario, **overrides):
    """Run a scenario and return its :class:`~servogen.sim.result.Result`.

    Parameters
    ----------
    scenario : str, path, dict or Scenario
        A packaged scenario name (``"paper-circle"``), a TOML file, or its content.
    **overrides
        ``phi``, ``phi_nominal`` (degrees), ``law`` ("adaptive"|"nonadaptive"),
        ``duration``, ``T``, ``substeps``, ``integrator``, ``whole_step``, ``compile``,
        ``build_dir``, ``progress``, ``backend``, ``gains`` (dict), ``measurement``
        (dict), ``elbow``, ``theta_hat0_factor``, ``disturbance`` (callable
        ``d(t, q, qd)``), ``pi_true``, ``model`` (a loaded model), ``trajectory``,
        ``check_workspace``, ``y_bound``, ``core`` ("generated" (default) or "numpy": how
        the runtime path evaluates the adaptive algebra). An unknown override is a
        ``TypeError``.
        Overriding ``phi`` alone keeps the scenario's ``phi' - phi`` offset.
    """
    b = build(scenario, **overrides)
    return run_closed_loop(b["controller"], b["plant"], b["measurement"], b["q0"],
                           b["duration"], b["T"], progress=b["progress"], y_bound=b["y_bound"],
                           meta=b["meta"], desc=b["meta"]["scenario"]["name"])


def reference_gamma(scenario, gamma=100.0, n_samples=200, **overrides):
    """Per-parameter ``Gamma`` scaled to the regressor's columns along the reference.

    Samples ``y_d, y_d', y_d''`` over the run, maps ``y_d`` to joint angles through the
    *nominal* camera (what the controller knows) and calls
    :func:`servogen.runtime.gains.scaled_gamma`. Use the result as
    ``simulate(..., gains={"Gamma": reference_gamma(...)})``.
    """
    import copy

    from servogen.runtime.gains import scaled_gamma
    from servogen.sim.ik import ik_image

    b = build(scenario, **overrides)
    traj = copy.deepcopy(b["trajectory"])
    cam = b["camera_nominal"]
    y0 = b["model"].image(b["q0"], b["camera"].vector())
    traj.reset(0.0, y0)
    dt = b["duration"] / n_samples
    qs, vs, as_ = [], [], []
    out = np.zeros((3, 2))
    elbow = overrides.get("elbow") or load_scenario_elbow(scenario)
    for i in range(n_samples + 1):
        traj.evaluate(i * dt, out)
        qs.append(ik_image(b["model"], cam, out[0], elbow=elbow))
        vs.append(out[1].copy())
        as_.append(out[2].copy())
        traj.advance(i * dt, dt)
    return scaled_gamma(b["model"], cam.vector(), qs, vs, as_, gamma=gamma)


def load_scenario_elbow(scenario):
    from servogen.sim.scenarios import load_scenario

    return load_scenario(scenario).get("elbow")
