"""``kelly-1996``: fixed-camera image-based regulation of a planar arm (Kelly 1996).

``tau = J(q)^T R_phi'^T K_p (y_d - y) - K_v q' + g(q, theta)``: the transpose of the
image Jacobian (without the scale ``alpha_l``, which ``K_p`` absorbs) on the image error,
joint-velocity damping and gravity compensation. ``R_phi'`` is the *nominal* camera
rotation (3); Kelly shows asymptotic stability for any ``K_p, K_v > 0`` when the rotation
error ``|phi - phi'| < pi/2`` — the same window the paper's adaptive law needs (35).
``y_d`` is a constant image point (a ``prm`` block). Stateless.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
from pydantic import BaseModel, ConfigDict, Field

from servogen.control.laws import joint
from servogen.control.laws.base import Law, RobotNeeds
from servogen.layout import Block, Layout

if TYPE_CHECKING:
    from servogen.model.loader import Model


class Params(BaseModel):
    """Gains, the nominal camera rotation and the image target of ``kelly-1996``."""

    model_config = ConfigDict(extra="forbid")
    K_p: joint.Gain = 0.5       # N per px of image error (in the robot plane)
    K_v: joint.Gain = 5.0       # N m s/rad
    phi_nominal: float = Field(default=0.0, allow_inf_nan=False)  # rad, the camera's phi'
    y_d: tuple[float, float] = (265.0, 185.0)                      # px, the target


def param_layout(model: Model, params: Params, reference: object = None) -> Layout:
    """The layout of ``prm``, the run-time parameter vector of the step: the image-error gain ``K_p``, the joint damping ``K_v``, the
    nominal camera rotation ``phi'``, the image target ``y_d`` and the nominal base
    parameters.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : object, optional
        The law's reference.

    Returns
    -------
    servogen.layout.Layout
        The blocks, with their defaults.
    """
    n = int(model.n)
    return Layout((joint.gain_block("K_p", params.K_p, 2, "image-error gain (N/px)"),
                   joint.gain_block("K_v", params.K_v, n, "joint damping"),
                   Block("phi_nominal", (), "nominal camera rotation phi' (rad)",
                         (params.phi_nominal,)),
                   Block("y_d", (2,), "image target (px)", tuple(params.y_d)),
                   joint.theta_block(model)))


def build(model: Model, params: Params, reference: object = None) -> ca.Function:
    """The law's step ``step(t, m, x, prm) -> (tau, x_next, aux)`` for ``model``:
    ``tau = J^T R_phi'^T K_p (y_d - y) - K_v q' + g(q, theta)``, stateless; ``aux`` the
    image target.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : object, optional
        The law's reference.

    Returns
    -------
    casadi.Function
        The step (its repeated subexpressions merged).
    """
    n = int(model.n)
    prm, P = param_layout(model, params, reference).symbol("prm")
    t, m, x = joint.step_symbols(2 * n + 2)
    q, qd, y = m[:n], m[n:2 * n], m[2 * n:]
    phi = P["phi_nominal"]
    R = ca.blockcat([[ca.cos(phi), ca.sin(phi)], [ca.sin(phi), -ca.cos(phi)]])  # (3)
    J = model.casadi("jacobian")(q)
    g = model.casadi("inverse_dynamics_theta")(q, ca.DM.zeros(n), ca.DM.zeros(n), P["theta"])
    tau = ca.mtimes(J.T, ca.mtimes(R.T, P["K_p"] * (P["y_d"] - y))) - P["K_v"] * qd + g
    return joint.step("kelly_1996", t, m, x, prm, tau, ca.SX(0, 1), P["y_d"])


LAW = Law(
    name="kelly-1996",
    reference="R. Kelly, 'Robust asymptotically stable visual servoing of planar robots', "
              "IEEE Trans. Robotics and Automation 12(5), 1996: transpose-Jacobian control "
              "with gravity compensation and joint damping",
    description="fixed-camera image regulation of a planar arm, transpose Jacobian + damping",
    measures=("q", "qd", "y"), reference_kind="image",
    robots=RobotNeeds(n_joints=(2,), planar=True, joint_types=("revolute",)),
    params=Params, param_layout=param_layout, state_layout=joint.no_state,
    build=build, init_state=joint.no_initial_state)
