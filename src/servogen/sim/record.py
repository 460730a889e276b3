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

import numpy as np

MAX_RECORD_BYTES = 4 * 2**30
"""Largest record a run may keep (4 GiB); beyond it set ``record_every``."""


def signal_widths(n, p):
    """Name -> values per sample of each recorded signal (0: a scalar per sample)."""
    return {"t": 0, "q": n, "qd": n, "y": 2, "y_meas": 2, "y_d": 2, "y_hat": 2, "tau": n,
            "theta_hat": p, "sigma": 2, "zeta_1": 0}


def n_recorded(n_samples, record_every):
    """Rows kept of a run of ``n_samples`` samples: every ``record_every``-th and the last."""
    return (n_samples - 1) // record_every + 2 if n_samples else 0


def record_bytes(n_samples, n, p, record_every=1):
    """Bytes of the record of a run (float64)."""
    width = sum(max(w, 1) for w in signal_widths(n, p).values())
    return 8 * width * n_recorded(n_samples, record_every)


def _zeros(rows, width):
    return np.zeros(rows) if width == 0 else np.zeros((rows, width))


class Recorder:
    """The record of one run of ``n_samples`` samples.

    Parameters
    ----------
    n_samples : int, samples the run will have at most
    n, p : joints, base parameters
    record_every : int >= 1, keep every ``record_every``-th sample (and the last)
    block : int, the largest block :meth:`add` receives
    bounds : Bounds or None, the running check of ``theta_hat`` (None: no check)
    settle : float, s, errors are accumulated from this time on

    Attributes
    ----------
    buffer : dict name -> array of ``block`` rows, for loops that fill a block sample by
        sample (then :meth:`add` ``(buffer, m)``)
    k : int, samples recorded so far
    """

    def __init__(self, n_samples, n, p, record_every=1, block=1000, bounds=None, settle=0.0):
        self.r = int(record_every)
        self.widths = signal_widths(n, p)
        rows = n_recorded(n_samples, self.r)
        self.store = {k: _zeros(rows, w) for k, w in self.widths.items()}
        self.buffer = {k: _zeros(block, w) for k, w in self.widths.items()}
        self.rows = 0
        self.k = 0
        self.bounds = bounds
        self.settle = float(settle)
        self._last = {k: _zeros(1, w) for k, w in self.widths.items()}
        self._acc = {"tracking_max": np.zeros(2), "tracking_ss": np.zeros(2),
                     "observation_max": np.zeros(2), "observation_ss": np.zeros(2),
                     "n_settled": 0, "peak_tau": np.zeros(n),
                     "margin_L": np.full(p, np.inf), "margin_U": np.full(p, np.inf)}

    def add(self, rows, m):
        """Record the next ``m`` samples, ``rows[name][:m]`` (the ``k``-th to ``k+m-1``-th)."""
        if m <= 0:
            return
        k0 = self.k
        first = (-k0) % self.r  # the first row on the grid k = 0, r, 2r...
        if first < m:
            idx = slice(first, m, self.r)
            cnt = len(range(first, m, self.r))
            for name, a in rows.items():
                self.store[name][self.rows:self.rows + cnt] = a[idx]
            self.rows += cnt
        for name, a in rows.items():
            self._last[name][0] = a[m - 1]
        self._accumulate(rows, m)
        self.k = k0 + m

    def _accumulate(self, rows, m):
        acc = self._acc
        t = rows["t"][:m]
        sel = t >= self.settle - 1e-12
        if sel.any():
            y = rows["y"][:m][sel]
            for name, ref in (("tracking", "y_d"), ("observation", "y_hat")):
                e = y - rows[ref][:m][sel]
                np.maximum(acc[f"{name}_max"], np.max(np.abs(e), axis=0), out=acc[f"{name}_max"])
                acc[f"{name}_ss"] += np.sum(e * e, axis=0)
            acc["n_settled"] += int(np.count_nonzero(sel))
        np.maximum(acc["peak_tau"], np.max(np.abs(rows["tau"][:m]), axis=0), out=acc["peak_tau"])
        if self.bounds is not None:
            th = rows["theta_hat"][:m]
            np.minimum(acc["margin_L"], np.min(th - self.bounds.L, axis=0), out=acc["margin_L"])
            np.minimum(acc["margin_U"], np.min(self.bounds.U - th, axis=0), out=acc["margin_U"])

    def signals(self):
        """The kept samples, the last sample included (views of the record: no copy)."""
        rows = self.rows
        if self.k and (self.k - 1) % self.r:  # the last sample is not on the grid: the
            for k, v in self.store.items():  # record's spare row holds it
                v[rows] = self._last[k][0]
            rows += 1
        return {k: v[:rows] for k, v in self.store.items()}

    def running(self):
        """The checks over every sample so far (JSON-serialisable; saved in ``meta``)."""
        acc = self._acc
        ns = acc["n_settled"]
        out = {"n_samples": self.k, "record_every": self.r, "settle_time": self.settle,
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
