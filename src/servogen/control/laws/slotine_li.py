"""``slotine-li``: adaptive joint-space tracking for any serial arm (Slotine and Li 1988).

With ``q~ = q - q_d``:

- ``s = q~' + Lambda q~`` and ``q_r' = q_d' - Lambda q~``, ``q_r'' = q_d'' - Lambda q~'``;
- ``tau = Y(q, q', q_r', q_r'') theta_hat - K_D s``;
- ``theta_hat' = -Gamma Y(q, q', q_r', q_r'')^T s``, optionally kept inside ``[L, U]``
  (a projection: each component clipped, which keeps ``theta_hat~^T Gamma^-1 theta_hat~``
  from growing, Slotine and Li 1991, section 9.3).

``Y(q, q', v, a)`` is the Slotine–Li regressor: ``Y theta = H(q) a + C(q, q') v + D v +
g(q)`` with ``C`` the Christoffel matrix (so that ``H' - 2C`` is skew and the Lyapunov
argument holds): the model's ``regressor_sl``, which the step never forms: it computes
``Y theta_hat`` and ``Y^T s`` from the recursion in the base parameters
(:func:`~servogen.codegen.slotine_li.slotine_li_form`). Discretisation: the adaptation by explicit
Euler over the sample (``theta_hat_{k+1} = theta_hat_k - T Gamma Y^T s``, then clipped),
the torque held over the sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Union

import casadi as ca
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from servogen.codegen.slotine_li import slotine_li_form
from servogen.control.laws import joint
from servogen.control.laws.base import Law
from servogen.errors import GainsError
from servogen.layout import Block, Layout

if TYPE_CHECKING:
    from servogen.control.trajectories import FourierSeries, JointSines
    from servogen.model.loader import Model

_UNBOUNDED = 1e300  # finite, so it prints as a C literal


class Params(BaseModel):
    """Gains of ``slotine-li``."""

    model_config = ConfigDict(extra="forbid")
    Lambda: joint.Gain = 10.0   # 1/s, the sliding surface s = q~' + Lambda q~
    K_D: joint.Gain = 50.0      # N m s/rad
    Gamma: joint.Gain = 1.0     # adaptation gain, one per base parameter (or one for all)
    theta_hat0_factor: float = Field(default=0.5, allow_inf_nan=False)
    theta_hat0: list[Annotated[float, Field(allow_inf_nan=False)]] | None = None  # theta_hat(0),
    # one per base parameter (e.g. identified ones); given, theta_hat0_factor is not used
    T: float = Field(default=1e-3, gt=0, allow_inf_nan=False)
    theta_L: Union[float, list[float], None] = None  # lower bounds of theta_hat (None: none)
    theta_U: Union[float, list[float], None] = None  # upper bounds


def theta_hat_start(model: Model, params: Params) -> np.ndarray:
    """``theta_hat(0)``: ``params.theta_hat0`` if given, else ``theta_hat0_factor *
    theta_nominal``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's parameters.

    Returns
    -------
    numpy.ndarray
        ``theta_hat(0)``.
    """
    p = int(model.n_theta)
    if params.theta_hat0 is None:
        return params.theta_hat0_factor * np.asarray(model.theta_nominal, float)
    if len(params.theta_hat0) != p:
        raise GainsError(f"theta_hat0 has {len(params.theta_hat0)} values; give one per base "
                         f"parameter of {model.name} ({p}: {', '.join(model.theta_names)})")
    return np.asarray(params.theta_hat0, float)


def param_layout(model: Model, params: Params, reference: JointSines | FourierSeries
                 ) -> Layout:
    """The layout of ``prm``, the run-time parameter vector of the step: the sample time, ``Lambda`` and ``K_D`` per joint, ``Gamma``,
    ``theta_hat(0)``, the bounds of ``theta_hat`` and the joint reference.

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
    n, p = int(model.n), int(model.n_theta)
    th0 = theta_hat_start(model, params)
    L = -_UNBOUNDED if params.theta_L is None else params.theta_L
    U = _UNBOUNDED if params.theta_U is None else params.theta_U
    lo = joint.gain_block("theta_L", L, p, "lower bound of theta_hat")
    hi = joint.gain_block("theta_U", U, p, "upper bound of theta_hat")
    bad = next((i for i, (a, b) in enumerate(zip(lo.value, hi.value)) if not a <= b), None)
    if bad is not None:
        raise GainsError(f"theta_L[{bad}] = {lo.value[bad]:g} is above theta_U[{bad}] = {hi.value[bad]:g} "
                         f"({model.theta_names[bad]}): give lower bounds at or below the upper ones")
    return Layout((Block("T", (), "sample time (s)", (params.T,)),
                   joint.gain_block("Lambda", params.Lambda, n, "sliding-surface gain (1/s)"),
                   joint.gain_block("K_D", params.K_D, n, "feedback on s"),
                   joint.gain_block("Gamma", params.Gamma, p, "adaptation gain, diagonal"),
                   Block("theta_hat0", (p,), "theta_hat at the first sample", tuple(th0)),
                   lo, hi,
                   *joint.reference_blocks(reference, n)))


def state_layout(model: Model, params: Params) -> Layout:
    """The law's state: the parameter estimate ``theta_hat``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.

    Returns
    -------
    servogen.layout.Layout
        One block, ``theta_hat`` (``n_theta`` values).
    """
    return Layout.of(("theta_hat", (int(model.n_theta),), "parameter estimate"))


def build(model: Model, params: Params, reference: JointSines | FourierSeries) -> ca.Function:
    """The law's step ``step(t, m, x, prm) -> (tau, x_next, aux)`` for ``model``: the Slotine–Li torque and the adaptation of ``theta_hat``
    (its state), one sample; ``aux`` the reference ``q_d``.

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
    n, p = int(model.n), int(model.n_theta)
    prm, P = param_layout(model, params, reference).symbol("prm")
    t, m, x = joint.step_symbols(2 * n, p)
    q, qd = joint.split_measurement(m, n)
    q_d, qd_d, qdd_d = joint.joint_reference(t, P)
    e, ed = q - q_d, qd - qd_d
    s = ed + P["Lambda"] * e
    qr_d = qd_d - P["Lambda"] * e
    qr_dd = qdd_d - P["Lambda"] * ed
    th = state_layout(model, params).split(x)["theta_hat"]
    # Y(q, q', q_r', q_r'') theta_hat and Y^T s without the n x p matrix: the Slotine-Li form
    # of the recursion in the base parameters, and its gradient in theta (Y theta is linear
    # in theta); 10 % fewer operations than through regressor_sl on the PUMA 560
    ID = model.casadi("inverse_dynamics_theta")
    Y_th = slotine_li_form(lambda v, a: ID(q, v, a, th), qd, qr_d, qr_dd)
    Yt_s = ca.gradient(ca.dot(s, Y_th), x)  # the state is theta_hat alone
    tau = Y_th - P["K_D"] * s
    th_next = ca.fmin(ca.fmax(th - P["T"] * P["Gamma"] * Yt_s, P["theta_L"]), P["theta_U"])
    return joint.step("slotine_li", t, m, x, prm, tau, th_next, q_d)


def init_state(model: Model, params: Params, reference: object, t0: float,
               m0: np.ndarray) -> np.ndarray:
    """The state at the first sample: ``theta_hat(0) = theta_hat0_factor * theta_nominal``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : Params
        The law's validated parameters.
    reference : object
        The law's reference (unused).
    t0 : float
        The start time (s).
    m0 : numpy.ndarray
        The first measurement (unused).

    Returns
    -------
    numpy.ndarray
        ``theta_hat(0)``.
    """
    return theta_hat_start(model, params)


LAW = Law(
    name="slotine-li",
    reference="J.-J. E. Slotine and W. Li, 'Adaptive manipulator control: a case study', "
              "IEEE Trans. Automatic Control 33(11), 1988, eqs. (7)-(10)",
    description="adaptive joint-space tracking, any serial arm (base parameters)",
    measures=("q", "qd"), reference_kind="joint", robots=joint.ANY_ARM, params=Params,
    param_layout=param_layout, state_layout=state_layout, build=build,
    init_state=init_state)
