"""Figures of a Result, apart from the simulation (matplotlib ``Figure`` objects, no pyplot:
drawing them never changes the process's matplotlib backend or global state).

The paper's Figures 2–5 and two more, each for a report:

- ``image``: ``y`` against ``y_d`` per coordinate, and the sizes ``|y - y_d|`` and
  ``|y - y_hat|`` on a log scale (the start-up transient and the steady state at once);
- ``tracking`` (``y - y_d``) and ``observation`` (``y - y_hat``): the whole run with the
  settling line labelled (where the metrics start), and beside it the samples after it,
  zoomed, titled with the largest value the metrics report;
- ``path``: the image-plane path against the reference, start and end marked;
- ``torques``; ``theta_hat``: each over ``|nominal|``, with the bounds ``[L, U]``.

Legends sit beside the axes, off the data; titles give ``phi'`` when it differs from
``phi``. Lines are decimated for drawing (:func:`decimate`: each bucket's extremes, so
peaks stay), margins are fixed (no layout engine) and PNGs are compressed at zlib level
1, which keeps six figures of a 40 s run to under a second of one core. Written as PNG
(and PDF on request), atomically (:mod:`servogen.util.atomic`) or into a file set with
the result; with a helper (:mod:`servogen.util.prefork`, forked by the command line when
the run starts, matplotlib imported there meanwhile by :func:`warm_up`) in two processes
at once, shared out by :data:`COST` — the same files.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from servogen.util.atomic import atomic_path

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from servogen.util.atomic import FileSet
    from servogen.util.prefork import Prefork

DPI = 120

FIGURES = ("image", "tracking", "observation", "path", "torques", "theta_hat")


class RunResult(Protocol):
    """What the figures read of a run: a :class:`servogen.sim.result.Result` (which
    imports this module), its signals also as attributes (``result.t``)."""

    @property
    def signals(self) -> dict[str, NDArray[Any]]: ...

    @property
    def meta(self) -> dict[str, Any]: ...

    @property
    def status(self) -> object: ...

    def metrics(self, settle: float | None = None) -> dict[str, Any]:
        """The run's metrics (:meth:`servogen.sim.result.Result.metrics`).

        Parameters
        ----------
        settle : float, optional
            The settling time (s).

        Returns
        -------
        dict
            The metrics.
        """
        ...

    def __getattr__(self, name: str) -> NDArray[Any]: ...


class _Figures:
    """The two pyplot calls the drawing functions use, on free-standing Figures."""

    @staticmethod
    def subplots(*args, figsize=None, **kwargs):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(*args, **kwargs)

    @staticmethod
    def close(fig):
        """Nothing to do: a free-standing Figure is freed with its last reference
        (clearing it first costs a tenth of its drawing time)."""


def _plt():
    return _Figures


MAX_POINTS = 2000
"""Points per drawn line at most (twice this, as the minimum and maximum of each bucket):
a 40 s run has 40 001 samples per signal, more than a figure shows."""


def decimate(t: ArrayLike, y: ArrayLike, n: int = MAX_POINTS) -> tuple[NDArray[Any], NDArray[Any]]:
    """``(t, y)`` reduced for drawing: the smallest and the largest sample of each of ``n``
    equal buckets, in time order, and the last sample (so that peaks, a transient's
    overshoot and the end stay visible). Shorter signals are returned as they are.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, shape ``(N,)``.
    y : numpy.ndarray
        Samples, first axis time.
    n : int
        The number of buckets.

    Returns
    -------
    tuple of numpy.ndarray
        ``(t, y)`` at the kept samples.
    """
    t, y = np.asarray(t), np.asarray(y)
    N = len(t)
    if N <= 2 * n:
        return t, y
    m = -(-N // n)                     # samples per bucket; the last one padded with
    k = -(-N // m)                     # the last sample (whose index then stands for it)
    body = np.concatenate([y, np.full(k * m - N, y[-1])]).reshape(k, m)
    base = np.arange(k) * m
    lo, hi = base + body.argmin(axis=1), base + body.argmax(axis=1)
    idx = np.unique(np.minimum(np.concatenate([[0], lo, hi, [N - 1]]), N - 1))
    return t[idx], y[idx]


def _margins(fig, left=0.85, right=0.25, bottom=0.55, top=0.5, wspace=None, hspace=None):
    """Fixed margins, in inches (a layout engine costs a second full text layout per
    figure, a third of the figure's time): ``right`` holds a legend beside the axes."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        wspace=wspace, hspace=hspace)
    return fig


LEGEND_BESIDE = 1.9
"""Inches right of the axes for a legend placed beside them (off the data)."""


def _legend_beside(ax):
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False,
              borderaxespad=0.0)


def _line(ax, t, y, *args, **kwargs):
    return ax.plot(*decimate(t, y), *args, **kwargs)


def _title(result):
    """``scenario (law, phi = ... deg[, phi' = ... deg])[ [status]]``: ``phi'`` (the
    controller's camera angle) when it differs from the true ``phi``."""
    sc = result.meta.get("scenario", {}).get("name", "")
    law = result.meta.get("law", "")
    phi, phi_n = result.meta.get("phi_deg"), result.meta.get("phi_nominal_deg")
    s = f"{sc} ({law}"
    if phi is not None:
        s += f", phi = {phi:.3g} deg"
        if phi_n is not None and abs(phi_n - phi) > 1e-9:
            s += f", phi' = {phi_n:.3g} deg"
    s += ")"
    if result.status != "ok":
        s += f" [{result.status}]"
    return s


def _settle(result):
    """The settling time (when the metrics start), or None when the run ended before."""
    ts = result.metrics()["settle_time"]
    t = result.t
    return ts if len(t) and t[-1] > ts else None


def _mark_settle(ax, ts, label=True):
    ax.axvline(ts, color="0.3", lw=0.8, ls="--", zorder=1,
               label=f"metrics from t = {ts:g} s" if label else None)


def fig_image(result: RunResult, plt: Any) -> Figure:
    """The image coordinates and their references over time, and the size of the tracking
    and observation errors (log scale: the start-up transient and the steady state).

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot`` (or an object with its ``figure``).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    t, y, yd, yh = result.t, result.y, result.y_d, result.y_hat
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8.5, 6.5),
                            gridspec_kw={"height_ratios": [1, 1, 1.2]})
    for i, ax in enumerate(axs[:2]):
        _line(ax, t, yd[:, i], color="0.55", lw=2.5, label=f"$y_{{d,{i + 1}}}$ (reference)")
        _line(ax, t, y[:, i], color="C0", lw=1.0, label=f"$y_{i + 1}$ (measured)")
        ax.set_ylabel(f"$y_{i + 1}$ (px)")
        ax.grid(True, alpha=0.3)
        _legend_beside(ax)
    ax = axs[2]
    floor = 1e-6
    _line(ax, t, np.maximum(np.linalg.norm(y - yd, axis=1), floor), color="C3",
          label=r"$|y - y_d|$ (tracking)")
    _line(ax, t, np.maximum(np.linalg.norm(y - yh, axis=1), floor), color="C2",
          label=r"$|y - \hat y|$ (observation)")
    ax.set_yscale("log")
    from matplotlib.ticker import LogFormatter

    ax.yaxis.set_major_formatter(LogFormatter())  # 0.01, 1: plain text, no mathtext to parse
    ax.set_ylabel("error (px)")
    ts = _settle(result)
    if ts is not None:
        _mark_settle(ax, ts)
        for a in axs[:2]:
            _mark_settle(a, ts, label=False)
    ax.grid(True, which="both", alpha=0.3)
    _legend_beside(ax)
    ax.set_xlabel("t (s)")
    return _margins(fig, right=LEGEND_BESIDE + 0.1, hspace=0.12)


def _error_fig(result, e, label, plt):
    """An error per image coordinate: the whole run (left) and, zoomed, the samples after
    the settling time (right, with the largest value the metrics report)."""
    t = result.t
    ts = _settle(result)
    cols = 2 if ts is not None else 1
    fig, axs = plt.subplots(2, cols, figsize=(9 if cols == 2 else 7, 5), squeeze=False,
                            gridspec_kw={"width_ratios": [1.3, 1]} if cols == 2 else None)
    for i in range(2):
        ax = axs[i, 0]
        _line(ax, t, e[:, i], color="C0", lw=0.9)
        ax.set_ylabel(f"{label(i + 1)} (px)")
        ax.grid(True, alpha=0.3)
        if ts is not None:
            _mark_settle(ax, ts, label=(i == 0))
            z = axs[i, 1]
            sel = t >= ts - 1e-12
            _line(z, t[sel], e[sel, i], color="C0", lw=0.9)
            peak = float(np.max(np.abs(e[sel, i]))) if sel.any() else 0.0
            z.axhline(peak, color="C3", lw=0.6, ls=":")
            z.axhline(-peak, color="C3", lw=0.6, ls=":")
            z.set_title(f"zoomed, t >= {ts:g} s: max |{label(i + 1)}| = {peak:.3g} px",
                        fontsize="small", color="C3")
            z.set_xlim(ts, t[-1])
            z.grid(True, alpha=0.3)
    if ts is not None:
        axs[0, 0].legend(loc="upper right", fontsize="small")
        axs[-1, 1].set_xlabel("t (s)")
    axs[-1, 0].set_xlabel("t (s)")
    return _margins(fig, top=0.65, wspace=0.25, hspace=0.35)


def fig_tracking(result: RunResult, plt: Any) -> Figure:
    """The tracking error ``y - y_d`` per coordinate: the whole run with the settling line,
    and the samples after it zoomed, titled with the largest value.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    return _error_fig(result, result.y - result.y_d, lambda i: f"$y_{i} - y_{{d,{i}}}$", plt)


def fig_observation(result: RunResult, plt: Any) -> Figure:
    """The observation error ``y - y_hat`` per coordinate, drawn as :func:`fig_tracking`.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    return _error_fig(result, result.y - result.y_hat, lambda i: f"$y_{i} - \\hat y_{i}$",
                      plt)


def fig_path(result: RunResult, plt: Any) -> Figure:
    """The image-plane path of the target against the reference, start and end marked.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    y, yd = result.y, result.y_d
    fig, ax = plt.subplots(figsize=(7.5, 5))
    k = max(1, len(y) // (2 * MAX_POINTS))  # every k-th sample (and the last)
    sel = np.r_[np.arange(0, len(y), k), len(y) - 1] if len(y) else slice(None)
    ax.plot(yd[sel, 0], yd[sel, 1], color="0.55", lw=2.5, label="$y_d$ (reference)")
    ax.plot(y[sel, 0], y[sel, 1], color="C0", lw=1.0, label="$y$ (measured)")
    if len(y):
        ax.plot(*y[0], "o", color="C2", ms=7, label=f"start, t = {result.t[0]:g} s")
        ax.plot(*y[-1], "s", color="C3", ms=6, label=f"end, t = {result.t[-1]:g} s")
        ax.plot(*yd[0], "x", color="0.3", ms=7, label="reference at the start")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()  # image v grows downwards
    ax.grid(True, alpha=0.3)
    _legend_beside(ax)
    return _margins(fig, right=LEGEND_BESIDE + 0.1)


def fig_torques(result: RunResult, plt: Any) -> Figure:
    """The joint torques over time, one line per joint.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    fig, ax = plt.subplots(figsize=(8.5, 4))
    for i in range(result.tau.shape[1]):
        _line(ax, result.t, result.tau[:, i], lw=0.9, label=f"$\\tau_{i + 1}$ (joint {i + 1})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m)")
    ax.grid(True, alpha=0.3)
    _legend_beside(ax)
    return _margins(fig, right=LEGEND_BESIDE)


def _theta_scales(nom, bounds, p):
    """Each parameter's scale: ``|nominal|``, or for a nominal 0 a fifth of its bound."""
    out = []
    for i in range(p):
        s = abs(nom[i]) if nom else 1.0
        if s == 0.0 and bounds:
            s = max(abs(bounds["L"][i]), abs(bounds["U"][i])) / 5.0
        out.append(s or 1.0)
    return np.asarray(out)


def fig_theta_hat(result: RunResult, plt: Any) -> Figure:
    """Each ``theta_hat`` over its scale (``|nominal|``), with the bounds ``[L, U]`` of the
    adaptive law's bounding term on the same scale; the legend beside the axes.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    th = result.theta_hat
    p = th.shape[1]
    names = result.meta.get("theta_names") or [f"theta{i + 1}" for i in range(p)]
    nom = result.meta.get("theta_nominal")
    b = result.meta.get("bounds")
    scale = _theta_scales(nom, b, p)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i in range(p):
        _line(ax, result.t, th[:, i] / scale[i], lw=1.0, color=f"C{i % 10}", label=names[i])
    if b:
        L, U = np.asarray(b["L"]) / scale, np.asarray(b["U"]) / scale
        if np.allclose(L, L[0]) and np.allclose(U, U[0]):
            for v, lab in ((L[0], f"bounds [L, U] = [{L[0]:.3g}, {U[0]:.3g}]"), (U[0], None)):
                ax.axhline(v, color="k", lw=1.0, ls="--", label=lab)
        else:
            for i in range(p):
                for v in (L[i], U[i]):
                    ax.axhline(v, color=f"C{i % 10}", lw=0.8, ls="--")
            ax.plot([], [], "k--", lw=0.8, label="[L, U] (its colour)")
    if nom:
        ax.axhline(1.0, color="0.5", lw=0.6, ls=":", label="|nominal|")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\hat\theta_i$ / |nominal $\theta_i$|" if nom else r"$\hat\theta$")
    ax.grid(True, alpha=0.3)
    _legend_beside(ax)
    return _margins(fig, right=LEGEND_BESIDE)


_DRAW = {"image": fig_image, "tracking": fig_tracking, "observation": fig_observation,
         "path": fig_path, "torques": fig_torques, "theta_hat": fig_theta_hat}

COST = {"image": 3, "tracking": 3, "observation": 3, "path": 1, "torques": 1, "theta_hat": 1}
"""Each figure's drawing time, relative (about its number of axes): for sharing the
figures out between processes."""

PNG_OPTIONS = {"compress_level": 1}
"""PIL's PNG options: zlib level 1 encodes the six figures in 60 % of the default level's
time, for files about 10 % larger (the same pixels)."""


def warm_up() -> None:
    """Import matplotlib's ``Figure`` and Agg canvas, load the font and build the
    mathtext parser: what drawing the first figure would pay (half a second), done ahead
    by a helper process (:func:`servogen.util.prefork.start`)."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401 -- the import
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    fig.subplots().set_title(r"$y_1 - \hat y_1$ (px)")
    fig.savefig(io.BytesIO(), format="png", dpi=20)


def _save(fig, path, fmt):
    fig.savefig(path, dpi=DPI, format=fmt, **({"pil_kwargs": PNG_OPTIONS} if fmt == "png" else {}))


def _draw_and_save(result, jobs):
    """Draw each figure of ``jobs`` (``[(name, [(path, fmt, atomic), ...]), ...]``) and
    write it to its paths (through a temporary file when ``atomic``); run by
    :func:`plot_result` in this process or in helper processes."""
    for name, targets in jobs:
        fig = _DRAW[name](result, _Figures)
        fig.suptitle(_title(result), fontsize="medium")
        for path, fmt, atomic in targets:
            if atomic:
                with atomic_path(path) as tmp:  # never a truncated figure
                    _save(fig, tmp, fmt)
            else:
                _save(fig, path, fmt)
    return len(jobs)


def share_out(names: Sequence[str], n: int, cost: Mapping[str, float] = COST) -> list[list[str]]:
    """``names`` in at most ``n`` groups of about equal total ``cost`` (the costliest
    first into the cheapest group), each group in :data:`FIGURES` order.

    Parameters
    ----------
    names : sequence of str
        Figure names.
    n : int
        The most groups.
    cost : dict
        Name -> relative cost.

    Returns
    -------
    list of list of str
        The groups.
    """
    groups: list[list[str]] = [[] for _ in range(max(1, min(n, len(names))))]
    load = [0.0] * len(groups)
    for name in sorted(names, key=lambda k: -cost.get(k, 1)):
        i = load.index(min(load))
        groups[i].append(name)
        load[i] += cost.get(name, 1)
    order = {k: i for i, k in enumerate(names)}
    return [sorted(g, key=order.__getitem__) for g in groups if g]


def plot_result(result: RunResult, out_dir: str | Path | None = None,
                which: Iterable[str] | None = None, formats: Sequence[str] = ("png", "pdf"),
                files: FileSet | None = None, helper: Prefork | None = None) -> dict[str, Any]:
    """Draw figures of ``result``; save them into ``out_dir`` when given.

    Parameters
    ----------
    result : servogen.sim.result.Result
        The run.
    out_dir : str or pathlib.Path, optional
        The folder to write ``<name>.<format>`` into.
    which : iterable of str, optional
        Names from :data:`FIGURES` (default all).
    formats : sequence of str
        File formats to write.
    files : FileSet, optional
        Write ``figures/<name>.<fmt>`` into this set (:func:`servogen.util.atomic.file_set`)
        instead of ``out_dir``: the figures appear with the result they show.
    helper : servogen.util.prefork.Prefork, optional
        Draw the figures to be written in the helper's processes, shared out by
        :data:`COST` (the same files; matplotlib already imported there).

    Returns
    -------
    dict
        Name -> list of written paths (``out_dir`` or ``files`` given) or name -> Figure.
    """
    which = FIGURES if which is None else tuple(which)
    unknown = set(which) - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {sorted(unknown)}; known: {list(FIGURES)}")
    if out_dir is None and files is None:
        figs = {}
        for name in which:
            figs[name] = _DRAW[name](result, _Figures)
            figs[name].suptitle(_title(result), fontsize="medium")
        return figs
    folder = None if out_dir is None else Path(out_dir)
    if files is None and folder is not None:  # (one of the two is given)
        folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Any] = {}
    jobs = {}
    for name in which:
        if files is not None:
            targets = [(files.path(f"figures/{name}.{fmt}"), fmt, False) for fmt in formats]
            out[name] = [files.folder / "figures" / f"{name}.{fmt}" for fmt in formats]
        elif folder is not None:
            targets = [(folder / f"{name}.{fmt}", fmt, True) for fmt in formats]
            out[name] = [p for p, _, _ in targets]
        jobs[name] = (name, targets)
    if helper is None or helper.pid is None:
        _draw_and_save(result, list(jobs.values()))
    else:
        groups = share_out(list(which), 2)
        helper.map(_draw_and_save, result, [[jobs[k] for k in g] for g in groups])
    return out
