"""What identification writes: ``theta.json`` and the report figures.

``theta.json`` (all numbers SI)::

    {"robot", "method", "friction", "v_s", "data": {...samples, rate, filter...},
     "parameters": [{"name", "value", "std", "kind", "cad"}],   # base, then FC_i, OFF_i
     "fixed": [...names fixed at 0...],
     "condition_number", "condition_number_scaled", "rank_deficient": [...],
     "residual_rms": [...per joint...], "noise_sigma": [...], "weights": [...],
     "consistency": {"mass_matrix": {...}, "pseudo_inertia": {...}},
     "description": {...identified.toml status...},
     "solver": {...}, "validation": {...}}

The figure: per joint the measured and predicted torque and the residual, and the
parameters with two-standard-deviation error bars (matplotlib, Agg backend).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from servogen.util.atomic import atomic_path, write_text


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def write_json(path: str | Path, doc: dict[str, Any]) -> Path:
    """Write ``doc`` as standard, indented JSON to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        The file.
    doc : dict
        JSON-serialisable.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    write_text(path, json.dumps(doc, indent=2, default=_jsonable, allow_nan=True) + "\n")
    return Path(path)


def plot_fit(path: str | Path, t: np.ndarray, tau: np.ndarray, pred: np.ndarray,
             names: Sequence[str], values: Sequence[float] | np.ndarray,
             stds: Sequence[float] | np.ndarray, title: str, max_points: int = 2000) -> Path:
    """Measured vs predicted torque and residuals per joint, and parameter bars.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    t : numpy.ndarray
        ``(N,)`` times (s).
    tau, pred : numpy.ndarray
        ``(N, n)`` measured and predicted torques.
    names, values, stds : sequence
        The parameters' names, values and standard deviations, drawn as bars with +- 2 std.
    title : str
        The figure's title.
    max_points : int
        Samples drawn at most per line.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n = tau.shape[1]
    step = max(1, len(t) // max_points)
    s = slice(None, None, step)
    height = 2.1 * n + 3.2
    fig = plt.figure(figsize=(12, height))
    gs = fig.add_gridspec(n + 1, 2, height_ratios=[1.0] * n + [1.4], left=0.07, right=0.98,
                          top=1 - 0.8 / height, bottom=1.0 / height, hspace=0.45, wspace=0.18)
    for i in range(n):
        ax = fig.add_subplot(gs[i, 0])
        ax.plot(t[s], tau[s, i], lw=1.0, label="measured")
        ax.plot(t[s], pred[s, i], lw=1.0, ls="--", label="predicted")
        ax.set_ylabel(f"tau_{i + 1}")
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
            ax.set_title("torque")
        ax2 = fig.add_subplot(gs[i, 1])
        r = tau[:, i] - pred[:, i]
        ax2.plot(t[s], r[s], lw=0.8, color="C3")
        ax2.set_ylabel(f"r_{i + 1}")
        if i == 0:
            ax2.set_title("residual (rms per joint in the label)")
        ax2.text(0.01, 0.92, f"rms {np.sqrt(np.mean(r * r)):.3g}", transform=ax2.transAxes, fontsize=8,
                 va="top")
        if i == n - 1:
            ax.set_xlabel("t (s)")
            ax2.set_xlabel("t (s)")
    ax = fig.add_subplot(gs[n, :])
    x = np.arange(len(names))
    ax.bar(x, values, yerr=2 * np.asarray(stds), capsize=2, color="C0", ecolor="k")
    ax.set_xticks(x, names, rotation=90, fontsize=7)
    ax.set_yscale("symlog", linthresh=max(1e-4, 1e-3 * float(np.max(np.abs(values))) if len(values) else 1e-4))
    ax.set_title("parameters (error bars: 2 standard deviations)")
    fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=Path(path).suffix.lstrip(".") or "png")
    plt.close(fig)
    return Path(path)
