"""Controller gains (ALGORITHM §10 defaults), their validation, and Gamma scaling.

:class:`Gains` is a frozen dataclass: every field is checked at construction and a bad
value raises :class:`~servogen.errors.GainsError` naming the field and the value.
Diagonal gains accept a scalar or one value per image coordinate; ``Gamma`` and ``rho``
accept a scalar or one value per base parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from servogen.errors import CameraMisalignmentError, GainsError

# name -> (lower bound, strict?) ; every gain must also be finite
_RANGES = {
    "Lambda_z": (0.0, True), "Lambda_y": (0.0, True), "k_d": (0.0, False),
    "K_beta": (0.0, True), "K_gamma": (0.0, True), "K_p": (0.0, True), "k": (0.0, True),
    "lambda_f": (0.0, True), "lam": (0.0, True), "zeta_0": (0.0, True), "zeta_2": (0.0, True),
    "alpha_1": (0.0, False), "alpha_2": (0.0, True), "eps_1": (0.0, True), "eps_2": (0.0, True),
    "Gamma": (0.0, True), "rho": (1.0, True),
}


@dataclass(frozen=True)
class Gains:
    """Gains of the observer (17)–(20), controller (21)–(36) and adaptive law (44)–(49).

    Parameters
    ----------
    Lambda_z, Lambda_y : observer and sliding-surface gains (20), (24); > 0
    k_d : observer gain (19); >= 0
    K_beta, K_gamma : integral sliding gains (29), (22); > 0
    K_p : feedback gain (30), (33); > 0
    k : decay rate of ``s_d`` (26); > 0
    lambda_f : filter pole of ``W(s) = lambda_f/(s + lambda_f)``; > 0
    lam : forgetting rate ``lambda`` of ``Z`` and ``b`` (46); > 0
    zeta_0, zeta_2 : prediction-error weights (45)–(48); > 0
    alpha_1 (>= 0), alpha_2 (> 0), eps_1, eps_2 (> 0) : the ``zeta_1`` rule (48)
    Gamma : adaptation "mass" (44), scalar or per parameter; > 0
    rho : bounding-term gain (49), scalar or per parameter; > 1
    """

    Lambda_z: float | tuple = 20.0
    Lambda_y: float | tuple = 5.0
    k_d: float = 30.0
    K_beta: float | tuple = 5.0
    K_gamma: float | tuple = 2.0
    K_p: float | tuple = 0.05
    k: float = 5.0
    lambda_f: float = 20.0
    lam: float = 1.0
    zeta_0: float = 1.0
    zeta_2: float = 1.0
    alpha_1: float = 2.5
    alpha_2: float = 1.0
    eps_1: float = 1000.0
    eps_2: float = 1.0
    Gamma: float | tuple = 100.0
    rho: float | tuple = 2.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (list, tuple, np.ndarray)):
                v = tuple(float(x) for x in np.ravel(v))
                object.__setattr__(self, f.name, v)
                vals = v
                if f.name in ("k_d", "k", "lambda_f", "lam", "zeta_0", "zeta_2", "alpha_1",
                              "alpha_2", "eps_1", "eps_2"):
                    raise GainsError(f"gain {f.name} must be a scalar, got {v!r}")
                if f.name not in ("Gamma", "rho") and len(v) != 2:
                    raise GainsError(f"gain {f.name} must be a scalar or 2 values, got {v!r}")
            else:
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    raise GainsError(f"gain {f.name} must be a number, got {v!r}") from None
                object.__setattr__(self, f.name, v)
                vals = (v,)
            lo, strict = _RANGES[f.name]
            for x in vals:
                ok = math.isfinite(x) and (x > lo if strict else x >= lo)
                if not ok:
                    rel = ">" if strict else ">="
                    raise GainsError(
                        f"gain {f.name} = {getattr(self, f.name)!r} is invalid: need finite "
                        f"values {rel} {lo:g}")

    def replace(self, **changes):
        """A copy with some gains changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise GainsError(f"unknown gain(s) {sorted(unknown)}; known: "
                             f"{[f.name for f in fields(self)]}")
        return replace(self, **changes)

    def diag(self, name, n=2):
        """Gain ``name`` as a length-``n`` vector (the diagonal)."""
        v = np.asarray(getattr(self, name), float)
        if v.ndim == 0:
            return np.full(n, float(v))
        if v.size != n:
            raise GainsError(f"gain {name} has {v.size} values, need 1 or {n}")
        return v.copy()


def check_sample_time(T):
    """Validate the sample time ``T`` (s)."""
    T = float(T) if isinstance(T, (int, float, np.floating)) else T
    if not isinstance(T, float) or not math.isfinite(T) or T <= 0:
        raise GainsError(f"sample time T = {T!r} is invalid: need a finite value > 0")
    return T


def check_camera_alignment(phi, phi_nominal):
    """Raise unless ``|phi - phi'| < pi/2`` (``R_phi' R_phi`` positive definite, (35))."""
    d = math.remainder(float(phi) - float(phi_nominal), 2 * math.pi)
    if abs(d) >= math.pi / 2:
        raise CameraMisalignmentError(
            f"|phi - phi'| = {abs(d):.4g} rad >= pi/2 (phi = {phi:.4g}, phi' = {phi_nominal:.4g}):"
            " R_phi' R_phi is not positive definite and the adaptive law has no guarantee;"
            " correct the nominal camera angle phi'")
    return d


def scaled_gamma(model, cam, q_samples, v_samples, a_samples, gamma=100.0):
    """Per-parameter ``Gamma`` scaled to the regressor's column sizes along a path.

    ``Gamma_i = gamma * (c_i / median(c))^2`` with ``c_i`` the RMS of column ``i`` of
    ``Y_y(q, v, a)`` over the samples (``v, a``: ``y_r'``, ``y_r''`` or ``y_d'``, ``y_d''``
    along the reference). Parameters whose columns are large (gravity, about ``g0`` times
    the others) thus get a proportionally stiffer estimate.

    Returns
    -------
    tuple of float, one per base parameter.
    """
    f = model.fast("regressor_y")
    cam = np.asarray(cam, float)
    acc = np.zeros(model.n_theta)
    for q, v, a in zip(q_samples, v_samples, a_samples):
        Y = f(q, v, a, cam)
        acc += np.sum(Y * Y, axis=0)
    c = np.sqrt(acc / max(1, len(q_samples)))
    c = np.where(c > 0, c, np.max(c) if np.max(c) > 0 else 1.0)
    ref = float(np.median(c))
    return tuple(float(gamma * (ci / ref) ** 2) for ci in c)
