"""Pieces the joint-space laws share: the measurement ``m = [q, q']``, the joint reference
``q_d(t)`` from ``prm``, the nominal base parameters as a ``prm`` block, and the pydantic
types of per-joint gains.

The reference is :class:`~servogen.control.trajectories.JointSines`, whose offsets,
amplitudes and frequencies are ``prm`` blocks (``qd0``, ``qd_amp``, ``qd_freq``): one
compiled law serves every reference of that kind.
"""

from __future__ import annotations

from typing import Annotated, Union

import casadi as ca
from pydantic import Field

from servogen.control.laws.base import RobotNeeds, per_joint
from servogen.layout import Block

PositiveGain = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Gain = Union[PositiveGain, list[PositiveGain]]
"""A gain: one positive number for every joint, or one per joint."""

ANY_ARM = RobotNeeds()


def gain_block(name, value, n, doc):
    """A per-joint gain as a ``prm`` block of ``n`` values."""
    return Block(name, (n,), doc, per_joint(value, n, name))


def reference_blocks(reference, n):
    """The joint reference's parameters as ``prm`` blocks."""
    return [Block("qd0", (n,), "reference offsets q_d0 (rad or m)", per_joint(reference.offset, n, "offset")),
            Block("qd_amp", (n,), "reference amplitudes (rad or m)",
                  per_joint(reference.amplitude, n, "amplitude")),
            Block("qd_freq", (n,), "reference frequencies (Hz)",
                  per_joint(reference.frequency, n, "frequency"))]


def theta_block(model, theta=None, name="theta", doc="nominal base parameters"):
    """The base parameters as a ``prm`` block (default the model's nominal ones)."""
    import numpy as np

    th = model.theta_nominal if theta is None else theta
    return Block(name, (int(model.n_theta),), doc, tuple(float(v) for v in np.ravel(th)))


def split_measurement(m, n):
    """``(q, q')`` of the measurement vector ``[q, q']``."""
    return m[:n], m[n:2 * n]


def joint_reference(t, P):
    """``q_d, q_d', q_d''`` at ``t`` from the ``prm`` blocks of :func:`reference_blocks`:
    ``q_d = q_d0 + A sin(2 pi f t)``."""
    w = 2 * ca.pi * P["qd_freq"]
    s, c = ca.sin(w * t), ca.cos(w * t)
    return P["qd0"] + P["qd_amp"] * s, P["qd_amp"] * w * c, -P["qd_amp"] * w * w * s


def step(name, t, m, x, prm, tau, x_next, aux):
    """The law's ``casadi.Function`` ``step(t, m, x, prm) -> (tau, x_next, aux)``, its
    repeated subexpressions merged."""
    outs = [ca.densify(tau), ca.densify(x_next), ca.densify(aux)]
    return ca.Function(name, [t, m, x, prm], ca.cse(outs), ["t", "m", "x", "prm"],
                       ["tau", "x_next", "aux"])
