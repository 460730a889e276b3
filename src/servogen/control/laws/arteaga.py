"""``arteaga-adaptive`` and ``arteaga-nonadaptive``: the paper's image-based law with a
velocity observer (the observer (17)–(20), the controller (21)–(36) and the adaptive law
(44)–(49); the non-adaptive law is (30)).

The graph is :func:`servogen.control.parametric.parametric_law` — the one the simulator's
fused loop, the per-sample :class:`~servogen.control.controller.Controller` and the C
controller export evaluate — so the numbers are today's. Its parameters are
:func:`~servogen.control.parametric.param_fields` (gains, bounds, nominal camera, ``T``,
the circle's centre, radius and rate). The law measures ``q`` and ``y`` and never the joint
velocities; it needs a two-joint planar arm with revolute joints (the image-space model
exists only for those).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import casadi as ca
from pydantic import BaseModel, ConfigDict

from servogen.control.laws.base import Law, RobotNeeds
from servogen.layout import Layout

if TYPE_CHECKING:
    from servogen.control.state import ControllerConfig
    from servogen.control.trajectories import Trajectory
    from servogen.model.loader import Model

PLANAR_2R = RobotNeeds(n_joints=(2,), planar=True, joint_types=("revolute",))


class Params(BaseModel):
    """The paper's configuration: a :class:`~servogen.control.state.ControllerConfig`."""

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)
    config: object  # ControllerConfig (gains, bounds, nominal camera, T, theta_hat0, ...)


def param_layout(model: Model, params: Params, reference: Trajectory) -> Layout:
    """The layout of ``prm``, the run-time parameter vector of the step: the fields of the paper's parametric law
    (:func:`servogen.control.parametric.law_fields`: gains, bounds, nominal camera,
    trajectory).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : servogen.control.trajectories.Trajectory
        The law's reference.

    Returns
    -------
    servogen.layout.Layout
        The blocks, with their defaults.
    """
    from servogen.control.parametric import law_fields

    # the field is typed object so that pydantic does not validate it; it holds a ControllerConfig
    config = cast("ControllerConfig", params.config)
    return Layout(tuple(law_fields(config, reference)))


def _build(model, params, reference):
    from servogen.control.parametric import parametric_law

    law, _ = parametric_law(model, params.config, reference, name="law_p")
    t, x, prm = ca.SX.sym("t"), ca.SX.sym("x", law.size1_in(3)), ca.SX.sym("prm", law.size1_in(4))
    m = ca.SX.sym("m", 4)
    tau, x_next, aux = law(t, m[:2], m[2:], x, prm)
    return ca.Function("arteaga", [t, m, x, prm], [tau, x_next, aux],
                       ["t", "m", "x", "prm"], ["tau", "x_next", "aux"])


def _init_state(model, params, reference, t0, m0):
    from servogen.control.law import initial_state

    return initial_state(params.config, reference, t0, m0[2:4])


def _state_layout(model, params, reference=None):
    from servogen.control.state import state_layout

    lay = state_layout(params.config.p)
    n_ref = getattr(reference, "n_state", 0)
    return lay + Layout.of(("reference", (n_ref,), "the trajectory's own state")) if n_ref else lay


def _law(name, adaptive, description):
    return Law(
        name=name,
        reference="J. Arteaga-Perez et al., adaptive image-based visual servoing of a "
                  "planar arm with a velocity observer: (17)-(49)" + ("" if adaptive else
                                                                     ", non-adaptive (30)"),
        description=description, measures=("q", "y"), reference_kind="image",
        robots=PLANAR_2R, params=Params, param_layout=param_layout,
        state_layout=_state_layout, build=_build, init_state=_init_state)


ADAPTIVE = _law("arteaga-adaptive", True,
                "the paper's adaptive image-based law with a velocity observer (default)")
NONADAPTIVE = _law("arteaga-nonadaptive", False,
                   "the paper's law without adaptation (30): theta_hat = 0")
