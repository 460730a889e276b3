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
# # 01 — The joint-space model of `a465_planar`, step by step
#
# This notebook rebuilds the joint-space model (1)–(2) of the paper's arm (a CRS A465 with
# shoulder and elbow moving in a vertical plane) **with servogen's own derivation
# functions**, shows every quantity as the equations a control engineer would write, and
# checks the identities of docs/algorithm.md §2 numerically on random states:
#
# $$H(q)\,\ddot q + C(q,\dot q)\,\dot q + D\,\dot q + g(q) = \tau - \tau_p \tag{1–2}$$
#
# | step | servogen function |
# |---|---|
# | description, symbols | `servogen.robots.load_robot`, `servogen.derive.parameters.make_symbols` |
# | target position $x(q)$, $J$, $\dot J$ | `servogen.derive.kinematics` |
# | kinetic / potential energy | `servogen.derive.dynamics.planar_energies` |
# | $H$, $C$, $g$, $D$ | `inertia_matrix`, `coriolis_matrix`, `gravity_vector`, `damping_matrix` |
# | regressor, base parameters, everything at once | `servogen.derive.model.derive` |
#
# Every check is an `assert`: if an identity fails, the notebook fails (`make notebooks`
# and `tests/test_notebooks.py` execute it).

# %%
import time

import numpy as np
import sympy as sp
from IPython.display import Markdown, Math, display

from servogen.derive import dynamics, kinematics
from servogen.derive.model import derive
from servogen.derive.parameters import make_symbols
from servogen.robots import load_robot

T_START = time.perf_counter()


# print q', q'' as \dot q, \ddot q
NAMES = {sp.Symbol(f"qd{i}", real=True): rf"\dot{{q}}_{{{i}}}" for i in (1, 2)}
NAMES.update({sp.Symbol(f"qdd{i}", real=True): rf"\ddot{{q}}_{{{i}}}" for i in (1, 2)})


def show(lhs, expr, rhs_note=""):
    """Display ``lhs = expr`` as LaTeX."""
    display(Math(f"{lhs} = {sp.latex(expr, symbol_names=NAMES)}{rhs_note}"))


# %% [markdown]
# ## 1. The description
#
# A robot is data: the preset `a465_planar` (docs/scenarios.md) gives per link the length
# $l_i$, mass $m_i$, centre of mass $(c_{x,i}, c_{y,i})$ in link frame $i$, inertia
# $I_{zz,i}$ about the centre of mass, and viscous / Coulomb friction $f_{v,i}, f_{c,i}$.
# The links are symmetric about their axes, so $c_y = 0$ is declared a *structural zero*
# (not a free parameter). The masses and inertias are illustrative — the paper does not
# publish them.

# %%
robot = load_robot("a465_planar")
rows = "\n".join(
    f"| {i} | {L.length} | {L.m} | {L.cx} | {L.cy} | {L.Izz} | {L.fv} | {L.fc} | {', '.join(L.zeros)} |"
    for i, L in enumerate(robot.links, 1)
)
display(Markdown(
    f"**{robot.name}** — {robot.kind}, gravity {robot.gravity} (g0 = {robot.g0} m/s²)\n\n"
    "| link | l (m) | m (kg) | cx (m) | cy (m) | Izz (kg m²) | fv (N m s) | fc (N m) | structural zeros |\n"
    "|---|---|---|---|---|---|---|---|---|\n" + rows))

# %% [markdown]
# ### Symbols and the two parameter sets
#
# The *physical* vector $\pi$ (what a user gives, and what every generated function takes)
# is per link $(m, c_x, c_y, I_{zz}, f_v, f_c)$. The equations of motion are **linear** in
# the *standard* parameters (per link $ZZ_i$ the inertia about joint $i$, first moments
# $MX_i = m_i c_{x,i}$, $MY_i = m_i c_{y,i}$, mass $M_i$, viscous friction $FV_i$). The
# structural zeros $c_{y,i}=0$ remove $MY_1, MY_2$. The lengths $l_i$ and $g_0$ stay
# symbolic in the derivation (their numbers are substituted at export).

# %%
sym = make_symbols(robot)
show(r"\pi^T", sym.pi.T)
show(r"\text{standard}^T", sym.std.T)
show(r"\text{standard}(\pi)^T", sym.std_of_pi.T)
print("dropped (structurally zero) standard parameters:", sym.dropped_std)
print("geometry:", sym.geometry, " g0 =", sym.g0_value)

# %% [markdown]
# ## 2. Kinematics (docs/algorithm.md §1)
#
# Standard DH with $a_i = l_i$, $\alpha_i = d_i = 0$: link $i$ points at the absolute angle
# $\vartheta_i = q_1 + \dots + q_i$. The target (the sphere whose image is $y$) is at the
# tip of link 2:
#
# $$x(q) = \sum_k l_k \begin{bmatrix}\cos\vartheta_k\\ \sin\vartheta_k\end{bmatrix},\qquad
#   J(q) = \frac{\partial x}{\partial q},\qquad \dot J = \sum_i \frac{\partial J}{\partial q_i}\dot q_i .$$

# %%
x = kinematics.target_position(robot, sym)
J = x.jacobian(sym.q)
Jd = kinematics.jacobian_dot(J, sym.q, sym.qd)
show("x(q)", x)
show("J(q)", J)
show(r"\dot J(q,\dot q)", Jd)
show(r"\det J", sp.simplify(J.det()), r"\quad(\text{singular at } q_2 = 0, \pi)")

# %% [markdown]
# ## 3. Energies
#
# `planar_energies` writes, per link $i$ with link-origin velocity $v_{o,i}$, angular rate
# $\omega_i = \dot\vartheta_i$ and first-moment vector
# $ms_i = MX_i\,u(\vartheta_i) + MY_i\,u(\vartheta_i + \pi/2)$:
#
# $$K_i = \tfrac12 M_i |v_{o,i}|^2 + v_{o,i}\cdot(\omega_i \times ms_i) + \tfrac12 ZZ_i\,\omega_i^2,
#   \qquad V_i = g_0 \,(M_i\, y_{o,i} + ms_{i,y}).$$
#
# Written about the joint origin rather than the centre of mass, every term is linear in
# the standard parameters — this is what makes the regressor exact later on.

# %%
K, V = dynamics.planar_energies(robot, sym)
show("K", sp.collect(sp.expand(K), list(sym.std)))
show("V", sp.collect(sp.expand(V), list(sym.std)))

# %% [markdown]
# ## 4. Inertia matrix $H(q)$
#
# $K = \tfrac12 \dot q^T H(q)\,\dot q$, so $H$ is the Hessian of $K$ in $\dot q$
# (`inertia_matrix`, which also returns $V$).

# %%
H, V2 = dynamics.inertia_matrix(robot, sym)
show("H(q)", H)
assert sp.expand(V2 - V) == 0
assert (H - sp.hessian(K, list(sym.qd))).applyfunc(sp.expand) == sp.zeros(2, 2)
assert (H - H.T) == sp.zeros(2, 2)

# %% [markdown]
# ## 5. Christoffel symbols and $C(q,\dot q)$
#
# With the Christoffel symbols of the first kind
#
# $$c_{ijk} = \tfrac12\left(\frac{\partial H_{kj}}{\partial q_i} + \frac{\partial H_{ki}}{\partial q_j}
#   - \frac{\partial H_{ij}}{\partial q_k}\right),\qquad C_{kj} = \sum_i c_{ijk}\,\dot q_i ,$$
#
# $C$ is the particular factorisation of the velocity terms for which $\dot H - 2C$ is skew
# (Property 22) and $C(q,x)y = C(q,y)x$ (Property 24). The non-zero symbols of this arm:

# %%
n = robot.n
half = sp.Rational(1, 2)
c = {}
for i in range(n):
    for j in range(n):
        for k in range(n):
            e = sp.expand(half * (H[k, j].diff(sym.q[i]) + H[k, i].diff(sym.q[j]) - H[i, j].diff(sym.q[k])))
            c[i, j, k] = e
            if e != 0:
                show(f"c_{{{i + 1}{j + 1}{k + 1}}}", e)

C = dynamics.coriolis_matrix(H, sym)
show(r"C(q,\dot q)", C)
C_by_hand = sp.Matrix(n, n, lambda k, j: sum(c[i, j, k] * sym.qd[i] for i in range(n)))
assert (C - C_by_hand).applyfunc(sp.expand) == sp.zeros(n, n), "coriolis_matrix differs from the Christoffel sum"

# %% [markdown]
# ## 6. Gravity $g(q) = \partial V/\partial q$ and damping $D = \mathrm{diag}(f_v)$
#
# Coulomb friction $\tau_p = f_c \odot \tanh(\dot q/v_s)$ is **not** part of the model the
# controller knows (it acts on the plant only), so $D$ holds viscous friction alone.

# %%
g = dynamics.gravity_vector(V, sym)
D = dynamics.damping_matrix(robot, sym)
show("g(q)", g)
show("D", D)

# %% [markdown]
# ## 7. Everything at once: `derive(robot)`
#
# `servogen.derive.model.derive` runs the same steps (with timings) and adds the regressor
# and the base parameters. Its matrices are the ones built above:

# %%
model = derive(robot)
print("derivation timings (s):", {k: round(v, 3) for k, v in model.timings.items()})
for name, mine in (("H", H), ("C", C), ("g", g), ("D", D), ("x", x), ("J", J)):
    assert (getattr(model, name) - mine).applyfunc(sp.expand) == sp.zeros(*mine.shape), name
assert (model.Jd - Jd).applyfunc(sp.expand) == sp.zeros(2, 2)
print("derive() reproduces H, C, g, D, x, J, J' of the step-by-step derivation")

# %% [markdown]
# ## 8. The regressor (Property 25)
#
# Because $\tau = H\ddot q + C\dot q + D\dot q + g$ is linear in the standard parameters,
# $\tau = Y_{std}(q,\dot q,\ddot q)\,p_{std}$ with $Y_{std} = \partial \tau/\partial p_{std}$
# (one column per standard parameter):

# %%
show(r"p_{std}^T", model.sym.std.T)
show(r"Y_{std}", model.Y_std)

# %% [markdown]
# ## 9. Base parameters $\theta$
#
# Not every standard parameter can be identified: some columns of $Y_{std}$ are zero or
# linear combinations of others. The **base parameters** are the minimal set of linear
# combinations the model depends on. servogen finds them exactly (the lengths stay
# symbolic): columns are taken in the fixed standard order and a column is kept iff it is
# independent of those kept before it; every other column is regrouped onto the kept ones.
# The result is the base regressor $Y$ (the kept columns) and $\theta$, with
#
# $$Y(q,\dot q,\ddot q)\,\theta = H\ddot q + C\dot q + D\dot q + g .$$

# %%
show(r"\theta", model.theta)
show(r"Y(q,\dot q,\ddot q)", model.Y)
show(r"\theta = \beta(\pi)", model.beta)

# %% [markdown]
# What each one is, physically:

# %%
meaning = {
    "ZZ1R": "inertia of link 1 about the shoulder **plus** the mass of link 2 concentrated at the "
            "elbow ($M_2 l_1^2$): link 2's mass is only ever seen through the elbow point",
    "MX1R": "first moment of link 1 about the shoulder plus link 2's mass at the elbow ($M_2 l_1$): "
            "what gravity acts on through $\\cos q_1$",
    "FV1": "viscous friction of the shoulder",
    "ZZ2": "inertia of link 2 about the elbow",
    "MX2": "first moment of link 2 about the elbow: the $\\cos q_2$ coupling in $H$, all of $C$, "
           "and gravity through $\\cos(q_1+q_2)$",
    "FV2": "viscous friction of the elbow",
}
rows = "\n".join(f"| `{nm}` | ${sp.latex(sp.sympify(d))}$ | {meaning.get(nm, '')} |"
                 for nm, d in zip(model.base.names, model.base.descriptions))
display(Markdown("| name | combination of standard parameters | meaning |\n|---|---|---|\n" + rows))
assert tuple(model.base.names) == ("ZZ1R", "MX1R", "FV1", "ZZ2", "MX2", "FV2")
display(Markdown(
    "Standard parameters that do **not** appear on their own: $M_1$ (the shoulder does not move, "
    "so link 1's mass never enters), $M_2$ (regrouped into `ZZ1R` and `MX1R`), and $MY_1, MY_2$ "
    "(structural zeros). Six base parameters, as docs/scenarios.md states."))

# %% [markdown]
# ### With $c_y$ free: 8 base parameters
#
# Dropping the structural zeros (same numbers, $c_y$ now a free parameter) adds the
# transverse first moments `MY1` and `MY2`. `MY1` stands alone (the elbow lies on link 1's
# $x$-axis, so link 2's mass adds nothing to it).

# %%
from servogen.robots import from_dict  # noqa: E402

d = robot.to_dict()
d["name"] = "a465_planar_cy_free"
for link in d["links"]:
    link["zeros"] = []
model8 = derive(from_dict(d))
print(len(model8.base.names), "base parameters:", dict(zip(model8.base.names, model8.base.descriptions)))
assert len(model8.base.names) == 8

# %% [markdown]
# ## 10. The identities of docs/algorithm.md §2, checked numerically
#
# Everything is turned into numbers with the description's geometry and $g_0$, as a
# function of $\pi$ (`model.in_pi`), and evaluated at random states **and random
# physical parameters** (the identities hold for every parameter value, not only the
# nominal ones):
#
# 1. regressor: $Y(q,\dot q,\ddot q)\,\beta(\pi) = H\ddot q + C\dot q + D\dot q + g$;
# 2. $H(q)$ symmetric positive definite;
# 3. $\dot H - 2C$ skew-symmetric (Property 22), with $\dot H = \sum_i \partial H/\partial q_i\,\dot q_i$;
# 4. $C(q,x)\,y = C(q,y)\,x$ (Property 24).

# %%
q, qd, qdd, pi = model.sym.q, model.sym.qd, model.sym.qdd, model.sym.pi
xs, ys = sp.Matrix(sp.symbols("x1 x2", real=True)), sp.Matrix(sp.symbols("y1 y2", real=True))
Hdot = sum((model.H.diff(qi) * qdi for qi, qdi in zip(q, qd)), sp.zeros(n, n))
args = [q, qd, qdd, pi]
f_H = sp.lambdify(args, model.in_pi(model.H))
f_C = sp.lambdify(args, model.in_pi(model.C))
f_Hd = sp.lambdify(args, model.in_pi(Hdot))
f_g = sp.lambdify(args, model.in_pi(model.g))
f_D = sp.lambdify(args, model.in_pi(model.D))
f_Y = sp.lambdify(args, model.numeric(model.Y))
f_beta = sp.lambdify([pi], model.beta)
f_Cx = sp.lambdify([q, xs, pi], model.in_pi(model.C.xreplace(dict(zip(qd, xs)))))

rng = np.random.default_rng(2024)
pi_nominal = robot.physical_vector()
N = 200
worst = dict(regressor=0.0, H_sym=0.0, skew=0.0, C_xy=0.0)
min_eig = np.inf
for trial in range(N):
    qv = rng.uniform(-np.pi, np.pi, 2)
    qdv, qddv = rng.normal(0, 2, 2), rng.normal(0, 5, 2)
    piv = pi_nominal * rng.uniform(0.3, 3.0, pi_nominal.size)   # random positive parameters
    a = (qv, qdv, qddv, piv)
    Hn, Cn, gn, Dn = f_H(*a), f_C(*a), f_g(*a).ravel(), f_D(*a)
    tau = Hn @ qddv + Cn @ qdv + Dn @ qdv + gn
    tau_Y = f_Y(*a) @ np.asarray(f_beta(piv), float).ravel()
    scale = 1 + np.abs(tau).max()
    worst["regressor"] = max(worst["regressor"], np.abs(tau_Y - tau).max() / scale)
    worst["H_sym"] = max(worst["H_sym"], np.abs(Hn - Hn.T).max())
    min_eig = min(min_eig, np.linalg.eigvalsh(Hn).min())
    S = f_Hd(*a) - 2 * Cn
    worst["skew"] = max(worst["skew"], np.abs(S + S.T).max())
    xv, yv = rng.normal(size=2), rng.normal(size=2)
    worst["C_xy"] = max(worst["C_xy"], np.abs(f_Cx(qv, xv, piv) @ yv - f_Cx(qv, yv, piv) @ xv).max())

display(Markdown(
    f"On {N} random states and parameter vectors:\n\n"
    "| identity | worst residual |\n|---|---|\n"
    f"| $Y\\theta - (H\\ddot q + C\\dot q + D\\dot q + g)$ (relative) | {worst['regressor']:.1e} |\n"
    f"| $H - H^T$ | {worst['H_sym']:.1e} |\n"
    f"| $\\min \\lambda(H)$ | {min_eig:.3e} (> 0) |\n"
    f"| $(\\dot H - 2C) + (\\dot H - 2C)^T$ | {worst['skew']:.1e} |\n"
    f"| $C(q,x)y - C(q,y)x$ | {worst['C_xy']:.1e} |\n"))
assert worst["regressor"] < 1e-12, worst
assert worst["H_sym"] < 1e-14, worst
assert min_eig > 0, min_eig
assert worst["skew"] < 1e-12, worst
assert worst["C_xy"] < 1e-12, worst

# %% [markdown]
# The skew-symmetry also holds *exactly* (symbolically), and the kinetic energy is
# $\tfrac12\dot q^T H \dot q$:

# %%
S = (Hdot - 2 * model.C).applyfunc(sp.expand)
show(r"\dot H - 2C", sp.simplify(S))
assert (S + S.T).applyfunc(sp.expand) == sp.zeros(n, n)
assert sp.expand(K - (model.sym.qd.T * model.H * model.sym.qd)[0] / 2) == 0

# %% [markdown]
# ## 11. The same model, generated
#
# `servogen generate a465_planar` exports these expressions to CasADi and C
# (`generated/a465_planar/`). The compiled functions agree with the derivation above
# (notebook 02 compares the image-space functions in more detail):

# %%
import servogen  # noqa: E402

gm = servogen.load("a465_planar", backend="compiled")
assert tuple(gm.theta_names) == tuple(model.base.names)
assert np.allclose(gm.theta_nominal, np.asarray(f_beta(pi_nominal), float).ravel(), rtol=1e-12)
for _ in range(20):
    qv, qdv, qddv = rng.uniform(-np.pi, np.pi, 2), rng.normal(0, 2, 2), rng.normal(0, 5, 2)
    a = (qv, qdv, qddv, pi_nominal)
    assert np.allclose(gm.inertia(qv, pi_nominal), f_H(*a), rtol=1e-12, atol=1e-14)
    assert np.allclose(gm.coriolis(qv, qdv, pi_nominal), f_C(*a), rtol=1e-12, atol=1e-14)
    assert np.allclose(gm.gravity(qv, pi_nominal), f_g(*a).ravel(), rtol=1e-12, atol=1e-12)
    assert np.allclose(gm.regressor(qv, qdv, qddv), f_Y(*a), rtol=1e-12, atol=1e-12)
    tau = f_H(*a) @ qddv + f_C(*a) @ qdv + f_D(*a) @ qdv + f_g(*a).ravel()
    assert np.allclose(gm.inverse_dynamics(qv, qdv, qddv, pi_nominal), tau, rtol=1e-12, atol=1e-12)
    assert np.allclose(gm.forward_dynamics(qv, qdv, tau, pi_nominal), qddv, rtol=1e-9, atol=1e-9)
print("generated inertia, coriolis, gravity, regressor, inverse/forward dynamics agree with the derivation")
print(f"notebook executed in {time.perf_counter() - T_START:.1f} s")
