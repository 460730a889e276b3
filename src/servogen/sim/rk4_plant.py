"""The true robot between control samples: its physical parameters, Coulomb friction
``tau_p = fc tanh(q'/v_s)``, an optional bounded disturbance, integrated with RK4
substeps (a generated CasADi ``plant_step``, or plain Python when a disturbance function
is given) or with ``scipy.integrate.solve_ivp``.

The plant knows the true parameters and the true camera; the controller never sees them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.codegen.buffers import bind_buffer
from servogen.errors import ScenarioError
from servogen.util.process_caches import process_cache

if TYPE_CHECKING:
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera
    from servogen.sim.specs import Disturbance


def coulomb_indices(model: Model) -> NDArray[np.intp]:
    """Indices of the Coulomb coefficients ``fc_i`` in the physical vector ``pi``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.

    Returns
    -------
    numpy.ndarray
        One index per joint.
    """
    names = [str(s).lower() for s in getattr(model, "pi_names", ())]
    idx = [i for i, s in enumerate(names) if s.startswith("fc")]
    if len(idx) == model.n:
        return np.array(idx)
    per = model.n_pi // model.n  # planar (m, cx, cy, Izz, fv, fc), spatial 12 with fc last
    return np.array([per * i + per - 1 for i in range(model.n)])


_STEPS = process_cache("sim.rk4_plant.steps", weak=True)
"""model -> {(T, substeps, v_s): plant step} (the entry goes with the model object)."""


def _plant_step(model, T, substeps, v_s):
    """:func:`make_plant_step`, built once per process for a model and integration."""
    try:
        steps = _STEPS.setdefault(model, {})
    except TypeError:  # a model object that cannot be referenced weakly: not cached
        return make_plant_step(model, T, substeps, v_s)
    key = (T, substeps, v_s)
    if key not in steps:
        steps[key] = make_plant_step(model, T, substeps, v_s)
    return steps[key]


def plant_qdd(model: Model, q: Any, qd: Any, tau: Any, theta: Any, fc: Any, v_s: float) -> Any:
    """The plant's ``q''`` under the torque ``tau``: ``forward_dynamics_theta(q, q', tau -
    fc tanh(q' (1/v_s)), theta)``, ``theta = base_parameters(pi)`` of the true parameters.

    The base-parameter form is the same dynamics as ``forward_dynamics(..., pi)`` (the
    dynamics depend on ``pi`` only through ``theta``, ``Y theta = H q'' + C q' + D q' +
    g``) in fewer operations: on the paper's arm 56 per RK4 stage instead of 65, with
    ``theta`` computed once per step. ``q'/v_s`` is ``q' (1/v_s)``: a multiplication, not
    a division, in every stage (every servogen plant computes it so).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (its CasADi functions are used).
    q : casadi.SX or casadi.MX
        Joint angles.
    qd : casadi.SX or casadi.MX
        Joint velocities.
    tau : casadi.SX or casadi.MX
        The applied torque.
    theta : casadi.SX or casadi.MX
        The true base parameters.
    fc : casadi.SX or casadi.MX
        The Coulomb coefficients.
    v_s : float
        The smoothing velocity (rad/s).

    Returns
    -------
    casadi.SX or casadi.MX
        ``q''``.
    """
    fd = model.casadi("forward_dynamics_theta")
    return fd(q, qd, tau - fc * ca.tanh(qd * (1.0 / v_s)), theta)


def make_plant_step(model: Model, T: float, substeps: int, v_s: float) -> ca.Function:
    """CasADi ``plant_step(x, tau, pi, fc) -> x+``: ``substeps`` RK4 steps over ``T``.

    ``x = [q, q']``; ``q'' = forward_dynamics_theta(q, q', tau - fc tanh(q'/v_s), theta)``
    with ``theta = base_parameters(pi)`` (:func:`plant_qdd`), computed once per step.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    T : float
        The control period (s).
    substeps : int
        RK4 steps per period.
    v_s : float
        The Coulomb smoothing velocity (rad/s).

    Returns
    -------
    casadi.Function
        ``plant_step``.
    """
    n, n_th = model.n, model.casadi("base_parameters").nnz_out(0)
    kinds: tuple[Any, ...] = (ca.SX, ca.MX)  # (SX and MX graphs mixed: casadi's stub cannot)
    for sym in kinds:  # an external (compiled) function only takes MX
        x, xs, tau, fc = sym.sym("x", 2 * n), sym.sym("xs", 2 * n), sym.sym("tau", n), sym.sym("fc", n)
        pi, th = sym.sym("pi", model.n_pi), sym.sym("theta", n_th)
        try:
            theta = model.casadi("base_parameters")(pi)
            qdd = plant_qdd(model, xs[:n], xs[n:], tau, th, fc, v_s)
            break
        except Exception:
            if sym is ca.MX:
                raise
    f = ca.Function("plant_rhs", [xs, tau, th, fc], [ca.vertcat(xs[n:], qdd)])
    h = T / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, tau, theta, fc)
        k2 = f(xk + h / 2 * k1, tau, theta, fc)
        k3 = f(xk + h / 2 * k2, tau, theta, fc)
        k4 = f(xk + h * k3, tau, theta, fc)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_step", [x, tau, pi, fc], [ca.densify(xk)], ["x", "tau", "pi", "fc"], ["x_next"])


class Plant:
    """The true arm with Coulomb friction, advanced over one control sample at a time.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``base_parameters``, ``forward_dynamics_theta``, ``image``).
    camera : servogen.sim.camera.Camera or array_like
        The *true* camera (or its vector).
    pi_true : array_like, optional
        The true physical vector (default ``model.pi_nominal``).
    v_s : float
        Coulomb smoothing velocity (rad/s).
    disturbance : callable, optional
        ``d(t, q, qd) -> (n,)``: a bounded extra torque added to ``tau_p`` (forces the
        Python RK4 path).
    T : float
        Control sample time (s).
    substeps : int
        RK4 substeps per sample.
    integrator : {"rk4", "solve_ivp"}
        ``solve_ivp`` uses RK45 with ``rtol`` and ``atol``.
    rtol : float
        The relative tolerance of ``solve_ivp``.
    atol : float
        Its absolute tolerance.
    compile : bool
        Generate C for ``plant_step`` and compile it (gcc -O3) into ``build_dir``.
    build_dir : str or pathlib.Path, optional
        Where (default ``sim/plant`` in the per-user cache,
        :func:`servogen.model.loader.build_root`).
    """

    def __init__(self, model: Model, camera: Camera | ArrayLike, pi_true: ArrayLike | None = None,
                 v_s: float = 0.01, disturbance: Disturbance | None = None, T: float = 1e-3,
                 substeps: int = 10, integrator: str = "rk4", rtol: float = 1e-9,
                 atol: float = 1e-11, compile: bool = False, build_dir: str | Path | None = None):
        self.model = model
        self.camera = camera
        self.n = model.n
        self.pi = np.array(model.pi_nominal if pi_true is None else pi_true, float).ravel()
        if self.pi.size != model.n_pi:
            raise ScenarioError(f"[plant] pi_true has {self.pi.size} values, the model "
                                f"{model.name} needs {model.n_pi} ({', '.join(model.pi_names)})")
        self.fc = np.ascontiguousarray(self.pi[coulomb_indices(model)])
        self.v_s = float(v_s)
        self.disturbance = disturbance
        self.T = float(T)
        self.substeps = int(substeps)
        if self.substeps < 1:
            raise ScenarioError(f"substeps = {substeps!r} must be >= 1")
        if integrator not in ("rk4", "solve_ivp"):
            raise ScenarioError(f"integrator must be 'rk4' or 'solve_ivp', got {integrator!r}")
        self.integrator = integrator
        self.rtol, self.atol = rtol, atol
        self.cam = np.ascontiguousarray(camera.vector() if hasattr(camera, "vector") else camera,
                                        dtype=float)
        self.theta = np.asarray(model.casadi("base_parameters")(self.pi), float).ravel()
        self._fd = model.fast("forward_dynamics_theta")  # plant_qdd's dynamics
        self._fd.inputs[3][:] = self.theta
        self._img = None  # spatial arms have no image-space model: joint-space laws only
        if "image" in model.function_names:
            self._img = model.fast("image")
            self._img.inputs[1][:] = self.cam
        self.x = np.zeros(2 * self.n)
        if integrator == "rk4" and disturbance is None:
            self.plant_step = self.plant_step_sx = _plant_step(model, self.T, self.substeps,
                                                               self.v_s)
            if compile:  # pi and fc are inputs: one library per model and integration
                from servogen.codegen.compile import cached_function
                from servogen.control.parametric import digest, model_hash, source_hash

                key = digest({"model": model_hash(model), "T": repr(self.T),
                              "substeps": self.substeps, "v_s": repr(self.v_s),
                              "source": source_hash()})
                if build_dir is None:
                    from servogen.model.loader import build_root

                    build_dir = build_root() / "sim" / "plant"
                self.plant_step = cached_function(key, lambda: self.plant_step_sx, build_dir,
                                                  name=f"plant_step_{model.name}")
            self._x_in = np.zeros(2 * self.n)
            self._tau_in = np.zeros(self.n)
            self._x_out = np.zeros(2 * self.n)
            self._buf, self._trig = bind_buffer(
                self.plant_step, (self._x_in, self._tau_in, self.pi, self.fc), (self._x_out,))
        else:
            self.plant_step = self.plant_step_sx = None

    def reset(self, q0: ArrayLike, qd0: ArrayLike | None = None) -> None:
        """Set the state ``x = [q, q']`` (at rest by default).

        Parameters
        ----------
        q0 : array_like
            Joint angles (rad).
        qd0 : array_like, optional
            Joint velocities (default zero).
        """
        self.x[: self.n] = q0
        self.x[self.n:] = 0.0 if qd0 is None else qd0

    @property
    def q(self) -> NDArray[np.float64]:
        """The joint positions (a view of :attr:`x`)."""
        return self.x[: self.n]

    @property
    def qd(self) -> NDArray[np.float64]:
        """The joint velocities (a view of :attr:`x`)."""
        return self.x[self.n:]

    def image(self, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """True image of the target at the current state.

        Parameters
        ----------
        out : numpy.ndarray, optional
            Write the image here.

        Returns
        -------
        numpy.ndarray
            The image (px): ``out``, or a new array.
        """
        if self._img is None:
            from servogen.errors import UnsupportedRobotError

            raise UnsupportedRobotError(f"robot {self.model.name!r} has no camera model (the "
                                        "image exists for two-joint planar arms)")
        self._img.inputs[0][:] = self.x[: self.n]
        self._img()
        y = self._img.outputs[0]
        if out is not None:
            out[:] = y
            return out
        return y.copy()

    def tau_p(self, t: float, q: NDArray[np.float64],
              qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Perturbation torque: Coulomb friction plus the disturbance.

        Parameters
        ----------
        t : float
            The time (s).
        q : numpy.ndarray
            Joint angles.
        qd : numpy.ndarray
            Joint velocities.

        Returns
        -------
        numpy.ndarray
            The torque ``tau_p`` (N m).
        """
        tp = self.fc * np.tanh(qd * (1.0 / self.v_s))
        if self.disturbance is not None:
            tp = tp + np.asarray(self.disturbance(t, q, qd), float)
        return tp

    def rhs(self, t: float, x: NDArray[np.float64], tau: ArrayLike) -> NDArray[np.float64]:
        """``x' = [q', q'']`` under the held torque ``tau``.

        Parameters
        ----------
        t : float
            The time (s).
        x : numpy.ndarray
            The state ``[q, q']``.
        tau : array_like
            The held torque.

        Returns
        -------
        numpy.ndarray
            ``x'``.
        """
        n = self.n
        q, qd = x[:n], x[n:]
        fd = self._fd
        fd.inputs[0][:] = q
        fd.inputs[1][:] = qd
        fd.inputs[2][:] = np.subtract(tau, self.tau_p(t, q, qd))
        fd()
        return np.concatenate((qd, fd.outputs[0]))

    def step(self, t: float, tau: ArrayLike) -> NDArray[np.float64]:
        """Advance the state from ``t`` to ``t + T`` under the zero-order-held ``tau``.

        Parameters
        ----------
        t : float
            The sample's time (s).
        tau : array_like
            The torque held over the period.

        Returns
        -------
        numpy.ndarray
            The state ``x`` at ``t + T``.
        """
        if self.plant_step is not None:
            self._x_in[:] = self.x
            self._tau_in[:] = tau
            self._trig()
            self.x[:] = self._x_out
            return self.x
        if self.integrator == "solve_ivp":
            from scipy.integrate import solve_ivp

            tau = np.array(tau, float)
            sol = solve_ivp(lambda tt, xx: self.rhs(tt, xx, tau), (t, t + self.T), self.x,
                            method="RK45", rtol=self.rtol, atol=self.atol)
            self.x[:] = sol.y[:, -1]
            return self.x
        h = self.T / self.substeps
        x = self.x.copy()
        for i in range(self.substeps):
            ti = t + i * h
            k1 = self.rhs(ti, x, tau)
            k2 = self.rhs(ti + h / 2, x + h / 2 * k1, tau)
            k3 = self.rhs(ti + h / 2, x + h / 2 * k2, tau)
            k4 = self.rhs(ti + h, x + h * k3, tau)
            x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.x[:] = x
        return self.x
