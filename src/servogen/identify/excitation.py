"""Optimal excitation trajectories: Fourier-series coefficients that make the stacked
base regressor well conditioned (Swevers et al. 1997), within the joint limits.

Decision variables: per joint the offset ``q0_j`` and the coefficients ``a_jk, b_jk``
(:mod:`.fourier`), ``n (2K + 1)`` numbers. The criterion is evaluated on the objective
grid ``t_i = i / (f M)``, ``i < M`` (one period, ``M = n_objective``), on the stacked
base regressor ``W = [Y(q(t_i), q'(t_i), q''(t_i))]_i`` through its Gram matrix
``G = W^T W / (M n)``:

- ``cond``: ``log cond(W) = (log lambda_max(G) - log lambda_min(G)) / 2``, made smooth
  by replacing max and min with log-sum-exp of ``beta log lambda_k`` (:data:`BETA` = 20;
  it exceeds ``log cond`` by at most ``log(p) / beta``);
- ``dopt``: ``-log det G / p`` (D-optimality; invariant to the parameters' units).

``G`` is a CasADi expression (the model's SX ``regressor`` mapped over the grid); the
spectral function of ``G`` is a :class:`casadi.Callback` with its exact gradient
(``d lambda_k = u_k^T dG u_k``), so IPOPT (limited-memory Hessian) gets exact first
derivatives. Constraints, hard, on the constraint grid (``n_constraint`` points per
period, with a 2 % margin): ``q_min <= q <= q_max``, ``|q'| <= qd_max``,
``|q''| <= qdd_max``, and ``|tau| <= tau_max`` with ``tau = inverse_dynamics(q, q',
q'', pi_nominal)`` where a torque limit is finite; and rest at ``t = 0`` (hence at
every whole period): ``sum_k a_jk = 0``, ``sum_k k b_jk = 0``. The position, speed and
acceleration constraints are linear in the coefficients.

Several random starts (fixed seed; the first around the centre of the position range,
the others around random points of its middle half); the best is checked on a fine grid (``n_check``
points per period) and, if a limit is exceeded between the constraint points, its
coefficients are scaled down until it holds (the rest conditions are homogeneous and
survive the scaling). The condition number reported is that of the fine grid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from servogen.errors import IdentificationError
from servogen.identify.fourier import FourierReference, fourier_basis
from servogen.identify.limits import JointLimits, resolve_limits
from servogen.identify.regressor import Batched
from servogen.identify.threads import single_threaded_blas

if TYPE_CHECKING:
    from servogen.model.loader import Model

CRITERIA = ("cond", "dopt")
MARGIN = 0.98
BETA = 20.0      # sharpness of the smooth condition number (log-sum-exp of log eigenvalues)


class _Spectral(ca.Callback):
    """``f(G)`` of a symmetric positive definite ``G`` (p x p) and its gradient."""

    def __init__(self, name, p, criterion, grad=False, opts=None):
        ca.Callback.__init__(self)
        self.p, self.criterion, self.grad = p, criterion, grad
        self._jac = None
        self.construct(name, opts or {})

    def get_n_in(self):
        return 2 if self.grad else 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.p, self.p) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.p * self.p) if self.grad else ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        G = np.array(arg[0])
        G = 0.5 * (G + G.T)
        w, U = np.linalg.eigh(G)
        w = np.maximum(w, 1e-300)
        lw = np.log(w)
        if self.criterion == "cond":
            # smooth log cond: soft-max minus soft-min of log(lambda) (log-sum-exp, BETA)
            b = BETA
            hi = np.exp(b * (lw - lw.max()))
            lo = np.exp(-b * (lw - lw.min()))
            f = 0.5 * ((lw.max() + np.log(hi.sum()) / b) - (lw.min() - np.log(lo.sum()) / b))
            if not self.grad:
                return [f]
            c = 0.5 * (hi / hi.sum() - lo / lo.sum()) / w      # d f / d lambda_k
        else:
            if not self.grad:
                return [-float(lw.sum()) / self.p]
            c = -1.0 / w / self.p
        D = (U * c) @ U.T
        return [ca.DM(D.reshape(1, -1, order="F"))]

    def has_jacobian(self):
        return not self.grad

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Spectral(name, self.p, self.criterion, grad=True, opts=opts)
        return self._jac


@dataclass
class Excitation:
    """A designed excitation: the reference, the criterion values and the checks.

    Attributes
    ----------
    reference : servogen.identify.fourier.FourierReference
        The trajectory.
    criterion : str
        ``"cond"`` or ``"dopt"``.
    condition_number : float
        The regressor's condition number on the fine grid.
    condition_number_objective : float
        The same on the objective's grid.
    logdet : float
        ``log det`` of the Gram matrix.
    limits : servogen.identify.limits.JointLimits
        The limits respected.
    peak : dict
        The fraction of each limit used, per joint (fine grid).
    scaled : float
        The factor applied after the fine-grid check (1: none).
    solver : dict
        The optimiser's statistics.
    """

    reference: FourierReference
    criterion: str
    condition_number: float           # on the fine grid
    condition_number_objective: float  # on the objective grid
    logdet: float
    limits: JointLimits
    peak: dict                        # fraction of each limit used, per joint, fine grid
    scaled: float                     # factor applied after the fine-grid check (1: none)
    solver: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The ``[excitation]`` provenance table of the trajectory file.

        Returns
        -------
        dict
            The table.
        """
        return {"criterion": self.criterion, "condition_number": self.condition_number,
                "condition_number_objective_grid": self.condition_number_objective,
                "logdet_information": self.logdet, "scaled_after_check": self.scaled,
                "limits": self.limits.to_dict(),
                "peak_fraction_of_limit": {k: list(map(float, v)) for k, v in self.peak.items()},
                **{k: v for k, v in self.solver.items()
                   if isinstance(v, (int, float, str)) and k != "time_s"}}  # deterministic file


def _coefficient_layout(n, K):
    """x = [q0 (n), then per joint a_j (K), b_j (K)]."""
    return n + 2 * n * K


def _unpack(x, n, K):
    x = np.asarray(x, float).ravel()
    q0 = x[:n]
    C = x[n:].reshape(n, 2 * K)
    return q0, C[:, :K], C[:, K:]


def _grid(f, M):
    return np.arange(M) / (f * M)


def stacked_gram(model: Model, ref: FourierReference, M: int,
                 batched: Batched | None = None) -> tuple[np.ndarray, float]:
    """``W^T W / (M n)`` of the base regressor on ``M`` points of one period, and ``W``'s
    condition number.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    ref : servogen.identify.fourier.FourierReference
        The trajectory.
    M : int
        Points per period.
    batched : servogen.identify.regressor.Batched, optional
        A batched regressor (made if not given).

    Returns
    -------
    tuple
        ``(G, cond)``.
    """
    t = _grid(ref.base_frequency, M)
    q, qd, qdd = ref(t)
    Y = (batched or Batched(model, "regressor"))(q, qd, qdd)
    A = Y.reshape(-1, Y.shape[2])
    G = A.T @ A / A.shape[0]
    w = np.linalg.eigvalsh(G)
    cond = float(np.sqrt(w[-1] / w[0])) if w[0] > 0 else float("inf")
    return G, cond


def peak_fractions(model: Model, ref: FourierReference, limits: JointLimits, M: int,
                   batched_id: Batched | None = None) -> dict[str, np.ndarray]:
    """Per joint the largest fraction of each limit used on ``M`` points per period
    (position: of the distance from the range's centre to its ends).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    ref : servogen.identify.fourier.FourierReference
        The trajectory.
    limits : servogen.identify.limits.JointLimits
        The limits.
    M : int
        Points per period.
    batched_id : servogen.identify.regressor.Batched, optional
        A batched inverse dynamics (made if not given).

    Returns
    -------
    dict
        Limit -> fraction per joint.
    """
    t = _grid(ref.base_frequency, M)
    q, qd, qdd = ref(t)
    mid, half = 0.5 * (limits.q_max + limits.q_min), 0.5 * (limits.q_max - limits.q_min)
    out = {"q": np.abs(q - mid).max(axis=0) / half, "qd": np.abs(qd).max(axis=0) / limits.qd_max,
           "qdd": np.abs(qdd).max(axis=0) / limits.qdd_max}
    if np.isfinite(limits.tau_max).any():
        f = batched_id or Batched(model, "inverse_dynamics")
        tau = f(q, qd, qdd, np.broadcast_to(model.pi_nominal, (len(t), model.n_pi)))
        out["tau"] = np.where(np.isfinite(limits.tau_max), np.abs(tau).max(axis=0) / limits.tau_max, 0.0)
    return out


def _initial(rng, n, K, f, limits, Pq, Pv, Pa, centred=True):
    """Random coefficients at rest, scaled to use about 40 % of every limit, around the
    centre of the position range (``centred``) or a random point of its middle half."""
    k = np.arange(1, K + 1)
    a = rng.normal(size=(n, K)) / k
    b = rng.normal(size=(n, K)) / k
    a -= a.mean(axis=1, keepdims=True)
    b -= (b @ k / (k @ k))[:, None] * k
    C = np.hstack([a, b])
    mid, half = 0.5 * (limits.q_max + limits.q_min), 0.5 * (limits.q_max - limits.q_min)
    if not centred:
        mid = mid + rng.uniform(-0.5, 0.5, n) * half
    s = np.min(np.stack([0.4 * half / np.abs(Pq @ C.T).max(axis=0),
                         0.4 * limits.qd_max / np.abs(Pv @ C.T).max(axis=0),
                         0.4 * limits.qdd_max / np.abs(Pa @ C.T).max(axis=0)]), axis=0)
    C = C * s[:, None]
    return np.concatenate([mid, C.reshape(-1)])


def design_excitation(model: Model, duration: float = 10.0, harmonics: int = 5,
                      base_frequency: float | None = None, criterion: str = "cond",
                      limits: JointLimits | None = None, n_objective: int | None = None,
                      n_constraint: int | None = None, n_check: int = 2000, starts: int = 2,
                      seed: int = 0, max_iter: int = 200, torque: bool = True,
                      verbose: bool = False) -> Excitation:
    """Optimise a Fourier-series excitation (see the module docstring).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``servogen.load``).
    duration : float
        Trajectory length, s; a whole number of periods ``1/f``.
    harmonics : int
        ``K``.
    base_frequency : float, optional
        ``f`` in Hz (default ``1/duration``: one period).
    criterion : {"cond", "dopt"}
        Minimise the regressor's condition number, or maximise ``log det`` (D-optimal).
    limits : JointLimits, optional
        Default :func:`~servogen.identify.limits.resolve_limits`.
    n_objective, n_constraint : int, optional
        Points per period of the objective and constraint grids (defaults ``max(8 K,
        ceil(2 p / n))`` and ``10 K``).
    n_check : int
        Points per period of the final check.
    starts : int
        Random starts (fixed ``seed``); the best is kept.
    max_iter : int
        IPOPT iterations per start.
    torque : bool
        Constrain ``|tau| <= tau_max`` (where finite) at the nominal parameters.
    seed : int
        The random starts' seed.
    verbose : bool
        IPOPT's log.

    Returns
    -------
    Excitation
        The design.
    """
    with single_threaded_blas():
        return _design(model, duration, harmonics, base_frequency, criterion, limits, n_objective,
                       n_constraint, n_check, starts, seed, max_iter, torque, verbose)


def _design(model, duration, harmonics, base_frequency, criterion, limits, n_objective, n_constraint,
            n_check, starts, seed, max_iter, torque, verbose) -> Excitation:
    if criterion not in CRITERIA:
        raise IdentificationError(f"--criterion {criterion!r}: use one of {', '.join(CRITERIA)}")
    K = int(harmonics)
    if K < 1:
        raise IdentificationError(f"--harmonics {harmonics!r} must be at least 1")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise IdentificationError(f"--duration {duration!r} must be a positive number of seconds")
    f = 1.0 / duration if base_frequency is None else float(base_frequency)
    if not (math.isfinite(f) and f > 0):
        raise IdentificationError(f"--base-frequency {base_frequency!r} must be a positive number (Hz)")
    periods = duration * f
    if abs(periods - round(periods)) > 1e-9 * max(periods, 1.0) or round(periods) < 1:
        raise IdentificationError(
            f"--duration {duration:g} s is not a whole number of periods 1/f = {1 / f:g} s; the trajectory "
            "starts and ends at rest only after whole periods")
    n, p = model.n, model.n_theta
    limits = limits or resolve_limits(model)
    if limits.n != n:
        raise IdentificationError(f"limits for {limits.n} joints, the robot has {n}")
    M = int(n_objective or max(8 * K, math.ceil(2 * p / n)))
    Mc = int(n_constraint or 10 * K)
    t0 = time.perf_counter()

    # symbolic trajectory on the grids
    nx = _coefficient_layout(n, K)
    x = ca.MX.sym("x", nx)
    q0 = x[:n]
    C = ca.reshape(x[n:], 2 * K, n)                          # column j: [a_j; b_j]

    def traj(tgrid):
        Pq, Pv, Pa = fourier_basis(tgrid, f, K)
        Q = ca.mtimes(ca.DM(Pq), C) + ca.repmat(q0.T, len(tgrid), 1)
        return Q, ca.mtimes(ca.DM(Pv), C), ca.mtimes(ca.DM(Pa), C), (Pq, Pv, Pa)

    Q, V, A, _ = traj(_grid(f, M))
    reg = model.casadi("regressor").map(M, "serial")
    Yall = reg(Q.T, V.T, A.T)                                # n x (p M)
    Z = ca.reshape(Yall.T, p, M * n)                         # columns: the rows of W
    G = ca.mtimes(Z, Z.T) / (M * n)
    spectral = _Spectral("criterion", p, criterion)
    J = spectral(G)

    tc = _grid(f, Mc)
    Qc, Vc, Ac, basis_c = traj(tc)
    mid, half = 0.5 * (limits.q_max + limits.q_min), 0.5 * (limits.q_max - limits.q_min)
    k_vec = ca.DM(np.arange(1, K + 1))
    rest = ca.vertcat(ca.mtimes(ca.DM(np.ones((1, K))), C[:K, :]).T,        # sum_k a_jk = 0
                      ca.mtimes(k_vec.T, C[K:, :]).T)                       # sum_k k b_jk = 0
    g, lbg, ubg = [rest], [np.zeros(2 * n)], [np.zeros(2 * n)]
    lo_q = np.tile(mid - MARGIN * half, Mc)
    hi_q = np.tile(mid + MARGIN * half, Mc)
    g += [ca.reshape(Qc.T, -1, 1), ca.reshape(Vc.T, -1, 1), ca.reshape(Ac.T, -1, 1)]
    lbg += [lo_q, -MARGIN * np.tile(limits.qd_max, Mc), -MARGIN * np.tile(limits.qdd_max, Mc)]
    ubg += [hi_q, MARGIN * np.tile(limits.qd_max, Mc), MARGIN * np.tile(limits.qdd_max, Mc)]
    tau_rows = np.isfinite(limits.tau_max)
    if torque and tau_rows.any():
        idm = model.casadi("inverse_dynamics").map(Mc, "serial")
        Tq = idm(Qc.T, Vc.T, Ac.T, ca.repmat(ca.DM(model.pi_nominal), 1, Mc))  # n x Mc
        sel = np.flatnonzero(tau_rows)
        g.append(ca.reshape(Tq[sel.tolist(), :], -1, 1))
        tm = np.tile(limits.tau_max[sel][:, None], (1, Mc)).reshape(-1, order="F")
        lbg.append(-MARGIN * tm)
        ubg.append(MARGIN * tm)
    gx = ca.vertcat(*g)
    lbx = np.full(nx, -np.inf)
    ubx = np.full(nx, np.inf)
    lbx[:n], ubx[:n] = limits.q_min, limits.q_max
    nlp = {"x": x, "f": J, "g": gx}
    opts = {"ipopt.print_level": 5 if verbose else 0, "print_time": False,
            "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": 1e-4, "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_iter": 5,
            "ipopt.jac_c_constant": "yes", "ipopt.sb": "yes"}
    if not (torque and tau_rows.any()):
        opts["ipopt.jac_d_constant"] = "yes"       # every inequality is linear in x
    solver = ca.nlpsol("excitation", "ipopt", nlp, opts)
    rng = np.random.default_rng(seed)
    Pq, Pv, Pa = basis_c
    best = None
    runs = []
    for s in range(max(int(starts), 1)):
        x0 = _initial(rng, n, K, f, limits, Pq, Pv, Pa, centred=(s == 0))
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
        st = solver.stats()
        xv = np.array(sol["x"]).ravel()
        fv = float(sol["f"])
        viol = float(np.maximum(0, np.maximum(np.array(sol["g"]).ravel() - np.concatenate(ubg),
                                              np.concatenate(lbg) - np.array(sol["g"]).ravel())).max())
        runs.append({"status": st.get("return_status"), "objective": fv, "iterations": st.get("iter_count"),
                     "violation": viol})
        ok = st.get("success") or st.get("return_status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level",
                                                             "Maximum_Iterations_Exceeded")
        if ok and viol < 1e-6 and np.isfinite(fv) and (best is None or fv < best[1]):
            best = (xv, fv)
    if best is None:
        raise IdentificationError(
            "the excitation optimisation (IPOPT) found no feasible trajectory in "
            f"{len(runs)} start(s) (statuses: {', '.join(str(r['status']) for r in runs)}); loosen the "
            "limits or change --harmonics/--duration")
    q0v, av, bv = _unpack(best[0], n, K)
    ref = FourierReference(f, q0v, av, bv, duration)

    # fine-grid check; scale the coefficients down if a limit is exceeded between the points
    batched_id = Batched(model, "inverse_dynamics") if (torque and tau_rows.any()) else None
    Mf = int(n_check)
    scale = 1.0
    for _ in range(40):
        pk = peak_fractions(model, ref, limits, Mf, batched_id)
        worst = max(float(np.max(v)) for v in pk.values())
        if worst <= 1.0 + 1e-12:
            break
        step = 0.995 / worst      # q - q0, q', q'' scale with the coefficients; tau nearly so
        scale *= step
        ref = FourierReference(f, ref.q0, ref.a * step, ref.b * step, duration)
    else:
        raise IdentificationError("the excitation trajectory exceeds its limits on the fine grid even after "
                                  "scaling; loosen the limits")
    _, cond_obj = stacked_gram(model, FourierReference(f, q0v, av, bv, duration), M)
    Gf, cond_fine = stacked_gram(model, ref, Mf)
    logdet = float(np.linalg.slogdet(Gf)[1])
    return Excitation(ref, criterion, cond_fine, cond_obj, logdet, limits, pk, scale,
                      {"solver": "ipopt", "starts": len(runs), "best_objective": best[1],
                       "time_s": time.perf_counter() - t0, "runs": runs,
                       "n_objective": M, "n_constraint": Mc, "n_check": Mf})


def write_excitation(exc: Excitation, path: str | Path, robot: str) -> None:
    """Write the trajectory file (``[reference]`` and ``[excitation]``).

    Parameters
    ----------
    exc : Excitation
        The design.
    path : str or Path
        The TOML file.
    robot : str
        The robot it is for.
    """
    from servogen.identify.tomlwrite import dumps
    from servogen.util.atomic import write_text

    doc = {"reference": exc.reference.to_dict(), "excitation": {"robot": robot, **exc.to_dict()}}
    header = (f"Excitation trajectory for {robot}: a Fourier series per joint (servogen excite).\n"
              "q_j(t) = q0_j + sum_k a_jk/(w k) sin(w k t) - b_jk/(w k) cos(w k t), w = 2 pi base_frequency\n"
              "See docs/identification.md.")
    write_text(path, dumps(doc, header))
