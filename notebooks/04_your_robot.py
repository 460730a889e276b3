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
# # 04 — Your own robot: description → generated model → closed loop
#
# servogen is not tied to the paper's arm. This notebook takes a robot that exists only as
# a TOML description written here, and goes through the whole chain:
#
# 1. **describe** it (`servogen.robots.load_robot` validates the file);
# 2. **generate** its model (`servogen.model.generate.generate`, or the CLI
#    `servogen generate my_arm.toml --out DIR`): SymPy derivation, CasADi functions, C code;
# 3. **load** it (`servogen.load(DIR/my_arm)`) and check it;
# 4. **simulate** the adaptive visual servoing loop on it, from a scenario TOML that points
#    at the generated folder.
#
# Everything is written to a temporary folder; nothing in the repository changes.

# %%
# %matplotlib inline
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import sympy as sp
from IPython.display import Markdown, Math, display

import servogen
from servogen.derive.model import derive
from servogen.model.generate import generate
from servogen.robots import DescriptionError, from_toml_text, load_robot
from servogen.sim.simulation import simulate

T_START = time.perf_counter()
work = Path(tempfile.mkdtemp(prefix="servogen-nb04-"))
print("working folder:", work)

# %% [markdown]
# ## 1. The description
#
# A two-link arm in a vertical plane, longer and heavier than the A465 in the shoulder,
# lighter in the forearm, with a short tool: the target (the tracked sphere) sits 4 cm past
# the elbow-to-wrist link along its axis (`target = [tx, ty]` in the last link frame).
# Link 1 is symmetric about its axis, so its $c_y$ is declared a structural zero; link 2
# carries its centre of mass 1 cm off-axis, so $c_y$ stays a parameter.
#
# Per link: `length` (m), `m` (kg), `cx, cy` (m, centre of mass in the link frame), `Izz`
# (kg m², about the centre of mass), `fv` (N m s/rad, viscous — in the model), `fc` (N m,
# Coulomb — only in the simulated plant), and `zeros` (structural zeros).

# %%
robot_toml = work / "my_arm.toml"
robot_toml.write_text(textwrap.dedent("""\
    name = "my_arm"
    kind = "planar"
    gravity = true
    g0 = 9.81
    target = [0.04, 0.0]
    source = "notebook 04: an illustrative arm"

    [[links]]
    length = 0.40
    m = 3.0
    cx = 0.18
    cy = 0.0
    Izz = 0.045
    fv = 0.8
    fc = 0.2
    zeros = ["cy"]

    [[links]]
    length = 0.26
    m = 1.1
    cx = 0.12
    cy = 0.01
    Izz = 0.008
    fv = 0.25
    fc = 0.1
    """))
robot = load_robot(robot_toml)
print(robot)

# %% [markdown]
# Descriptions are validated when read: every error names the file, the field and the
# value. For instance a negative mass:

# %%
try:
    from_toml_text(robot_toml.read_text().replace("m = 1.1", "m = -1.1"), origin=str(robot_toml))
    raise AssertionError("a negative mass should be rejected")
except DescriptionError as e:
    print("DescriptionError:", e)

# %% [markdown]
# ## 2. What the derivation finds
#
# Before generating anything, `derive` shows the base parameters of this arm. Compared
# with `a465_planar` (6 parameters, notebook 01) there is one more, `MY2`: the off-axis
# centre of mass of link 2 ($MY_2 = m_2 c_{y,2}$) is identifiable. The target offset
# changes the kinematics ($x$, $J$) but not the dynamics.

# %%
model = derive(robot)
display(Math(r"\theta = " + sp.latex(model.theta)))
display(Math(r"x(q) = " + sp.latex(model.numeric(model.x))))
assert len(model.base.names) == 7 and "MY2" in model.base.names

# %% [markdown]
# ## 3. Generate
#
# `generate(description, out_dir)` derives, converts to CasADi, writes one serialised
# `casadi.Function` per contract function, the C source and header, and `manifest.json`
# (layouts, base parameters, nominal values, signatures). Generation is deterministic and
# cached on the description and tool versions.

# %%
gen_root = work / "generated"
report = generate(robot_toml, gen_root / robot.name)
print(report.line())
print(sorted(p.name for p in (gen_root / robot.name).iterdir()))
assert report.regenerated

# %% [markdown]
# The command line does the same (`servogen generate my_arm.toml --out DIR` writes
# `DIR/my_arm/`); run on the same description it finds the output up to date:

# %%
cli = subprocess.run([sys.executable, "-m", "servogen.cli", "generate", str(robot_toml), "--out", str(gen_root)],
                     capture_output=True, text=True, check=True)
print(cli.stdout.strip())
assert "up to date" in cli.stdout

# %% [markdown]
# ## 4. Load and check
#
# `servogen.load(path)` takes the generated folder (a preset name looks in the
# repository's `generated/`). The `compiled` backend builds the C code into a shared
# library on first use.

# %%
m = servogen.load(gen_root / robot.name, backend="compiled")
display(Markdown(
    f"`{m.name}`: n = {m.n}, planar = {m.planar}, {m.n_pi} physical parameters, "
    f"{m.n_theta} base parameters, {len(m.function_names)} functions\n\n"
    "| base parameter | = | nominal |\n|---|---|---|\n"
    + "\n".join(f"| `{nm}` | `{ex}` | {v:.5g} |"
                for nm, ex, v in zip(m.theta_names, m.theta_expressions, m.theta_nominal))))

rng = np.random.default_rng(1)
for _ in range(50):
    q, qd, qdd = rng.uniform(-np.pi, np.pi, 2), rng.normal(0, 2, 2), rng.normal(0, 5, 2)
    tau = m.inverse_dynamics(q, qd, qdd, m.pi_nominal)
    assert np.allclose(m.regressor(q, qd, qdd) @ m.base_parameters(m.pi_nominal), tau, rtol=1e-12, atol=1e-12)
    assert np.allclose(m.forward_dynamics(q, qd, tau, m.pi_nominal), qdd, rtol=1e-9, atol=1e-9)
    H = m.inertia(q, m.pi_nominal)
    assert np.allclose(H, H.T) and np.linalg.eigvalsh(H).min() > 0
x_stretched = m.fk(np.zeros(2))
print("target with the arm stretched along x:", x_stretched, "m (l1 + l2 + tx =", 0.40 + 0.26 + 0.04, ")")
assert np.allclose(x_stretched, [0.70, 0.0])
print("regressor x base_parameters = inverse_dynamics; forward_dynamics inverts it; H SPD")

# %% [markdown]
# ## 5. Simulate the visual servoing loop on it
#
# A scenario is a TOML file (the same schema as the shipped `paper-circle`). Its `robot`
# key is handed to `servogen.load`, so besides a preset name it can be **the path of a
# generated folder** — here the one just written. (It must be the generated folder, not the
# description TOML; a relative path is taken from the current working directory.) Keys not
# given take the defaults (docs/algorithm.md §10 gains, the paper's camera, `T = 1` ms, RK4 at
# 0.1 ms). Here the camera is rotated by 20°, and `Gamma = 1000`: the scenario starts
# elbow up (the default `elbow`), where on the paper's arm §10's 100 limit-cycles (the
# `paper-gamma` sweep maps this; `paper-circle-elbow-up` is that start).
#
# The runner checks the whole trajectory against the workspace and the elbow singularity
# before starting; the cell below shows the margin: the circle seen through this camera,
# mapped back to the plane, against the reach $[\,|l_1 - l_2'|,\ l_1 + l_2'\,]$ with
# $l_2' = l_2 + t_x = 0.30$ m.

# %%
scenario_toml = work / "my_arm_circle.toml"
scenario_toml.write_text(textwrap.dedent(f"""\
    name = "my-arm-circle"
    description = "my_arm tracking the circle (52) through a camera rotated by 20 deg"
    robot = "{(gen_root / robot.name).as_posix()}"
    law = "adaptive"
    duration = 10.0
    theta_hat0_factor = 0.5

    [camera]
    phi_deg = 20.0

    [trajectory]
    kind = "circle"
    center = [265.0, 185.0]
    radius = 60.0
    omega = 0.2

    [gains]
    Gamma = 1000.0
    """))

from servogen.sim.camera import Camera  # noqa: E402

cam = Camera(phi=np.radians(20.0))
ts = np.linspace(0, 10, 101)
circle = np.c_[60 * np.sin(0.2 * ts) + 265, -60 * np.cos(0.2 * ts) + 185]
dist = np.linalg.norm([cam.to_plane(yv) for yv in circle], axis=1)
print(f"circle at {dist.min():.3f}-{dist.max():.3f} m from the shoulder; reach {0.40 - 0.30:.2f}-{0.40 + 0.30:.2f} m")
assert 0.10 < dist.min() and dist.max() < 0.70

t0 = time.perf_counter()
r = simulate(scenario_toml, path="fused", progress=False)
print(r, f"in {time.perf_counter() - t0:.1f} s")
assert r.status == "ok", r.message
assert r.meta["robot"] == "my_arm"

# %% [markdown]
# ### The true arm differs from its description
#
# The description is what the controller's *bounds* and $\hat\theta(0)$ are built from;
# the plant can be given other true parameters (`pi_true`, in the physical layout
# `m.pi_names`). Say the forearm carries a 0.4 kg payload at its tip that the description
# does not mention: link 2's mass, first moment and inertia change. The adaptive law
# starts from half of the (wrong) nominal base parameters anyway.

# %%
pi_true = m.pi_nominal.copy()
names = list(m.pi_names)
m2, cx2, Izz2 = (pi_true[names.index(k)] for k in ("m2", "cx2", "Izz2"))
payload, at = 0.4, 0.26 + 0.04
m2_new = m2 + payload
cx2_new = (m2 * cx2 + payload * at) / m2_new
Izz2_new = Izz2 + m2 * (cx2 - cx2_new) ** 2 + payload * (at - cx2_new) ** 2
pi_true[names.index("m2")], pi_true[names.index("cx2")], pi_true[names.index("Izz2")] = m2_new, cx2_new, Izz2_new
theta_true = m.base_parameters(pi_true)
print("true / nominal base parameters:",
      {k: round(float(v), 3) for k, v in zip(m.theta_names, theta_true / m.theta_nominal)})

t0 = time.perf_counter()
r_payload = simulate(scenario_toml, path="fused", progress=False, pi_true=pi_true.tolist())
print(r_payload, f"in {time.perf_counter() - t0:.1f} s")
assert r_payload.status == "ok", r_payload.message

# %%
fig, axs = plt.subplots(1, 3, figsize=(14, 3.8))
for res, lab, st in ((r, "as described", "-"), (r_payload, "+0.4 kg payload", "--")):
    for i in range(2):
        axs[i].plot(res.t, res.y[:, i] - res.y_d[:, i], st, label=lab)
    axs[2].plot(res.y[:, 0], res.y[:, 1], st, label=lab)
axs[2].plot(r.y_d[:, 0], r.y_d[:, 1], "k:", lw=0.8, label="$y_d$")
for i in range(2):
    axs[i].set_ylim(-3, 3)
    axs[i].set_xlabel("t (s)")
    axs[i].set_ylabel(f"$y_{i + 1} - y_{{d,{i + 1}}}$ (px)")
axs[2].set_aspect("equal", adjustable="datalim")
axs[2].invert_yaxis()
axs[2].set_xlabel("u (px)")
axs[2].set_ylabel("v (px)")
for ax in axs:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
fig.suptitle("my_arm, camera at 20°: tracking error (clipped to ±3 px) and image path")
fig.tight_layout()
plt.show()

rows = []
for lab, res in (("as described", r), ("+0.4 kg payload", r_payload)):
    mt = res.metrics()
    rows.append(f"| {lab} | {', '.join(f'{v:.3f}' for v in mt['tracking_max_px'])} | "
                f"{', '.join(f'{v:.4f}' for v in mt['observation_max_px'])} | "
                f"{', '.join(f'{v:.2f}' for v in mt['peak_torque_Nm'])} | {mt['theta_hat_in_bounds']} |")
    assert max(mt["tracking_max_px"]) < 2.0 and mt["theta_hat_in_bounds"], (lab, mt)
display(Markdown(
    f"After {r.metrics()['settle_time']:g} s:\n\n| plant | tracking max (px) | observation max (px) "
    "| peak torque (N m) | $\\hat\\theta$ in bounds |\n|---|---|---|---|---|\n" + "\n".join(rows)))

# %% [markdown]
# ## Summary: the workflow for your robot
#
# ```bash
# servogen generate my_arm.toml --out generated      # -> generated/my_arm/
# servogen simulate my_arm_circle.toml               # scenario with robot = "generated/my_arm"
# ```
#
# ```python
# import servogen
# from servogen.sim.simulation import simulate
# m = servogen.load("generated/my_arm")             # contract: docs/model-api.md
# r = simulate("my_arm_circle.toml", duration=20)  # Result: r.metrics(), r.plot(out_dir), r.save(out_dir)
# ```
#
# Or pass a loaded model directly: `simulate(scenario, model=m)`. The image-space model
# (and so the visual servoing loop) needs a two-joint planar arm; spatial arms get the
# joint-space functions only.

# %%
# the `model=` override: same run, model passed in instead of named in the scenario
r_model = simulate(scenario_toml, model=servogen.load(gen_root / robot.name, backend="casadi"),
                   path="fused", progress=False, duration=2.0)
assert r_model.status == "ok"
assert np.allclose(r_model.y, r.y[: len(r_model.y)])
print(f"notebook executed in {time.perf_counter() - T_START:.1f} s")
