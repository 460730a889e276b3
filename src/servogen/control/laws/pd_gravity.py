"""``pd-gravity``: PD control with gravity compensation from the nominal model, any arm.

``tau = -K_p (q - q_d) - K_d (q' - q_d') + g(q, theta)`` (Takegaki and Arimoto 1981; for a
constant ``q_d`` the closed loop is globally asymptotically stable for any ``K_p, K_d > 0``
when ``g`` is exact). ``g(q, theta)`` is ``inverse_dynamics_theta(q, 0, 0, theta)`` of the
generated model, ``theta`` a ``prm`` block (the nominal base parameters by default, or an
identified set). Stateless.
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
    """Gains of ``pd-gravity``."""

    model_config = ConfigDict(extra="forbid")
    K_p: joint.Gain = 100.0  # N m/rad (N/m), per joint or one for all
    K_d: joint.Gain = 20.0   # N m s/rad


def param_layout(model: Model, params: Params, reference: JointSines | FourierSeries) -> Layout:
    """The layout of ``prm``, the run-time parameter vector of the step: ``K_p``, ``K_d`` per joint, the base parameters ``theta`` and the
    joint reference (:func:`servogen.control.laws.joint.pd_param_layout`).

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
    return joint.pd_param_layout(model, params, reference, "position gain", "velocity gain")


def build(model: Model, params: Params, reference: JointSines | FourierSeries) -> ca.Function:
    """The law's step ``step(t, m, x, prm) -> (tau, x_next, aux)`` for ``model``: ``tau = g(q) + K_p (q_d - q) + K_d (q_d' - q')``, stateless;
    ``aux`` the reference ``q_d``.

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
    lay = param_layout(model, params, reference)
    prm, P = lay.symbol("prm")
    t, m, x = joint.step_symbols(2 * n)
    q, qd = joint.split_measurement(m, n)
    q_d, qd_d, _ = joint.joint_reference(t, P)
    g = model.casadi("inverse_dynamics_theta")(q, ca.DM.zeros(n), ca.DM.zeros(n), P["theta"])
    tau = -P["K_p"] * (q - q_d) - P["K_d"] * (qd - qd_d) + g
    return joint.step("pd_gravity", t, m, x, prm, tau, ca.SX(0, 1), q_d)


LAW = Law(
    name="pd-gravity",
    reference="M. Takegaki and S. Arimoto, 'A new feedback method for dynamic control of "
              "manipulators', ASME J. Dyn. Syst. Meas. Control 103(2), 1981: PD + gravity",
    description="PD on the joint error plus the nominal model's gravity; any arm",
    measures=("q", "qd"), reference_kind="joint", robots=joint.ANY_ARM, params=Params,
    param_layout=param_layout, state_layout=joint.no_state, build=build,
    init_state=joint.no_initial_state)
