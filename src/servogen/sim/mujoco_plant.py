"""The true robot as a MuJoCo model: an independent plant for the closed loop.

:class:`MujocoPlant` has the interface of :class:`servogen.sim.rk4_plant.Plant` (``reset``,
``step``, ``q``, ``qd``, ``x``, ``image``) but its dynamics are MuJoCo's, compiled from the
robot *description* by :mod:`servogen.sim.mjcf`; no servogen-generated function is called.
Each control sample the torque is held in ``ctrl`` and MuJoCo takes ``substeps`` steps of
``T / substeps`` (``mj_step``, integrator RK4 by default). ``image()`` is the model
camera (3) applied to the target site's position.

Coulomb friction is one of
- ``"frictionloss"``: MuJoCo's joint ``frictionloss``, a dry-friction constraint solved
  with the dynamics (true sticking up to ``fc``, softened by MuJoCo's ``solreffriction``),
- ``"tanh"``: servogen's plant law ``fc tanh(q'/v_s)``, added to the passive force by
  MuJoCo's ``mjcb_passive`` callback, so it is evaluated at every stage of the
  integrator like servogen's RK4 evaluates it (the callback is process-wide: it is
  installed for the duration of :meth:`MujocoPlant.step` only and the previous one
  restored),
- ``"tanh-held"``: the same law applied as ``qfrc_applied``, evaluated at the start of
  every MuJoCo step and held over it (no callback; first order in the step),
- ``"none"``.

This module knows nothing of the controller or of rendering.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.sim.mjcf import (
    compile_model,
    field_names,
    import_mujoco,
    is_planar,
    physical_vector,
)
from servogen.util.atomic import write_text

if TYPE_CHECKING:
    from servogen.model.loader import Model
    from servogen.sim.camera import Camera
    from servogen.sim.mjcf import Robot
    from servogen.sim.rk4_plant import Plant
    from servogen.sim.specs import Disturbance, PlantSpec

FRICTION = ("frictionloss", "tanh", "tanh-held", "none")


def description_of(model_or_robot: Model | Robot) -> Robot:
    """The robot description of a loaded servogen model (its manifest), or the
    description itself.

    Parameters
    ----------
    model_or_robot : servogen.model.loader.Model or description
        A loaded model or a robot description.

    Returns
    -------
    description or Chain
        The robot.
    """
    man = getattr(model_or_robot, "manifest", None)
    if man is None:  # a description (only a loaded model has a manifest)
        return cast("Robot", model_or_robot)
    from servogen.robots import from_dict

    path = cast("Model", model_or_robot).path
    return from_dict(man["description"], origin=f"{path}/manifest.json")


class MujocoPlant:
    """The true arm simulated by MuJoCo, advanced one control sample at a time.

    Parameters
    ----------
    robot : servogen.model.loader.Model, description or Chain
        A loaded servogen model (its manifest's description is used, not its functions)
        or a robot description.
    camera : servogen.sim.camera.Camera
        The *true* camera (for :meth:`image`; also put in the MJCF as ``camera``, for the
        rendered camera and the viewer).
    pi_true : array_like, optional
        The true physical vector (default: the description's).
    v_s : float
        Smoothing velocity of the ``"tanh"`` friction (rad/s).
    disturbance : callable or None
        ``d(t, q, qd) -> (n,)``, an extra perturbation torque (subtracted like ``tau_p``),
        evaluated at each MuJoCo step.
    T : float
        Control sample time.
    substeps : int
        MuJoCo steps per control sample.
    friction : {"frictionloss", "tanh", "tanh-held", "none"}
        The Coulomb friction model (MuJoCo's own, servogen's ``tanh`` per step or held, none).
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo's integrator.
    marker_radius : float
        Radius of the target marker (m).
    torque_limits : array_like, optional
        Actuator limits (N m); None: none.
    """

    engine = "mujoco"

    def __init__(self, robot: Model | Robot, camera: Camera, pi_true: ArrayLike | None = None,
                 v_s: float = 0.01, disturbance: Disturbance | None = None, T: float = 1e-3,
                 substeps: int = 10, friction: str = "frictionloss", integrator: str = "RK4",
                 marker_radius: float = 0.012, torque_limits: ArrayLike | None = None):
        mujoco = import_mujoco()
        self._mj = mujoco
        self.model = robot if hasattr(robot, "manifest") else None
        self.robot = description_of(robot)
        self.n = self.robot.n
        self.camera = camera
        self.cam = np.asarray(camera.vector(), float)
        self.T = float(T)
        self.substeps = int(substeps)
        if self.substeps < 1:
            raise ValueError(f"substeps = {substeps!r} must be >= 1")
        if friction not in FRICTION:
            raise ValueError(f"friction = {friction!r}; expected one of {list(FRICTION)}")
        self.friction = friction
        self._t0 = 0.0
        self.v_s = float(v_s)
        self.disturbance = disturbance
        self.pi = np.asarray(physical_vector(self.robot) if pi_true is None else pi_true,
                             float).ravel()
        self.mj_model, self.xml = compile_model(
            self.robot, self.pi, camera=camera if is_planar(self.robot) else None,
            friction="frictionloss" if friction == "frictionloss" else "none", timestep=self.T / self.substeps, integrator=integrator,
            marker_radius=marker_radius, torque_limits=torque_limits,
            comment=f"servogen.sim.mjcf: robot {self.robot.name!r}, friction {friction!r}, "
                    f"integrator {integrator}, timestep {self.T / self.substeps:g} s")
        self.mj_data = mujoco.MjData(self.mj_model)
        names = field_names(self.robot)
        self.fc = np.array([self.pi[i * len(names) + names.index("fc")] for i in range(self.n)])
        self._fc_list = [float(v) for v in self.fc]
        self._site = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_SITE, "target")
        self.x = np.zeros(2 * self.n)
        self.plant_step = self.plant_step_sx = None  # never fused with generated code
        self.reset(np.zeros(self.n))

    # ------------------------------------------------------------------ state
    def reset(self, q0: ArrayLike, qd0: ArrayLike | None = None) -> None:
        """Set the state ``x = [q, q']`` (at rest by default).

        Parameters
        ----------
        q0 : array_like
            Joint angles (rad).
        qd0 : array_like, optional
            Joint velocities (default zero).
        """
        mj, d = self._mj, self.mj_data
        mj.mj_resetData(self.mj_model, d)
        d.qpos[:] = q0
        d.qvel[:] = 0.0 if qd0 is None else qd0
        mj.mj_forward(self.mj_model, d)
        self._sync()

    def _sync(self):
        d = self.mj_data
        self.x[: self.n] = d.qpos
        self.x[self.n:] = d.qvel

    @property
    def q(self) -> NDArray[np.float64]:
        """The joint positions (a view of :attr:`x`)."""
        return self.x[: self.n]

    @property
    def qd(self) -> NDArray[np.float64]:
        """The joint velocities (a view of :attr:`x`)."""
        return self.x[self.n:]

    @property
    def target(self) -> NDArray[np.float64]:
        """Position of the target site (m, world frame) at the current state."""
        return self.mj_data.site_xpos[self._site]

    def write_model(self, path: str | Path) -> Path:
        """Write the MJCF of this plant (e.g. ``model.xml`` next to the results).

        Parameters
        ----------
        path : str or pathlib.Path
            The file.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        return write_text(out, self.xml)

    # ------------------------------------------------------------------ measurement
    def image(self, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """The model camera (3) applied to the target site: true image at the state.

        Parameters
        ----------
        out : numpy.ndarray, optional
            Write the image here.

        Returns
        -------
        numpy.ndarray
            The image (px).
        """
        y = self.camera.to_image(self.target[:2])
        if out is not None:
            out[:] = y
            return out
        return y

    # ------------------------------------------------------------------ dynamics
    def tau_p(self, t: float, q: NDArray[np.float64],
              qd: NDArray[np.float64]) -> NDArray[np.float64]:
        """The perturbation torque applied by this plant (``"tanh"`` friction and the
        disturbance); MuJoCo's own ``frictionloss`` is not included.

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
            The torque (N m).
        """
        tanh = self.friction in ("tanh", "tanh-held")
        tp = self.fc * np.tanh(qd * (1.0 / self.v_s)) if tanh else np.zeros(self.n)
        if self.disturbance is not None:
            tp = tp + np.asarray(self.disturbance(t, q, qd), float)
        return tp

    def _passive(self, m, d):
        """``mjcb_passive``: subtract ``tau_p`` at the integrator stage's state."""
        if self.disturbance is not None:
            d.qfrc_passive[:] -= self.tau_p(self._t0 + d.time, d.qpos, d.qvel)
            return
        f, qv, fc, vs = d.qfrc_passive, d.qvel, self._fc_list, self.v_s
        for i in range(len(fc)):  # plain floats: cheaper than NumPy for a few joints
            f[i] -= fc[i] * math.tanh(qv[i] * (1.0 / vs))

    def step(self, t: float, tau: ArrayLike) -> NDArray[np.float64]:
        """Advance from ``t`` to ``t + T`` under the zero-order-held ``tau``.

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
        mj, m, d = self._mj, self.mj_model, self.mj_data
        d.ctrl[:] = tau
        if self.friction == "tanh-held":
            h = self.T / self.substeps
            for i in range(self.substeps):
                d.qfrc_applied[:] = -self.tau_p(t + i * h, d.qpos, d.qvel)
                mj.mj_step(m, d)
        elif self.friction == "tanh" or self.disturbance is not None:
            self._t0 = t - d.time
            previous = mj.get_mjcb_passive()
            mj.set_mjcb_passive(self._passive)
            try:
                mj.mj_step(m, d, self.substeps)
            finally:
                mj.set_mjcb_passive(previous)
        else:
            mj.mj_step(m, d, self.substeps)
        mj.mj_kinematics(m, d)  # positions (site, camera view) at the new state
        self._sync()
        return self.x


def run_open_loop(plant: MujocoPlant | Plant, q0: ArrayLike, taus: ArrayLike) -> NDArray[np.float64]:
    """States of ``plant`` from rest at ``q0`` under the torque samples ``taus``
    (``(N, n)``, each held for one sample): ``(N + 1, 2n)``.

    Parameters
    ----------
    plant : MujocoPlant or servogen.sim.rk4_plant.Plant
        The plant.
    q0 : array_like
        The start (rad).
    taus : array_like
        ``(N, n)`` torques.

    Returns
    -------
    numpy.ndarray
        ``(N + 1, 2n)`` states.
    """
    taus = np.asarray(taus, float)
    plant.reset(np.asarray(q0, float))
    X = np.zeros((len(taus) + 1, 2 * plant.n))
    X[0] = plant.x
    for k, tau in enumerate(taus):
        plant.step(k * plant.T, tau)
        X[k + 1] = plant.x
    return X


PLANT_OPTIONS = ("friction", "mujoco_integrator", "marker_radius")


def plant_from_spec(spec: PlantSpec) -> MujocoPlant:
    """The ``[plant] engine = "mujoco"`` factory: a :class:`MujocoPlant` from a plant
    spec (``model, camera, T, substeps, v_s, pi_true, disturbance, integrator, options``).

    ``[plant]`` options: ``friction`` (default ``"frictionloss"``), ``mujoco_integrator``
    (default ``"RK4"``), ``marker_radius`` (m). The scenario's ``integrator`` must stay
    ``"rk4"`` (MuJoCo's own integrators are chosen with ``mujoco_integrator``).

    Parameters
    ----------
    spec : servogen.sim.specs.PlantSpec
        The plant spec.

    Returns
    -------
    MujocoPlant
        The plant.
    """
    from servogen.errors import ScenarioError

    opts = dict(getattr(spec, "options", {}) or {})
    bad = sorted(set(opts) - set(PLANT_OPTIONS))
    if bad:
        raise ScenarioError(f"[plant] engine = 'mujoco': unknown key(s) {bad}; known: "
                            f"{list(PLANT_OPTIONS)}")
    if getattr(spec, "integrator", "rk4") not in ("rk4", None):
        raise ScenarioError(f"integrator = {spec.integrator!r} is servogen's plant's; the MuJoCo "
                            "plant integrates with [plant] mujoco_integrator (RK4, Euler, "
                            "implicit, implicitfast)")
    friction = opts.get("friction", "frictionloss")
    if friction not in FRICTION:
        raise ScenarioError(f"[plant] friction = {friction!r}; expected one of {list(FRICTION)}")
    integ = opts.get("mujoco_integrator", "RK4")
    from servogen.sim.mjcf import INTEGRATORS

    if integ not in INTEGRATORS:
        raise ScenarioError(f"[plant] mujoco_integrator = {integ!r}; expected one of "
                            f"{list(INTEGRATORS)}")
    return MujocoPlant(spec.model, spec.camera, pi_true=spec.pi_true, v_s=spec.v_s,
                       disturbance=spec.disturbance, T=spec.T, substeps=spec.substeps,
                       friction=friction, integrator=integ,
                       marker_radius=float(opts.get("marker_radius", 0.012)))
