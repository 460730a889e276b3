"""Running any declared law (:mod:`servogen.control.laws`) against a plant, fused.

:func:`run_law` composes one control period — the law's graph
``step(t, m, x, prm) -> (tau, x_next, aux)`` on the measurement of the plant state, the
torque saturated at the actuator limits, and the plant's RK4 substeps under the held torque
(:func:`servogen.sim.rk4_plant.make_plant_step`) — and runs it chunk by chunk, compiled to
C with servogen's loop driver (:mod:`servogen.codegen.driver`, one library per law, robot
and integration, every gain, bound, reference and true parameter a run-time input), or
interpreted with CasADi's ``mapaccum``. A plant without a generated step (MuJoCo) runs
the same law graph once per sample (:func:`run_law_per_sample`). Both return a
:class:`~servogen.sim.result.Result` whose signals are the law-independent ones
(:func:`signal_layout`: ``t, q, qd, tau, ref, x, sat``) and whose metrics are the joint
errors (:meth:`Result.metrics <servogen.sim.result.Result.metrics>`, ``space = "joint"``).
A run whose joint error or image leaves its bound ends as ``diverged`` (:func:`divergence`),
one with a non-finite torque or state as ``non-finite``, each keeping the samples before.

Knows nothing of scenario files; knows the law only through its declaration.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.codegen.buffers import bind_buffer
from servogen.layout import Layout
from servogen.sim.loop import diverged_image
from servogen.sim.result import Result, settle_time
from servogen.util.process_caches import process_cache

if TYPE_CHECKING:
    from pydantic import BaseModel

    from servogen.codegen.driver import CompiledLoop
    from servogen.control.laws.base import Law
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model
    from servogen.sim.mujoco_plant import MujocoPlant
    from servogen.sim.rk4_plant import Plant
    from servogen.util.interrupt import StopRequest

FLAGS = ("-O3",)


def signal_layout(n: int, n_aux: int, nx: int, image: bool = False) -> Layout:
    """One recorded sample of a law run: ``t, q, qd`` (the plant state at ``t``), ``tau``
    (the torque applied over the sample, after saturation), ``ref`` (the law's ``aux``:
    its reference at ``t``), ``x`` (the law's state at ``t``), ``sat`` (1 when a torque
    was clipped at its limit) and, for a law that measures the image, ``y`` (the true
    image at ``t``, px).

    Parameters
    ----------
    n : int
        The number of joints.
    n_aux : int
        The size of the law's ``aux`` output.
    nx : int
        The size of the law's state.
    image : bool
        Record the image ``y`` too.

    Returns
    -------
    servogen.layout.Layout
        The record's layout.
    """
    lay = Layout.of(("t", ()), ("q", (n,)), ("qd", (n,)), ("tau", (n,)), ("ref", (n_aux,)),
                    ("x", (nx,)), ("sat", ()))
    return lay + Layout.of(("y", (2,))) if image else lay


def measurement(law: Law, model: Model, q: Any, qd: Any,
                image: Callable[[Any], Any] | None = None) -> Any:
    """The law's measurement vector ``m`` (``q``, ``q'``, ``y`` as it declares).

    Parameters
    ----------
    law : servogen.control.laws.base.Law
        The law (its ``measures``).
    model : servogen.model.loader.Model
        The robot's model (its ``image`` function).
    q : casadi.SX or casadi.MX
        Joint angles.
    qd : casadi.SX or casadi.MX
        Joint velocities.
    image : callable, optional
        ``image(q)``: the image, when the law measures it.

    Returns
    -------
    casadi.SX or casadi.MX
        ``m``.
    """
    parts = {"q": q, "qd": qd}
    if "y" in law.measures:
        if image is None:  # (was: 'NoneType' object is not callable)
            raise TypeError(f"law {law.name!r} measures the image y: give image(q)")
        parts["y"] = image(q)
    return ca.vertcat(*(parts[k] for k in law.measures))


def period_function(law: Law, step: ca.Function, model: Model, plant_step: ca.Function,
                    n_x: int) -> ca.Function:
    """``period(xc, xp, t, noise, prm, pp) -> (xc+, xp+, rec)``: one control period.

    ``xp = [q, q']`` the plant state, ``noise`` added to the measured ``q`` (``n``
    values), ``pp = [pi, fc, cam, tau_max]`` the plant's true parameters, Coulomb
    coefficients, true camera and actuator limits (``inf``: none), ``rec`` one sample of
    :func:`signal_layout`.

    Parameters
    ----------
    law : servogen.control.laws.base.Law
        The law.
    step : casadi.Function
        Its step graph for this model, parameters and reference.
    model : servogen.model.loader.Model
        The robot's model.
    plant_step : casadi.Function
        The plant's RK4 step.
    n_x : int
        The size of the law's state.

    Returns
    -------
    casadi.Function
        ``period``.
    """
    n, n_pi = int(model.n), int(model.n_pi)
    xc, xp = ca.SX.sym("xc", n_x), ca.SX.sym("xp", 2 * n)
    t, noise = ca.SX.sym("t"), ca.SX.sym("noise", n)
    prm = ca.SX.sym("prm", step.nnz_in(3))
    pp = ca.SX.sym("pp", n_pi + n + 8 + n)
    pi, fc, cam, tmax = pp[:n_pi], pp[n_pi:n_pi + n], pp[n_pi + n:n_pi + n + 8], pp[-n:]
    q, qd = xp[:n], xp[n:]
    image = (lambda qq: model.casadi("image")(qq, cam)) if "y" in law.measures else None
    m = measurement(law, model, q + noise, qd, image)
    y_true = [image(q)] if image is not None else []
    tau_c, xc_n, aux = step(t, m, xc, prm)
    tau = ca.fmin(ca.fmax(tau_c, -tmax), tmax)  # the actuators' limits
    sat = ca.sum1(ca.if_else(ca.fabs(tau_c) > tmax, 1, 0)) > 0
    xp_n = plant_step(xp, tau, pi, fc)
    rec = ca.vertcat(t, q, qd, tau, aux, xc, sat, *y_true)
    return ca.Function("period", [xc, xp, t, noise, prm, pp], [xc_n, xp_n, rec],
                       ["xc", "xp", "t", "noise", "prm", "pp"], ["xc_next", "xp_next", "rec"])


def _key(law, model, plant, reference, n_x, n_prm):
    from servogen.control.parametric import digest, model_hash, source_hash

    return digest({"law": law.name, "law_module": law.build.__module__,
                   "law_source": source_hash((law.build.__module__,)),
                   "model": model_hash(model), "reference": type(reference).__name__,
                   "n_x": int(n_x), "n_prm": int(n_prm), "T": repr(float(plant.T)), "substeps": int(plant.substeps),
                   "v_s": repr(float(plant.v_s)), "flags": list(FLAGS), "casadi": ca.__version__,
                   "source": source_hash()})


# (law, robot, reference kind, structure of the parameters) -> step graph
_GRAPHS = process_cache("sim.law_loop.graphs")


def _structure(value):
    """What of a parameter value may shape a law's graph: its floats replaced by ``"#"``
    (they enter ``prm``), lists by their lengths and elements, the rest kept."""
    if isinstance(value, dict):
        return {k: _structure(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [len(value), *(_structure(v) for v in value)]
    return "#" if isinstance(value, float) else value


def step_graph(law: Law, model: Model, params: BaseModel,
               reference: Trajectory | None) -> ca.Function:
    """``law.step_function(model, params, reference)``, built once per process for a law,
    robot, reference kind, structure of the parameters (:func:`_structure`: ``prm`` is
    symbolic, so one graph serves every value of the gains, as one compiled library does)
    and layout of ``prm`` (its blocks' names and shapes: a Fourier reference's harmonics);
    parameters that do not dump to JSON are built every time.

    Parameters
    ----------
    law : servogen.control.laws.base.Law
        The law.
    model : servogen.model.loader.Model
        The robot's model.
    params : pydantic.BaseModel
        The law's parameters.
    reference : servogen.control.trajectories.Trajectory or None
        The reference (None: an image point, in the parameters).

    Returns
    -------
    casadi.Function
        The step.
    """
    from servogen.control.parametric import model_hash

    law.check_robot(model)
    try:
        shape = json.dumps(_structure(params.model_dump(mode="json")), sort_keys=True)
    except Exception:  # noqa: BLE001 - an arbitrary object among the parameters: no memo
        return law.step_function(model, params, reference)
    prm = tuple((b.name, b.shape) for b in law.param_layout(model, params, reference))
    key = (law.name, law.build.__module__, law.build.__qualname__, model_hash(model),
           str(getattr(model, "path", "")), type(reference).__name__, shape, prm)
    if key not in _GRAPHS:
        _GRAPHS[key] = law.step_function(model, params, reference)
    return _GRAPHS[key]


class LawRun:
    """A declared law on a plant, ready to run: the law, its parameters and reference, the
    model, the plant, the start, the limits and the record's layout.

    Parameters
    ----------
    law : servogen.control.laws.base.Law
        The declared law (checked against the robot).
    params : pydantic.BaseModel
        Its validated parameters.
    reference : servogen.control.trajectories.Trajectory or None
        The reference (``joint_sines``, ``fourier``; None: an image point, in ``params``).
    model : servogen.model.loader.Model
        The robot's model.
    plant : servogen.sim.rk4_plant.Plant or servogen.sim.mujoco_plant.MujocoPlant
        The plant.
    q0 : array_like
        The start (rad), at rest.
    duration : float
        The run's length (s).
    T : float
        The control period (s).
    torque_limits : array_like, optional
        Actuator limits (N m); None: none.
    noise_q : float
        Standard deviation of the noise on the measured ``q`` (rad).
    seed : int
        The noise's seed.
    meta : dict, optional
        The run's description, kept in the result.
    y_bound : float
        Pixels from the image centre beyond which an image law's run has diverged.
    q_error_bound : float
        The joint error ``|q - q_d|`` beyond which a joint law's run has diverged.
    """

    def __init__(self, law: Law, params: BaseModel, reference: Trajectory | None, model: Model,
                 plant: Plant | MujocoPlant, q0: ArrayLike, duration: float, T: float,
                 torque_limits: ArrayLike | None = None, noise_q: float = 0.0, seed: int = 0,
                 meta: Mapping[str, Any] | None = None, y_bound: float = 1e4,
                 q_error_bound: float = math.inf):
        law.check_robot(model)
        self.law, self.params, self.reference = law, params, reference
        self.model, self.plant = model, plant
        self.n = int(model.n)
        self.q0 = np.asarray(q0, float).ravel()
        self.duration, self.T = float(duration), float(T)
        lim = np.full(self.n, np.inf) if torque_limits is None else np.asarray(torque_limits, float)
        self.torque_limits = np.broadcast_to(lim, (self.n,)).astype(float).copy()
        self.noise_q, self.seed = float(noise_q), int(seed)
        self.y_bound, self.q_error_bound = float(y_bound), float(q_error_bound)
        self.step = step_graph(law, model, params, reference)
        self.prm = law.prm(model, params, reference)
        self.n_x = int(self.step.nnz_in(2))
        self.n_aux = int(self.step.nnz_out(2))
        self.layout = signal_layout(self.n, self.n_aux, self.n_x, "y" in law.measures)
        self.meta = dict(meta or {})

    def initial(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(xc0, xp0)``: the law's state at the first sample and the plant's (at rest).

        Returns
        -------
        tuple of numpy.ndarray
            ``(xc0, xp0)``.
        """
        qd0 = np.zeros(self.n)
        parts = {"q": self.q0, "qd": qd0}
        if "y" in self.law.measures:
            parts["y"] = np.asarray(self.model.image(self.q0, self.plant.cam), float)
        m0 = np.concatenate([parts[s] for s in self.law.measures])
        xc0 = np.asarray(self.law.init_state(self.model, self.params, self.reference, 0.0, m0),
                         float).ravel()
        return xc0, np.concatenate([self.q0, qd0])

    def plant_parameters(self) -> NDArray[np.float64]:
        """The plant's inputs of the period function: ``[pi, fc, cam, tau_max]``.

        Returns
        -------
        numpy.ndarray
            The vector.
        """
        p = self.plant
        return np.concatenate([p.pi, p.fc, p.cam, self.torque_limits]).astype(float)


def divergence(run: LawRun, rec: NDArray[np.float64], k0: int) -> tuple[int | None, str]:
    """The first diverged sample of the record block ``rec`` (signal-major, its first
    column sample ``k0``) and why: ``(j, message)``, or ``(None, "")``.

    An image law's run diverges when the true image is more than ``run.y_bound`` px from
    the image centre (as the paper's, :func:`servogen.sim.loop.diverged_image`), a joint
    law's when a joint's error ``|q - q_d|`` (``q_d`` the law's ``aux``) exceeds
    ``run.q_error_bound``. Non-finite samples are not divergence (``non-finite``).

    Parameters
    ----------
    run : LawRun
        The run.
    rec : numpy.ndarray
        A record block, signal-major.
    k0 : int
        The block's first sample.

    Returns
    -------
    tuple of (int or None, str)
        ``(j, message)`` or ``(None, "")``.
    """
    sl = run.layout.slices
    if "y" in sl:
        dy = rec[sl["y"]] - np.asarray(run.plant.cam[6:8], float)[:, None]
        bad = np.sum(dy * dy, axis=0) > run.y_bound * run.y_bound
    elif run.n_aux == run.n and math.isfinite(run.q_error_bound):
        bad = np.any(np.abs(rec[sl["q"]] - rec[sl["ref"]]) > run.q_error_bound, axis=0)
    else:
        return None, ""
    if not bad.any():
        return None, ""
    j = int(np.argmax(bad))
    t = float(rec[sl["t"]][0, j])
    if "y" in sl:
        return j, str(diverged_image(k0 + j, t, rec[sl["y"], j].tolist(), run.y_bound))
    e = (rec[sl["q"], j] - rec[sl["ref"], j]).tolist()
    return j, (f"diverged at sample {k0 + j} (t = {t:.4f} s): joint error q - q_d = {e} is "
               f"more than {run.q_error_bound:g} (rad or m)")


def compiled_period(run: LawRun, build_dir: str | Path | None = None) -> CompiledLoop:
    """The compiled loop (:class:`~servogen.codegen.driver.CompiledLoop`) of ``run``'s
    period, built once per key into the per-user cache.

    Parameters
    ----------
    run : LawRun
        The run.
    build_dir : str or pathlib.Path, optional
        Where to build (default the per-user cache).

    Returns
    -------
    servogen.codegen.driver.CompiledLoop
        The loop.
    """
    from servogen.codegen.c_code import renamed
    from servogen.codegen.compile import cached_library
    from servogen.codegen.driver import CompiledLoop, driver_c
    from servogen.model.loader import build_root

    name = f"law_{run.law.name.replace('-', '_')}_{run.model.name}"

    def build():
        return renamed(period_function(run.law, run.step, run.model, run.plant.plant_step_sx,
                                       run.n_x), f"{name}_period")

    def load(lib, names):
        return CompiledLoop(lib, name, 6, 3)

    folder = build_root() / "sim" / "laws" if build_dir is None else build_dir
    return cached_library(_key(run.law, run.model, run.plant, run.reference, run.n_x, run.prm.size), build,
                          folder, name, load, flags=FLAGS, extra_c=lambda f: driver_c(f, name))


def run_law(run: LawRun, chunk: int = 1000, compile: bool = True,
            stop: StopRequest | None = None, build_dir: str | Path | None = None) -> Result:
    """Run ``run`` (a :class:`LawRun` on a plant with a generated step) to its duration.

    Parameters
    ----------
    run : LawRun
        The run.
    chunk : int
        Control periods per call of the compiled loop.
    compile : bool
        Compile the loop to C (False: the per-sample path, interpreted).
    stop : servogen.util.interrupt.StopRequest, optional
        Checked between chunks.
    build_dir : str or pathlib.Path, optional
        Where to build (default the per-user cache).

    Returns
    -------
    Result
        Signals of :func:`signal_layout` at every sample; status ``"ok"``, or
        ``"non-finite"`` (the samples before the first non-finite torque or state are
        kept) or ``"interrupted"`` (``stop.requested``).
    """
    plant_step = getattr(run.plant, "plant_step_sx", None)
    if plant_step is None:
        return run_law_per_sample(run, stop=stop)
    t_wall = time.perf_counter()
    N = int(round(run.duration / run.T))
    lay = run.layout
    width = lay.size
    xc, xp = run.initial()
    pp = run.plant_parameters()
    rng = np.random.default_rng(run.seed) if run.noise_q else None
    chunk = max(1, min(chunk, N))
    rec = np.zeros((width, N))
    status, message, done = "ok", "", 0
    steps, quiet = np.arange(chunk), np.zeros((chunk, run.n))  # made once, not per chunk
    if compile:
        loop = compiled_period(run, build_dir)
        xcs, xps = np.zeros((chunk, xc.size)), np.zeros((chunk, xp.size))
        ts, noise = np.zeros(chunk), np.zeros((chunk, run.n))
        block = np.zeros((width, chunk))
        ins = [np.ascontiguousarray(xc), np.ascontiguousarray(xp), ts, noise, run.prm, pp]
        call = loop.bind(ins, [xcs, xps, block], chunk)
    else:
        period = period_function(run.law, run.step, run.model, plant_step, run.n_x)
        F = period.mapaccum("periods", chunk, 2)
    while done < N:
        if stop is not None and stop.requested:
            status, message = "interrupted", f"stopped at t = {done * run.T:.3f} s"
            break
        m = min(chunk, N - done)
        t_chunk = (done + steps) * run.T
        nz = rng.normal(scale=run.noise_q, size=(chunk, run.n)) if rng is not None else quiet
        if compile:
            ins[0][:], ins[1][:] = xc, xp
            ts[:], noise[:] = t_chunk, nz
            call(m)
            out_rec, x_c, x_p = block[:, :m], xcs[m - 1], xps[m - 1]
        else:
            XC, XP, REC = F(xc, xp, t_chunk[None, :], nz.T, ca.repmat(run.prm, 1, chunk),
                            ca.repmat(pp, 1, chunk))
            out_rec = np.asarray(REC)[:, :m]
            x_c, x_p = np.asarray(XC)[:, m - 1], np.asarray(XP)[:, m - 1]
        bad = ~np.all(np.isfinite(out_rec), axis=0)
        j, why = divergence(run, out_rec, done)
        if j is not None and not bad[:j + 1].any():  # beyond its bound before any NaN
            rec[:, done:done + j] = out_rec[:, :j]
            done += j
            status, message = "diverged", why
            break
        if bad.any() or not (np.all(np.isfinite(x_c)) and np.all(np.isfinite(x_p))):
            k = int(np.argmax(bad)) if bad.any() else m
            rec[:, done:done + k] = out_rec[:, :k]
            done += k
            status = "non-finite"
            message = f"non-finite torque or state at t = {done * run.T:.4f} s"
            break
        rec[:, done:done + m] = out_rec
        xc, xp = np.array(x_c, float), np.array(x_p, float)
        done += m
    meta = dict(run.meta, space="joint", reference_kind=run.law.reference_kind, law=run.law.name,
                path="fused" if compile else "casadi",
                duration=run.duration, T=run.T, n_samples=done,
                torque_limits=[None if not math.isfinite(v) else float(v)
                               for v in run.torque_limits],
                wall_time_s=time.perf_counter() - t_wall)
    return _result(run, rec[:, :done], status, message, meta)


def compiled_step(run: LawRun, build_dir: str | Path | None = None) -> ca.Function:
    """The law's step compiled to C (one library per law and robot, in the per-user
    cache), as a ``casadi.Function``.

    Parameters
    ----------
    run : LawRun
        The run.
    build_dir : str or pathlib.Path, optional
        Where to build (default the per-user cache).

    Returns
    -------
    casadi.Function
        The compiled step.
    """
    from servogen.codegen.compile import cached_function
    from servogen.control.parametric import digest, model_hash, source_hash
    from servogen.model.loader import build_root

    key = digest({"law": run.law.name, "law_source": source_hash((run.law.build.__module__,)),
                  "model": model_hash(run.model), "reference": type(run.reference).__name__,
                  "n_prm": int(run.prm.size),
                  "casadi": ca.__version__,  # type: ignore[attr-defined]  # (not in CasADi's stubs)
                  "source": source_hash()})
    folder = build_root() / "sim" / "laws" if build_dir is None else build_dir
    return cached_function(key, lambda: run.step, folder,
                           name=f"step_{run.law.name.replace('-', '_')}_{run.model.name}")


def _bound(f, args, outs):
    """``call()``: ``f`` evaluated on the arrays ``args`` into ``outs`` (CasADi's buffer)."""
    buf, trig = bind_buffer(f, args, outs)

    def call(buf=buf):  # holds the buffer, which the trigger alone does not keep alive
        trig()
    return call


def run_law_per_sample(run: LawRun, stop: StopRequest | None = None, compile: bool = True,
                       build_dir: str | Path | None = None) -> Result:
    """The same law, one sample at a time, on any plant (``reset``, ``step``, ``q``,
    ``qd``, ``image``): the MuJoCo plant's path. The law's step is compiled (or, with
    ``compile=False``, interpreted) and evaluated in place through CasADi's buffers.

    Parameters
    ----------
    run : LawRun
        The run.
    stop : servogen.util.interrupt.StopRequest, optional
        Checked every sample.
    compile : bool
        Compile the step to C.
    build_dir : str or pathlib.Path, optional
        Where to build (default the per-user cache).

    Returns
    -------
    servogen.sim.result.Result
        As for :func:`run_law`.
    """
    t_wall = time.perf_counter()
    N = int(round(run.duration / run.T))
    f = compiled_step(run, build_dir) if compile else run.step
    xc, xp = run.initial()
    plant = run.plant
    plant.reset(run.q0)
    rng = np.random.default_rng(run.seed) if run.noise_q else None
    rec = np.zeros((run.layout.size, N))
    lim = run.torque_limits
    t_in, m_in = np.zeros(1), np.zeros(f.nnz_in(1))
    x_in, prm = np.array(xc, float), np.ascontiguousarray(run.prm, float)
    tau_c, xn, aux = np.zeros(f.nnz_out(0)), np.zeros(f.nnz_out(1)), np.zeros(f.nnz_out(2))
    call = _bound(f, (t_in, m_in, x_in, prm), (tau_c, xn, aux))
    sl, tau = run.layout.slices, np.zeros(run.n)
    sizes = {"q": run.n, "qd": run.n, "y": 2}  # the measurement's parts, in the law's order
    ends = np.cumsum([sizes[s] for s in run.law.measures]).tolist()
    m_sl = {s: slice(e - sizes[s], e) for s, e in zip(run.law.measures, ends)}
    image = "y" in run.law.measures
    status, message, done = "ok", "", 0
    for k in range(N):
        if stop is not None and stop.requested:
            status, message = "interrupted", f"stopped at t = {k * run.T:.3f} s"
            break
        t = k * run.T
        col = rec[:, k]  # the sample is written in place, kept only once it checks
        col[sl["t"]], col[sl["q"]], col[sl["qd"]] = t, plant.q, plant.qd
        if "q" in m_sl:
            m_in[m_sl["q"]] = col[sl["q"]]
            if rng is not None:
                m_in[m_sl["q"]] += rng.normal(scale=run.noise_q, size=run.n)
        if "qd" in m_sl:
            m_in[m_sl["qd"]] = col[sl["qd"]]
        if image:  # the true image (a rendered camera would measure it instead)
            col[sl["y"]] = m_in[m_sl["y"]] = plant.image()
        t_in[0], x_in[:] = t, xc
        call()
        np.clip(tau_c, -lim, lim, out=tau)
        col[sl["tau"]], col[sl["ref"]], col[sl["x"]] = tau, aux, xc
        col[sl["sat"]] = float(np.any(np.abs(tau_c) > lim))
        if not (np.isfinite(col).all() and np.isfinite(xn).all()):
            status, message = "non-finite", f"non-finite torque or state at t = {t:.4f} s"
            break
        j, why = divergence(run, rec[:, k:k + 1], k)
        if j is not None:
            status, message = "diverged", why
            break
        plant.step(t, tau)
        xc = xn.copy()
        done = k + 1
    meta = dict(run.meta, space="joint", reference_kind=run.law.reference_kind, law=run.law.name,
                path="per-sample",
                duration=run.duration, T=run.T, n_samples=done,
                torque_limits=[None if not math.isfinite(v) else float(v) for v in lim],
                wall_time_s=time.perf_counter() - t_wall)
    del xp
    return _result(run, rec[:, :done], status, message, meta)


def _result(run, rec, status, message, meta):
    sig = {}
    for name, sl in run.layout.slices.items():
        block = rec[sl]
        sig[name] = block[0] if run.layout[name].shape == () else block.T.copy()
    meta.setdefault("settle", settle_time(run.duration, meta.get("settle")))
    meta["signals"] = {"ref": "law aux (reference)", "x": "law state"}
    state = run.law.state_layout(run.model, run.params)
    meta["state_names"] = list(state.names)
    meta["state_blocks"] = [[b.name, b.size] for b in state.blocks]
    meta["theta_names"] = list(run.model.theta_names)
    if "theta_hat" in state:  # an adaptive law: how far its estimate is from the truth
        sl = state.slices["theta_hat"]
        meta["theta_hat_slice"] = [sl.start, sl.stop]
        meta["theta_true"] = (np.asarray(run.model.theta_nominal, float)
                              * float(meta.get("pi_scale", 1.0))).tolist()
    return Result(sig, meta, status, message)
