"""Controller gains (the paper's section-10 defaults), their schema, and Gamma scaling.

:class:`Gains` is a frozen pydantic model, the one declaration of the gains: it checks
its values at construction and validates a scenario's ``[gains]`` table; a bad value
raises :class:`~servogen.errors.GainsError` naming the gain, the value and the range.
Diagonal gains accept a scalar or one value per image coordinate; ``Gamma`` and ``rho``
accept a scalar or one value per base parameter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from numpy.typing import ArrayLike
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from servogen.errors import CameraMisalignmentError, GainsError
from servogen.util.validation import describe

if TYPE_CHECKING:
    from servogen.model.loader import Model

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
AboveOne = Annotated[float, Field(gt=1, allow_inf_nan=False)]
AboveTwo = Annotated[float, Field(gt=2, allow_inf_nan=False)]
_Diag = Positive | tuple[Positive, Positive]  # scalar or one value per image coordinate
_PerParam = Positive | tuple[Positive, ...]  # scalar or one value per base parameter


class Gains(BaseModel):
    """Gains of the observer (17)–(20), controller (21)–(36) and adaptive law (44)–(49).

    Every value is checked at construction; a bad one raises
    :class:`~servogen.errors.GainsError` naming the gain, the value and the allowed range.

    Attributes
    ----------
    Lambda_z, Lambda_y
        Observer and sliding-surface gains (20), (24); > 0.
    k_d
        Observer gain (19); >= 0.
    K_beta, K_gamma
        Integral sliding gains (29), (22); > 0.
    K_p
        Feedback gain (30), (33); > 0.
    k
        Decay rate of ``s_d`` (26); > 0.
    lambda_f
        Filter pole of ``W(s) = lambda_f/(s + lambda_f)``; > 0.
    forgetting
        Forgetting rate ``lambda`` of ``Z`` and ``b`` (46); > 0.
    zeta_0, zeta_2
        Prediction-error weights (45)–(48); > 0.
    alpha_1, alpha_2, eps_1, eps_2
        The ``zeta_1`` rule (48); ``alpha_1 > 2``, the others > 0.
    Gamma
        Adaptation "mass" (44), scalar or per parameter; > 0.
    rho
        Bounding-term gain (49), scalar or per parameter; > 1.
    """

    model_config = ConfigDict(extra="forbid", strict=False, frozen=True, json_schema_extra={
        "description": "The controller gains (a scenario's [gains] table; "
                       "servogen.control.gains.Gains)."})

    Lambda_z: _Diag = 20.0
    Lambda_y: _Diag = 5.0
    k_d: NonNegative = 30.0
    K_beta: _Diag = 5.0
    K_gamma: _Diag = 2.0
    K_p: _Diag = 0.05
    k: Positive = 5.0
    lambda_f: Positive = 20.0
    forgetting: Positive = 1.0
    zeta_0: Positive = 1.0
    zeta_2: Positive = 1.0
    alpha_1: AboveTwo = 2.5  # (48): the stability proof needs alpha_1 > 2
    alpha_2: Positive = 1.0
    eps_1: Positive = 1000.0
    eps_2: Positive = 1.0
    Gamma: _PerParam = 100.0
    rho: Annotated[float, Field(gt=1, allow_inf_nan=False)] | tuple[AboveOne, ...] = 2.0

    def __init__(self, **gains: Any) -> None:
        _check_names(gains)
        try:
            super().__init__(**gains)
        except ValidationError as e:
            raise GainsError(describe(e, "gains").replace("gains: ", "gain ", 1)) from None

    # validation as a scenario's table skips __init__ (its errors name the file and table;
    # pydantic-settings marks its __init__ the same way)
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    @field_validator("*", mode="before")
    @classmethod
    def _sequences_as_tuples(cls, v: Any) -> Any:
        if isinstance(v, np.ndarray):
            v = v.tolist()
        return tuple(v) if isinstance(v, list) else v

    def replace(self, **changes: Any) -> Gains:
        """A copy with some gains changed (validated again).

        Parameters
        ----------
        **changes
            Gain name -> new value.

        Returns
        -------
        Gains
            The new gains.
        """
        _check_names(changes)
        return type(self)(**{**self.model_dump(), **changes})

    def diag(self, name: str, n: int = 2) -> np.ndarray:
        """Gain ``name`` as a length-``n`` vector (the diagonal).

        Parameters
        ----------
        name : str
            The gain's name.
        n : int
            The length.

        Returns
        -------
        numpy.ndarray
            ``n`` values.
        """
        v = np.asarray(getattr(self, name), float)
        if v.ndim == 0:
            return np.full(n, float(v))
        if v.size != n:
            raise GainsError(f"gain {name} has {v.size} values, need 1 or {n}")
        return v.copy()


def _check_names(gains: Mapping[str, Any]) -> None:
    unknown = set(gains) - set(Gains.model_fields)
    if unknown:
        raise GainsError(f"unknown gain(s) {sorted(unknown)}; known: {list(Gains.model_fields)}")


def check_sample_time(T: object) -> float:
    """Validate the sample time ``T`` (s).

    Parameters
    ----------
    T : float
        The sample time.

    Returns
    -------
    float
        ``T``.

    Raises
    ------
    GainsError
        ``T`` is not a finite number > 0.
    """
    T = float(T) if isinstance(T, (int, float, np.floating)) else T
    if not isinstance(T, float) or not math.isfinite(T) or T <= 0:
        raise GainsError(f"sample time T = {T!r} is invalid: need a finite value > 0")
    return T


def check_camera_alignment(phi: float, phi_nominal: float) -> float:
    """Raise unless ``|phi - phi'| < pi/2`` (``R_phi' R_phi`` positive definite, (35)).

    Parameters
    ----------
    phi, phi_nominal : float
        The true and the controller's camera rotation (rad).

    Returns
    -------
    float
        ``phi - phi'`` (rad).

    Raises
    ------
    CameraError
        ``|phi - phi'| >= pi/2``.
    """
    d = math.remainder(float(phi) - float(phi_nominal), 2 * math.pi)
    if abs(d) >= math.pi / 2:
        raise CameraMisalignmentError(
            f"|phi - phi'| = {abs(d):.4g} rad >= pi/2 (phi = {phi:.4g}, phi' = {phi_nominal:.4g}):"
            " R_phi' R_phi is not positive definite and the adaptive law has no guarantee;"
            " correct the nominal camera angle phi'")
    return d


def scaled_gamma(model: Model, cam: ArrayLike, q_samples: Sequence[ArrayLike] | np.ndarray,
                 v_samples: Sequence[ArrayLike] | np.ndarray,
                 a_samples: Sequence[ArrayLike] | np.ndarray,
                 gamma: float = 100.0) -> tuple[float, ...]:
    """Per-parameter ``Gamma`` scaled to the regressor's column sizes along a path.

    ``Gamma_i = gamma * (c_i / median(c))^2`` with ``c_i`` the RMS of column ``i`` of
    ``Y_y(q, v, a)`` over the samples (``v, a``: ``y_r'``, ``y_r''`` or ``y_d'``, ``y_d''``
    along the reference). Parameters whose columns are large (gravity, about ``g0`` times
    the others) thus get a proportionally stiffer estimate.

    Parameters
    ----------
    model : servogen.model.loader.Model
        A two-link planar model (its ``regressor_y``).
    cam : array_like
        The camera vector.
    q_samples, v_samples, a_samples : array_like
        ``(N, 2)`` each: the joint angles and the image rates along the path.
    gamma : float
        The median ``Gamma``.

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
