"""Pieces the joint-space laws share: the measurement ``m = [q, q']``, the joint reference
``q_d(t)`` from ``prm``, the nominal base parameters as a ``prm`` block, and the pydantic
types of per-joint gains.

The reference is :class:`~servogen.control.trajectories.JointSines`, whose offsets,
amplitudes and frequencies are ``prm`` blocks (``qd0``, ``qd_amp``, ``qd_freq``), or
:class:`~servogen.control.trajectories.FourierSeries`, whose base frequency, offsets and
coefficients are (``qd_f``, ``qd_q0``, ``qd_a``, ``qd_b``): one compiled law serves every
reference of that kind (and, for a Fourier series, that number of harmonics).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Any, Protocol, Union

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from pydantic import BaseModel, Field

from servogen.control.laws.base import RobotNeeds, per_joint
from servogen.control.trajectories import FourierSeries, JointSines, fourier_series
from servogen.errors import ScenarioError
from servogen.layout import Block, Layout

if TYPE_CHECKING:
    from servogen.model.loader import Model

PositiveGain = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Gain = Union[PositiveGain, list[PositiveGain]]
"""A gain: one positive number for every joint, or one per joint."""

ANY_ARM = RobotNeeds()


class _PDGains(Protocol):
    """The parameters of a PD-type joint law: ``K_p`` and ``K_d``."""

    @property
    def K_p(self) -> float | Sequence[float]: ...

    @property
    def K_d(self) -> float | Sequence[float]: ...


def gain_block(name: str, value: float | Sequence[float], n: int, doc: str) -> Block:
    """A per-joint gain as a ``prm`` block of ``n`` values.

    Parameters
    ----------
    name : str
        The block's name.
    value : float or sequence of float
        One value, or one per joint.
    n : int
        The number of values.
    doc : str
        What the gain is.

    Returns
    -------
    servogen.layout.Block
        The block.
    """
    return Block(name, (n,), doc, per_joint(value, n, name))


def reference_blocks(reference: JointSines | FourierSeries, n: int) -> list[Block]:
    """The joint reference's parameters as ``prm`` blocks.

    Parameters
    ----------
    reference : servogen.control.trajectories.JointSines or FourierSeries
        The joint reference.
    n : int
        The number of joints.

    Returns
    -------
    list of servogen.layout.Block
        ``qd0``, ``qd_amp``, ``qd_freq``.
    """
    if isinstance(reference, FourierSeries):
        K = reference.harmonics
        if reference.n != n:
            raise ScenarioError(f"fourier reference: {reference.n} joints (q0, a, b), the robot has {n}")
        return [Block("qd_f", (), "reference base frequency (Hz)", (reference.base_frequency,)),
                Block("qd_q0", (n,), "reference offsets (rad or m)", tuple(reference.q0.tolist())),
                Block("qd_a", (n, K), "reference cosine coefficients of q_d' (rad/s or m/s)",
                      tuple(np.ravel(reference.a, order="F").tolist())),
                Block("qd_b", (n, K), "reference sine coefficients of q_d' (rad/s or m/s)",
                      tuple(np.ravel(reference.b, order="F").tolist()))]
    return [Block("qd0", (n,), "reference offsets q_d0 (rad or m)", per_joint(reference.offset, n, "offset")),
            Block("qd_amp", (n,), "reference amplitudes (rad or m)",
                  per_joint(reference.amplitude, n, "amplitude")),
            Block("qd_freq", (n,), "reference frequencies (Hz)",
                  per_joint(reference.frequency, n, "frequency"))]


def theta_block(model: Model, theta: ArrayLike | None = None, name: str = "theta",
                doc: str = "nominal base parameters") -> Block:
    """The base parameters as a ``prm`` block (default the model's nominal ones).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    theta : array_like, optional
        The values (default ``model.theta_nominal``).
    name : str
        The block's name.
    doc : str
        What it is.

    Returns
    -------
    servogen.layout.Block
        The block.
    """
    import numpy as np

    th = model.theta_nominal if theta is None else theta
    return Block(name, (int(model.n_theta),), doc, tuple(float(v) for v in np.ravel(th)))


def pd_param_layout(model: Model, params: _PDGains, reference: JointSines | FourierSeries,
                    doc_p: str, doc_d: str) -> Layout:
    """``prm`` of a PD-type joint law: ``K_p``, ``K_d`` per joint, the base parameters
    ``theta`` and the joint reference.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model.
    params : pydantic.BaseModel
        The law's parameters (``K_p``, ``K_d``).
    reference : servogen.control.trajectories.JointSines or FourierSeries
        The joint reference.
    doc_p, doc_d : str
        What ``K_p`` and ``K_d`` are.

    Returns
    -------
    servogen.layout.Layout
        The layout.
    """
    n = int(model.n)
    return Layout((gain_block("K_p", params.K_p, n, doc_p), gain_block("K_d", params.K_d, n, doc_d),
                   theta_block(model), *reference_blocks(reference, n)))


def no_state(model: Model, params: BaseModel) -> Layout:
    """The state layout of a stateless law (empty).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (unused).
    params : pydantic.BaseModel
        The law's parameters (unused).

    Returns
    -------
    servogen.layout.Layout
        An empty layout.
    """
    return Layout(())


def no_initial_state(model: Model, params: BaseModel, reference: object, t0: float,
                     m0: np.ndarray) -> np.ndarray:
    """The (empty) state of a stateless law at its first sample.

    Parameters
    ----------
    model, params, reference, t0, m0
        As a law's ``init_state`` takes them (unused).

    Returns
    -------
    numpy.ndarray
        An empty array.
    """
    return np.zeros(0)


def step_symbols(n_m: int, n_x: int = 0) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(t, m, x)``: the symbols of a law's step (time, measurement, state).

    Parameters
    ----------
    n_m : int
        The size of the measurement.
    n_x : int
        The size of the state.

    Returns
    -------
    tuple of casadi.SX
        ``(t, m, x)``.
    """
    return ca.SX.sym("t"), ca.SX.sym("m", n_m), ca.SX.sym("x", n_x)


def split_measurement(m: ca.SX, n: int) -> tuple[ca.SX, ca.SX]:
    """``(q, q')`` of the measurement vector ``[q, q']``.

    Parameters
    ----------
    m : casadi.SX
        The measurement.
    n : int
        The number of joints.

    Returns
    -------
    tuple of casadi.SX
        ``(q, q')``.
    """
    return m[:n], m[n:2 * n]


def joint_reference(t: ca.SX, P: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """``q_d, q_d', q_d''`` at ``t`` from the ``prm`` blocks of :func:`reference_blocks`:
    ``q_d = q_d0 + A sin(2 pi f t)``, or the Fourier series
    (:func:`~servogen.control.trajectories.fourier_series`).

    Parameters
    ----------
    t : casadi.SX
        The time.
    P : dict
        The ``prm`` blocks by name (``Layout.split``).

    Returns
    -------
    tuple of casadi.SX
        ``(q_d, q_d', q_d'')``.
    """
    if "qd_a" in P:
        return fourier_series(t, P["qd_f"], P["qd_q0"], P["qd_a"], P["qd_b"], lib=ca)
    w = 2 * ca.pi * P["qd_freq"]
    s, c = ca.sin(w * t), ca.cos(w * t)
    return P["qd0"] + P["qd_amp"] * s, P["qd_amp"] * w * c, -P["qd_amp"] * w * w * s


def step(name: str, t: ca.SX, m: ca.SX, x: ca.SX, prm: ca.SX, tau: Any, x_next: Any,
         aux: Any) -> ca.Function:
    """The law's ``casadi.Function`` ``step(t, m, x, prm) -> (tau, x_next, aux)``, its
    repeated subexpressions merged.

    Parameters
    ----------
    name : str
        The function's name.
    t, m, x, prm : casadi.SX
        The step's symbols.
    tau, x_next, aux : casadi.SX
        Its outputs.

    Returns
    -------
    casadi.Function
        The step.
    """
    outs = [ca.densify(tau), ca.densify(x_next), ca.densify(aux)]
    return ca.Function(name, [t, m, x, prm], ca.cse(outs), ["t", "m", "x", "prm"],
                       ["tau", "x_next", "aux"])
