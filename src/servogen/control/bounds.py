"""Parameter bounds ``L < l < m <= theta <= M < u < U`` of the bounding term (49).

The default is built from a nominal ``theta`` with factors ``L=0.05, l=0.1, m=0.2, M=3,
u=4, U=5``; for a negative nominal value the interval is mirrored (``L = -5|theta|`` ...
``U = -0.05|theta|``). A zero nominal value (a parameter the nominal robot does not
have, e.g. ``MY1`` of an arm whose centres of mass lie on the links) has no relative
interval: give an absolute scale ``zero_scale = S`` (a scenario's ``[bounds]
zero_scale``), and it gets the symmetric interval ``L, l, m, M, u, U = -U_f S, -u_f S,
-M_f S, M_f S, u_f S, U_f S`` (the factors ``U_f = 5, u_f = 4, M_f = 3`` by default, so
``[-5 S, 5 S]``); without it, an error saying so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import BoundsError

DEFAULT_FACTORS = {"L": 0.05, "l": 0.1, "m": 0.2, "M": 3.0, "u": 4.0, "U": 5.0}


@dataclass(frozen=True)
class Bounds:
    """Per-parameter bounds (arrays of length ``p``), checked at construction.

    Parameters
    ----------
    L, l, m, M, u, U : array_like
        ``L < l < m <= M < u < U`` element-wise. ``theta_hat`` is pushed back above ``l``
        and below ``u`` and stays inside ``(L, U)``.
    names : tuple of str, optional
        Parameter names, for messages.
    """

    L: np.ndarray
    l: np.ndarray
    m: np.ndarray
    M: np.ndarray
    u: np.ndarray
    U: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        arrs = {}
        for k in "LlmMuU":
            a = np.array(getattr(self, k), dtype=float).ravel()
            a.setflags(write=False)
            arrs[k] = a
            object.__setattr__(self, k, a)
        p = arrs["L"].size
        if any(a.size != p for a in arrs.values()):
            raise BoundsError(f"bounds must all have the same length, got "
                              f"{ {k: a.size for k, a in arrs.items()} }")
        for k, a in arrs.items():
            if not np.all(np.isfinite(a)):
                raise BoundsError(f"bound {k} has non-finite values: {a}")
        names = self.names or tuple(f"theta[{i}]" for i in range(p))
        object.__setattr__(self, "names", tuple(names))
        chain = [("L", "l", np.less), ("l", "m", np.less), ("m", "M", np.less_equal),
                 ("M", "u", np.less), ("u", "U", np.less)]
        for lo, hi, op in chain:
            bad = ~op(arrs[lo], arrs[hi])
            if np.any(bad):
                i = int(np.argmax(bad))
                raise BoundsError(
                    f"bounds of {names[i]}: need {lo} {'<' if op is np.less else '<='} {hi}, "
                    f"got {lo} = {arrs[lo][i]:.6g}, {hi} = {arrs[hi][i]:.6g}")

    @property
    def n(self) -> int:
        """Number of parameters."""
        return self.L.size

    @classmethod
    def from_nominal(cls, theta: ArrayLike, factors: Mapping[str, float] | None = None,
                     names: Sequence[str] = (), zero_scale: float | None = None) -> Bounds:
        """Bounds from a nominal ``theta`` (factors default to the paper's section 10;
        ``zero_scale``: the absolute scale of the parameters whose nominal value is 0).

        Parameters
        ----------
        theta : array_like
            The nominal base parameters.
        factors : dict, optional
            ``L, l, u, U`` as factors of ``|theta|`` (default the paper's).
        names : sequence of str
            The parameters' names.
        zero_scale : float, optional
            The scale of the parameters whose nominal value is 0.

        Returns
        -------
        Bounds
            The bounds.
        """
        f = dict(DEFAULT_FACTORS)
        if factors:
            unknown = set(factors) - set(f)
            if unknown:
                raise BoundsError(f"unknown bound factor(s) {sorted(unknown)}; known {sorted(f)}")
            f.update(factors)
        theta = np.asarray(theta, float).ravel()
        names = tuple(names) or tuple(f"theta[{i}]" for i in range(theta.size))
        zero = theta == 0
        if zero.any() and zero_scale is None:
            raise BoundsError(
                f"nominal value of {names[int(np.argmax(zero))]} is 0: bounds relative to it "
                "are undefined; set [bounds] zero_scale = S in the scenario (its bounds are "
                "then [-5 S, 5 S], S in its units), or use the non-adaptive law")
        a = np.abs(theta)
        pos = theta > 0
        out = {}
        mirror = {"L": "U", "l": "u", "m": "M", "M": "m", "u": "l", "U": "L"}
        sym = {"L": -f["U"], "l": -f["u"], "m": -f["M"], "M": f["M"], "u": f["u"], "U": f["U"]}
        for k in "LlmMuU":
            v = np.where(pos, f[k] * a, -f[mirror[k]] * a)
            if zero.any() and zero_scale is not None:  # (None with a zero raised above)
                v = np.where(zero, sym[k] * float(zero_scale), v)
            out[k] = v
        return cls(names=names, **out)

    def contains(self, theta: ArrayLike) -> bool:
        """Whether ``theta`` lies inside ``[L, U]`` element-wise.

        Parameters
        ----------
        theta : array_like
            The parameters.

        Returns
        -------
        bool
            Whether every one is inside.
        """
        theta = np.asarray(theta)
        return bool(np.all((theta >= self.L) & (theta <= self.U)))
