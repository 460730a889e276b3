"""Evaluating the law, one sample per ``step``: :class:`Controller`.

:class:`Controller` is built from a generated model (``servogen.load(...)``), the
*nominal* camera, :class:`~servogen.control.gains.Gains`,
:class:`~servogen.control.bounds.Bounds`, a trajectory and the sample time ``T``. It
builds the law graph once (:func:`servogen.control.law.law_function`), optionally
compiles it to C (``compile=True``), and evaluates it through CasADi's buffer interface:
``reset(t0, q0, y0)`` initialises the packed state ``x``, ``step(t, q, y) -> tau`` checks
the measurement, evaluates the law and advances ``x``. ``inspect=True`` evaluates the
graph with its inspection output (``controller.last["P"]``, ``["Y_f"]``, ``["G"]``...).

Knows nothing of the mathematics (that is :mod:`servogen.control.law`), of plants or
simulation; never imports SymPy or ``servogen.derive``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.codegen.buffers import bind_buffer
from servogen.control.bounds import Bounds
from servogen.control.gains import Gains
from servogen.control.law import initial_state, inspect_slices, law_function
from servogen.control.singularity import arm_geometry, check_configuration
from servogen.control.state import (
    ControllerConfig,
    ControllerState,
    camera_vector,
    state_layout,
)
from servogen.errors import BoundsError, NonFiniteMeasurementError

if TYPE_CHECKING:
    from servogen.control.state import _HasVector
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model


def check_finite(v: Sequence[float] | np.ndarray, name: str, sample: int, t: float) -> None:
    """Raise :class:`NonFiniteMeasurementError` unless every value of ``v`` is finite.

    Parameters
    ----------
    v : array_like
        The values.
    name : str
        What they are (``"q"``, ``"y"``).
    sample : int
        The sample, for the message.
    t : float
        Its time (s).

    Raises
    ------
    NonFiniteMeasurementError
        A NaN or an infinity.
    """
    for x in v:
        if not math.isfinite(x):
            raise NonFiniteMeasurementError(
                f"measurement {name} = {np.asarray(v).tolist()} is not finite at sample "
                f"{sample} (t = {t:.6g} s)", index=sample, t=t, signal=name)


class Controller:
    """Adaptive (or non-adaptive) IBVS controller with velocity observer.

    Parameters
    ----------
    model : servogen model
        From ``servogen.load(...)``; needs ``jacobian``, ``regressor_y``,
        ``momentum_regressor_y``, ``regressor_n_y``.
    camera : Camera or sequence of 8
        The *nominal* camera (layout ``servogen.camera_layout.CAMERA_NAMES``).
    trajectory : servogen.control.trajectories.Trajectory
        The desired image trajectory.
    gains : Gains
        Optional (the paper's defaults).
    bounds : Bounds, optional (default from ``model.theta_nominal``; the non-adaptive
        law needs none)
    T : float
        Sample time (s).
    theta_hat0 : array_like
        Optional; default ``theta_hat0_factor * model.theta_nominal``.
    theta_hat0_factor : float
        Default 0.5.
    adaptive : bool
        False for the non-adaptive law (30).
    theta_update
        {"implicit", "explicit"}; "explicit" only to show why §8 is needed.
    singular_tol : float, a configuration with ``|det J| / (l1 r) = |sin(q2 + delta)| <
        singular_tol`` is an error (:mod:`servogen.control.singularity`)
    compile : bool, generate C for the law and compile it (the parametric law of
        :mod:`servogen.control.parametric`: one library, loaded once per process, for
        every configuration of a model and law; not with ``inspect``, which evaluates the
        graph with its extra output interpreted)
    build_dir
        Folder for the compiled law (default: the model's build folder).
    inspect : bool
        Evaluate the law with its inspection output (see :attr:`last`).
    lazy : bool, build the interpreted law graph only when first needed (a loop that
        evaluates the law elsewhere, the fused loop, never needs it)

    Attributes
    ----------
    function : casadi.Function
        The law graph (SX), for composing larger graphs.
    x : ndarray
        The packed state (controller state, then the trajectory's).
    tau : ndarray
        The last torque (the evaluation writes into it).
    sample : int
        Index of the next sample.
    """

    def __init__(self, model: Model, camera: _HasVector | ArrayLike, trajectory: Trajectory,
                 gains: Gains | None = None, bounds: Bounds | None = None, T: float = 1e-3,
                 theta_hat0: ArrayLike | None = None, theta_hat0_factor: float = 0.5,
                 adaptive: bool = True, theta_update: str = "implicit",
                 singular_tol: float = 0.02, compile: bool = False,
                 build_dir: Path | str | None = None, inspect: bool = False,
                 lazy: bool = False) -> None:
        p = int(model.n_theta)
        if bounds is None and adaptive:
            bounds = Bounds.from_nominal(model.theta_nominal, names=tuple(model.theta_names))
        if theta_hat0 is None:
            theta_hat0 = theta_hat0_factor * np.asarray(model.theta_nominal, float)
        self.config = ControllerConfig(
            camera=tuple(camera_vector(camera).tolist()),  # the config takes 8 floats
            gains=Gains() if gains is None else gains, bounds=bounds, T=T,
            theta_hat0=tuple(np.ravel(theta_hat0)), adaptive=adaptive,
            theta_update=theta_update, singular_tol=singular_tol)
        if self.config.p != p:
            raise BoundsError(f"bounds and theta_hat0 have {self.config.p} parameters, the "
                              f"model {model.name} has {p}")
        self.model, self.trajectory, self.p = model, trajectory, p
        self.singular_offset = arm_geometry(model)[2]  # delta of det J = l1 r sin(q2 + delta)
        self._function = None
        self.compile = bool(compile)
        if build_dir is None:
            from servogen.model.loader import build_root

            build_dir = build_root() / "law"
        self.build_dir = build_dir
        self.inspect = bool(inspect)
        self._nxc = state_layout(p).size
        self._sl = state_layout(p).slices
        self._t, self._q, self._y = np.zeros(1), np.zeros(2), np.zeros(2)
        self.x = np.zeros(self._nxc + trajectory.n_state)
        self._xn = np.zeros(self.x.size)
        self.tau = np.zeros(2)
        self._aux = np.zeros(3)
        self.evaluated = None
        self.sample = 0
        self._reset_done = False
        if not lazy or self.inspect or self.compile:
            self._prepare()  # compile errors at construction

    @property
    def function(self) -> Any:
        """The law graph (SX) :func:`~servogen.control.law.law_function`, built on first use."""
        if self._function is None:
            self._function = law_function(self.model, self.config, self.trajectory)
        return self._function

    def _prepare(self) -> None:
        """Build what :meth:`step` evaluates (a loop that evaluates the law elsewhere, the
        fused loop, never needs it)."""
        model, trajectory, p = self.model, self.trajectory, self.p
        if self.inspect:  # the graph with its inspection output (interpreted)
            f = law_function(model, self.config, trajectory, inspect=True, name="law_inspect")
            self._info_slices = inspect_slices(p)
        elif self.compile:  # the parametric law: one library for every configuration
            from servogen.codegen.compile import cached_function
            from servogen.control import parametric

            key = parametric.digest(parametric.law_key(model, self.config, trajectory))
            f = cached_function(key, lambda: parametric.parametric_law(
                model, self.config, trajectory, name="law_p")[0], self.build_dir,
                name=f"law_{model.name}")
            self._prm = parametric.law_parameters(self.config, trajectory)
        else:
            f = self.function
        self.evaluated = f
        outs = [self.tau, self._xn, self._aux]
        if self.inspect:
            self._info = np.zeros(f.nnz_out(3))
            outs.append(self._info)
        ins: tuple[np.ndarray, ...] = (self._t, self._q, self._y, self.x)
        if f.n_in() > 4:
            ins += (self._prm,)
        self._buf, self._trig = bind_buffer(f, ins, outs)

    # ------------------------------------------------------------------ configuration views
    @property
    def T(self) -> float:
        """Sample time (s)."""
        return self.config.T

    @property
    def gains(self) -> Gains:
        """The gains."""
        return self.config.gains

    @property
    def bounds(self) -> Bounds | None:
        """The bounds (None: the non-adaptive law)."""
        return self.config.bounds

    @property
    def singular_tol(self) -> float:
        """The smallest ``|det J| / (l1 r)`` allowed."""
        return self.config.singular_tol

    @property
    def adaptive(self) -> bool:
        """False for the non-adaptive law (30)."""
        return self.config.adaptive

    # ------------------------------------------------------------------ reset, step
    def reset(self, t0: float, q0: ArrayLike, y0: ArrayLike) -> None:
        """Initialise the state at ``t0`` from the measured ``q0`` (robot at rest) and ``y0``.

        Parameters
        ----------
        t0 : float
            The start time (s).
        q0 : array_like
            The measured joint angles (rad).
        y0 : array_like
            The measured image (px).
        """
        q0 = np.asarray(q0, float)
        y0 = np.asarray(y0, float)
        check_finite(q0, "q", 0, t0)
        check_finite(y0, "y", 0, t0)
        check_configuration(q0, 0, t0, self.config.singular_tol, self.singular_offset)
        traj = self.trajectory
        self.x[:] = initial_state(self.config, traj, t0, y0)
        self._aux[:] = (*traj(t0)[0], 0.0)
        self.sample = 0
        self._reset_done = True

    def step(self, t: float, q: Sequence[float] | np.ndarray,
             y: Sequence[float] | np.ndarray) -> np.ndarray:
        """Controller output ``tau_k`` for the sample ``(t_k, q_k, y_k)``; advances the state.

        Returns the internal ``tau`` array (copy it to keep it).

        Parameters
        ----------
        t : float
            The sample's time (s).
        q : array_like
            The measured joint angles (rad).
        y : array_like
            The measured image (px).

        Returns
        -------
        numpy.ndarray
            ``tau_k`` (N m).
        """
        if not self._reset_done:
            raise RuntimeError("Controller.step called before reset(t0, q0, y0)")
        k = self.sample
        q0_, q1_ = float(q[0]), float(q[1])
        if not (math.isfinite(q0_) and math.isfinite(q1_)):
            check_finite(q, "q", k, t)
        if not (math.isfinite(y[0]) and math.isfinite(y[1])):
            check_finite(y, "y", k, t)
        if abs(math.sin(q1_ + self.singular_offset)) < self.config.singular_tol:
            check_configuration(q, k, t, self.config.singular_tol, self.singular_offset)
        self._t[0] = t
        self._q[0], self._q[1] = q0_, q1_
        self._y[:] = y
        if self.evaluated is None:
            self._prepare()
        self._trig()
        self.x[:] = self._xn
        self.sample = k + 1
        return self.tau

    def set_state(self, x: ArrayLike, sample: int, tau: ArrayLike | None = None,
                  aux: ArrayLike | None = None) -> None:
        """Put the packed state ``x`` (and the last ``tau``, ``aux = [y_d, zeta_1]``) back,
        as after ``sample`` steps: how a loop that evaluated the law elsewhere (the fused
        loop) hands the controller its state.

        Parameters
        ----------
        x : array_like
            The packed state.
        sample : int
            The number of samples done.
        tau : array_like, optional
            The last torque.
        aux : array_like, optional
            The last ``[y_d, zeta_1]``.
        """
        self.x[:] = x
        self.sample = int(sample)
        if tau is not None:
            self.tau[:] = tau
        if aux is not None:
            self._aux[:] = aux

    # ------------------------------------------------------------------ views
    @property
    def slices(self) -> dict[str, slice]:
        """Name -> slice of each controller state in :attr:`x`."""
        return dict(self._sl)

    @property
    def state(self) -> ControllerState:
        """The current state as a :class:`ControllerState` (a copy)."""
        return ControllerState.unpack(self.x[: self._nxc], self.p)

    @property
    def y_hat(self) -> np.ndarray:
        """Observer estimate ``y_hat`` at the next sample (the current state)."""
        return self.x[self._sl["y_hat"]]

    @property
    def theta_hat(self) -> np.ndarray:
        """The parameter estimate at the next sample (a view of :attr:`x`)."""
        return self.x[self._sl["theta_hat"]]

    @property
    def sigma(self) -> np.ndarray:
        """The integral sliding state (22) at the next sample (a view of :attr:`x`)."""
        return self.x[self._sl["sigma"]]

    @property
    def y_d(self) -> np.ndarray:
        """``y_d`` of the last step."""
        return self._aux[:2]

    @property
    def zeta_1(self) -> float:
        """``zeta_1`` (48) of the last step."""
        return float(self._aux[2])

    @property
    def last(self) -> dict[str, Any]:
        """The intermediates of the last step (``inspect=True`` only): a dict of new arrays
        ``z, s_d, yhat_d, yo_d, s, s1, sigma_d, yr_d, yr_dd, s_o, F_c, Y_a, Y_f, P, YaTso,
        G, f_b, lmin, zeta_1`` (docs/runtime.md)."""
        if not self.inspect:
            raise RuntimeError("Controller.last needs Controller(..., inspect=True)")
        out = {}
        for key, (sl, shape) in self._info_slices.items():
            v = self._info[sl]
            out[key] = float(v[0]) if not shape else v.reshape(shape, order="F").copy()
        return out
