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
# # 02 — The camera and the image-space model (3)–(16)
#
# The controller of the paper never works in joint coordinates: it tracks the image
# $y \in \mathbb{R}^2$ (pixels) of a target on the arm's tip, seen by a fixed camera
# looking at the arm's plane. This notebook builds the image-space model of `a465_planar`
# with `servogen.derive.image.ImageModel`, checks the properties the stability proof uses
# (docs/algorithm.md §3) numerically with `assert`s, shows how the two camera quantities the
# controller cannot know exactly — the rotation $\phi$ and the scale $\alpha_l$ — enter,
# and compares everything with the generated, compiled functions of
# `servogen.load("a465_planar", backend="compiled")` (contract: `docs/model-api.md`).
#
# The generated image-space functions are composed in CasADi directly from the
# joint-space ones by (6)–(16); the SymPy `ImageModel` used here is a second, independent
# derivation. Their agreement (§6) is a real check, not a tautology.

# %%
# %matplotlib inline
import time

import matplotlib.pyplot as plt
import numpy as np
import sympy as sp
from IPython.display import Markdown, Math, display

import servogen
from servogen.derive.image import CAM_NAMES, ImageModel
from servogen.derive.model import derive
from servogen.sim.camera import Camera

T_START = time.perf_counter()
NAMES = {sp.Symbol(f"qd{i}", real=True): rf"\dot{{q}}_{{{i}}}" for i in (1, 2)}
NAMES.update({sp.Symbol(f"qdd{i}", real=True): rf"\ddot{{q}}_{{{i}}}" for i in (1, 2)})
NAMES.update({sp.Symbol(f"cam_{c}", real=True): t for c, t in zip(
    CAM_NAMES, (r"\alpha", r"\lambda", "o_3", r"\phi", "o_1", "o_2", "u_0", "v_0"))})


def show(lhs, expr, note=""):
    display(Math(f"{lhs} = {sp.latex(expr, symbol_names=NAMES)}{note}"))


model = derive("a465_planar")
im = ImageModel(model)
q, pi = model.sym.q, model.sym.pi
cam, v, a = im.cam, im.v, im.a

# %% [markdown]
# ## 1. Camera model (3)
#
# $$y = \alpha_l R_\phi \left(x_R - \begin{bmatrix}o_1\\o_2\end{bmatrix}\right) + \begin{bmatrix}u_0\\v_0\end{bmatrix},
#   \qquad \alpha_l = \frac{\alpha\lambda}{o_3 - \lambda},\qquad
#   R_\phi = \begin{bmatrix}\cos\phi & \sin\phi\\ \sin\phi & -\cos\phi\end{bmatrix}$$
#
# $\alpha$ (px/m) and $\lambda$ (m) are the sensor's scale and focal length, $o_3$ the
# camera's distance from the plane, $(o_1, o_2)$ where its optical axis meets the plane,
# $(u_0, v_0)$ the principal point. $R_\phi$ is a rotation by $\phi$ composed with the
# flip of the image $v$-axis: $R_\phi = R_\phi^T = R_\phi^{-1}$, $\det R_\phi = -1$.
# The generated functions take the camera as
# `cam = [alpha, lambda, o3, phi, o1, o2, u0, v0]`.

# %%
show(r"\alpha_l", im.alpha_l)
show("R_\\phi", im.R)
assert (im.R * im.R).applyfunc(sp.simplify) == sp.eye(2) and im.R == im.R.T
assert sp.simplify(im.R.det()) == -1
show("y(q)", im.y)
cam_paper = Camera()  # docs/scenarios.md: alpha 72727 px/m, lambda 8 mm, o3 1.2 m, ...
print(f"paper camera: alpha_l = {cam_paper.alpha_l:.1f} px/m, cam = {cam_paper.vector().tolist()}")

# %% [markdown]
# ## 2. Velocities and accelerations: (6), (64)
#
# $$\dot y = \alpha_l R_\phi J\dot q \quad(6), \qquad
#   \dot q = \tfrac{1}{\alpha_l} J^{-1} R_\phi \dot y \quad(64), \qquad
#   \ddot q = \tfrac{1}{\alpha_l}\left[J^{-1}R_\phi\ddot y + \tfrac{d}{dt}(J^{-1}) R_\phi\dot y\right],\quad
#   \tfrac{d}{dt}J^{-1} = -J^{-1}\dot J J^{-1}.$$
#
# $J^{-1}$ exists away from the elbow singularity $\sin q_2 = 0$:

# %%
show(r"\alpha_l R_\phi J", im.image_jacobian)
show("J^{-1}", im.Jinv.applyfunc(sp.simplify))

# %% [markdown]
# ## 3. The image-space model (11)–(16)
#
# Multiplying (1) by $R_\phi J^{-T}$ and substituting (64):
#
# $$H_y\ddot y + C_y\dot y + D_y\dot y + g_y = F - \tau_y \tag{11}$$
#
# $$H_y = \tfrac{1}{\alpha_l} R_\phi J^{-T} H J^{-1} R_\phi \quad(12)\qquad
#   C_y = \tfrac{1}{\alpha_l} R_\phi J^{-T}\left[C(q,\dot q)J^{-1} + H\tfrac{d}{dt}(J^{-1})\right] R_\phi \quad(13)$$
# $$D_y = \tfrac{1}{\alpha_l} R_\phi J^{-T} D J^{-1} R_\phi \quad(14)\qquad
#   g_y = R_\phi J^{-T} g \quad(15)\qquad F = R_\phi J^{-T}\tau \quad(16)$$
#
# **Departure from the printed paper (docs/algorithm.md §9):** (13) is printed with
# $+HJ^{-1}\dot J J^{-1}$; the paper itself defines $\dot J^{-1} = \frac{d}{dt}J^{-1} =
# -J^{-1}\dot J J^{-1}$, and only this sign makes (11) equal to (1) — checked in §4 below.
#
# The matrices are rational in $\sin, \cos$ of $q$ and $\phi$ and far too long to read
# (`C_y` has tens of thousands of nodes before common-subexpression elimination). Their
# sizes, in the SymPy derivation and in the generated CasADi code (after elimination):

# %%
gm = servogen.load("a465_planar", backend="compiled")
sizes = [("H_y", "inertia_y"), ("C_y", "coriolis_y"), ("D_y", "damping_y"), ("g_y", "gravity_y"),
         ("Y_y", "regressor_y"), ("Y_P", "momentum_regressor_y"), ("Y_N", "regressor_n_y")]
def tree_size(M):
    return sum(1 for e in M for _ in sp.preorder_traversal(e))


rows = "\n".join(f"| ${nm}$ | {getattr(im, nm).shape} | {tree_size(getattr(im, nm))} | "
                 f"`{fn}` | {gm.manifest['functions'][fn]['n_instructions']} |" for nm, fn in sizes)
display(Markdown("| quantity | shape | SymPy expression-tree nodes | generated function | CasADi instructions |\n"
                 "|---|---|---|---|---|\n" + rows))

# %% [markdown]
# `g_y` is short enough to read at $\phi = 0$ (with the description's numbers):

# %%
show(r"g_y\big|_{\phi=0}", sp.simplify(model.numeric(im.g_y.xreplace({cam[3]: 0}))))

# %% [markdown]
# ### Image-space regressors, all linear in the same $\theta$
#
# - $Y_y(q,v,a)\,\theta = H_y a + C_y(q,v)v + D_y v + g_y$ $\;(= R_\phi J^{-T} Y(q,\dot q_v,\ddot q_a))$
# - $Y_P(q,v)\,\theta = H_y v$ (image-space momentum)
# - $Y_N(q,v)\,\theta = (C_y(q,v) - \dot H_y(q,v))v + D_y v + g_y$, so that
#   $F = \frac{d}{dt}(H_y\dot y) + Y_N(q,\dot y)\,\theta$ — the identity that lets the
#   filtered regressor of §7 avoid accelerations.
#
# Here $\dot H_y(q, v) = \sum_i \partial H_y/\partial q_i\,\dot q_i$ with
# $\dot q = \frac{1}{\alpha_l}J^{-1}R_\phi v$ (64).

# %% [markdown]
# ## 4. The properties of §3, checked numerically
#
# Lambdify the SymPy expressions (as functions of $\pi$ with the geometry and $g_0$
# substituted) and evaluate at random configurations away from the singularity
# ($|\sin q_2| > 0.15$), random image rates, random physical parameters **and random
# cameras** (any $\phi$, $o_3$, $\alpha$):
#
# 1. (11) is (1) seen through the camera: with $\dot y = \alpha_l R_\phi J\dot q$ and
#    $\ddot y = \alpha_l R_\phi(J\ddot q + \dot J\dot q)$,
#    $H_y\ddot y + C_y\dot y + D_y\dot y + g_y = R_\phi J^{-T}(H\ddot q + C\dot q + D\dot q + g)$ —
#    and it fails with the printed sign of (13);
# 2. $H_y$ symmetric positive definite;
# 3. $\dot H_y - 2C_y$ skew-symmetric;
# 4. $C_y(q,v)w = C_y(q,w)v$;
# 5. the three regressors reproduce $H_y, C_y, D_y, g_y$ with $\theta = \beta(\pi)$.

# %%
t0 = time.perf_counter()
qd_v = im.joint_rate(v)
Hyd = sum((im.H_y.diff(qi) * qdi for qi, qdi in zip(q, qd_v)), sp.zeros(2, 2))
ws = sp.Matrix(sp.symbols("w1 w2", real=True))
args = [q, v, a, pi, cam]


def num(M):
    return sp.lambdify(args, model.in_pi(M), cse=True)


f = {name: num(getattr(im, name)) for name in ("y", "H_y", "C_y", "D_y", "g_y")}
f["Hyd"] = num(Hyd)
f["C_y_w"] = sp.lambdify([q, ws, pi, cam], model.in_pi(im.C_y.xreplace(dict(zip(v, ws)))), cse=True)
for name in ("Y_y", "Y_P", "Y_N"):
    f[name] = sp.lambdify(args, model.numeric(getattr(im, name)), cse=True)
jargs = [q, model.sym.qd, model.sym.qdd, pi]
fj = {nm: sp.lambdify(jargs, model.in_pi(getattr(model, nm)), cse=True) for nm in ("H", "C", "D", "g", "J", "Jd")}
f_beta = sp.lambdify([pi], model.beta)
print(f"lambdified in {time.perf_counter() - t0:.1f} s")

# %%
rng = np.random.default_rng(7)
pi_nom = gm.pi_nominal


def random_state():
    while True:
        qv = rng.uniform(-np.pi, np.pi, 2)
        if abs(np.sin(qv[1])) > 0.15:
            break
    c = Camera(alpha=rng.uniform(3e4, 1e5), o3=rng.uniform(0.6, 2.5), phi=rng.uniform(-np.pi, np.pi),
               o1=rng.uniform(0, 0.5), o2=rng.uniform(0, 0.5)).vector()
    piv = pi_nom * rng.uniform(0.3, 3.0, pi_nom.size)
    return qv, rng.normal(0, 50, 2), rng.normal(0, 200, 2), piv, c


def Rn(phi):
    return np.array([[np.cos(phi), np.sin(phi)], [np.sin(phi), -np.cos(phi)]])


worst = dict.fromkeys(["(11)=(1)", "(11)=(1), printed (13)", "H_y sym", "skew", "C_y(v)w=C_y(w)v",
                       "Y_y", "Y_P", "Y_N"], 0.0)
min_eig, N = np.inf, 200
for _ in range(N):
    qv, vv, av, piv, c = random_state()
    A = (qv, vv, av, piv, c)
    th = np.asarray(f_beta(piv), float).ravel()
    Hy, Cy, Dy, gy = f["H_y"](*A), f["C_y"](*A), f["D_y"](*A), f["g_y"](*A).ravel()
    F_model = Hy @ av + Cy @ vv + Dy @ vv + gy
    # 1. against the joint-space model, with joint motion (qd, qdd) mapped into the image
    qdv, qddv = rng.normal(0, 1, 2), rng.normal(0, 3, 2)
    Jn, Jdn = fj["J"](qv, qdv, qddv, piv), fj["Jd"](qv, qdv, qddv, piv)
    al, R = c[0] * c[1] / (c[2] - c[1]), Rn(c[3])
    y1, y2 = al * R @ Jn @ qdv, al * R @ (Jn @ qddv + Jdn @ qdv)
    A1 = (qv, y1, y2, piv, c)
    lhs = f["H_y"](*A1) @ y2 + f["C_y"](*A1) @ y1 + f["D_y"](*A1) @ y1 + f["g_y"](*A1).ravel()
    Ja = (qv, qdv, qddv, piv)
    tau = fj["H"](*Ja) @ qddv + fj["C"](*Ja) @ qdv + fj["D"](*Ja) @ qdv + fj["g"](*Ja).ravel()
    Jinv = np.linalg.inv(Jn)
    rhs = R @ Jinv.T @ tau
    sc = 1 + np.abs(rhs).max()
    worst["(11)=(1)"] = max(worst["(11)=(1)"], np.abs(lhs - rhs).max() / sc)
    Cy_printed = R @ Jinv.T @ (fj["C"](*Ja) @ Jinv + fj["H"](*Ja) @ Jinv @ Jdn @ Jinv) @ R / al
    lhs_p = f["H_y"](*A1) @ y2 + Cy_printed @ y1 + f["D_y"](*A1) @ y1 + f["g_y"](*A1).ravel()
    worst["(11)=(1), printed (13)"] = max(worst["(11)=(1), printed (13)"], np.abs(lhs_p - rhs).max() / sc)
    # 2.-4.
    worst["H_y sym"] = max(worst["H_y sym"], np.abs(Hy - Hy.T).max() / np.abs(Hy).max())
    min_eig = min(min_eig, np.linalg.eigvalsh(Hy).min())
    S = f["Hyd"](*A) - 2 * Cy
    worst["skew"] = max(worst["skew"], np.abs(S + S.T).max() / (1e-300 + np.abs(S).max()))
    wv = rng.normal(0, 50, 2)
    e = f["C_y_w"](qv, vv, piv, c) @ wv - f["C_y_w"](qv, wv, piv, c) @ vv
    worst["C_y(v)w=C_y(w)v"] = max(worst["C_y(v)w=C_y(w)v"], np.abs(e).max() / (1 + np.abs(Cy @ wv).max()))
    # 5. regressors
    worst["Y_y"] = max(worst["Y_y"], np.abs(f["Y_y"](*A) @ th - F_model).max() / (1 + np.abs(F_model).max()))
    worst["Y_P"] = max(worst["Y_P"], np.abs(f["Y_P"](*A) @ th - Hy @ vv).max() / (1e-12 + np.abs(Hy @ vv).max()))
    N_model = (Cy - f["Hyd"](*A)) @ vv + Dy @ vv + gy
    worst["Y_N"] = max(worst["Y_N"], np.abs(f["Y_N"](*A) @ th - N_model).max() / (1 + np.abs(N_model).max()))

display(Markdown(f"Worst relative residuals on {N} random states, parameters and cameras:\n\n"
                 "| check | worst |\n|---|---|\n"
                 + "\n".join(f"| {k} | {w:.1e} |" for k, w in worst.items())
                 + f"\n| min eigenvalue of $H_y$ | {min_eig:.2e} (> 0) |"))
for k, w in worst.items():
    if k == "(11)=(1), printed (13)":
        assert w > 1e-2, "the printed sign of (13) should NOT reproduce (1)"
    else:
        assert w < 1e-9, (k, w)
assert min_eig > 0

# %% [markdown]
# ## 5. How $\phi$ and $\alpha_l$ enter
#
# From (12)–(15): $H_y, C_y, D_y$ scale as $1/\alpha_l$ and $g_y$ does not depend on
# $\alpha_l$ at all, while $R_\phi$ multiplies on both sides. Since $R_\phi$ is orthogonal
# and symmetric, **the eigenvalues of $H_y$ do not depend on $\phi$** — only its
# eigenvectors turn with the camera — and $|g_y|$ does not either. Hence the importance of
# scaling the adaptation gain in image space: $\alpha_l H_y = R_\phi (J^{-T} H J^{-1}) R_\phi$
# is the Cartesian mass matrix at the tip, so at the paper's camera
# ($\alpha_l \approx 488$ px/m) the inertia "seen in pixels" is about 500 times smaller.

# %%
q0 = np.array([0.35, 1.6])
o3s = np.linspace(0.3, 3.0, 40)
alpha_ls, eigs = [], []
for o3 in o3s:
    c = cam_paper.replace(o3=o3)
    alpha_ls.append(c.alpha_l)
    eigs.append(np.linalg.eigvalsh(gm.inertia_y(q0, pi_nom, c.vector())))
alpha_ls, eigs = np.array(alpha_ls), np.array(eigs)
phis = np.linspace(-np.pi, np.pi, 73)
eig_phi = np.array([np.linalg.eigvalsh(gm.inertia_y(q0, pi_nom, cam_paper.replace(phi=p).vector())) for p in phis])
g_phi = np.array([gm.gravity_y(q0, pi_nom, cam_paper.replace(phi=p).vector()) for p in phis])
# alpha_l * eig(H_y) = eig(J^-T H J^-1): independent of the camera
assert np.allclose(eigs * alpha_ls[:, None], eigs[0] * alpha_ls[0], rtol=1e-10)
assert np.allclose(eig_phi, eig_phi[0], rtol=1e-10)
assert np.allclose(np.linalg.norm(g_phi, axis=1), np.linalg.norm(g_phi[0]), rtol=1e-10)

fig, axs = plt.subplots(1, 3, figsize=(13, 3.6))
axs[0].loglog(alpha_ls, eigs[:, 0], label=r"$\lambda_{min}(H_y)$")
axs[0].loglog(alpha_ls, eigs[:, 1], label=r"$\lambda_{max}(H_y)$")
axs[0].axvline(cam_paper.alpha_l, color="k", ls=":", lw=0.8, label="paper camera")
axs[0].set_xlabel(r"$\alpha_l$ (px/m), varying $o_3$ from 0.3 to 3 m")
axs[0].set_ylabel("eigenvalue (kg m / px)")
axs[0].set_title(r"$H_y \propto 1/\alpha_l$ (slope $-1$)")
axs[0].xaxis.set_minor_formatter(plt.NullFormatter())
axs[0].legend(fontsize=8)
axs[1].plot(np.degrees(phis), eig_phi[:, 0], label=r"$\lambda_{min}(H_y)$")
axs[1].plot(np.degrees(phis), eig_phi[:, 1], label=r"$\lambda_{max}(H_y)$")
axs[1].set_xlabel(r"$\phi$ (deg)")
axs[1].set_title(r"eigenvalues of $H_y$ do not depend on $\phi$")
axs[1].legend(fontsize=8)
axs[2].plot(np.degrees(phis), g_phi[:, 0], label=r"$g_{y,1}$")
axs[2].plot(np.degrees(phis), g_phi[:, 1], label=r"$g_{y,2}$")
axs[2].plot(np.degrees(phis), np.linalg.norm(g_phi, axis=1), "k--", label=r"$|g_y|$")
axs[2].set_xlabel(r"$\phi$ (deg)")
axs[2].set_title(r"$g_y = R_\phi J^{-T} g$ turns with $\phi$")
axs[2].legend(fontsize=8)
for ax in axs:
    ax.grid(True, alpha=0.3)
fig.tight_layout()
plt.show()

# %% [markdown]
# ### The nominal camera: $\tilde R = R_{\phi'} R_\phi$
#
# The controller knows only a nominal rotation $\phi'$; the torque it applies is
# $\tau = J^T R_{\phi'} F_c$ (docs/algorithm.md §6, (36) as corrected in §9), so the image
# force that reaches the loop is $R_\phi J^{-T}\tau = R_\phi R_{\phi'} F_c$. Since both
# matrices are reflections, $R_{\phi}R_{\phi'}$ is a pure rotation by
# $\tilde\phi = \phi - \phi'$, whose symmetric part is $\cos\tilde\phi\, I$: positive
# definite iff $|\tilde\phi| < \pi/2$ — the theorem's condition. The
# `paper-circle-misaligned` scenario ($\tilde\phi = 0.5$ rad ≈ 29°) is well inside it.

# %%
ph, php = sp.symbols("phi phi_n", real=True)
NAMES.update({ph: r"\phi", php: r"\phi'"})
Rt = sp.simplify(im.R.xreplace({cam[3]: ph}) * im.R.xreplace({cam[3]: php}))
show(r"R_{\phi} R_{\phi'}", Rt)
show(r"\tfrac12\left(R_\phi R_{\phi'} + (R_\phi R_{\phi'})^T\right)", sp.simplify((Rt + Rt.T) / 2))
assert sp.simplify((Rt + Rt.T) / 2 - sp.cos(ph - php) * sp.eye(2)) == sp.zeros(2, 2)

# %% [markdown]
# ## 6. The generated functions agree with the derivation
#
# `servogen.load("a465_planar", backend="compiled")` loads the C code generated by
# `servogen generate` (compiled on demand). Each contract function, evaluated at random
# states with the nominal parameters and random cameras, against the SymPy `ImageModel`
# lambdified above (regressors: the generated ones take no $\pi$; multiplied by the
# generated `base_parameters(pi)` they give the model terms):

# %%
worst_g = {}


def upd(key, x_gen, x_ref):
    x_gen, x_ref = np.asarray(x_gen, float), np.asarray(x_ref, float).reshape(np.shape(x_gen))
    worst_g[key] = max(worst_g.get(key, 0.0), np.abs(x_gen - x_ref).max() / (1e-12 + np.abs(x_ref).max()))


for _ in range(100):
    qv, vv, av, _piv, c = random_state()
    A = (qv, vv, av, pi_nom, c)
    upd("image", gm.image(qv, c), f["y"](*A))
    al, R = c[0] * c[1] / (c[2] - c[1]), Rn(c[3])
    upd("image_jacobian", gm.image_jacobian(qv, c), al * R @ gm.jacobian(qv))
    upd("inertia_y", gm.inertia_y(qv, pi_nom, c), f["H_y"](*A))
    upd("coriolis_y", gm.coriolis_y(qv, vv, pi_nom, c), f["C_y"](*A))
    upd("damping_y", gm.damping_y(qv, pi_nom, c), f["D_y"](*A))
    upd("gravity_y", gm.gravity_y(qv, pi_nom, c), f["g_y"](*A))
    upd("regressor_y", gm.regressor_y(qv, vv, av, c), f["Y_y"](*A))
    upd("momentum_regressor_y", gm.momentum_regressor_y(qv, vv, c), f["Y_P"](*A))
    upd("regressor_n_y", gm.regressor_n_y(qv, vv, c), f["Y_N"](*A))
    th = gm.base_parameters(pi_nom)
    Hy, Cy = gm.inertia_y(qv, pi_nom, c), gm.coriolis_y(qv, vv, pi_nom, c)
    upd("regressor_y @ theta", gm.regressor_y(qv, vv, av, c) @ th,
        Hy @ av + Cy @ vv + gm.damping_y(qv, pi_nom, c) @ vv + gm.gravity_y(qv, pi_nom, c))

display(Markdown("| generated function | worst relative difference from the SymPy derivation |\n|---|---|\n"
                 + "\n".join(f"| `{k}` | {w:.1e} |" for k, w in worst_g.items())))
assert all(w < 1e-9 for w in worst_g.values()), worst_g

# %% [markdown]
# ### Speed
#
# What the per-sample path of the controller pays: the compiled functions through
# `m.fast(name)` (preallocated buffers, no allocation per call) against the lambdified
# SymPy expression (NumPy, common subexpressions eliminated).

# %%
qv, vv, av, _, c = random_state()
rows = []
for name, sym_name, fargs in (("inertia_y", "H_y", (qv, pi_nom, c)),
                              ("regressor_y", "Y_y", (qv, vv, av, c)),
                              ("regressor_n_y", "Y_N", (qv, vv, c))):
    fast = gm.fast(name)
    fast(*fargs)
    reps = 2000
    t0 = time.perf_counter()
    for _ in range(reps):
        fast()
    t_fast = (time.perf_counter() - t0) / reps
    A = (qv, vv, av, pi_nom, c)
    t0 = time.perf_counter()
    for _ in range(200):
        f[sym_name](*A)
    t_sym = (time.perf_counter() - t0) / 200
    rows.append(f"| `{name}` | {t_fast * 1e6:.2f} | {t_sym * 1e6:.0f} | {t_sym / t_fast:.0f}× |")
display(Markdown("| function | compiled `fast` (µs/call) | lambdified SymPy (µs/call) | ratio |\n"
                 "|---|---|---|---|\n" + "\n".join(rows)))
print(f"notebook executed in {time.perf_counter() - T_START:.1f} s")
