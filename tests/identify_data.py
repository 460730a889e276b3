"""Helpers of the identification tests: physically consistent random parameters, random
rest-to-rest Fourier trajectories, noise-free data."""

from __future__ import annotations

import numpy as np

from servogen.identify.fourier import FourierReference
from servogen.identify.standard import pi_fields


def random_reference(n, rng, K=5, f=0.1, amplitude=0.6, duration=None) -> FourierReference:
    """A random Fourier series at rest at t = 0 (and after whole periods)."""
    k = np.arange(1, K + 1)
    a = rng.normal(size=(n, K)) * amplitude / k
    b = rng.normal(size=(n, K)) * amplitude / k
    a -= a.mean(axis=1, keepdims=True)
    b -= (b @ k / (k @ k))[:, None] * k
    return FourierReference(f, rng.uniform(-0.3, 0.3, n), a, b, duration or 1.0 / f)


def random_consistent_pi(model, rng, fv=(0.1, 1.0), fc=(0.1, 0.5)) -> np.ndarray:
    """Random parameters of real rigid bodies (second moments ``Sigma_c`` positive definite,
    ``I_c = tr(Sigma_c) 1 - Sigma_c``), structural zeros respected."""
    fields = pi_fields(model)
    desc = model.manifest["description"]
    zeros = [set(L.get("zeros", ())) for L in desc["links"]] if "links" in desc else \
        [set(j.get("zeros", ())) for j in desc["chain"]["joints"]]
    rows = []
    for i in range(model.n):
        m = rng.uniform(0.5, 4.0)
        c = rng.uniform(-0.15, 0.15, 3)
        A = rng.normal(size=(3, 3))
        Q, _ = np.linalg.qr(A)
        s = rng.uniform(0.002, 0.02, 3) * m
        Sig = (Q * s) @ Q.T
        Ic = np.trace(Sig) * np.eye(3) - Sig
        v = {"m": m, "cx": c[0], "cy": c[1], "cz": c[2], "Ixx": Ic[0, 0], "Ixy": Ic[0, 1], "Ixz": Ic[0, 2],
             "Iyy": Ic[1, 1], "Iyz": Ic[1, 2], "Izz": Ic[2, 2], "fv": rng.uniform(*fv), "fc": rng.uniform(*fc)}
        if "cz" not in fields:                       # planar: only m, cx, cy, Izz matter
            v["Izz"] = s[0] + s[1]
        for z in zeros[i]:
            v[z] = 0.0
        rows.append([v[k] for k in fields])
    return np.array(rows).reshape(-1)


def noise_free_columns(model, ref, rate, pi, v_s=0.01) -> dict:
    """``t, q, qd, qdd, tau`` columns (exact rates) of ``ref`` under ``pi``."""
    from servogen.identify.synthetic import measure

    d = measure(model, ref, rate, pi, v_s=v_s)
    cols = {"t": d["t"]}
    for name in ("q", "qd", "qdd", "tau"):
        for j in range(model.n):
            cols[f"{name}_{j + 1}"] = d[name][:, j]
    return cols
