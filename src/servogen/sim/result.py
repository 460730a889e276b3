"""Simulation results: named signals, status, metrics; saved as ``result.npz`` and
``summary.json``; loaded back with :meth:`Result.load`; plotted by :mod:`servogen.sim.figures`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import InputFileError, OutputError
from servogen.util.atomic import file_set
from servogen.util.json_text import dumps

if TYPE_CHECKING:
    from servogen.errors import Status
    from servogen.util.atomic import FileSet
    from servogen.util.prefork import Prefork

MANIFEST = "summary.json"
"""The file a result folder's set is complete with (written last)."""

REQUIRED = ("t", "q", "qd", "y", "y_d", "y_hat", "tau", "theta_hat", "sigma", "zeta_1")


def settle_time(duration: float, settle: float | None = None) -> float:
    """Default settling time: 15 s, or the second half of runs shorter than 30 s.

    Parameters
    ----------
    duration : float
        The run's length (s).
    settle : float, optional
        An explicit settling time (s): returned as it is.

    Returns
    -------
    float
        The time (s) from which the metrics are taken.
    """
    if settle is not None:
        return float(settle)
    return 15.0 if duration >= 30.0 else duration / 2.0


class Result:
    """A closed-loop run: signals sampled at the control instants ``t_k``.

    Parameters
    ----------
    signals : dict
        Name -> array, first axis time (at least :data:`REQUIRED`).
    meta : dict
        JSON-serialisable description of the run (scenario, bounds, wall time...).
    status : servogen.errors.Status or str
        How the run ended: ``"ok"``, ``"interrupted"``, ``"diverged"``, ``"non-finite"``,
        ``"singular"``, ``"lost"`` or ``"error"``.
    message : str
        Why the run stopped early (empty when ``status == "ok"``).

    Notes
    -----
    With ``record_every > 1`` the signals hold every n-th sample (and the last);
    :meth:`metrics` then takes the errors, peak torque and ``theta_hat`` check from
    ``meta["running"]``, accumulated over every sample.
    """

    def __init__(self, signals: Mapping[str, ArrayLike], meta: Mapping[str, Any] | None = None,
                 status: Status | str = "ok", message: str = ""):
        self.signals = {k: np.asarray(v) for k, v in signals.items()}
        self.meta = dict(meta or {})
        self.status = status
        self.message = message
        self._summary: dict[str, Any] | None = None

    def __getattr__(self, name):
        sig = self.__dict__.get("signals", {})
        if name in sig:
            return sig[name]
        raise AttributeError(name)

    def __repr__(self):
        t = self.signals.get("t", np.zeros(1))
        return (f"Result({self.meta.get('scenario', {}).get('name', '?')!r}, status={self.status!r},"
                f" {len(t)} samples, t_end={t[-1] if len(t) else 0:.3f} s)")

    # -------------------------------------------------------------- metrics
    def metrics(self, settle: float | None = None) -> dict[str, Any]:
        """Error and torque metrics after the settling time (``settle``; default the
        scenario's ``settle``, else :func:`settle_time`), over every sample when the run
        accumulated them (``meta["running"]``), else over the recorded ones.

        Parameters
        ----------
        settle : float, optional
            The settling time (s); default the scenario's, else :func:`settle_time`.

        Returns
        -------
        dict
            The metrics ``summary.json`` records: the settling time, status and message, the
            largest tracking and observation errors per coordinate, the peak torque, whether
            ``theta_hat`` stayed in its bounds, the sample counts.
        """
        t = self.signals["t"]
        duration = float(self.meta.get("duration", t[-1] if len(t) else 0.0))
        ts = settle_time(duration, self.meta.get("settle") if settle is None else settle)
        if self.meta.get("space") == "joint":
            return self._joint_metrics(ts)
        running = self.meta.get("running")
        if running and abs(running.get("settle_time", -1.0) - ts) > 1e-12:
            running = None  # another settling time: only the recorded samples know
        m: dict[str, Any] = {"settle_time": ts, "status": self.status, "message": self.message,
                             "t_end": float(t[-1]) if len(t) else 0.0,
                             "n_samples": running["n_samples"] if running else len(t), "n_recorded": len(t)}
        keys = ("tracking_max_px", "tracking_rms_px", "observation_max_px",
                "observation_rms_px", "peak_torque_Nm")
        if running:
            m.update({k: running[k] for k in keys})
        else:
            sel = t >= ts - 1e-12
            for name, ref in (("tracking", "y_d"), ("observation", "y_hat")):
                e = self.signals["y"][sel] - self.signals[ref][sel]
                if e.size:
                    m[f"{name}_max_px"] = np.max(np.abs(e), axis=0).tolist()
                    m[f"{name}_rms_px"] = np.sqrt(np.mean(e * e, axis=0)).tolist()
                else:
                    m[f"{name}_max_px"] = m[f"{name}_rms_px"] = None
            tau = self.signals["tau"]
            m["peak_torque_Nm"] = np.max(np.abs(tau), axis=0).tolist() if len(tau) else None
        b = self.meta.get("bounds")
        th = self.signals["theta_hat"]
        if running and "theta_hat_in_bounds" in running:
            m["theta_hat_in_bounds"] = running["theta_hat_in_bounds"]
            m["theta_hat_margin"] = running["theta_hat_margin"]
        elif b and len(th):
            L, U = np.asarray(b["L"]), np.asarray(b["U"])
            m["theta_hat_in_bounds"] = bool(np.all((th >= L) & (th <= U)))
        else:  # the non-adaptive law has no bounds (theta_hat does not move)
            m["theta_hat_in_bounds"] = None
        m["theta_hat_final"] = th[-1].tolist() if len(th) else None
        if "stop" in self.meta:
            m["stop"] = self.meta["stop"]
        for k in ("wall_time_s", "law", "path"):
            if k in self.meta:
                m[k] = self.meta[k]
        return m

    def _joint_metrics(self, ts):
        """A declared law's run (:mod:`servogen.sim.law_loop`): the joint errors ``q - q_d``
        after ``ts`` per joint (rad, or m for a prismatic joint) or, for an image law, the
        image errors ``y - y_d`` (px), the peak torque, the share of samples with a
        saturated torque, the law's final state."""
        s, t = self.signals, self.signals["t"]
        m = {"settle_time": ts, "status": self.status, "message": self.message,
             "t_end": float(t[-1]) if len(t) else 0.0, "n_samples": len(t)}
        sel = t >= ts - 1e-12
        ref = s.get("ref")
        if self.meta.get("reference_kind") == "image" and "y" in s:
            e = s["y"][sel] - ref[sel]  # an image law's error, px
            m["image_error_max_px"] = np.max(np.abs(e), axis=0).tolist() if e.size else None
            m["image_error_rms_px"] = np.sqrt(np.mean(e * e, axis=0)).tolist() if e.size else None
        elif ref is not None and ref.shape[1:] == s["q"].shape[1:]:
            e = s["q"][sel] - ref[sel]
            m["joint_error_max"] = np.max(np.abs(e), axis=0).tolist() if e.size else None
            m["joint_error_rms"] = np.sqrt(np.mean(e * e, axis=0)).tolist() if e.size else None
        m["peak_torque"] = np.max(np.abs(s["tau"]), axis=0).tolist() if len(t) else None
        m["saturated_fraction"] = float(np.mean(s["sat"])) if len(t) else 0.0
        m["state_final"] = s["x"][-1].tolist() if len(t) and s["x"].size else []
        if "theta_true" in self.meta and len(t):  # |theta_hat - theta| / |theta|, first and last
            a, b = self.meta["theta_hat_slice"]
            th, th_true = s["x"][:, a:b], np.asarray(self.meta["theta_true"], float)
            rel = np.linalg.norm(th[[0, -1]] - th_true, axis=1) / np.linalg.norm(th_true)
            m["theta_hat_error_start"], m["theta_hat_error_end"] = float(rel[0]), float(rel[1])
        for k in ("wall_time_s", "law", "path"):
            if k in self.meta:
                m[k] = self.meta[k]
        return m

    @property
    def summary(self) -> dict[str, Any]:
        """The metrics with the default settling time (:meth:`metrics`, computed once)."""
        if self._summary is None:
            self._summary = self.metrics()
        return self._summary

    # -------------------------------------------------------------- save/load
    def write(self, files: FileSet) -> None:
        """Write ``result.npz`` (signals) and ``summary.json`` (metrics, meta, the set's
        manifest) into ``files``, a :class:`servogen.util.atomic.FileSet` whose manifest is
        ``summary.json`` (the command line adds the figures and the MJCF to the same set).

        Parameters
        ----------
        files : servogen.util.atomic.FileSet
            The open file set to write into.
        """
        doc = {"status": self.status, "message": self.message, "metrics": self.metrics(),
               "meta": self.meta}
        text = dumps(doc, indent=2, default=_jsonable) + "\n"  # standard JSON
        try:
            with open(files.path("result.npz"), "wb") as f:
                # uncompressed: deflate took longer than the run. (numpy's stub types **kwds
                # as possibly its allow_pickle: bool; they are the signals' arrays here)
                np.savez(f, **self.signals)  # type: ignore[arg-type]
            files.path(MANIFEST).write_text(text, encoding="utf-8")
        except OSError as e:
            raise OutputError(f"cannot write the result into {files.folder}: "
                              f"{e.strerror or e}") from None

    def save(self, out_dir: str | Path) -> Path:
        """Write ``result.npz`` and ``summary.json`` into ``out_dir`` as one set
        (:func:`servogen.util.atomic.file_set`, ``summary.json`` last): a killed process
        leaves the old pair or the new one, or ``result.npz`` without ``summary.json``,
        which :meth:`load` refuses.

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The folder (created if missing).

        Returns
        -------
        pathlib.Path
            The folder written.
        """
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"cannot write the result into {out}: {e.strerror or e}") from None
        with file_set(out, MANIFEST) as files:
            self.write(files)
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> Result:
        """Read a result written by :meth:`save` (or ``servogen simulate``).

        Raises
        ------
        InputFileError
            When ``out_dir`` holds no complete result: ``summary.json`` (written last) is
            missing, or a file cannot be read.

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The folder holding ``result.npz`` and ``summary.json``.

        Returns
        -------
        Result
            The result as it was saved.
        """
        out = Path(out_dir)
        if not (out / MANIFEST).is_file():
            if (out / "result.npz").exists():
                raise InputFileError(
                    f"{out}: result.npz without summary.json, an incomplete result (its run "
                    "was stopped while writing, or is writing now); run it again")
            raise InputFileError(f"{out}: no result here (no summary.json); give the folder "
                                 "a run wrote (servogen simulate --out)")
        try:
            doc = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
            with np.load(out / "result.npz") as f:
                signals = {k: f[k] for k in f.files}
        except (OSError, ValueError) as e:
            raise InputFileError(f"{out}: cannot read the result: {e}") from None
        return cls(signals, doc.get("meta"), doc.get("status", "ok"), doc.get("message", ""))

    def plot(self, out_dir: str | Path | None = None, which: Iterable[str] | None = None,
             formats: Sequence[str] = ("png", "pdf"), files: FileSet | None = None,
             helper: Prefork | None = None) -> dict[str, Any]:
        """Draw the figures (see :func:`servogen.sim.figures.plot_result`, which draws
        them in ``helper``'s processes when given; a declared law's joint-space run:
        :func:`servogen.sim.joint_figures.plot_joint_result`).

        Parameters
        ----------
        out_dir : str or pathlib.Path, optional
            Where to write the figures (``<name>.<format>``); ``None``: only drawn.
        which : iterable of str, optional
            The figures to draw (default all).
        formats : sequence of str
            The file formats written.
        files : servogen.util.atomic.FileSet, optional
            Write into this file set instead of ``out_dir``.
        helper : servogen.util.prefork.Prefork, optional
            Draw the figures in its processes.

        Returns
        -------
        dict
            Each figure's name -> its ``matplotlib`` figure, or -> the paths written (with
            ``out_dir`` or ``files``).
        """
        if self.meta.get("space") == "joint":
            from servogen.sim.joint_figures import plot_joint_result

            return plot_joint_result(self, out_dir=out_dir, which=which, formats=formats,
                                     files=files)
        from servogen.sim.figures import plot_result

        return plot_result(self, out_dir=out_dir, which=which, formats=formats, files=files,
                           helper=helper)


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return str(o)
