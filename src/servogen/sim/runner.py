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

from servogen.errors import (
    DivergenceError,
    ScenarioError,
    ServogenError,
    SingularConfigurationError,
)
from servogen.sim.result import Result


def _progress(enabled, total, desc):
    if enabled is None:
        enabled = sys.stderr.isatty() and total > 5000
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sample", unit_scale=True, leave=False)


def run_closed_loop(controller, plant, measurement, q0, duration, T, t0=0.0, progress=None,
                    y_bound=1e4, meta=None, desc="simulate", fused=None):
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
    fused : bool or None; run many samples per call of one generated function (see
        :func:`run_fused`); None: whenever :func:`fused_eligible`

    Returns
    -------
    Result
    """
    N = int(round(duration / T))
    if fused is None:
        fused = fused_eligible(controller, plant, measurement)
    if fused:
        return run_fused(controller, plant, measurement, q0, duration, T, t0=t0,
                         progress=progress, y_bound=y_bound, meta=meta, desc=desc)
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

    def finish(status, message):
        return _result(sig, max(k, 0), meta, duration, T, controller, status, message,
                       time.perf_counter() - wall0)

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
    except ServogenError as e:
        status, message = _stopped(e, k, finish)
    finally:
        if bar is not None:
            bar.close()
    return finish(status, message)


# ---------------------------------------------------------------------------- fused
def fused_eligible(controller, plant, measurement):
    """True when the loop can run as :func:`run_fused`: a whole-step controller, the
    generated RK4 ``plant_step`` (no disturbance function) and an ideal measurement."""
    return (getattr(controller, "sx_function", None) is not None
            and getattr(plant, "plant_step_sx", None) is not None
            and getattr(measurement, "ideal", False))


def _signal_slices(controller, n):
    """Row layout of the fused function's per-sample record."""
    p = controller.p
    sizes = (("q", n), ("qd", n), ("y", 2), ("y_hat", 2), ("theta_hat", p), ("sigma", 2),
             ("tau", n), ("y_d", 2), ("zeta_1", 1))
    out, i = {}, 0
    for name, k in sizes:
        out[name] = slice(i, i + k)
        i += k
    return out, i


def fused_function(controller, plant, chunk=1000):
    """``periods(xc, xp, t[1 x chunk]) -> (XC, XP, REC)``: ``chunk`` control periods.

    One period is the true image of the plant state, the whole-step controller and the
    plant's RK4 substeps under the held torque (the same generated functions the
    per-sample loop calls, composed into one graph); ``casadi.Function.mapaccum`` chains
    ``chunk`` of them. ``XC``, ``XP`` are the controller and plant states after each
    period, ``REC`` the recorded signals at each sample (layout :func:`_signal_slices`).
    """
    import casadi as ca

    ws, ps = controller.sx_function, plant.plant_step_sx
    n = plant.n
    xc = ca.SX.sym("xc", ws.nnz_in(3))
    xp = ca.SX.sym("xp", 2 * n)
    t = ca.SX.sym("t")
    q = xp[:n]
    y = plant.model.casadi("image")(q, ca.DM(plant.cam))
    tau, xc_n, aux = ws(t, q, y, xc)
    xp_n = ps(xp, tau, ca.DM(plant.pi), ca.DM(plant.fc))
    sl = controller._sl
    rec = ca.vertcat(xp, y, xc[sl["y_hat"]], xc[sl["theta_hat"]], xc[sl["sigma"]], tau, aux)
    period = ca.Function("period", [xc, xp, t], [xc_n, xp_n, rec])
    return period.mapaccum(f"periods_{chunk}", chunk, 2)


def run_fused(controller, plant, measurement, q0, duration, T, t0=0.0, progress=None,
              y_bound=1e4, meta=None, desc="simulate", chunk=1000):
    """:func:`run_closed_loop` evaluating ``chunk`` samples per call of one generated
    function (:func:`fused_function`; compiled to C when the controller is
    ``compile=True``). Same samples, checks, messages and :class:`Result` as the
    per-sample loop (to rounding); the divergence checks run on each chunk afterwards,
    in sample order, and the run is cut at the first failing sample."""
    N = int(round(duration / T))
    n, p = plant.n, controller.p
    sl, nr = _signal_slices(controller, n)
    F = fused_function(controller, plant, chunk)
    if getattr(controller, "compile", False):
        from servogen.runtime.whole_step import compile_function

        name = f"fused_{getattr(plant.model, 'name', 'robot')}"
        F = compile_function(F, Path(controller.build_dir) / "fused", name=name)
    nxc = controller.x.size
    xc_in, xp_in, tt = np.zeros(nxc), np.zeros(2 * n), np.zeros(chunk)
    XC, XP, REC = np.zeros((chunk, nxc)), np.zeros((chunk, 2 * n)), np.zeros((chunk, nr))
    buf, trig = F.buffer()
    for i, a in enumerate((xc_in, xp_in, tt)):
        buf.set_arg(i, memoryview(a))
    for j, a in enumerate((XC, XP, REC)):
        buf.set_res(j, memoryview(a.reshape(-1)))
    sig = {
        "t": np.zeros(N + 1), "q": np.zeros((N + 1, n)), "qd": np.zeros((N + 1, n)),
        "y": np.zeros((N + 1, 2)), "y_meas": np.zeros((N + 1, 2)), "y_d": np.zeros((N + 1, 2)),
        "y_hat": np.zeros((N + 1, 2)), "tau": np.zeros((N + 1, n)),
        "theta_hat": np.zeros((N + 1, p)), "sigma": np.zeros((N + 1, 2)),
        "zeta_1": np.zeros(N + 1),
    }
    plant.reset(q0)
    measurement.reset(T, N)
    center = plant.cam[6:8]
    tol = controller.ref.singular_tol
    y_true = np.zeros(2)
    status, message = "ok", ""
    bar = _progress(progress, N + 1, desc)
    wall0 = time.perf_counter()

    def finish(status, message):
        return _result(sig, max(k, 0), meta, duration, T, controller, status, message,
                       time.perf_counter() - wall0)

    k = -1
    ks = np.arange(chunk, dtype=float)

    def settle(xc, xp, last, steps):
        controller.x[:] = xc
        plant.x[:] = xp
        controller.k = steps
        if last is not None:
            controller.tau[:] = last[sl["tau"]]
            controller._aux[:] = last[nr - 3:]

    try:
        plant.image(y_true)
        y_meas = measurement.measure(0, y_true)
        controller.reset(t0, plant.q.copy(), y_meas.copy())
        xc_in[:] = controller.x
        xp_in[:] = plant.x
        k0 = 0
        while k0 <= N:
            m = min(chunk, N + 1 - k0)
            np.multiply(ks + k0, T, out=tt)
            tt += t0
            trig()
            rec = REC[:m]
            seg = slice(k0, k0 + m)
            sig["t"][seg] = tt[:m]
            for key in ("q", "qd", "y", "y_hat", "theta_hat", "sigma", "tau", "y_d"):
                sig[key][seg] = rec[:, sl[key]]
            sig["y_meas"][seg] = sig["y"][seg]
            sig["zeta_1"][seg] = rec[:, sl["zeta_1"]][:, 0]
            # the per-sample loop's checks, in its order
            y = rec[:, sl["y"]]
            dy0, dy1 = y[:, 0] - center[0], y[:, 1] - center[1]
            bad_y = ~(dy0 * dy0 + dy1 * dy1 <= y_bound * y_bound)
            bad_s = np.abs(np.sin(rec[:, sl["q"]][:, 1])) < tol
            bad_tau = ~np.all(np.isfinite(rec[:, sl["tau"]]), axis=1)
            bad_x = ~np.all(np.isfinite(XP[:m]), axis=1)
            if k0 + m - 1 == N:
                bad_x[m - 1] = False  # no plant step after the last sample
            bad = bad_y | bad_s | bad_tau | bad_x
            if bad.any():
                j = int(np.argmax(bad))
                k = k0 + j
                t = float(tt[j])
                prev_c = XC[j - 1] if j else xc_in
                prev_p = XP[j - 1] if j else xp_in
                if bad_y[j]:
                    settle(prev_c, prev_p, None, k)
                    raise DivergenceError(
                        f"diverged at sample {k} (t = {t:.4f} s): image y = {y[j].tolist()} px "
                        f"is more than {y_bound:g} px from the image centre")
                if bad_s[j]:
                    settle(prev_c, prev_p, None, k)
                    controller.ref._check_singular(sig["q"][k], k, t)
                settle(XC[j], prev_p if bad_tau[j] else XP[j], rec[j], k + 1)
                if bad_tau[j]:
                    raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): torque "
                                          f"{rec[j, sl['tau']].tolist()} is not finite")
                raise DivergenceError(f"diverged at sample {k} (t = {t:.4f} s): plant state "
                                      f"{XP[j].tolist()} is not finite")
            xc_in[:] = XC[m - 1]
            xp_in[:] = XP[m - 1]
            k0 += m
            if bar is not None:
                bar.update(m)
        last = REC[m - 1]
        settle(xc_in, last[: 2 * n], last, N + 1)
        k = N + 1
    except ServogenError as e:
        status, message = _stopped(e, k, finish)
    finally:
        if bar is not None:
            bar.close()
    return finish(status, message)


def _stopped(e, k, finish):
    """How a run that raised ``e`` at sample ``k`` ends: a divergence stops it (its
    samples kept); bad input (NaN measurement, singular start...) is raised again with
    the samples so far attached as ``e.result``."""
    if isinstance(e, DivergenceError):
        return "diverged", str(e)
    if isinstance(e, SingularConfigurationError):
        if k <= 0:
            raise e
        return "diverged", f"diverged into the singularity: {e}"
    e.result = finish("error", f"{type(e).__name__}: {e}")
    raise e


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
              "check_workspace", "y_bound", "core", "fused")


def _resolve_robot(robot, source):
    """A scenario's ``robot``: a preset name, a generated folder, or a robot description
    TOML (generated on first use into ``build/models/``); relative paths are taken from
    the scenario file's folder."""
    robot = str(robot)
    p = Path(robot)
    if not p.is_absolute() and source and not source.startswith("<"):
        cand = Path(source).resolve().parent / p
        if cand.exists():
            p = cand
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"scenario {source}: robot description {str(p)!r} does not exist")
        from servogen.export.generate import generate  # needs SymPy: only for descriptions
        from servogen.export.loader import build_root
        from servogen.robots import load_robot

        desc = load_robot(p)
        out = build_root(p.parent / "generated" / desc.name) / "models" / desc.name
        generate(desc, out)
        return str(out)
    return str(p) if p.exists() else robot


def _load_model(robot, backend):
    import servogen
    from servogen.export.loader import resolve

    folder = resolve(robot)
    man = folder / "manifest.json"
    key = (str(folder.resolve()), backend, man.stat().st_mtime_ns)  # a regenerated folder reloads
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = servogen.load(folder, backend=backend)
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
    model = ov.get("model") or _load_model(
        _resolve_robot(sc.get("robot", "a465_planar"), sc.source), get("backend"))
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
            "progress": ov.get("progress"), "fused": ov.get("fused")}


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
                           meta=b["meta"], desc=b["meta"]["scenario"]["name"], fused=b["fused"])


def reference_gamma(scenario, gamma=100.0, n_samples=200, **overrides):
    """Per-parameter ``Gamma`` scaled to the regressor's columns along the reference.

    Samples ``y_d, y_d', y_d''`` over the run, maps ``y_d`` to joint angles through the
    *nominal* camera (what the controller knows) and calls
    :func:`servogen.runtime.gains.scaled_gamma`; pass the result as
    ``simulate(..., gains={"Gamma": ...})``.

    An aid for exploring, not a tuned default: on ``paper-circle`` the median-normalised
    scaling with ``gamma=100`` gives the smallest columns ``Gamma`` below 1 and the loop
    diverges within 0.1 s; renormalised so that its smallest entry is 100 it is stable,
    but the gravity parameters then get ``Gamma`` ~1e6–1e7 and barely adapt.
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
