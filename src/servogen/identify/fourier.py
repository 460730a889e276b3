"""Finite Fourier series joint trajectories (Swevers, Ganseman, Tukel, De Schutter and
Van Brussel 1997): the excitation reference ``[reference] kind = "fourier"``.

Per joint ``j`` with base (angular) frequency ``w = 2 pi f`` and ``K`` harmonics::

    q_j(t)   = q0_j + sum_k ( a_jk / (w k) sin(w k t) - b_jk / (w k) cos(w k t) )
    q'_j(t)  =        sum_k ( a_jk cos(w k t) + b_jk sin(w k t) )
    q''_j(t) =        sum_k ( -a_jk w k sin(w k t) + b_jk w k cos(w k t) )

so the motion is periodic with period ``1/f``, its mean over a period is ``q0`` and the
coefficients ``a, b`` are velocity amplitudes (rad/s, or m/s for prismatic joints). It
starts (and, after whole periods, ends) at rest when ``sum_k a_jk = 0`` and
``sum_k k b_jk = 0`` for every joint.

The trajectory file (TOML)::

    [reference]
    kind = "fourier"
    base_frequency = 0.1          # f, Hz
    duration = 10.0               # s, a whole number of periods 1/f
    q0 = [0.0, -0.3, ...]         # offsets, one per joint
    a = [[...K values...], ...]   # one row of K coefficients per joint
    b = [[...K values...], ...]

    [excitation]                  # optional provenance written by `servogen excite`
    robot = "puma560"
    ...

:func:`fourier_reference` is a pure NumPy function of ``t`` and the coefficients: the
series of the joint-space laws' ``[reference] kind = "fourier"``
(:func:`servogen.control.trajectories.fourier_series`, written once there, with its
:func:`~servogen.control.trajectories.fourier_basis`); this module adds the trajectory
file and its checks.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.control.trajectories import fourier_basis, fourier_coefficients
from servogen.control.trajectories import fourier_series as fourier_reference
from servogen.errors import IdentificationError

__all__ = ["KIND", "FourierReference", "fourier_basis", "fourier_reference", "read_reference",
           "reference_from_dict"]

KIND = "fourier"


@dataclass(frozen=True)
class FourierReference:
    """A Fourier-series reference: coefficients, and a call ``q, qd, qdd = ref(t)``.

    Attributes
    ----------
    base_frequency : float
        ``f`` (Hz).
    q0 : numpy.ndarray
        ``(n,)`` offsets.
    a, b : numpy.ndarray
        ``(n, K)`` sine and cosine coefficients.
    duration : float
        The trajectory's length (s).
    """

    base_frequency: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    duration: float

    def __post_init__(self):
        try:
            f, q0, a, b = fourier_coefficients(self.base_frequency, self.q0, self.a, self.b)
            dur = float(self.duration)
        except (TypeError, ValueError) as e:
            raise IdentificationError(f"fourier reference: {e}") from None
        if not (math.isfinite(dur) and dur > 0):
            raise IdentificationError(f"fourier reference: duration = {dur!r} must be a positive number (s)")
        object.__setattr__(self, "q0", q0)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "base_frequency", f)
        object.__setattr__(self, "duration", dur)

    @property
    def n(self) -> int:
        return self.q0.size

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def period(self) -> float:
        return 1.0 / self.base_frequency

    def __call__(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q, qd, qdd`` at ``t`` (see :func:`fourier_reference`).

        Parameters
        ----------
        t : float or array_like
            Time(s) (s).

        Returns
        -------
        tuple of numpy.ndarray
            ``(q, qd, qdd)``.
        """
        return fourier_reference(t, self.base_frequency, self.q0, self.a, self.b)

    def sample(self, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``t, q, qd, qdd`` on ``[0, duration]`` at ``rate`` samples per second.

        Parameters
        ----------
        rate : float
            Samples per second.

        Returns
        -------
        tuple of numpy.ndarray
            ``(t, q, qd, qdd)``.
        """
        N = int(round(self.duration * float(rate))) + 1
        t = np.linspace(0.0, self.duration, N)
        return (t, *self(t))

    def to_dict(self) -> dict[str, Any]:
        """The ``[reference]`` table.

        Returns
        -------
        dict
            The table.
        """
        return {"kind": KIND, "base_frequency": self.base_frequency, "duration": self.duration,
                "q0": self.q0.tolist(), "a": self.a.tolist(), "b": self.b.tolist()}


def reference_from_dict(d: dict, origin: str = "<dict>") -> FourierReference:
    """A :class:`FourierReference` from a ``[reference]`` table.

    Parameters
    ----------
    d : dict
        The ``[reference]`` table.
    origin : str
        Where it came from, for the messages.

    Returns
    -------
    FourierReference
        The reference.
    """
    if not isinstance(d, dict):
        raise IdentificationError(f"{origin}: [reference] must be a table")
    kind = d.get("kind")
    if kind != KIND:
        raise IdentificationError(f"{origin}: [reference] kind = {kind!r}; expected {KIND!r}")
    unknown = sorted(set(d) - {"kind", "base_frequency", "duration", "q0", "a", "b"})
    if unknown:
        raise IdentificationError(f"{origin}: [reference] unknown key {unknown[0]!r}; allowed: "
                                  "kind, base_frequency, duration, q0, a, b")
    missing = [k for k in ("base_frequency", "q0", "a", "b") if k not in d]
    if missing:
        raise IdentificationError(f"{origin}: [reference] missing key {missing[0]!r}")
    try:
        f = float(d["base_frequency"])
        return FourierReference(f, np.asarray(d["q0"], float), np.asarray(d["a"], float),
                                np.asarray(d["b"], float), float(d.get("duration", 1.0 / f)))
    except IdentificationError as e:
        raise IdentificationError(f"{origin}: {e}") from None
    except (TypeError, ValueError) as e:
        raise IdentificationError(f"{origin}: [reference] values must be numbers and lists of numbers ({e})") from None


def read_reference(path: str | Path) -> FourierReference:
    """Read a trajectory file written by ``servogen excite``.

    Parameters
    ----------
    path : str or Path
        The trajectory file.

    Returns
    -------
    FourierReference
        The reference.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise IdentificationError(f"trajectory file {str(p)!r} cannot be read: {e.strerror or e}") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise IdentificationError(f"trajectory file {str(p)!r} is not valid TOML: {e}") from None
    if "reference" not in data:
        raise IdentificationError(f"trajectory file {str(p)!r} has no [reference] table")
    return reference_from_dict(data["reference"], origin=str(p))
