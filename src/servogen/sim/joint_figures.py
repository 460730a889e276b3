"""Figures of a declared law's run (:mod:`servogen.sim.law_loop`): the joint errors with a
zoom after the settling time, the torques against their limits, the law's state.

Written as ``figures/<name>.<fmt>`` into the run's file set, like the paper's figures
(:mod:`servogen.sim.figures`). Knows nothing of laws beyond the result's signals.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from servogen.sim.figures import DPI, RunResult, _plt

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from servogen.util.atomic import FileSet

JOINT_FIGURES = ("joint_error", "torques", "law_state")


def _title(result):
    sc = result.meta.get("scenario", {}).get("name", "")
    return f"{sc}: law {result.meta.get('law', '?')}, robot {result.meta.get('robot', '?')}" \
        + ("" if result.status == "ok" else f" ({result.status})")


def fig_joint_error(result: RunResult, plt: Any) -> Figure:
    """The joint tracking error ``q - q_d`` over time, one line per joint.

    Parameters
    ----------
    result : servogen.sim.result.Result
        A declared law's joint-space run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    t, q, ref = result.signals["t"], result.signals["q"], result.signals["ref"]
    ts = float(result.meta.get("settle") or 0.0)
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=False)
    e = q - ref if ref.shape == q.shape else np.zeros_like(q)
    for i in range(q.shape[1]):
        a.plot(t, e[:, i], label=f"joint {i + 1}")
    a.axvline(ts, color="k", ls=":", lw=1, label=f"settling, t = {ts:g} s")
    a.set_ylabel("q - q_d (rad or m)")
    a.grid(True, alpha=0.3)
    a.legend(loc="upper right", fontsize="small", ncol=3)
    sel = t >= ts
    for i in range(q.shape[1]):
        b.plot(t[sel], 1e3 * e[sel, i])
    b.set_xlabel("t (s)")
    b.set_ylabel("after settling (mrad or mm)")
    b.grid(True, alpha=0.3)
    return fig


def fig_torques(result: RunResult, plt: Any) -> Figure:
    """The joint torques over time.

    Parameters
    ----------
    result : servogen.sim.result.Result
        A declared law's joint-space run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    t, tau = result.signals["t"], result.signals["tau"]
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(tau.shape[1]):
        ax.plot(t, tau[:, i], label=f"tau{i + 1}")
    for lim in result.meta.get("torque_limits") or []:
        if lim is not None:
            ax.axhline(lim, color="k", lw=0.5, ls="--")
            ax.axhline(-lim, color="k", lw=0.5, ls="--")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m) or force (N)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small", ncol=3)
    return fig


def fig_law_state(result: RunResult, plt: Any) -> Figure:
    """The law's own state over time (its recorded ``x``: an adaptive law's estimates).

    Parameters
    ----------
    result : servogen.sim.result.Result
        A declared law's joint-space run.
    plt : module
        ``matplotlib.pyplot``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    t, x = result.signals["t"], result.signals["x"]
    fig, ax = plt.subplots(figsize=(7, 4))
    if x.size and x.shape[1]:
        scale = np.maximum(np.abs(x[0]), 1e-12)
        ax.plot(t, x / scale, lw=0.8)
        ax.set_ylabel("law state / |its start|")
    else:
        ax.text(0.5, 0.5, "the law has no state", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("t (s)")
    ax.grid(True, alpha=0.3)
    return fig


_DRAW = {"joint_error": fig_joint_error, "torques": fig_torques, "law_state": fig_law_state}


def plot_joint_result(result: RunResult, out_dir: str | Path | None = None,
                      which: Iterable[str] | None = None, formats: Sequence[str] = ("png",),
                      files: FileSet | None = None) -> dict[str, Any]:
    """Draw the joint-space figures (:data:`JOINT_FIGURES`); into ``files`` (a file set) or
    ``out_dir`` when given, else return them (name -> Figure).

    Parameters
    ----------
    result : servogen.sim.result.Result
        A declared law's joint-space run.
    out_dir : str or pathlib.Path, optional
        The folder to write ``<name>.<format>`` into.
    which : iterable of str, optional
        Names from :data:`JOINT_FIGURES` (default all).
    formats : sequence of str
        The file formats written.
    files : servogen.util.atomic.FileSet, optional
        Write into this file set instead.

    Returns
    -------
    dict
        Name -> list of written paths, or name -> Figure when nothing is written.
    """
    from servogen.util.atomic import atomic_path

    plt = _plt()
    out: dict[str, Any] = {}
    for name in (JOINT_FIGURES if which is None else tuple(which)):
        fig = _DRAW[name](result, plt)
        fig.suptitle(_title(result), fontsize="medium")
        fig.tight_layout()
        if out_dir is None and files is None:
            out[name] = fig
            continue
        paths = []
        for fmt in formats:
            if files is not None:
                p = files.path(f"figures/{name}.{fmt}")
                fig.savefig(p, dpi=DPI, format=fmt)
                paths.append(files.folder / "figures" / p.name)
            elif out_dir is not None:
                d = Path(out_dir)
                d.mkdir(parents=True, exist_ok=True)
                with atomic_path(d / f"{name}.{fmt}") as tmp:
                    fig.savefig(tmp, dpi=DPI, format=fmt)
                paths.append(d / f"{name}.{fmt}")
        plt.close(fig)
        out[name] = paths
    return out
