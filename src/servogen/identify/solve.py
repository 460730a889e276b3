"""Least-squares and physically consistent solutions of ``tau = W x``.

With the stacked regressor ``W`` (``N n`` rows, ``p`` columns: free base parameters,
then Coulomb and offset columns) and the measured torques ``tau``:

- **OLS**: ``x = argmin |W x - tau|^2``; covariance ``sigma^2 (W^T W)^{-1}`` with
  ``sigma^2 = |r|^2 / (rho N n - p)``.
- **WLS** (Gautier 1997): per-joint noise levels from the OLS residuals,
  ``sigma_i^2 = |r_i|^2 / (rho N - p/n)``; rows of joint ``i`` weighted by ``1/sigma_i``;
  covariance ``(W^T Sigma^{-1} W)^{-1}``.

  ``rho`` is 1, or for data filtered in parallel the share of a white noise's power the
  filter keeps (:func:`servogen.identify.regressor.noise_gain`, ``1.80 cutoff / fs``
  for the order-4 zero-phase Butterworth): the filtered residuals are coloured, with
  ``rho`` times the variance of the measurement noise ``sigma`` that the levels and
  covariances are about (the filtered columns lie in the pass band).
- **SDP** (Wensing, Kim, Slotine 2017): over the *standard* parameters ``phi`` of every
  link (:mod:`.standard`), ``x = [B phi, fc, offset]``, minimise the WLS-weighted residual
  subject to every link's pseudo-inertia ``J_i(phi) >= 0`` (PSD), ``fv >= 0``, ``fc >= 0``
  and optional mass bounds, plus a regulariser towards the CAD values ``phi_0`` (the
  model's nominal description)::

      |W_w x - tau_w|^2 / |tau_w|^2
        + lambda_0 |P_N S^{-1} (phi - phi_0)|^2          (always; lambda_0 tiny)
        + lambda_p |S^{-1} (phi - phi_0)|^2 / n_phi      (--prior-weight lambda_p)

  ``S`` scales each kind of standard parameter (masses, first moments, inertias,
  friction) to its typical CAD magnitude; ``P_N`` projects onto the null space of ``B S``:
  the standard parameters the data cannot see. The first regulariser makes the
  solution unique without pulling the identifiable base parameters (it acts on the
  unidentifiable directions only); the second is a genuine prior (biases towards CAD).
  Solved by cvxpy with Clarabel; the covariance reported is the WLS one at the solution
  (the active constraints ignored).

The problems are formed from the normal equations (``W^T W``, ``W^T tau``, built from the
batched regressor in one pass), with columns scaled to unit norm; the OLS/WLS solution is
refined by one step on the residual of the full data.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import IdentificationError
from servogen.identify.regressor import Regression
from servogen.identify.standard import (
    StandardLayout,
    project_consistent,
    pseudo_inertia_map,
)

METHODS = ("ols", "wls", "sdp")
RANK_RTOL = 1e-6        # sigma_min / sigma_max of the column-scaled regressor below this: rank-deficient
NULL_WEIGHT = 1e-4      # lambda_0, relative to the data term's largest gain (curvature without a prior)
SHARE_NAMED = 0.05      # a parameter with this share of a null direction is named


@dataclass
class Solution:
    """An identification result.

    Attributes
    ----------
    method : {"ols", "wls", "sdp"}
        The fitting method: ordinary or weighted least squares, or the physically consistent semidefinite fit.
    names : list of str
        Regression columns (free base parameters, ``FC_i``, ``OFF_i``).
    x : ndarray, shape (p,)
        The solution.
    cov, std : ndarray
        Covariance and standard deviations of ``x``.
    weights : ndarray, shape (n,)
        Per-joint row weights used (1 for OLS).
    sigma : ndarray, shape (n,)
        Per-joint noise estimates from the OLS residuals.
    residual_rms : ndarray, shape (n,)
        Per-joint RMS of ``tau - W x``.
    cond, cond_scaled : float
        Condition number of the (unweighted) stacked regressor, and of it with unit columns.
    phi : ndarray or None
        Standard parameters (SDP: the solution; OLS/WLS: the realisation nearest the CAD
        values, :func:`realise_standard`).
    rotor : ndarray or None
        SDP with rotors: the rotor inertia ``Ir_i >= 0`` about each joint's axis included
        in ``phi`` (``phi - U Ir`` is the rigid links', each consistent).
    solver : dict
        Status, time and objective of the solver.
    """

    method: str
    names: list
    x: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    weights: np.ndarray
    sigma: np.ndarray
    residual_rms: np.ndarray
    cond: float
    cond_scaled: float
    phi: np.ndarray | None = None
    solver: dict[str, Any] = field(default_factory=dict)
    rotor: np.ndarray | None = None


# ---- checks ------------------------------------------------------------------------------------

def _scaled(G):
    d = np.sqrt(np.clip(np.diag(G), 0.0, None))
    safe = np.where(d > 0, d, 1.0)
    return G / np.outer(safe, safe), d, safe


def condition(G: np.ndarray) -> tuple[float, float]:
    """``(cond(W), cond(W D^{-1}))`` from ``G = W^T W`` (``D``: column norms).

    Parameters
    ----------
    G : numpy.ndarray
        The Gram matrix.

    Returns
    -------
    tuple of float
        The two condition numbers.
    """
    w = np.linalg.eigvalsh(G)
    cond = float(np.sqrt(w[-1] / w[0])) if w[0] > 0 else float("inf")
    Gs, d, _ = _scaled(G)
    ws = np.linalg.eigvalsh(Gs)
    conds = float(np.sqrt(ws[-1] / ws[0])) if ws[0] > 0 and (d > 0).all() else float("inf")
    return cond, conds


def unexcited(G: np.ndarray, names: Sequence[str], rtol: float = RANK_RTOL) -> list[str]:
    """Parameters in the numerical null space of the column-scaled ``G`` (zero columns,
    or a share above :data:`SHARE_NAMED` of a singular direction).

    Parameters
    ----------
    G : numpy.ndarray
        The Gram matrix.
    names : sequence of str
        The columns' names.
    rtol : float
        The rank tolerance.

    Returns
    -------
    list of str
        The names.
    """
    Gs, d, _ = _scaled(G)
    out = [names[int(k)] for k in np.flatnonzero(d == 0)]
    keep = np.flatnonzero(d > 0)
    if keep.size:
        w, V = np.linalg.eigh(Gs[np.ix_(keep, keep)])
        null = w < (rtol ** 2) * max(w[-1], 1e-300)
        if null.any():
            share = (V[:, null] ** 2).sum(axis=1)
            out += [names[int(keep[k])] for k in np.flatnonzero(share > SHARE_NAMED)]
    return out


def check_problem(reg: Regression, G: np.ndarray | None = None,
                  allow_deficient: bool = False) -> list[str]:
    """Raise :class:`IdentificationError` if there are too few equations or the regressor
    is rank-deficient (naming the unexcited parameters).

    Parameters
    ----------
    reg : servogen.identify.regressor.Regression
        The problem.
    G : numpy.ndarray, optional
        Its Gram matrix (computed if not given).
    allow_deficient : bool
        Return the unexcited parameters instead of raising.

    Returns
    -------
    list of str
        The unexcited parameters (empty for a full rank).

    Raises
    ------
    IdentificationError
        Too few equations, or a rank deficiency (without ``allow_deficient``).
    """
    rows, p = reg.N * reg.n, reg.p
    if rows < p:
        raise IdentificationError(
            f"too few samples: {reg.N} samples x {reg.n} joints = {rows} equations for {p} parameters; "
            "record a longer trajectory")
    if G is None:
        G = reg.gram()[0]
    bad = unexcited(G, reg.names)
    if bad and not allow_deficient:
        raise IdentificationError(
            f"the regressor is rank-deficient: {', '.join(bad)} not excited (or not separable) by this "
            f"data ({reg.N} samples); excite those joints (servogen excite) or use --method sdp with "
            "--prior-weight")
    return bad


# ---- least squares ------------------------------------------------------------------------------

def _rmatvec(reg: Regression, r, weights):
    """``W_w^T r_w`` for a residual ``r`` of shape (N, n) (one pass over the data)."""
    w = np.ones(reg.n) if weights is None else np.asarray(weights, float)
    rw = r * w * w
    g = [np.einsum("kip,ki->p", reg.Y, rw)[reg.keep]]
    if reg.has_coulomb:
        assert reg.coulomb is not None  # has_coulomb: the columns were made
        g.append(np.einsum("ki,ki->i", reg.coulomb, rw))
    if reg.has_offset:
        g.append(rw.sum(axis=0))
    return np.concatenate(g)


def _solve_normal(G, h):
    from scipy.linalg import cho_factor, cho_solve

    Gs, _, safe = _scaled(G)
    try:
        c = cho_factor(Gs, check_finite=False)
    except np.linalg.LinAlgError:
        raise IdentificationError("the normal equations are singular (rank-deficient regressor)") from None
    return cho_solve(c, h / safe, check_finite=False) / safe, c, safe


def _least_squares(reg: Regression, weights=None):
    G, h, _ = reg.gram(weights)
    x, c, safe = _solve_normal(G, h)
    from scipy.linalg import cho_solve

    r = reg.tau - reg.predict(x)                       # one refinement step on the full data
    x = x + cho_solve(c, _rmatvec(reg, r, weights) / safe, check_finite=False) / safe
    r = reg.tau - reg.predict(x)
    Ginv = cho_solve(c, np.diag(1.0 / safe), check_finite=False) / safe[:, None]
    return x, r, G, 0.5 * (Ginv + Ginv.T)


def noise_levels(r: np.ndarray, p: int, gain: float = 1.0) -> np.ndarray:
    """Per-joint noise ``sigma_i = sqrt(|r_i|^2 / (gain N - p/n))`` from residuals ``r``
    (N, n) of a fit whose data were filtered with noise power gain ``gain``
    (:func:`servogen.identify.regressor.noise_gain`; 1: not filtered), floored at
    ``1e-12`` of the largest (noise-free data).

    Parameters
    ----------
    r : numpy.ndarray
        ``(N, n)`` residuals.
    p : int
        The number of unknowns.
    gain : float
        The filter's noise power gain (1: not filtered).

    Returns
    -------
    numpy.ndarray
        ``(n,)``.
    """
    N, n = r.shape
    s = np.sqrt((r * r).sum(axis=0) / max(gain * N - p / n, 1.0))
    floor = max(1e-12 * s.max(), 1e-300)
    return np.maximum(s, floor)


def ols(reg: Regression) -> Solution:
    """Ordinary least squares (see the module docstring).

    Parameters
    ----------
    reg : servogen.identify.regressor.Regression
        The problem.

    Returns
    -------
    Solution
        The fit, its covariance and standard deviations.
    """
    t0 = time.perf_counter()
    G = reg.gram()[0]
    check_problem(reg, G)
    x, r, G, Ginv = _least_squares(reg)
    dof = max(reg.noise_gain * reg.N * reg.n - reg.p, 1.0)    # filtered: coloured residuals
    s2 = float((r * r).sum() / dof)
    cov = s2 * Ginv
    cond, conds = condition(G)
    return Solution("ols", reg.names, x, cov, np.sqrt(np.clip(np.diag(cov), 0, None)), np.ones(reg.n),
                    noise_levels(r, reg.p, reg.noise_gain), np.sqrt((r * r).mean(axis=0)), cond, conds,
                    solver={"name": "normal equations (Cholesky, 1 refinement)", "status": "optimal",
                            "time_s": time.perf_counter() - t0})


def wls(reg: Regression, base: Solution | None = None) -> Solution:
    """Weighted least squares with per-joint weights from the OLS residuals.

    Parameters
    ----------
    reg : servogen.identify.regressor.Regression
        The problem.
    base : Solution, optional
        The OLS fit whose residuals give the weights (computed if not given).

    Returns
    -------
    Solution
        The fit.
    """
    t0 = time.perf_counter()
    base = base or ols(reg)
    w = 1.0 / base.sigma
    x, r, Gw, Ginv = _least_squares(reg, w)
    return Solution("wls", reg.names, x, Ginv, np.sqrt(np.clip(np.diag(Ginv), 0, None)), w, base.sigma,
                    np.sqrt((r * r).mean(axis=0)), base.cond, base.cond_scaled,
                    solver={"name": "normal equations (Cholesky, 1 refinement)", "status": "optimal",
                            "time_s": time.perf_counter() - t0})


# ---- standard parameters ----------------------------------------------------------------------

def parameter_scales(layout: StandardLayout, phi0: ArrayLike) -> np.ndarray:
    """``S``: per standard parameter the RMS magnitude of its kind (mass, first moment,
    inertia, viscous friction) in the CAD values ``phi0`` (fallbacks 1 kg, 0.1 kg m,
    0.01 kg m^2, 1 N m s when the CAD values of a kind are all zero).

    Parameters
    ----------
    layout : servogen.identify.standard.StandardLayout
        The standard-parameter layout.
    phi0 : array_like
        The CAD standard parameters.

    Returns
    -------
    numpy.ndarray
        ``S``, one scale per standard parameter.
    """
    P = np.asarray(phi0, float).reshape(layout.n, layout.per)
    groups = {"M": ("M",), "h": ("MX", "MY", "MZ"), "I": ("XX", "XY", "XZ", "YY", "YZ", "ZZ"), "FV": ("FV",)}
    rms = {}
    for g, kinds in groups.items():
        cols = [layout.kinds.index(k) for k in kinds if k in layout.kinds]
        v = P[:, cols].ravel()
        v = v[v != 0]
        rms[g] = float(np.sqrt(np.mean(v * v))) if v.size else 0.0
    m = rms["M"] or 1.0
    fallback = {"M": m, "h": 0.1 * m, "I": 0.01 * m, "FV": 1.0}
    S = np.zeros((layout.n, layout.per))
    for g, kinds in groups.items():
        for k in kinds:
            if k in layout.kinds:
                S[:, layout.kinds.index(k)] = rms[g] or fallback[g]
    return S.reshape(-1)


def realise_standard(layout: StandardLayout, theta: ArrayLike, phi0: ArrayLike) -> np.ndarray:
    """Standard parameters reproducing ``theta`` exactly, nearest the CAD values ``phi0``
    in the scaled norm ``|S^{-1} (phi - phi0)|`` (minimum-norm correction; not
    necessarily physically consistent).

    Parameters
    ----------
    layout : servogen.identify.standard.StandardLayout
        The standard-parameter layout.
    theta : array_like
        Base parameters.
    phi0 : array_like
        The CAD standard parameters.

    Returns
    -------
    numpy.ndarray
        ``phi``.
    """
    S = parameter_scales(layout, phi0)
    free = ~layout.fixed
    BS = layout.B[:, free] * S[free]
    phi = np.asarray(phi0, float).copy()
    phi[layout.fixed] = 0.0
    d = np.linalg.lstsq(BS, np.asarray(theta, float) - layout.B @ phi, rcond=None)[0]
    phi[free] += S[free] * d
    return phi


def sdp(reg: Regression, layout: StandardLayout, phi0: ArrayLike,
        weights: ArrayLike | None = None, prior_weight: float = 0.0,
        null_weight: float = NULL_WEIGHT, mass_min: ArrayLike | None = None,
        mass_max: ArrayLike | None = None, rotor: ArrayLike | None = None, tol: float = 1e-8,
        max_iter: int = 500, verbose: bool = False) -> Solution:
    """The physically consistent fit (see the module docstring).

    Parameters
    ----------
    reg : Regression
        The stacked problem (:func:`servogen.identify.regressor.build_regression`).
    layout : StandardLayout
        The standard-parameter layout (:func:`servogen.identify.standard.standard_layout`).
    phi0 : array_like
        CAD standard parameters (prior and scales).
    weights : array_like (n,), optional
        Per-joint row weights (default: WLS weights from the OLS residuals when the
        regressor has full rank, else 1).
    prior_weight : float
        ``lambda_p`` (0: no prior on the identifiable directions).
    null_weight : float
        ``lambda_0`` of the null-space regulariser, relative to the data term's largest
        curvature.
    mass_min, mass_max : array_like (n,), optional
        Bounds on the link masses.
    rotor : array_like (n_phi, n), optional
        The rotor map ``U`` (:func:`~servogen.identify.standard.rotor_map`): each link's
        standard parameters are then a consistent rigid body's plus a rotor inertia
        ``Ir_i >= 0`` about its joint's axis, ``phi = phi_rigid + U Ir`` (a geared arm's
        reflected motor inertia, which no rigid body has).
    tol : float
        Clarabel's gap and feasibility tolerances.
    max_iter : int
        Clarabel's iteration limit.
    verbose : bool
        Clarabel's log on stdout.

    Returns
    -------
    Solution
        The physically consistent fit.
    """
    from servogen.identify.threads import single_threaded_blas

    with single_threaded_blas():
        return _sdp(reg, layout, phi0, weights, prior_weight, null_weight, mass_min, mass_max, rotor,
                    tol, max_iter, verbose)


def _sdp(reg, layout, phi0, weights, prior_weight, null_weight, mass_min, mass_max, rotor, tol,
         max_iter, verbose) -> Solution:
    try:
        import cvxpy as cp
    except ImportError:
        raise IdentificationError("--method sdp needs cvxpy and clarabel: pip install 'servogen[identify]'") from None
    t0 = time.perf_counter()
    G0 = reg.gram()[0]
    deficient = check_problem(reg, G0, allow_deficient=prior_weight > 0)
    base = None
    if weights is None:
        if deficient:
            weights = np.ones(reg.n)
        else:
            base = ols(reg)
            weights = 1.0 / base.sigma
    weights = np.asarray(weights, float)
    G, h, c = reg.gram(weights)
    c = max(c, 1e-300)
    # data term |W_w x - tau_w|^2 / c = |R D x - v|^2 + const, from the eigen-decomposition of the scaled G
    Gs, _, safe = _scaled(G)
    eigenvalues, V = np.linalg.eigh(Gs)
    good = eigenvalues > 1e-14 * eigenvalues[-1]
    Rm = (np.sqrt(eigenvalues[good])[:, None] * V[:, good].T) * safe[None, :]     # R^T R = G
    v = (V[:, good].T @ (h / safe)) / np.sqrt(eigenvalues[good])
    Rm, v = Rm / np.sqrt(c), v / np.sqrt(c)

    phi0 = np.asarray(phi0, float).copy()
    phi0[layout.fixed] = 0.0
    S = parameter_scales(layout, phi0)
    n_phi = layout.n_phi
    free = ~layout.fixed
    if reg.fixed.size:                          # FV not identified: fixed at 0
        fvi = layout.indices("FV")
        free = free.copy()
        free[fvi] = False
    nb = reg.n_base
    Bk = layout.B[reg.keep]                     # theta_free = Bk phi

    psi = cp.Variable(n_phi)
    phi = cp.multiply(S, psi)
    parts = [Bk @ phi]
    fc = off = None
    if reg.has_coulomb:
        fc = cp.Variable(reg.n)
        parts.append(fc)
    if reg.has_offset:
        off = cp.Variable(reg.n)
        parts.append(off)
    z = cp.hstack(parts) if len(parts) > 1 else parts[0]
    # curvature of the data term in psi, for the relative regulariser weights
    M = Rm[:, :nb] @ (Bk * S[None, :])
    curv = float(np.linalg.norm(M, 2) ** 2) if M.size else 1.0
    psi0 = np.where(S > 0, phi0 / S, 0.0)
    Mf = M[:, free]
    _, sv, Vt = np.linalg.svd(Mf, full_matrices=True)
    rank = int((sv > 1e-10 * (sv[0] if sv.size else 1.0)).sum())
    N_basis = Vt[rank:].T                      # null space of the data in the free psi
    dpsi = psi[free] - psi0[free]
    if prior_weight > 0:                        # MAP: squared residual + squared prior
        obj = cp.sum_squares(Rm @ z - v) + prior_weight * cp.sum_squares(dpsi) / max(int(free.sum()), 1)
        if N_basis.size and null_weight > 0:
            obj = obj + null_weight * curv * cp.sum_squares(N_basis.T @ dpsi)
    else:                                       # constrained least squares, exact tie-break
        obj = cp.norm(Rm @ z - v, 2)
        if N_basis.size and null_weight > 0:
            obj = obj + null_weight * np.sqrt(curv) * cp.norm(N_basis.T @ dpsi, 2)

    cons = []
    if (~free).any():
        cons.append(psi[~free] == 0)
    P = pseudo_inertia_map(layout)
    d = 3 if layout.planar else 4
    mscale = S[layout.indices("M")]
    iscale = S[layout.index("ZZ", 0)]
    L = np.sqrt(iscale / mscale[0]) if mscale[0] > 0 else 1.0
    T = np.diag([1.0 / L] * (d - 1) + [1.0]) / np.sqrt(mscale[0])
    TT = np.kron(T, T)                          # vec(T J T) = (T kron T) vec(J), row-major vec
    rigid, ir, U = phi, None, None
    if rotor is not None:                       # phi = phi_rigid + U Ir, Ir >= 0
        U = np.asarray(rotor, float)
        ir = cp.Variable(U.shape[1])            # Ir / iscale
        rigid = phi - (U * iscale) @ ir
        cons.append(ir >= 0)
    for i in range(layout.n):
        Z = cp.Variable((d, d), PSD=True)
        cons.append(cp.vec(Z, order="C") == (TT @ P[i]) @ rigid)
    cons.append(psi[layout.indices("FV")] >= 0)
    if fc is not None:
        cons.append(fc >= 0)
    mi = layout.indices("M")
    for bound, what, le in ((mass_min, "--mass-min", False), (mass_max, "--mass-max", True)):
        if bound is None:
            continue
        try:
            b = np.broadcast_to(np.asarray(bound, float), (layout.n,))
        except ValueError:
            raise IdentificationError(f"{what} {bound!r}: give one value or one per link ({layout.n})") from None
        cons.append(phi[mi] <= b if le else phi[mi] >= b)
    prob = cp.Problem(cp.Minimize(obj), cons)
    try:
        with warnings.catch_warnings():      # "optimal_inaccurate" is reported in the status
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL, verbose=verbose, max_iter=max_iter, tol_gap_abs=tol,
                       tol_gap_rel=tol, tol_feas=tol, tol_ktratio=1e-8)
    except cp.error.SolverError as e:
        raise IdentificationError(f"the SDP solver (Clarabel) failed: {e}") from None
    status = prob.status
    if status not in ("optimal", "optimal_inaccurate") or psi.value is None:
        raise IdentificationError(
            f"the SDP solver (Clarabel) failed: status {status!r}; check the mass bounds (--mass-min/--mass-max) "
            "and the data")
    ir_val = None if ir is None else iscale * np.maximum(np.asarray(ir.value).ravel(), 0.0)
    rotor_phi = np.zeros(n_phi) if ir_val is None else U @ ir_val
    phi_val = project_consistent(layout, S * np.asarray(psi.value).ravel() - rotor_phi) + rotor_phi
    fc_val = np.maximum(np.asarray(fc.value).ravel(), 0.0) if fc is not None else None
    off_val = np.asarray(off.value).ravel() if off is not None else None
    x = _assemble(Bk @ phi_val, fc_val, off_val)
    polished = False
    if prior_weight <= 0 and not deficient:
        x, phi_val, polished = _polish(x, phi_val, G, h, layout, Bk, S, free, reg, rotor_phi)
    r = reg.tau - reg.predict(x)
    try:
        Ginv = np.linalg.inv(G)
    except np.linalg.LinAlgError:
        Ginv = np.linalg.pinv(G)
    sigma = noise_levels(r, reg.p, reg.noise_gain) if base is None else base.sigma
    cond, conds = condition(G0)
    return Solution("sdp", reg.names, x, Ginv, np.sqrt(np.clip(np.diag(Ginv), 0, None)), weights, sigma,
                    np.sqrt((r * r).mean(axis=0)), cond, conds, phi=phi_val, rotor=ir_val,
                    solver={"name": "cvxpy + Clarabel", "status": status, "time_s": time.perf_counter() - t0,
                            "objective": float(prob.value), "iterations": prob.solver_stats.num_iters,
                            "polished": polished, "deficient": deficient})


def _assemble(theta_free, fc, off):
    return np.concatenate([theta_free] + [v for v in (fc, off) if v is not None])


def _polish(x, phi, G, h, layout, Bk, S, free, reg, rotor_phi):
    """If the unconstrained (weighted least-squares) optimum is physically consistent it
    is the exact solution: move the SDP's standard parameters by the smallest scaled
    correction that reproduces it (the null-space part unchanged) and keep the result if
    it is consistent (its rigid part ``phi - rotor_phi``) and fits at least as well.
    Removes the interior-point method's tolerance-level error when the constraints are
    not active."""
    try:
        z, _, _ = _solve_normal(G, h)
    except IdentificationError:
        return x, phi, False
    nb = reg.n_base
    BS = Bk[:, free] * S[free]
    d = np.linalg.lstsq(BS, z[:nb] - Bk @ phi, rcond=None)[0]
    cand = phi.copy()
    cand[free] += S[free] * d
    cand = project_consistent(layout, cand - rotor_phi) + rotor_phi
    _, fc, off = reg.split(z)
    xc = _assemble(Bk @ cand, None if fc is None else np.maximum(fc, 0.0), off)

    def J(v):
        return float(v @ G @ v - 2.0 * h @ v)

    if J(xc) <= J(x) + 1e-14 * abs(J(x)):
        return xc, cand, True
    return x, phi, False


def solve(reg: Regression, method: str, layout: StandardLayout | None = None,
          phi0: ArrayLike | None = None, **sdp_options: Any) -> Solution:
    """Dispatch to :func:`ols`, :func:`wls` or :func:`sdp`; OLS/WLS get the standard-
    parameter realisation of :func:`realise_standard` when ``layout`` is given.

    Parameters
    ----------
    reg : servogen.identify.regressor.Regression
        The problem.
    method : {"ols", "wls", "sdp"}
        The method.
    layout : servogen.identify.standard.StandardLayout, optional
        The standard-parameter layout (needed by ``sdp``).
    phi0 : array_like, optional
        The CAD standard parameters.
    **sdp_options : Any
        The options of :func:`sdp`.

    Returns
    -------
    Solution
        The fit.
    """
    if method not in METHODS:
        raise IdentificationError(f"--method {method!r}: use one of {', '.join(METHODS)}")
    if method == "sdp":
        if layout is None or phi0 is None:
            raise IdentificationError("the SDP needs the standard-parameter layout and CAD values")
        return sdp(reg, layout, phi0, **sdp_options)
    sol = ols(reg) if method == "ols" else wls(reg)
    if layout is not None and phi0 is not None:
        theta = reg.full_theta(sol.x)
        sol.phi = realise_standard(layout, theta, phi0)
    return sol
