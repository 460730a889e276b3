"""The fused closed loop: ``chunk`` control periods per call of one generated function.

:func:`fused_function` composes one period — the true image of the plant state, the law
(:attr:`Controller.function <servogen.control.controller.Controller.function>`, the same
graph the per-sample loop evaluates) and the plant's RK4 substeps under the held torque —
and chains ``chunk`` of them with ``casadi.Function.mapaccum``; :func:`run_fused` runs it
chunk by chunk (holding one chunk's outputs, recording every ``record_every``-th sample),
compiled to C when asked. Same samples, checks, messages and :class:`Result` as the
per-sample loop (:mod:`servogen.sim.loop`), to rounding. Knows nothing of scenarios.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.codegen.buffers import bind_buffer
from servogen.codegen.c_code import renamed
from servogen.codegen.driver import CompiledLoop, driver_c
from servogen.control.singularity import check_configuration, singularity_measure
from servogen.errors import NonFiniteError, ServogenError
from servogen.sim.loop import (
    begin,
    diverged_image,
    end_of_run,
    interrupted,
    new_recorder,
    progress_bar,
    result_maker,
)
from servogen.sim.record import record_layout
from servogen.util.process_caches import process_cache

if TYPE_CHECKING:
    from servogen.control.controller import Controller
    from servogen.sim.camera import Measurement
    from servogen.sim.result import Result
    from servogen.sim.rk4_plant import Plant
    from servogen.sim.specs import SimPlant
    from servogen.util.interrupt import StopRequest


def fused_eligible(plant: SimPlant, measurement: Measurement) -> bool:
    """True when the loop can run fused: the generated RK4 ``plant_step`` (no
    disturbance function) and a measurement that is the true image plus noise
    (``measurement.additive``), possibly held between frames and delayed
    (:func:`held_frames`: a frame rate, a latency; not rounded).

    Parameters
    ----------
    plant : servogen.sim.specs.SimPlant
        The plant.
    measurement : servogen.sim.camera.Measurement
        The measurement.

    Returns
    -------
    bool
        Whether :func:`run_fused` can run them.
    """
    return (getattr(plant, "plant_step_sx", None) is not None
            and (bool(getattr(measurement, "additive", False))
                 or held_frames(measurement) is not None))


def held_frames(measurement: Measurement) -> Measurement | None:
    """``measurement`` when it is a :class:`~servogen.sim.camera.Measurement` with a frame
    rate or a latency and no rounding (its :meth:`~servogen.sim.camera.Measurement.
    frame_samples` give ``(every, delay)`` in samples), None otherwise.

    Parameters
    ----------
    measurement : servogen.sim.camera.Measurement
        The measurement.

    Returns
    -------
    servogen.sim.camera.Measurement or None
        ``measurement``, or None.
    """
    if not hasattr(measurement, "frame_rate") or getattr(measurement, "quantize", True):
        return None
    if measurement.frame_rate is None and not measurement.latency:
        return None
    return measurement


def ring_size(every: int, delay: int) -> int:
    """Frames the fused loop keeps: a power of two >= ``delay // every + 2`` (the frames
    alive at once), so that runs with similar frame rates and latencies share a library.

    Parameters
    ----------
    every : int
        Samples per frame.
    delay : int
        The latency in samples.

    Returns
    -------
    int
        The ring's size.
    """
    need = delay // every + 2
    return 1 << (need - 1).bit_length()


def fused_parameters(controller: Controller, plant: Plant,
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(prm, pp)``: the values of the fused function's parameter inputs: the law's
    (:func:`servogen.control.parametric.law_parameters`) and the plant's ``[pi, fc,
    camera]`` (true parameters, Coulomb coefficients, true camera).

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant.

    Returns
    -------
    tuple of numpy.ndarray
        ``(prm, pp)``.
    """
    from servogen.control.parametric import law_parameters

    prm = law_parameters(controller.config, controller.trajectory)
    pp = np.concatenate([plant.pi, plant.fc, plant.cam]).astype(float)
    return prm, pp


def structure_key(controller: Controller, plant: Plant, chunk: int, ring: int = 0) -> str:
    """What the fused function's code depends on once every per-run value is an input:
    the law's (:func:`servogen.control.parametric.law_key`: model, adaptive, theta
    update, trajectory kind), the plant's integration (``T``, substeps, ``v_s``), the
    chunk size, the flags and this module's code. Runs with equal keys share one graph
    and one compiled library.

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant.
    chunk : int
        Periods per call.
    ring : int
        Frame slots (0: no frame rate or latency).

    Returns
    -------
    str
        A digest.
    """
    from servogen.control.parametric import digest, law_key, source_hash

    d = law_key(plant.model, controller.config, controller.trajectory)
    d.update(n=plant.n, nx=int(controller.x.size), T=repr(float(plant.T)),
             substeps=int(plant.substeps), v_s=repr(float(plant.v_s)), chunk=int(chunk),
             ring=int(ring), flags=list(FLAGS), fused=source_hash())
    return digest(d)


FLAGS = ("-O3",)
"""C compiler flags of the fused library (portable: no ``-march=native``, no fast-math)."""

_GRAPHS = process_cache("sim.fused.graphs")
"""structure key -> the fused graph (built once per process)."""


def fused_function(controller: Controller, plant: Plant, chunk: int = 1000,
                   ring: int = 0) -> ca.Function:
    """``periods(xc, xp, t[1 x chunk], noise[2 x chunk], prm, pp) -> (XC, XP, REC)``:
    ``chunk`` control periods.

    The law reads the true image of the plant state plus ``noise`` (the measurement's
    pixel noise of each sample). ``XC``, ``XP`` are the controller and plant states after
    each period, ``REC`` the recorded signals at each sample (in the recorder's layout,
    :func:`servogen.sim.record.record_layout`).
    Every per-run value is an input (values: :func:`fused_parameters`): ``prm`` the law's
    (gains incl. ``Gamma``, bounds, nominal camera, trajectory), ``pp`` the plant's true
    parameters and camera; the graph is built once per :func:`structure_key` and cached.

    With ``ring > 0`` (a frame rate or a latency, :func:`ring_size`) the function is
    ``periods(xc, xp, frames, t, noise, sched, prm, pp) -> (XC, XP, FRAMES, REC)``:
    ``frames`` (``2 x ring``) holds the last frames, ``sched`` (``3 x chunk``) says per
    sample whether a frame is captured (1/0), its slot and the slot the law reads (the
    frame of ``(k - delay) // every``), ``noise`` is added at capture: the camera of
    :class:`~servogen.sim.camera.Measurement`, sample for sample.

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant.
    chunk : int
        Periods per call.
    ring : int
        Frame slots (0: no frame rate or latency).

    Returns
    -------
    casadi.Function
        ``periods``.
    """
    key = structure_key(controller, plant, chunk, ring)
    if key not in _GRAPHS:
        _GRAPHS[key] = _repeat(period_function(controller, plant, ring), chunk, ring)
    return _GRAPHS[key]


def period_function(controller: Controller, plant: Plant, ring: int = 0) -> ca.Function:
    """One control period, ``period(xc, xp, t, noise, prm, pp) -> (xc+, xp+, rec)`` (with
    ``ring``: ``frames`` after ``xp`` and ``sched`` after ``noise``, ``frames+`` after
    ``xp+``): what :func:`fused_function` repeats, and what the compiled loop calls.
    Built once per process and structure (the key of a chunk of 0).

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant.
    ring : int
        Frame slots (0: no frame rate or latency).

    Returns
    -------
    casadi.Function
        ``period``.
    """
    key = structure_key(controller, plant, 0, ring)
    if key not in _GRAPHS:
        _GRAPHS[key] = _build_fused(controller, plant, ring)
    return _GRAPHS[key]


def _build_fused(controller, plant, ring=0):
    """The fused period's SX graph: the true image, the measurement, the parametric law
    and the plant's RK4 step (see :func:`period_function`)."""
    from servogen.control.parametric import parametric_law

    law, n_prm = parametric_law(controller.model, controller.config, controller.trajectory)
    prm = ca.SX.sym("prm", n_prm)
    ps = plant.plant_step_sx
    n, n_pi = plant.n, plant.model.n_pi
    pp = ca.SX.sym("pp", n_pi + n + 8)
    pi, fc, cam = pp[:n_pi], pp[n_pi:n_pi + n], pp[n_pi + n:]
    xc = ca.SX.sym("xc", law.nnz_in(3))
    xp = ca.SX.sym("xp", 2 * n)
    t = ca.SX.sym("t")
    nz = ca.SX.sym("noise", 2)
    q = xp[:n]
    y = plant.model.casadi("image")(q, cam)
    if ring:  # capture into a slot, read the (delayed, held) frame of another
        fr = ca.SX.sym("frames", 2, ring)
        sched = ca.SX.sym("sched", 3)
        new = y + nz
        cols = [ca.if_else(sched[0] * (sched[1] == i), new, fr[:, i]) for i in range(ring)]
        fr_n = ca.horzcat(*cols)
        y_meas = sum(ca.if_else(sched[2] == i, cols[i], ca.SX.zeros(2)) for i in range(ring))
    else:
        y_meas = y + nz
    tau, xc_n, aux = law(t, q, y_meas, xc, prm)
    xp_n = ps(xp, tau, pi, fc)
    sl = controller.slices
    rec = ca.vertcat(t, xp, y, y_meas, xc[sl["y_hat"]], xc[sl["theta_hat"]], xc[sl["sigma"]],
                     tau, aux)  # record_layout's order: aux is (y_d, zeta_1)
    if ring:
        return ca.Function("period", [xc, xp, ca.vec(fr), t, nz, sched, prm, pp],
                           [xc_n, xp_n, ca.vec(fr_n), rec])
    return ca.Function("period", [xc, xp, t, nz, prm, pp], [xc_n, xp_n, rec])


def _repeat(period, chunk, ring):
    """CasADi's ``mapaccum`` of ``period`` over ``chunk`` periods, the per-run values
    repeated per period: the interpreted fused loop."""
    n_acc = 3 if ring else 2
    acc = period.mapaccum(f"periods_{chunk}", chunk, n_acc)
    ins = [ca.MX.sym(period.name_in(i), period.nnz_in(i), 1 if i < n_acc else chunk)
           for i in range(period.n_in() - 2)]
    ins += [ca.MX.sym(nm, period.nnz_in(i)) for i, nm in
            ((period.n_in() - 2, "prm"), (period.n_in() - 1, "pp"))]
    outs = acc(*ins[:-2], ca.repmat(ins[-2], 1, chunk), ca.repmat(ins[-1], 1, chunk))
    names_in = ["xc", "xp", "frames", "t", "noise", "sched", "prm", "pp"] if ring else \
        ["xc", "xp", "t", "noise", "prm", "pp"]
    names_out = ["XC", "XP", "FRAMES", "REC"] if ring else ["XC", "XP", "REC"]
    return ca.Function(f"periods_{chunk}_ring{ring}" if ring else f"periods_{chunk}", ins, outs,
                       names_in, names_out)


def image_function(plant: Plant, name: str = "image") -> ca.Function:
    """The true-image function ``(q, cam) -> y`` of the fused graph, named ``name``.

    Parameters
    ----------
    plant : servogen.sim.rk4_plant.Plant
        The plant (its model).
    name : str
        The function's name.

    Returns
    -------
    casadi.Function
        ``image``, renamed.
    """
    return renamed(plant.model.casadi("image"), name)


def _bind_casadi(F, args, outs):
    """``F``'s buffer bound to ``args`` and ``outs``; returns ``call(m)``, which runs the whole chunk."""
    buf, trig = bind_buffer(F, [a.reshape(-1) for a in args], [a.reshape(-1) for a in outs])

    def call(m, buf=buf):  # holds the buffer, which the trigger alone does not keep alive
        trig()                # (always the whole chunk: the graph's size is fixed)
    return call


def compiled_fused(controller: Controller, plant: Plant, chunk: int, build_dir: str | Path,
                   ring: int = 0) -> tuple[CompiledLoop, ca.Function]:
    """The fused loop compiled to C in ``build_dir/fused`` (:func:`period_function` and
    :func:`driver_c`), loaded once per process
    (:func:`servogen.codegen.compile.cached_library` keyed by :func:`structure_key`: a
    library built before, by any process, loads without building the graph or C), and
    the true image compiled beside it: ``(loop, image)``. The start's image comes from
    that ``image``, so that it equals, bit for bit, the loop's image of the same state
    (the observer starts with ``z = 0`` and ``s_1 = 0`` exactly, (17), (25)).

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant.
    chunk : int
        Periods per call.
    build_dir : str or pathlib.Path
        Where to build.
    ring : int
        Frame slots (0: no frame rate or latency).

    Returns
    -------
    tuple of (CompiledLoop, casadi.Function)
        ``(loop, image)``: a :class:`~servogen.codegen.driver.CompiledLoop` and a
        ``casadi.Function``.
    """
    from servogen.codegen.compile import cached_library

    name = f"fused_{getattr(plant.model, 'name', 'robot')}"
    n_in, n_out = (8, 4) if ring else (6, 3)

    def build():
        return renamed(period_function(controller, plant, ring), f"{name}_period")

    def load(lib, names):
        return CompiledLoop(lib, name, n_in, n_out), ca.external(names[1], lib)

    return cached_library(structure_key(controller, plant, chunk, ring), build,
                          Path(build_dir) / "fused", name, load, flags=FLAGS,
                          also=lambda: [image_function(plant, f"{name}_image")],
                          extra_c=lambda f: driver_c(f, name))


def run_fused(controller: Controller, plant: Plant, measurement: Measurement, q0: ArrayLike,
              duration: float, T: float, t0: float = 0.0, progress: bool | None = None,
              y_bound: float = 1e4, meta: Mapping[str, Any] | None = None,
              desc: str = "simulate", chunk: int = 1000, compile: bool = False,
              build_dir: str | Path | None = None, record_every: int = 1,
              settle: float | None = None, stop: StopRequest | None = None) -> Result:
    """:func:`servogen.sim.loop.run_closed_loop` evaluating ``chunk`` samples per call of
    :func:`fused_function` (compiled to C into ``build_dir/fused`` with ``compile``;
    ``build_dir`` None: ``sim`` in the per-user cache).

    Only one chunk of states and records is held at a time: the
    :class:`~servogen.sim.record.Recorder` keeps every ``record_every``-th sample and
    checks every one. The divergence checks run on each chunk afterwards, in sample
    order, and the run is cut at the first failing sample; ``stop`` is checked between
    chunks.

    Parameters
    ----------
    controller : servogen.control.controller.Controller
        The controller.
    plant : servogen.sim.rk4_plant.Plant
        The plant (with its generated RK4 ``plant_step``: :func:`fused_eligible`).
    measurement : servogen.sim.camera.Measurement
        The measurement (additive, or holding frames: :func:`fused_eligible`).
    q0 : array_like
        The start (rad), at rest.
    duration : float
        The run's length (s).
    T : float
        The control period (s).
    t0 : float
        The start time (s).
    progress : bool or None
        As for :func:`servogen.sim.loop.run_closed_loop`.
    y_bound : float
        As for :func:`servogen.sim.loop.run_closed_loop`.
    meta : dict, optional
        The run's description, kept in the result.
    desc : str
        The progress bar's label.
    chunk : int
        Control periods per call.
    compile : bool
        Compile the loop to C.
    build_dir : str or pathlib.Path, optional
        Where to build.
    record_every : int
        As for :func:`servogen.sim.loop.run_closed_loop`.
    settle : float or None
        As for :func:`servogen.sim.loop.run_closed_loop`.
    stop : servogen.util.interrupt.StopRequest or None
        As for :func:`servogen.sim.loop.run_closed_loop`.

    Returns
    -------
    servogen.sim.result.Result
        The run.
    """
    N = int(round(duration / T))
    n, p = plant.n, controller.p
    sl, nr = record_layout(n, p)
    q_sl, qd_sl, y_sl = sl["q"], sl["qd"], sl["y"]
    assert isinstance(q_sl, slice) and isinstance(qd_sl, slice) and isinstance(y_sl, slice)
    x_sl = slice(q_sl.start, qd_sl.stop)  # the plant state, [q, qd]
    held = None if getattr(measurement, "additive", False) else held_frames(measurement)
    ring = ring_size(*held.frame_samples(T)) if held is not None else 0
    F: CompiledLoop | ca.Function
    if compile:
        if build_dir is None:
            from servogen.model.loader import build_root

            build_dir = build_root() / "sim"
        F, image = compiled_fused(controller, plant, chunk, build_dir, ring)
    else:
        F, image = fused_function(controller, plant, chunk, ring), image_function(plant)
    prm, pp = fused_parameters(controller, plant)
    nxc = controller.x.size
    xc_in, xp_in, tt = np.zeros(nxc), np.zeros(2 * n), np.zeros(chunk)
    noise = np.zeros((chunk, 2))  # column-major 2 x chunk: row j is sample j's noise
    XC, XP = np.zeros((chunk, nxc)), np.zeros((chunk, 2 * n))
    # the record signal-major (the recorder's blocks): the compiled loop writes it so,
    # CasADi's mapaccum sample-major (REC), copied over after each chunk
    RT = np.zeros((nr, chunk))
    REC = RT if compile else np.zeros((chunk, nr))
    iy, iq = y_sl.start, q_sl.start
    fr_in, FR = np.zeros(2 * ring), np.zeros((chunk, 2 * ring))
    sched = np.zeros((chunk, 3))
    args = (xc_in, xp_in, fr_in, tt, noise, sched, prm, pp) if ring else \
        (xc_in, xp_in, tt, noise, prm, pp)
    outs = (XC, XP, FR, REC) if ring else (XC, XP, REC)
    trig = F.bind(args, outs, chunk) if isinstance(F, CompiledLoop) else _bind_casadi(F, args, outs)
    rec = new_recorder(N, n, controller, record_every, settle, duration, chunk)
    center = plant.cam[6:8]
    tol, delta = controller.singular_tol, controller.singular_offset
    status, message, error = "ok", "", None
    bar = progress_bar(progress, N + 1, desc)
    finish = result_maker(rec, meta, duration, T, controller.bounds)
    k = -1
    ks = np.arange(chunk, dtype=float)
    draw = getattr(measurement, "noise", None)

    def settle_state(xc, xp, last, steps):
        plant.x[:] = xp
        if last is None:
            controller.set_state(xc, steps)
        else:
            controller.set_state(xc, steps, tau=last[sl["tau"]], aux=last[nr - 3:])

    try:
        # the start's image as the loop computes it (its C math or the SX interpreter's)
        begin(controller, plant, measurement, q0, T, N, t0,
              image=lambda q: np.asarray(image(q, plant.cam), float).ravel())
        xc_in[:] = controller.x
        xp_in[:] = plant.x
        k0 = 0
        m = 0
        while k0 <= N:
            if k0 and stop is not None and stop.requested:
                break
            m = min(chunk, N + 1 - k0)
            np.multiply(ks + k0, T, out=tt)
            tt += t0
            if held is not None:  # ring > 0
                held.schedule(k0, m, noise, sched, ring)
            elif draw is not None:
                draw(k0, m, noise[:m])
            trig(m)
            r = RT[:, :m]
            if REC is not RT:
                np.copyto(r, REC[:m].T)  # signal-major: the checks and the record reduce rows
            # the per-sample loop's checks, in its order (the finiteness ones on the whole
            # chunk first: a sum is finite when every term is)
            dy0, dy1 = r[iy] - center[0], r[iy + 1] - center[1]
            bad_y = ~(dy0 * dy0 + dy1 * dy1 <= y_bound * y_bound)
            bad_s = np.asarray(singularity_measure(r[iq + 1], delta) < tol)  # (an array: q2's)
            bad = bad_y | bad_s
            last_x = m - 1 if k0 + m - 1 == N else m  # no plant step after the last sample
            if bad.any() or not (np.isfinite(r[sl["tau"]].sum())
                                 and np.isfinite(XP[:last_x].sum())):
                bad_tau = ~np.all(np.isfinite(r[sl["tau"]]), axis=0)
                bad_x = ~np.all(np.isfinite(XP[:m]), axis=1)
                bad_x[last_x:] = False
                bad |= bad_tau | bad_x
            if bad.any():
                j = int(np.argmax(bad))
                k = k0 + j
                t = float(tt[j])
                rec.add_block(r, j)
                prev_c = XC[j - 1] if j else xc_in
                prev_p = XP[j - 1] if j else xp_in
                if bad_y[j]:
                    settle_state(prev_c, prev_p, None, k)
                    raise diverged_image(k, t, r[sl["y"], j].tolist(), y_bound)
                if bad_s[j]:
                    settle_state(prev_c, prev_p, None, k)
                    check_configuration(r[sl["q"], j], k, t, tol, delta)
                settle_state(XC[j], prev_p if bad_tau[j] else XP[j], r[:, j], k + 1)
                if bad_tau[j]:
                    raise NonFiniteError(f"non-finite at sample {k} (t = {t:.4f} s): torque "
                                         f"{r[sl['tau'], j].tolist()} is not finite")
                raise NonFiniteError(f"non-finite at sample {k} (t = {t:.4f} s): plant "
                                     f"state {XP[j].tolist()} is not finite")
            rec.add_block(r, m)
            xc_in[:] = XC[m - 1]
            xp_in[:] = XP[m - 1]
            if ring:
                fr_in[:] = FR[m - 1]
            k0 += m
            if bar is not None:
                bar.update(m)
        last = RT[:, m - 1]
        settle_state(xc_in, last[x_sl], last, k0)
        k = k0
        if k < N + 1:
            status, message = interrupted(stop, k, T, t0)
    except ServogenError as e:
        error = e
        status, message = end_of_run(e, k, lambda kk, st, msg, err=e: finish(kk, st, msg, err))
    finally:
        if bar is not None:
            bar.close()
    return finish(k, status, message, error)
