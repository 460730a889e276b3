"""Recorded joint data for identification: reading, checking, filtering, differentiation.

Formats (chosen by the file name):

- ``.csv``: a header row, then one row per sample; columns ``t, q_1..q_n, tau_1..tau_n``
  and optionally ``qd_1..qd_n`` and ``qdd_1..qdd_n`` (any order; other columns ignored).
- ``.npz``: the same names as 1-D arrays, or 2-D arrays ``q, tau[, qd, qdd]`` of shape
  ``(N, n)`` with ``t`` — the layout of a servogen ``result.npz`` (a closed-loop run:
  ``t, q, qd, tau, ...``; a folder holding ``result.npz`` may be given). The plant's
  ``v_s`` is taken from the ``summary.json`` next to it.
- ``.parquet``: the column names of the CSV (needs ``pyarrow``).

Units: SI (rad, m, N m, N, s). Samples must be in increasing time.

Missing rates are estimated: when ``qd`` or ``qdd`` is not given, ``q`` (and a given
``qd``) is low-pass filtered with a zero-phase Butterworth filter (order
:data:`FILTER_ORDER` = 4, forward and backward: ``scipy.signal.sosfiltfilt``, the
second-order-sections form of ``filtfilt``; cut-off ``cutoff`` Hz, default
:data:`DEFAULT_CUTOFF`), the rates are central differences of the filtered signals
(``numpy.gradient``, second order), and ``ceil(fs / (2 cutoff))`` samples are dropped
at each end (the filter's edge transient). The filter extends the signal at each end by
its odd reflection over ``3 fs / cutoff`` samples (three cut-off periods; scipy's
default pad of 15 samples left an edge transient of 8e-4 rad in ``q`` and 0.03 rad/s in
``q'`` on a 5 s closed-loop record filtered at 3.2 Hz, 20 times the interior error). The torques are kept as measured; the
regression then applies the same filter to them and to every regressor column
(*parallel filtering*, :func:`servogen.identify.regressor.build_regression`), which
removes the noise above the cut-off without biasing the fit. The default 2 Hz suits the
default excitation (harmonics up to 0.5 Hz): choose 3-5 times the highest frequency of
the motion. Given ``qd`` and ``qdd`` are used as they are, and nothing is filtered.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import IdentificationError

DEFAULT_CUTOFF = 2.0   # Hz
FILTER_ORDER = 4
UNIFORM_RTOL = 1e-3    # sample-time deviation allowed for filtering, relative to the median
EDGE_PERIODS = 0.5     # samples dropped at each end after filtering: this many cut-off periods
PAD_PERIODS = 3.0      # the filter's odd extension at each end: this many cut-off periods
PARALLEL_EDGE_PERIODS = 1.0   # rows dropped at each end of the filtered regression


@dataclass
class JointData:
    """Samples ready for the regressor: ``t`` (N,), ``q, qd, qdd, tau`` (N, n).

    Attributes
    ----------
    t : numpy.ndarray
        ``(N,)`` times (s).
    q, qd, qdd, tau : numpy.ndarray
        ``(N, n)`` each.
    source : str
        The file they came from.
    estimated : tuple of str
        The rates estimated by differentiation (``"qd"``, ``"qdd"``).
    filter : dict
        The filter applied (cut-off, order), if any.
    v_s : float or None
        A result's Coulomb smoothing velocity.
    robot : str or None
        A result's robot.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    source: str = ""
    estimated: tuple[str, ...] = ()
    filter: dict[str, Any] = field(default_factory=dict)
    v_s: float | None = None       # from a result's summary.json
    robot: str | None = None       # from a result's summary.json

    @property
    def N(self) -> int:
        return self.t.size

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def lowpass(self) -> ParallelFilter | None:
        """The filter applied to the signals, for parallel filtering (a
        :class:`ParallelFilter`), or None.

        Returns
        -------
        ParallelFilter or None
            The filter (a callable).
        """
        if not self.filter:
            return None
        fs, fc, order = self.filter["sample_rate_hz"], self.filter["cutoff_hz"], self.filter["order"]
        return ParallelFilter(fs, fc, order)

    @property
    def sample_rate(self) -> float:
        return float(1.0 / np.median(np.diff(self.t))) if self.N > 1 else float("nan")


@dataclass(frozen=True)
class ParallelFilter:
    """``x -> zero_phase_lowpass(x, fs, cutoff, order)`` along axis 0, and ``edge``: the rows
    to drop at each end of the filtered regression (``ceil(PARALLEL_EDGE_PERIODS fs /
    cutoff)``). Next to the ends the padded filter multiplies the noise: its variance
    within 0.1 s of an end of a 3 Hz filter at 1 kHz is 54 times that in the interior,
    doubling the residual's power over a 10 s record; one cut-off period in, it is 1.01.

    Attributes
    ----------
    fs : float
        The sampling rate (Hz).
    cutoff : float
        The cut-off (Hz).
    order : int
        The Butterworth filter's order.
    """

    fs: float
    cutoff: float
    order: int = FILTER_ORDER

    @property
    def edge(self) -> int:
        return int(math.ceil(PARALLEL_EDGE_PERIODS * self.fs / self.cutoff))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``x`` filtered along its first axis (:func:`zero_phase_lowpass`).

        Parameters
        ----------
        x : numpy.ndarray
            The signal(s), time first.

        Returns
        -------
        numpy.ndarray
            The filtered signal.
        """
        return zero_phase_lowpass(x, self.fs, self.cutoff, self.order)


# ---- reading ---------------------------------------------------------------------------------

def _read_csv(p: Path) -> dict[str, np.ndarray]:
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise IdentificationError(f"{p}: not a UTF-8 text (CSV) file") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise IdentificationError(f"{p}: empty CSV file (need a header row t, q_1, ..., tau_1, ...)")
    header = [h.strip().strip('"') for h in lines[0].split(",")]
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise IdentificationError(f"{p}: column {dup!r} appears twice in the header")
    rows = []
    for r, ln in enumerate(lines[1:], 2):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise IdentificationError(f"{p}: row {r} has {len(cells)} values, the header {len(header)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise IdentificationError(f"{p}: row {r}: {bad.strip()!r} is not a number") from None
    arr = np.array(rows, float).reshape(len(rows), len(header))
    return {h: arr[:, j] for j, h in enumerate(header)}


def _is_float(s) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _read_npz(p: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(p, allow_pickle=False) as f:
            return {k: np.asarray(f[k]) for k in f.files}
    except (OSError, ValueError) as e:
        raise IdentificationError(f"{p}: not a readable NPZ file ({e})") from None


def _read_parquet(p: Path) -> dict[str, np.ndarray]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise IdentificationError(f"{p}: reading Parquet needs pyarrow (pip install 'servogen[identify]')") from None
    try:
        table = pq.read_table(p)
    except Exception as e:  # noqa: BLE001 - pyarrow raises several types for a bad file
        raise IdentificationError(f"{p}: not a readable Parquet file ({type(e).__name__}: {e})") from None
    return {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}


def read_columns(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The named arrays of a data file, and metadata (``v_s``, ``robot``) of a result.

    Parameters
    ----------
    path : str or Path
        A CSV, Parquet or ``result.npz`` file (or a result's folder).

    Returns
    -------
    tuple
        ``(columns, metadata)``.
    """
    p = Path(path)
    if p.is_dir():
        if (p / "result.npz").is_file():
            p = p / "result.npz"
        else:
            raise IdentificationError(f"{p}: a folder without result.npz; give a CSV, NPZ or Parquet file")
    if not p.is_file():
        raise IdentificationError(f"data file {str(p)!r} does not exist")
    suffix = p.suffix.lower()
    readers = {".csv": _read_csv, ".npz": _read_npz, ".parquet": _read_parquet, ".pq": _read_parquet}
    if suffix not in readers:
        raise IdentificationError(f"{p}: unknown data format {suffix!r}; use .csv, .npz or .parquet")
    cols = readers[suffix](p)
    meta = {}
    summary = p.with_name("summary.json")
    if suffix == ".npz" and summary.is_file():
        try:
            doc = json.loads(summary.read_text())
            m = doc.get("meta", {})
            meta["robot"] = m.get("robot")
            plant = ((m.get("scenario") or {}).get("data") or {}).get("plant") or {}
            meta["v_s"] = float(plant.get("v_s", 0.01))
        except (OSError, ValueError, AttributeError, TypeError):
            pass
    return cols, meta


def _signal(cols, name, n, N, source, required) -> np.ndarray | None:
    """``(N, n)`` from a 2-D ``name`` array or the columns ``name_1..name_n``."""
    if name in cols and np.ndim(cols[name]) == 2:
        a = np.asarray(cols[name])
        if a.shape[1] != n:
            raise IdentificationError(f"{source}: {name!r} has {a.shape[1]} columns, the robot {n} joints")
        return a
    names = [f"{name}_{i}" for i in range(1, n + 1)]
    have = [k for k in names if k in cols]
    if not have:
        if name in cols and np.ndim(cols[name]) == 1 and n == 1:
            return np.asarray(cols[name])[:, None]
        if required:
            raise IdentificationError(
                f"{source}: missing columns {', '.join(names)} (need t, q_1..q_{n}, tau_1..tau_{n}; "
                f"optional qd_*, qdd_*)")
        return None
    missing = [k for k in names if k not in cols]
    if missing:
        raise IdentificationError(f"{source}: missing column{'s' if len(missing) > 1 else ''} "
                                  f"{', '.join(missing)} (the robot has {n} joints)")
    return np.column_stack([np.asarray(cols[k]) for k in names])


def raw_signals(cols: dict[str, np.ndarray], n: int, source: str = "data") -> dict[str, np.ndarray]:
    """``t, q, tau`` and, if present, ``qd, qdd`` as float arrays, checked: present,
    numeric, of one length, finite, ``t`` strictly increasing.

    Parameters
    ----------
    cols : dict
        The file's columns.
    n : int
        The robot's joints.
    source : str
        The file, for the messages.

    Returns
    -------
    dict
        Name -> array.
    """
    if "t" not in cols:
        raise IdentificationError(f"{source}: missing column 't' (time, s)")
    out = {"t": cols["t"]}
    for name, req in (("q", True), ("tau", True), ("qd", False), ("qdd", False)):
        s = _signal(cols, name, n, None, source, req)
        if s is not None:
            out[name] = s
    lengths = {}
    for k, v in out.items():
        try:
            v = np.asarray(v, float)
        except (TypeError, ValueError):
            raise IdentificationError(f"{source}: {k!r} is not numeric") from None
        if k == "t":
            v = v.reshape(-1)
        out[k] = v
        lengths[k] = v.shape[0]
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}: {v}" for k, v in lengths.items())
        raise IdentificationError(f"{source}: signals of different lengths ({desc} samples)")
    for k, v in out.items():
        V = v.reshape(v.shape[0], -1)
        bad = ~np.isfinite(V)
        if bad.any():
            r, c = (int(x) for x in np.argwhere(bad)[0])
            col = k if v.ndim == 1 else f"{k}_{c + 1}"
            when = f" (t = {out['t'][r]:g})" if k != "t" else ""
            raise IdentificationError(f"{source}: {col} is {V[r, c]} at sample {r}{when}; every value must be finite")
    t = out["t"]
    if t.size < 2:
        raise IdentificationError(f"{source}: {t.size} sample(s); identification needs many")
    if not (np.diff(t) > 0).all():
        r = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise IdentificationError(f"{source}: t is not strictly increasing at sample {r + 1} "
                                  f"(t = {t[r]:g}, then {t[r + 1]:g})")
    return out


# ---- filtering and differentiation --------------------------------------------------------------

def edge_samples(fs: float, cutoff: float) -> int:
    """Samples dropped at each end after filtering: ``ceil(EDGE_PERIODS fs / cutoff)``.

    Parameters
    ----------
    fs : float
        The sampling rate (Hz).
    cutoff : float
        The cut-off (Hz).

    Returns
    -------
    int
        The number of samples.
    """
    return int(math.ceil(EDGE_PERIODS * fs / cutoff))


def zero_phase_lowpass(x: np.ndarray, fs: float, cutoff: float,
                       order: int = FILTER_ORDER) -> np.ndarray:
    """Butterworth low-pass of order ``order`` applied forward and backward (zero phase)
    along the first axis of ``x``, the signal extended at each end by its odd reflection
    over ``PAD_PERIODS fs / cutoff`` samples (scipy's default, ``3 (2 sections + 1)``
    samples, is far shorter than the filter's memory).

    Parameters
    ----------
    x : numpy.ndarray
        The signal(s), time first.
    fs : float
        The sampling rate (Hz).
    cutoff : float
        The cut-off (Hz).
    order : int
        The filter's order.

    Returns
    -------
    numpy.ndarray
        The filtered signal.
    """
    from scipy.signal import butter, sosfiltfilt

    sos = butter(order, cutoff, btype="low", fs=fs, output="sos")
    pad = min(int(x.shape[0]) - 1, int(math.ceil(PAD_PERIODS * fs / cutoff)))
    return sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=pad)


def prepare(sig: dict[str, np.ndarray], cutoff: float | None = None, order: int = FILTER_ORDER,
            source: str = "data") -> JointData:
    """Rates and filtering of checked signals (see the module docstring).

    Parameters
    ----------
    sig : dict
        Output of :func:`raw_signals`.
    cutoff : float, optional
        Filter cut-off in Hz (default :data:`DEFAULT_CUTOFF`); used only when a rate is
        estimated.
    order : int
        The filter's order.
    source : str
        The file, for the messages.

    Returns
    -------
    JointData
        The samples.
    """
    t, q, tau = sig["t"], sig["q"], sig["tau"]
    qd, qdd = sig.get("qd"), sig.get("qdd")
    if qd is not None and qdd is not None:
        return JointData(t, q, qd, qdd, tau, source)
    dt = np.diff(t)
    h = float(np.median(dt))
    if np.abs(dt - h).max() > UNIFORM_RTOL * h:
        raise IdentificationError(
            f"{source}: the sampling is not uniform (steps {dt.min():.6g} to {dt.max():.6g} s); estimating "
            "qd, qdd needs uniform samples: resample the data or give qd_*, qdd_* columns")
    fs = 1.0 / h
    cutoff = DEFAULT_CUTOFF if cutoff is None else float(cutoff)
    if not (math.isfinite(cutoff) and 0 < cutoff < 0.5 * fs):
        raise IdentificationError(f"--cutoff {cutoff:g} Hz must be positive and below the Nyquist "
                                  f"frequency {0.5 * fs:g} Hz of the data")
    trim = edge_samples(fs, cutoff)
    pad = 3 * (2 * (order // 2 + order % 2) + 1)
    if t.size <= max(pad, 2 * trim + 3):
        raise IdentificationError(
            f"{source}: {t.size} samples are too few to filter at {cutoff:g} Hz (need more than "
            f"{max(pad, 2 * trim + 3)}); record longer or give qd_*, qdd_* columns")
    qf = zero_phase_lowpass(q, fs, cutoff, order)
    estimated = []
    if qd is None:
        qdf = np.gradient(qf, h, axis=0, edge_order=2)
        estimated.append("qd")
    else:
        qdf = zero_phase_lowpass(qd, fs, cutoff, order)
    qddf = np.gradient(qdf, h, axis=0, edge_order=2)
    estimated.append("qdd")
    s = slice(trim, t.size - trim)
    filt = {"kind": "butterworth zero-phase (sosfiltfilt)", "order": order, "cutoff_hz": cutoff,
            "sample_rate_hz": fs, "trimmed_samples_per_end": trim,
            "filtered": ["q", "qd (given)" if "qd" not in estimated else "q before differentiation",
                         "tau and every regressor column (parallel filtering)"]}
    return JointData(t[s], qf[s], qdf[s], qddf[s], tau[s], source, tuple(estimated), filt)


def load_data(path: str | Path, n: int, cutoff: float | None = None,
              order: int = FILTER_ORDER) -> JointData:
    """Read, check and prepare a data file for an ``n``-joint robot.

    Parameters
    ----------
    path : str or Path
        The data file.
    n : int
        The robot's joints.
    cutoff : float, optional
        The filter's cut-off (Hz).
    order : int
        The filter's order.

    Returns
    -------
    JointData
        The samples.
    """
    cols, meta = read_columns(path)
    src = str(path)
    data = prepare(raw_signals(cols, n, src), cutoff, order, src)
    data.v_s = meta.get("v_s")
    data.robot = meta.get("robot")
    return data


def write_csv(path: str | Path, t: ArrayLike, q: np.ndarray, tau: np.ndarray,
              qd: np.ndarray | None = None, qdd: np.ndarray | None = None) -> Path:
    """Write samples in the CSV layout of the module docstring (full precision).

    Parameters
    ----------
    path : str or Path
        The file.
    t : array_like
        ``(N,)`` times (s).
    q, tau : numpy.ndarray
        ``(N, n)`` each.
    qd, qdd : numpy.ndarray, optional
        ``(N, n)`` each.

    Returns
    -------
    pathlib.Path
        The file.
    """
    p = Path(path)
    n = q.shape[1]
    cols, names = [np.asarray(t)[:, None], q], ["t"] + [f"q_{i}" for i in range(1, n + 1)]
    for arr, nm in ((qd, "qd"), (qdd, "qdd")):
        if arr is not None:
            cols.append(arr)
            names += [f"{nm}_{i}" for i in range(1, n + 1)]
    cols.append(tau)
    names += [f"tau_{i}" for i in range(1, n + 1)]
    np.savetxt(p, np.hstack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return p
