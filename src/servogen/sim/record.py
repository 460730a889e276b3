"""Recording a run: every ``record_every``-th sample kept, running checks over every sample.

Both loops (:mod:`servogen.sim.loop`, :mod:`servogen.sim.fused`) hand the
:class:`Recorder` blocks of consecutive samples (at most ``block`` of them); it keeps the
samples ``k = 0, r, 2r, ...`` (``r = record_every``) and the last one, so memory grows
with ``duration / (r T)``, not with the number of samples, and accumulates over *every*
sample the numbers a decimated record would miss: the largest and RMS tracking and
observation errors after the settling time, the peak torque, and the smallest margin of
``theta_hat`` to its bounds ``[L, U]``. Knows nothing of controllers, plants or files.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from servogen.control.bounds import Bounds

MAX_RECORD_BYTES = 4 * 2**30
"""Largest record a run may keep (4 GiB); beyond it set ``record_every``."""


def signal_widths(n: int, p: int) -> dict[str, int]:
    """Name -> values per sample of each recorded signal (0: a scalar per sample), in the
    order of :func:`record_layout`.

    Parameters
    ----------
    n : int
        The number of joints.
    p : int
        The number of base parameters.

    Returns
    -------
    dict
        Signal name -> width.
    """
    return {"t": 0, "q": n, "qd": n, "y": 2, "y_meas": 2, "y_hat": 2, "theta_hat": p,
            "sigma": 2, "tau": n, "y_d": 2, "zeta_1": 0}


def record_layout(n: int, p: int) -> tuple[dict[str, int | slice], int]:
    """The columns of one recorded sample: ``(layout, width)``, ``layout`` name -> slice
    (a column index for a scalar signal). Every loop writes its samples in this layout
    (the fused loop's generated code too), so that a block of samples is recorded with
    one copy; ``q, qd`` are adjacent (the plant state) and ``y_d, zeta_1`` last (the
    law's auxiliary outputs).

    Parameters
    ----------
    n : int
        The number of joints.
    p : int
        The number of base parameters.

    Returns
    -------
    tuple of (dict, int)
        ``(layout, width)``: name -> slice or column, and the number of columns.
    """
    out: dict[str, int | slice] = {}
    i = 0
    for name, w in signal_widths(n, p).items():
        out[name] = i if w == 0 else slice(i, i + w)
        i += max(w, 1)
    return out, i


def n_recorded(n_samples: int, record_every: int) -> int:
    """Rows kept of a run of ``n_samples`` samples: every ``record_every``-th and the last.

    Parameters
    ----------
    n_samples : int
        The run's samples.
    record_every : int
        Every how many samples one is kept.

    Returns
    -------
    int
        The number of rows.
    """
    return (n_samples - 1) // record_every + 2 if n_samples else 0


def record_bytes(n_samples: int, n: int, p: int, record_every: int = 1) -> int:
    """Bytes of the record of a run (float64).

    Parameters
    ----------
    n_samples : int
        The run's samples.
    n : int
        The number of joints.
    p : int
        The number of base parameters.
    record_every : int
        Every how many samples one is kept.

    Returns
    -------
    int
        Bytes.
    """
    return 8 * record_layout(n, p)[1] * n_recorded(n_samples, record_every)


class Recorder:
    """The record of one run of ``n_samples`` samples.

    Samples arrive in blocks, in increasing time: a block is an array ``(width, m)``,
    one column per sample, its rows the signals of :func:`record_layout` (signal-major,
    so that each signal's values are contiguous: the running checks reduce rows).

    Parameters
    ----------
    n_samples : int
        Samples the run will have at most.
    n : int
        The number of joints.
    p : int
        The number of base parameters.
    record_every : int >= 1
        Keep every ``record_every``-th sample (and the last).
    block : int
        The largest block :meth:`add_block` receives.
    bounds : Bounds or None
        The running check of ``theta_hat`` (None: no check).
    settle : float
        Errors are accumulated from this time on (s).

    Attributes
    ----------
    layout : dict
        Name -> slice or column (:func:`record_layout`).
    width : int
        Columns of one sample (:func:`record_layout`).
    block : numpy.ndarray
        ``(width, block)``, for loops that fill a block sample by sample (then
        :meth:`add_block` ``(block, m)``).
    buffer : dict
        The block's signals by name (views, time first, like :meth:`signals`).
    k : int
        Samples recorded so far.
    """

    def __init__(self, n_samples: int, n: int, p: int, record_every: int = 1, block: int = 1000,
                 bounds: Bounds | None = None, settle: float = 0.0):
        self.r = int(record_every)
        self.layout, self.width = record_layout(n, p)
        self.store = np.zeros((self.width, n_recorded(n_samples, self.r)))
        self.block = np.zeros((self.width, block))
        self.buffer = self.views(self.block)
        self.rows = 0
        self.k = 0
        self.bounds = bounds
        self.settle = float(settle)
        self._last = np.zeros(self.width)
        self._acc: dict[str, Any] = {"tracking_max": np.zeros(2), "tracking_ss": np.zeros(2),
                     "observation_max": np.zeros(2), "observation_ss": np.zeros(2),
                     "n_settled": 0, "peak_tau": np.zeros(n),
                     "margin_L": np.full(p, np.inf), "margin_U": np.full(p, np.inf)}

    def views(self, a: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """The signals of the signal-major array ``a`` by name, time first (``(samples,)``
        or ``(samples, width)``): views, no copies.

        Parameters
        ----------
        a : numpy.ndarray
            ``(width, samples)``, in :attr:`layout`.

        Returns
        -------
        dict
            Name -> view.
        """
        return {name: a[c] if isinstance(c, int) else a[c].T for name, c in self.layout.items()}

    def add(self, rows: Mapping[str, NDArray[np.float64]], m: int) -> None:
        """Record the next ``m <= block`` samples given by name, time first,
        ``rows[name][:m]`` (the ``k``-th to ``k+m-1``-th): :meth:`add_block` of them.

        Parameters
        ----------
        rows : dict
            Name -> array of at least ``m`` samples, time first.
        m : int
            The number of samples.
        """
        for name, v in self.buffer.items():
            v[:m] = rows[name][:m]
        self.add_block(self.block, m)

    def add_block(self, block: NDArray[np.float64], m: int) -> None:
        """Record the next ``m`` samples, the columns ``block[:, :m]``.

        Parameters
        ----------
        block : numpy.ndarray
            ``(width, >= m)``, in :attr:`layout`.
        m : int
            The number of samples.
        """
        if m <= 0:
            return
        k0 = self.k
        first = (-k0) % self.r  # the first sample on the grid k = 0, r, 2r...
        if first < m:
            cnt = len(range(first, m, self.r))
            self.store[:, self.rows:self.rows + cnt] = block[:, first:m:self.r]
            self.rows += cnt
        self._last[:] = block[:, m - 1]
        self._accumulate(block, m)
        self.k = k0 + m

    def _accumulate(self, block, m):
        acc, c = self._acc, self.layout
        s = int(np.searchsorted(block[c["t"], :m], self.settle - 1e-12))  # first settled sample
        if s < m:
            y = block[c["y"], s:m]
            for name, ref in (("tracking", "y_d"), ("observation", "y_hat")):
                e = y - block[c[ref], s:m]
                np.maximum(acc[f"{name}_max"], np.abs(e).max(axis=1), out=acc[f"{name}_max"])
                acc[f"{name}_ss"] += np.einsum("ij,ij->i", e, e)
            acc["n_settled"] += m - s
        np.maximum(acc["peak_tau"], np.abs(block[c["tau"], :m]).max(axis=1), out=acc["peak_tau"])
        if self.bounds is not None:  # min_k (th_k - L) = min_k th_k - L: rounding is monotone
            th = block[c["theta_hat"], :m]
            np.minimum(acc["margin_L"], th.min(axis=1) - self.bounds.L, out=acc["margin_L"])
            np.minimum(acc["margin_U"], self.bounds.U - th.max(axis=1), out=acc["margin_U"])

    def signals(self) -> dict[str, NDArray[np.float64]]:
        """The kept samples, the last sample included (views of the record: no copy).

        Returns
        -------
        dict
            Name -> array, time first.
        """
        rows = self.rows
        if self.k and (self.k - 1) % self.r:  # the last sample is not on the grid: the
            self.store[:, rows] = self._last  # record's spare column holds it
            rows += 1
        return self.views(self.store[:, :rows])

    def running(self) -> dict[str, Any]:
        """The checks over every sample so far (JSON-serialisable; saved in ``meta``).

        Returns
        -------
        dict
            The accumulated maxima, margins and counts.
        """
        acc = self._acc
        ns = acc["n_settled"]
        out: dict[str, Any] = {"n_samples": self.k, "record_every": self.r, "settle_time": self.settle,
               "n_settled": ns}
        for name in ("tracking", "observation"):
            out[f"{name}_max_px"] = acc[f"{name}_max"].tolist() if ns else None
            out[f"{name}_rms_px"] = np.sqrt(acc[f"{name}_ss"] / ns).tolist() if ns else None
        out["peak_torque_Nm"] = acc["peak_tau"].tolist() if self.k else None
        if self.bounds is not None and self.k:
            margin = np.minimum(acc["margin_L"], acc["margin_U"])
            out["theta_hat_margin"] = margin.tolist()  # min over samples of the distance to [L, U]
            out["theta_hat_in_bounds"] = bool(np.all(margin >= 0))
        return out
