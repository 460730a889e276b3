# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 — Reproducing the paper's experiment
#
# The scenario `paper-circle` (docs/scenarios.md): the A465 arm in its vertical plane, seen by
# a fixed camera, tracks the image circle (52)
#
# $$y_d(t) = \begin{bmatrix}60\sin(0.2t) + 265\\ -60\cos(0.2t) + 185\end{bmatrix}\ \text{px}$$
#
# with the **adaptive law** (33)/(36) and the adaptation (44)–(49), using only joint
# angles and the camera image — no velocity measurement: the image velocity comes from
# the observer (17)–(20). The controller starts with half the true base parameters,
# $\hat\theta(0) = \theta/2$, and the plant has Coulomb friction the model does not know.
# The loop is sampled at $T = 1$ ms (torque held between samples) and the plant is
# integrated with RK4 at 0.1 ms (docs/algorithm.md §8).
#
# Runs here:
#
# | run | camera $\phi$ | controller's $\phi'$ | law |
# |---|---|---|---|
# | `paper-circle` | 0° | 0° | adaptive |
# | `paper-circle-45` | 45° | 45° | adaptive |
# | `paper-circle-misaligned` | 45° | 45° − 0.5 rad | adaptive |
# | `paper-circle`, `law="nonadaptive"` | 0° | 0° | (30), for comparison |
#
# **Duration.** To keep this notebook under a minute, every run lasts `DURATION = 20` s
# (the metrics are then taken over the second half, 10–20 s) and uses the fastest path,
# `path="fused"` (1000 control periods, law and plant, per call of one generated function). The
# scenarios' full 40 s — more than one period of the circle (31.4 s) — is what
# **`make demo`** runs (`servogen demo --out results`: results, figures and a summary for
# the three paper scenarios). Set `DURATION = 40.0` below to reproduce it here.

# %%
# %matplotlib inline
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

from servogen.sim.simulation import simulate

T_START = time.perf_counter()
DURATION = 20.0  # s; the scenarios (and `make demo`) use 40 s

# %% [markdown]
# ## 1. The runs
#
# `simulate(scenario, **overrides)` builds the model (`servogen.load`), true and nominal
# cameras, trajectory, controller and plant from the scenario TOML shipped in
# `servogen/sim/scenarios/`, runs the sampled-data loop and returns a `Result`: signals
# (`r.t, r.y, r.y_d, r.y_hat, r.tau, r.theta_hat, ...`), `r.status`, `r.metrics()`, and
# `r.plot(out_dir)`.

# %%
RUNS = {
    "0°": ("paper-circle", {}),
    "45°": ("paper-circle-45", {}),
    "misaligned": ("paper-circle-misaligned", {}),
    "non-adaptive 0°": ("paper-circle", {"law": "nonadaptive"}),
}
results = {}
for label, (scenario, kw) in RUNS.items():
    t0 = time.perf_counter()
    r = simulate(scenario, duration=DURATION, progress=False, path="fused", **kw)
    results[label] = r
    print(f"{label:16s} {scenario:24s} {r.status:8s} {len(r.t)} samples in {time.perf_counter() - t0:.1f} s")
    assert r.status == "ok", (label, r.message)

# %% [markdown]
# ## 2. The paper's Figures 2–5, side by side for $\phi = 0°$ and $45°$
#
# ### Figure 2 — image coordinates: $y$, $y_d$ and the observer's $\hat y$
#
# The arm starts at rest in the elbow-down configuration ($q_2 > 0$) whose image is
# $y_d(0) = (265, 125)$ px.
# The three curves are indistinguishable at this scale after the first second.

# %%
pair = ("0°", "45°")


def side_by_side(draw, ylabels, title, sharey="row"):
    fig, axs = plt.subplots(2, 2, sharex=True, sharey=sharey, figsize=(12, 5.2))
    for col, label in enumerate(pair):
        r = results[label]
        for row in range(2):
            draw(axs[row, col], r, row)
            axs[row, col].grid(True, alpha=0.3)
            axs[row, 0].set_ylabel(ylabels[row])
        axs[0, col].set_title(f"$\\phi = {label[:-1]}°$")
        axs[1, col].set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    plt.show()


def draw_image(ax, r, i):
    ax.plot(r.t, r.y[:, i], label="$y$")
    ax.plot(r.t, r.y_d[:, i], "--", label="$y_d$")
    ax.plot(r.t, r.y_hat[:, i], ":", label=r"$\hat y$")
    if i == 0:
        ax.legend(loc="best", fontsize=8)


side_by_side(draw_image, ("$y_1$ (px)", "$y_2$ (px)"), "Figure 2: image coordinates", sharey=False)

# %% [markdown]
# ### Figure 3 — tracking error $\Delta y = y - y_d$
#
# Large only during the first second (the arm is at rest while $\dot y_d(0) \neq 0$, and
# $\hat\theta(0)$ is half the truth); afterwards a fraction of a pixel. The dashed line
# marks the start of the metrics window.

# %%
def error_drawer(ref):
    def draw(ax, r, i):
        e = r.y[:, i] - getattr(r, ref)[:, i]
        ax.plot(r.t, e)
        ax.axvline(r.metrics()["settle_time"], color="k", ls="--", lw=0.6)
    return draw


side_by_side(error_drawer("y_d"), (r"$\Delta y_1$ (px)", r"$\Delta y_2$ (px)"), "Figure 3: tracking error")

# %%
# the same after the first two seconds, where the steady behaviour is visible
def error_drawer_zoom(ref, t_from=2.0):
    def draw(ax, r, i):
        sel = r.t >= t_from
        ax.plot(r.t[sel], r.y[sel, i] - getattr(r, ref)[sel, i])
    return draw


side_by_side(error_drawer_zoom("y_d"), (r"$\Delta y_1$ (px)", r"$\Delta y_2$ (px)"),
             "Figure 3 (zoom, t ≥ 2 s)")

# %% [markdown]
# ### Figure 4 — observation error $z = y - \hat y$ (17)
#
# The observer (17)–(20) with $\Lambda_z = 20 I$, $k_d = 30$ keeps $z$ at hundredths of a
# pixel: the velocity estimate $\dot{\hat y}$ the controller uses is consistent with the
# measured image.

# %%
side_by_side(error_drawer_zoom("y_hat", 0.0), ("$z_1$ (px)", "$z_2$ (px)"), "Figure 4: observation error")

# %% [markdown]
# ### Figure 5 — the path in the image plane
#
# The image $v$-axis points down (as on the camera), so the plots invert it. At $\phi = 45°$
# the camera is rotated, so the *same* image circle is a different path of the arm — and a
# different gravity load in image space (notebook 02, $g_y = R_\phi J^{-T} g$).

# %%
fig, axs = plt.subplots(1, 2, figsize=(11, 4.6))
for ax, label in zip(axs, pair):
    r = results[label]
    ax.plot(r.y[:, 0], r.y[:, 1], label="$y$")
    ax.plot(r.y_d[:, 0], r.y_d[:, 1], "--", label="$y_d$")
    ax.plot(*r.y[0], "o", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(f"$\\phi = {label[:-1]}°$ (t ≤ {DURATION:g} s)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
fig.suptitle("Figure 5: image-plane path")
fig.tight_layout()
plt.show()

# %% [markdown]
# ### Torques and parameter estimates
#
# $\hat\theta$ normalised by the true base parameters: starting at 0.5, it stays inside the
# bounds of (49). Convergence to the truth is **not** expected — the circle is not
# persistently exciting for all six parameters, and the proof only needs $\hat\theta$
# bounded.

# %%
fig, axs = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
for col, label in enumerate(pair):
    r = results[label]
    names, nominal = r.meta["theta_names"], np.asarray(r.meta["theta_nominal"])
    for i in range(r.tau.shape[1]):
        axs[0, col].plot(r.t, r.tau[:, i], label=f"$\\tau_{i + 1}$")
    for i, nm in enumerate(names):
        axs[1, col].plot(r.t, r.theta_hat[:, i] / nominal[i], label=nm)
    axs[0, col].set_title(f"$\\phi = {label[:-1]}°$")
    axs[0, col].set_ylabel("torque (N m)")
    axs[1, col].set_ylabel(r"$\hat\theta_i / \theta_i$")
    axs[1, col].set_xlabel("t (s)")
    for ax in axs[:, col]:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 3. Metrics
#
# `r.metrics()`: largest and RMS |error| per image coordinate after the settling time
# (15 s for runs of 30 s or more, else half the run: here from 10 s), peak torques, and
# whether $\hat\theta$ stayed within the outer bounds $[L, U]$.
#
# For reference, docs/algorithm.md §10 reports, for a plain implementation over 15–30 s of the
# 40 s runs (largest |error|, px): tracking 0.39 / 0.13 at 0°, 0.64 / 0.42 at 45°,
# 0.83 / 0.09 misaligned, 0.76 / 0.95 non-adaptive; observation ≤ 0.07. The windows
# differ (10–20 s here), so the numbers are comparable in size, not identical.

# %%
def fmt(v, digits=3):
    return ", ".join(f"{x:.{digits}f}" for x in v)


rows = []
for label, r in results.items():
    m = r.metrics()
    rows.append(f"| {label} | {fmt(m['tracking_max_px'])} | {fmt(m['tracking_rms_px'])} | "
                f"{fmt(m['observation_max_px'], 4)} | {fmt(m['peak_torque_Nm'], 2)} | "
                f"{m['theta_hat_in_bounds']} | {m['wall_time_s']:.1f} |")
display(Markdown(
    f"Window {results['0°'].metrics()['settle_time']:g}–{DURATION:g} s:\n\n"
    "| run | tracking max (px) | tracking RMS (px) | observation max (px) | peak torque (N m) "
    "| $\\hat\\theta$ in bounds | wall time (s) |\n|---|---|---|---|---|---|---|\n" + "\n".join(rows)))

for label, r in results.items():
    m = r.metrics()
    assert max(m["tracking_max_px"]) < 2.0, (label, m["tracking_max_px"])
    # over 10-20 s the misaligned camera's observer is still settling (0.25 px; 0.12 px over 15-40 s)
    assert max(m["observation_max_px"]) < 0.3, (label, m["observation_max_px"])
    assert m["theta_hat_in_bounds"] is not False, label  # None: the non-adaptive law has no bounds
# the adaptive law tracks better than the non-adaptive one
assert max(results["0°"].metrics()["tracking_rms_px"]) < max(results["non-adaptive 0°"].metrics()["tracking_rms_px"])

# %% [markdown]
# ## 4. A misaligned camera
#
# `paper-circle-misaligned`: the camera is rotated by $\phi = 45°$ but the controller
# believes $\phi' = 45° - 0.5$ rad ≈ 16.4°. The misjudgement $\tilde\phi = 0.5$ rad ≈ 29° is
# inside the theorem's $|\tilde\phi| < \pi/2$ (the image force reaching the loop is turned by
# $\tilde\phi$; its symmetric part is $\cos\tilde\phi\, I \succ 0$ — notebook 02, §5). The
# controller also evaluates its regressor $Y_a$ with the nominal camera. Tracking degrades a
# little during the transient but converges to the same sub-pixel level.

# %%
rm, ra = results["misaligned"], results["45°"]
print(f"true phi = {rm.meta['phi_deg']:.1f} deg, nominal phi' = {rm.meta['phi_nominal_deg']:.1f} deg, "
      f"misjudged by {rm.meta['phi_deg'] - rm.meta['phi_nominal_deg']:.1f} deg")
fig, axs = plt.subplots(1, 3, figsize=(14, 3.8))
for i in range(2):
    for r, lab, st in ((ra, r"$\phi' = \phi$", "-"), (rm, r"$\phi' = \phi - 0.5$", "--")):
        axs[i].plot(r.t, r.y[:, i] - r.y_d[:, i], st, label=lab)
    axs[i].set_ylim(-3, 3)
    axs[i].set_xlabel("t (s)")
    axs[i].set_ylabel(f"$\\Delta y_{i + 1}$ (px)")
    axs[i].legend(fontsize=8)
    axs[i].grid(True, alpha=0.3)
axs[2].plot(ra.y[:, 0], ra.y[:, 1], label=r"$\phi' = \phi$")
axs[2].plot(rm.y[:, 0], rm.y[:, 1], "--", label=r"$\phi' = \phi - 0.5$")
axs[2].plot(rm.y_d[:, 0], rm.y_d[:, 1], "k:", lw=0.8, label="$y_d$")
axs[2].set_aspect("equal", adjustable="datalim")
axs[2].invert_yaxis()
axs[2].set_xlabel("u (px)")
axs[2].set_ylabel("v (px)")
axs[2].legend(fontsize=8)
axs[2].grid(True, alpha=0.3)
fig.suptitle(r"$\phi = 45°$: correct vs misjudged camera rotation (tracking error clipped to ±3 px)")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 5. The package's own figures: `r.plot(out_dir)`
#
# `Result.plot` writes the same figures (PNG and PDF) that `make demo` puts in
# `results/<scenario>/figures/`; `Result.save` writes `result.npz` and `summary.json`.
# Written here to a temporary folder (this cell is last because `r.plot` switches
# matplotlib to its non-interactive Agg backend):

# %%
out = Path(tempfile.mkdtemp(prefix="servogen-nb03-"))
written = results["misaligned"].plot(out / "figures", formats=("png",))
results["misaligned"].save(out)
print("written:", sorted(p.name for p in out.rglob("*") if p.is_file()))
png = next(iter(written["tracking"])) if isinstance(written["tracking"], (list, tuple)) else written["tracking"]
display(Image(filename=str(png), width=560))
print(f"notebook executed in {time.perf_counter() - T_START:.1f} s")
