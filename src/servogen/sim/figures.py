"""Figures of a Result, apart from the simulation (matplotlib ``Figure`` objects, no pyplot:
drawing them never changes the process's matplotlib backend or global state).

The paper's Figures 2–5 — ``y, y_d, y_hat`` per coordinate; tracking error ``y - y_d``;
observation error ``y - y_hat``; the image-plane path — plus torques and ``theta_hat``.
Each is written as PNG and PDF, atomically (:mod:`servogen.util.atomic`).
"""

from __future__ import annotations

from pathlib import Path

from servogen.util.atomic import atomic_path

DPI = 120

FIGURES = ("image", "tracking", "observation", "path", "torques", "theta_hat")


class _Figures:
    """The two pyplot calls the drawing functions use, on free-standing Figures."""

    @staticmethod
    def subplots(*args, figsize=None, **kwargs):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(*args, **kwargs)

    @staticmethod
    def close(fig):
        fig.clear()


def _plt():
    return _Figures


def _title(result):
    sc = result.meta.get("scenario", {}).get("name", "")
    law = result.meta.get("law", "")
    phi = result.meta.get("phi_deg")
    s = f"{sc} ({law}" + (f", phi = {phi:.0f} deg" if phi is not None else "") + ")"
    if result.status != "ok":
        s += f" [{result.status}]"
    return s


def fig_image(result, plt):
    t, y, yd, yh = result.t, result.y, result.y_d, result.y_hat
    fig, axs = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i, ax in enumerate(axs):
        ax.plot(t, y[:, i], label="y")
        ax.plot(t, yd[:, i], "--", label="y_d")
        ax.plot(t, yh[:, i], ":", label="y_hat")
        ax.set_ylabel(f"y{i + 1} (px)")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="best")
    axs[-1].set_xlabel("t (s)")
    return fig


def _error_fig(t, e, name, plt, settle=None):
    fig, axs = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i, ax in enumerate(axs):
        ax.plot(t, e[:, i])
        ax.set_ylabel(f"{name}{i + 1} (px)")
        ax.grid(True, alpha=0.3)
        if settle is not None:
            ax.axvline(settle, color="k", lw=0.5, ls="--")
    axs[-1].set_xlabel("t (s)")
    return fig


def fig_tracking(result, plt):
    return _error_fig(result.t, result.y - result.y_d, "y - y_d ", plt,
                      result.metrics()["settle_time"])


def fig_observation(result, plt):
    return _error_fig(result.t, result.y - result.y_hat, "z ", plt,
                      result.metrics()["settle_time"])


def fig_path(result, plt):
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(result.y[:, 0], result.y[:, 1], label="y")
    ax.plot(result.y_d[:, 0], result.y_d[:, 1], "--", label="y_d")
    if len(result.y):
        ax.plot(*result.y[0], "o", label="start")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def fig_torques(result, plt):
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(result.tau.shape[1]):
        ax.plot(result.t, result.tau[:, i], label=f"tau{i + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("torque (N m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def fig_theta_hat(result, plt):
    th = result.theta_hat
    names = result.meta.get("theta_names") or [f"theta{i + 1}" for i in range(th.shape[1])]
    nom = result.meta.get("theta_nominal")
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(th.shape[1]):
        scale = abs(nom[i]) if nom else 1.0
        ax.plot(result.t, th[:, i] / scale, label=names[i])
    ax.set_xlabel("t (s)")
    ax.set_ylabel("theta_hat / |theta_nominal|" if nom else "theta_hat")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", ncol=2)
    return fig


_DRAW = {"image": fig_image, "tracking": fig_tracking, "observation": fig_observation,
         "path": fig_path, "torques": fig_torques, "theta_hat": fig_theta_hat}


def plot_result(result, out_dir=None, which=None, formats=("png", "pdf"), files=None):
    """Draw figures of ``result``; save them into ``out_dir`` when given.

    Parameters
    ----------
    which : iterable of names from :data:`FIGURES` (default all)
    formats : file formats to write
    files : FileSet, optional
        Write ``figures/<name>.<fmt>`` into this set (:func:`servogen.util.atomic.file_set`)
        instead of ``out_dir``: the figures appear with the result they show.

    Returns
    -------
    dict name -> list of written paths (``out_dir`` or ``files`` given) or name -> Figure.
    """
    plt = _plt()
    which = FIGURES if which is None else tuple(which)
    unknown = set(which) - set(FIGURES)
    if unknown:
        raise ValueError(f"unknown figure(s) {sorted(unknown)}; known: {list(FIGURES)}")
    out = {}
    for name in which:
        fig = _DRAW[name](result, plt)
        fig.suptitle(_title(result), fontsize="medium")
        fig.tight_layout()
        if out_dir is None and files is None:
            out[name] = fig
            continue
        if files is None:
            d = Path(out_dir)
            d.mkdir(parents=True, exist_ok=True)
        paths = []
        for fmt in formats:
            if files is not None:
                p = files.path(f"figures/{name}.{fmt}")
                fig.savefig(p, dpi=DPI, format=fmt)
                paths.append(files.folder / "figures" / p.name)
                continue
            p = d / f"{name}.{fmt}"
            with atomic_path(p) as tmp:  # never a truncated figure
                fig.savefig(tmp, dpi=DPI, format=fmt)
            paths.append(p)
        plt.close(fig)
        out[name] = paths
    return out
