"""Figures of a sweep (PNG + PDF), drawn from its rows.

- Two or more grid axes: a **stability map** of the first two (cells: the worst error
  after settling on a log colour scale, its value written in the cell; failed runs hatched
  and labelled by status), one panel per value of each further grid axis.
- One grid axis: the worst tracking error against it.
- Random axes: the **distribution** of the error (histogram of ``log10``), and its
  **scatter** against each random axis (failed runs marked at the top, by status).

The error is the row's kind's (:data:`servogen.sweep.results.WORST`): the paper's
``tracking_worst_px``, an image-space law's ``image_error_worst_px`` (px), a joint-space
law's ``joint_error_worst`` (rad or m). Knows the row columns of
:mod:`servogen.sweep.results` and nothing of running.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, overload

import numpy as np

from servogen.sweep.results import WORST, worst_column

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from servogen.sweep.spec import SweepSpec

METRIC = "tracking_worst_px"  # the paper's rows' (the default of the functions below)
MARK = {"diverged": "x", "non-finite": "+", "singular": "s", "lost": "v", "interrupted": "o",
        "error": "!"}


def _fmt(v):
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _save(fig, out, name, formats):
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in formats:
        p = out / f"{name}.{ext}"
        fig.savefig(p, dpi=130, bbox_inches="tight")
        paths.append(p)
    return paths


def _label(key):
    return {"gains.Gamma": "Gamma (x I)", "camera.phi_deg": "phi (deg)",
            "camera_nominal.phi_offset": "phi' - phi (rad)", "camera.phi": "phi (rad)",
            "params.phi_nominal": "phi' (rad)", "elbow": "start (elbow)"}.get(key, key)


@overload
def stability_map(df: pd.DataFrame, x_key: str, y_key: str, panels: Sequence[str] = (),
                  title: str = "", out: None = None, formats: Sequence[str] = ("png", "pdf"),
                  metric: str = METRIC) -> Figure: ...
@overload
def stability_map(df: pd.DataFrame, x_key: str, y_key: str, panels: Sequence[str] = (),
                  title: str = "", *, out: str | Path, formats: Sequence[str] = ("png", "pdf"),
                  metric: str = METRIC) -> list[Path]: ...
@overload
def stability_map(df: pd.DataFrame, x_key: str, y_key: str, panels: Sequence[str],
                  title: str, out: str | Path, formats: Sequence[str] = ("png", "pdf"),
                  metric: str = METRIC) -> list[Path]: ...
def stability_map(df: pd.DataFrame, x_key: str, y_key: str, panels: Sequence[str] = (),
                  title: str = "", out: str | Path | None = None,
                  formats: Sequence[str] = ("png", "pdf"),
                  metric: str = METRIC) -> Figure | list[Path]:
    """Stability map of ``metric`` over two grid axes; one panel per value of ``panels``.

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's rows.
    x_key : str
        The grid axis along x (a column of ``df``).
    y_key : str
        The grid axis along y (a column of ``df``).
    panels : sequence of str
        Further grid axes: one panel per combination of their values.
    title : str
        The figure's title.
    out : str or pathlib.Path, optional
        The folder to write ``map.<format>`` into; ``None``: return the figure.
    formats : sequence of str
        The file formats written when ``out`` is given.
    metric : str
        The column mapped.

    Returns
    -------
    matplotlib.figure.Figure or list of pathlib.Path
        The figure, or the written paths if ``out`` is given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    xs = list(dict.fromkeys(df[x_key].tolist()))
    ys = list(dict.fromkeys(df[y_key].tolist()))
    combos = list(itertools.product(*[list(dict.fromkeys(df[k].tolist())) for k in panels]))
    ok = df[(df["status"] == "ok") & np.isfinite(df[metric].astype(float))]
    vals = ok[metric].astype(float)
    vmin = max(float(vals.min()) if len(vals) else 0.1, 1e-3)
    vmax = max(float(vals.max()) if len(vals) else 10.0, vmin * 10)
    norm = LogNorm(vmin=vmin, vmax=vmax)
    n = len(combos)
    fig, axes = plt.subplots(1, n, figsize=(1.1 * len(xs) * n + 2.5, 0.75 * len(ys) + 2.0),
                             squeeze=False, constrained_layout=True)
    im = None
    for ax, combo in zip(axes[0], combos):
        sel = df
        for k, v in zip(panels, combo):
            sel = sel[sel[k] == v]
        Z = np.full((len(ys), len(xs)), np.nan)
        for _, r in sel.iterrows():
            i, j = ys.index(r[y_key]), xs.index(r[x_key])
            if r["status"] == "ok" and np.isfinite(r[metric]):
                Z[i, j] = r[metric]
                ax.text(j, i, f"{r[metric]:.2g}", ha="center", va="center", fontsize=8,
                        color="white" if norm(r[metric]) < 0.5 else "black")
            else:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                           edgecolor="0.4", lw=0))
                ax.text(j, i, r["status"], ha="center", va="center", fontsize=7, color="k")
        im = ax.imshow(Z, norm=norm, cmap="viridis", origin="lower", aspect="auto")
        ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs])
        ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
        ax.set_xlabel(_label(x_key))
        ax.set_ylabel(_label(y_key))
        ax.set_title(", ".join(f"{_label(k)} = {_fmt(v)}" for k, v in zip(panels, combo)),
                     fontsize=9)
    assert im is not None  # n >= 1 panels: plt.subplots refuses 0 columns
    cb = fig.colorbar(im, ax=axes[0].tolist(), shrink=0.9)
    cb.set_label(WORST.get(metric, metric))
    if title:
        fig.suptitle(title, fontsize=10)
    if out is None:
        return fig
    paths = _save(fig, Path(out), "map", formats)
    plt.close(fig)
    return paths


def _failed_marks(ax, df, x_key, top):
    for status, m in MARK.items():
        f = df[df["status"] == status]
        if len(f):
            ax.scatter(f[x_key], np.full(len(f), top), marker=m, color="C3", s=18,
                       label=f"{status} ({len(f)})", clip_on=False)


@overload
def line_plot(df: pd.DataFrame, x_key: str, title: str = "", out: None = None,
              formats: Sequence[str] = ("png", "pdf"), metric: str = METRIC) -> Figure: ...
@overload
def line_plot(df: pd.DataFrame, x_key: str, title: str = "", *, out: str | Path,
              formats: Sequence[str] = ("png", "pdf"), metric: str = METRIC) -> list[Path]: ...
@overload
def line_plot(df: pd.DataFrame, x_key: str, title: str, out: str | Path,
              formats: Sequence[str] = ("png", "pdf"), metric: str = METRIC) -> list[Path]: ...
def line_plot(df: pd.DataFrame, x_key: str, title: str = "", out: str | Path | None = None,
              formats: Sequence[str] = ("png", "pdf"),
              metric: str = METRIC) -> Figure | list[Path]:
    """``metric`` against one grid axis (log scale); failed runs marked at the top.

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's rows.
    x_key : str
        The grid axis.
    title : str
        The figure's title.
    out : str or pathlib.Path, optional
        The folder to write ``line.<format>`` into.
    formats : sequence of str
        The formats.
    metric : str
        The column drawn.

    Returns
    -------
    matplotlib.figure.Figure or list of pathlib.Path
        The figure, or the written paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    ok = df[df["status"] == "ok"]
    ax.plot(ok[x_key], ok[metric], "o-")
    ax.set_yscale("log")
    top = ax.get_ylim()[1]
    _failed_marks(ax, df, x_key, top)
    ax.set_xlabel(_label(x_key))
    ax.set_ylabel(WORST.get(metric, metric))
    ax.set_title(title, fontsize=10)
    if out is None:
        return fig
    paths = _save(fig, Path(out), "line", formats)
    plt.close(fig)
    return paths


def distribution(df: pd.DataFrame, keys: Sequence[str], title: str = "",
                 out: str | Path | None = None, formats: Sequence[str] = ("png", "pdf"),
                 log_keys: Collection[str] = (), metric: str = METRIC) -> list[Path]:
    """Histogram of ``metric`` (ok runs, log bins) and its scatter against each random axis
    (axes in ``log_keys`` on a log scale), with the fraction of failed runs per decile of
    the axis (right-hand scale).

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's rows.
    keys : sequence of str
        The random axes.
    title : str
        The figure's title.
    out : str or pathlib.Path, optional
        The folder to write into (None: nothing written, no paths returned).
    formats : sequence of str
        The formats.
    log_keys : collection of str
        The axes drawn on a log scale.
    metric : str
        The column drawn.

    Returns
    -------
    list of pathlib.Path
        The written paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[(df["status"] == "ok") & np.isfinite(df[metric].astype(float))]
    failed = len(df) - len(ok)
    what = WORST.get(metric, metric)
    unit = what[what.rfind("(") + 1:-1] if what.endswith(")") else ""
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    v = ok[metric].astype(float).clip(lower=1e-6)
    if len(v):
        lo, hi = math.floor(np.log10(v.min()) * 4) / 4, math.ceil(np.log10(v.max()) * 4) / 4
        # matplotlib's stub types bins as a Sequence; hist takes an array (its documentation)
        ax.hist(v, bins=np.logspace(lo, max(hi, lo + 0.25), 40), color="C0")  # type: ignore[arg-type]
        ax.axvline(float(v.median()), color="k", lw=1, ls="--",
                   label=f"median {float(v.median()):.3g} {unit}")
        ax.legend(fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel(what)
    ax.set_ylabel("runs")
    ax.set_title(f"{title} — {len(ok)} ok, {failed} failed", fontsize=10)
    paths = [] if out is None else _save(fig, Path(out), "distribution", formats)
    plt.close(fig)
    ncol = min(3, len(keys))
    nrow = math.ceil(len(keys) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False,
                             constrained_layout=True)
    for ax, k in zip(axes.flat, keys):
        ax.scatter(ok[k], ok[metric], s=6, alpha=0.6)
        ax.set_yscale("log")
        top = ax.get_ylim()[1] if len(ok) else 10.0
        _failed_marks(ax, df, k, top)
        ax.set_xlabel(_label(k))
        ax.set_ylabel(what.replace(" after settling", ""))
        if k in log_keys:
            ax.set_xscale("log")
        if failed:
            ax.legend(fontsize=7, loc="lower right")
            x = df[k].astype(float)
            edges = np.unique(np.quantile(x, np.linspace(0, 1, 11)))
            idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
            bad = (df["status"] != "ok").to_numpy()
            frac = [bad[idx == i].mean() if np.any(idx == i) else np.nan
                    for i in range(len(edges) - 1)]
            tw = ax.twinx()
            tw.step(edges, frac + frac[-1:], where="post", color="C3", lw=1.2, alpha=0.8)
            tw.set_ylim(0, 1.05)
            tw.set_ylabel("failed fraction", color="C3", fontsize=8)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    if out is not None:
        paths += _save(fig, Path(out), "scatter", formats)
    plt.close(fig)
    return paths


def plot_sweep(df: pd.DataFrame, spec: SweepSpec, out: str | Path,
               formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """Every figure that fits the spec's axes into ``out``, of the rows' kind of error
    (:func:`servogen.sweep.results.worst_column`); returns the written paths.

    Parameters
    ----------
    df : pandas.DataFrame
        The sweep's rows.
    spec : servogen.sweep.spec.SweepSpec
        The sweep.
    out : str or pathlib.Path
        The folder to write into.
    formats : sequence of str
        The formats.

    Returns
    -------
    list of pathlib.Path
        The written paths.
    """
    if not len(df):
        return []
    grid = [a.key for a in spec.grid_axes if len(set(map(repr, a.values or []))) > 1]  # varying
    rand = [a.key for a in spec.random_axes]
    df = df.copy()
    for k in grid + rand:  # a per-joint list value (params.K_D = [...]): one label each
        if len(df) and not np.isscalar(df[k].iloc[0]):
            df[k] = [_fmt(list(np.asarray(v, float).tolist())) for v in df[k]]
    paths = []
    title = spec.name
    metric = worst_column(df.columns)
    if len(grid) >= 2 and not rand:
        paths += stability_map(df, grid[0], grid[1], grid[2:], title, out, formats, metric)
    elif len(grid) == 1 and not rand:
        paths += line_plot(df, grid[0], title, out, formats, metric)
    if rand:
        logs = [a.key for a in spec.random_axes if a.kind == "loguniform"]
        paths += distribution(df, rand, title, out, formats, log_keys=logs, metric=metric)
    return paths
