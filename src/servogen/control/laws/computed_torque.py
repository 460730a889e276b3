"""``computed-torque``: inverse-dynamics (computed-torque) tracking with the nominal model,
any arm.

``tau = H(q) a + C(q, q') q' + D q' + g(q)``, ``a = q_d'' - K_d (q' - q_d') - K_p (q - q_d)``,
all from the generated ``inverse_dynamics_theta(q, q', a, theta)`` (one call: the
recursive Newton–Euler in the base parameters). With an exact model the error obeys
``e'' + K_d e' + K_p e = 0`` (Spong, Hutchinson, Vidyasagar, *Robot Modeling and Control*,
2006, section 8.3). ``theta`` is a ``prm`` block. Stateless.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
from pydantic import BaseModel, ConfigDict

from servogen.control.laws import joint
from servogen.control.laws.base import Law
from servogen.layout import Layout

if TYPE_CHECKING:
    from servogen.control.trajectories import FourierSeries, JointSines
    from servogen.model.loader import Model


class Params(BaseModel):
    """Gains of ``computed-torque`` (1/s^2 and 1/s: they shape the error dynamics)."""

    model_config = ConfigDict(extra="forbid")
    K_p: joint.Gain = 400.0
    K_d: joint.Gain = 40.0


def param_layout(model: Model, params: Params, reference: JointSines | FourierSeries) -> Layout:
    """The layout of ``prm``, the run-time parameter vector of the step: ``K_p``, ``K_d`` per joint (error stiffness and damping),
    the base parameters ``theta`` and the joint reference.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : servogen.control.trajectories.JointSines or FourierSeries
        The law's joint reference.

    Returns
    -------
    servogen.layout.Layout
        The blocks, with their defaults.
    """
    return joint.pd_param_layout(model, params, reference, "error stiffness (1/s^2)", "error damping (1/s)")


def build(model: Model, params: Params, reference: JointSines | FourierSeries) -> ca.Function:
    """The law's step ``step(t, m, x, prm) -> (tau, x_next, aux)`` for ``model``: ``tau = H(q) (q_d'' + K_d e' + K_p e) + C q' + D q' + g``
    with the nominal model, stateless; ``aux`` the reference ``q_d``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : servogen.control.trajectories.JointSines or FourierSeries
        The law's joint reference.

    Returns
    -------
    casadi.Function
        The step (its repeated subexpressions merged).
    """
    n = int(model.n)
    prm, P = param_layout(model, params, reference).symbol("prm")
    t, m, x = joint.step_symbols(2 * n)
    q, qd = joint.split_measurement(m, n)
    q_d, qd_d, qdd_d = joint.joint_reference(t, P)
    a = qdd_d - P["K_d"] * (qd - qd_d) - P["K_p"] * (q - q_d)
    tau = model.casadi("inverse_dynamics_theta")(q, qd, a, P["theta"])
    return joint.step("computed_torque", t, m, x, prm, tau, ca.SX(0, 1), q_d)


LAW = Law(
    name="computed-torque",
    reference="M. W. Spong, S. Hutchinson, M. Vidyasagar, Robot Modeling and Control, "
              "Wiley 2006, section 8.3: inverse dynamics control",
    description="inverse-dynamics tracking with the nominal model (error e''+K_d e'+K_p e=0)",
    measures=("q", "qd"), reference_kind="joint", robots=joint.ANY_ARM, params=Params,
    param_layout=param_layout, state_layout=joint.no_state, build=build,
    init_state=joint.no_initial_state)
