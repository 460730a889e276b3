"""The identification regressor: the model's base regressor stacked over every sample in
one batched call, and the friction columns identification adds.

Batched evaluation (:class:`Batched`) calls ``f.map(N)`` of a generated function through
CasADi's buffer interface, so the samples go through the compiled C (backend
``"compiled"``: ``casadi.external`` of the model's library) or the SX interpreter in one
call each chunk of :data:`CHUNK` samples, writing straight into NumPy memory; there is no
Python loop over samples. For the PUMA 560, 100,000 samples stack in well under a second.

Friction columns per joint ``i`` (``--friction``):

- ``viscous``: ``q'_i``. The model already contains ``D = diag(fv)`` and its base
  parameters ``FV_i`` (columns of the base regressor), so nothing is added; without
  ``viscous`` those columns are removed (``FV_i`` fixed at 0). A joint whose ``fv`` is a
  structural zero has no ``FV_i`` and gets none.
- ``coulomb``: ``tanh(q'_i / v_s)``, the plant's smoothed law ``fc tanh(q'/v_s)`` (the
  same ``v_s``), parameter ``FC_i`` (the description's ``fc``).
- ``offset``: ``1``, parameter ``OFF_i`` (a constant torque offset, e.g. a sensor bias).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import IdentificationError

if TYPE_CHECKING:
    from servogen.model.loader import Model

CHUNK = 16384
FRICTION_KINDS = ("viscous", "coulomb", "offset")
DEFAULT_V_S = 0.01  # the plant's default Coulomb smoothing velocity (rad/s)


def model_function(model: Model, name: str) -> ca.Function:
    """The numeric ``casadi.Function`` of a generated function for batched calls: the
    compiled library's symbol for the ``"compiled"`` backend, else the serialised SX
    function (the ``"sympy"`` backend has no batched form; its SX twin is used).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    name : str
        A contract function's name.

    Returns
    -------
    casadi.Function
        The function.
    """
    if getattr(model, "backend", None) == "compiled" and getattr(model, "library", None):
        sym = model.manifest["functions"][name]["c_symbol"]
        return ca.external(sym, str(model.library))
    return model.casadi(name)


class Batched:
    """``f(*arrays) -> outputs`` over a batch: inputs of shape ``(N, k)`` (vectors),
    outputs of shape ``(N, rows, cols)`` (``(N, rows)`` for vector outputs), C-ordered.

    The function is wrapped in one returning its outputs transposed, so that the mapped
    call's horizontally concatenated, column-major result *is* the C-ordered
    ``(N, rows, cols)`` array: each chunk is written in place, with no copy.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``servogen.load``).
    name : str
        A generated function with vector inputs (``"regressor"``,
        ``"inverse_dynamics_theta"``, ...).
    chunk : int
        Samples per mapped call.
    """

    def __init__(self, model: Model, name: str, chunk: int = CHUNK) -> None:
        self.name = name
        f = model_function(model, name)
        sig = model.manifest["functions"][name]
        self.shapes_in = [tuple(d["shape"]) for d in sig["inputs"]]
        self.shapes_out = [tuple(d["shape"]) for d in sig["outputs"]]
        if any(c != 1 for _, c in self.shapes_in):
            raise IdentificationError(f"{name}: batched evaluation takes vector inputs only")
        args = [ca.MX.sym(f"x{i}", r) for i, (r, _) in enumerate(self.shapes_in)]
        res = f(*args)
        outs = [res] if isinstance(res, ca.MX) else list(res)
        self.f = ca.Function(f"{name}_T", args, [o.T for o in outs])
        self.chunk = int(chunk)
        self._maps: dict[int, tuple[ca.FunctionBuffer, Callable[[], object]]] = {}

    def _mapped(self, m):
        if m not in self._maps:
            self._maps[m] = self.f.map(m, "serial").buffer()
        return self._maps[m]

    def __call__(self, *args):
        """Evaluate at every row of the arguments.

        Parameters
        ----------
        *args : array_like
            One ``(N, size)`` array per input.

        Returns
        -------
        numpy.ndarray or tuple of numpy.ndarray
            ``(N, ...)`` per output.
        """
        if len(args) != len(self.shapes_in):
            raise IdentificationError(f"{self.name} takes {len(self.shapes_in)} batched inputs, got {len(args)}")
        X, N = [], None
        for a, (r, _) in zip(args, self.shapes_in):
            a = np.ascontiguousarray(np.asarray(a, float))
            a = a.reshape(a.shape[0], -1) if a.ndim else a.reshape(1, 1)
            if a.shape[1] != r:
                raise IdentificationError(f"{self.name}: batched input of width {a.shape[1]}, expected {r}")
            if N is None:
                N = a.shape[0]
            elif a.shape[0] != N:
                raise IdentificationError(f"{self.name}: batched inputs of different lengths ({N}, {a.shape[0]})")
            X.append(a)
        outs = [np.empty((N, r, c)) for r, c in self.shapes_out]
        full = min(self.chunk, N)
        start = 0
        while start < N:
            m = min(full, N - start)
            buf, trigger = self._mapped(m)
            for i, a in enumerate(X):
                buf.set_arg(i, memoryview(a[start:start + m].reshape(-1)))
            for j, o in enumerate(outs):
                buf.set_res(j, memoryview(o[start:start + m].reshape(-1)))
            trigger()
            start += m
        res = [o[:, :, 0] if c == 1 else o for o, (r, c) in zip(outs, self.shapes_out)]
        return res[0] if len(res) == 1 else tuple(res)


def stack_regressor(model: Model, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                    batched: Batched | None = None) -> np.ndarray:
    """The base regressor at every sample: shape ``(N, n, n_theta)``, C-ordered (its
    reshape to ``(N n, n_theta)`` is the stacked regressor, rows sample by sample).

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.
    q, qd, qdd : array_like
        ``(N, n)`` each.
    batched : Batched, optional
        A batched regressor (made if not given).

    Returns
    -------
    numpy.ndarray
        ``(N, n, n_theta)``.
    """
    f = batched or Batched(model, "regressor")
    return f(q, qd, qdd)


def parse_friction(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"viscous,coulomb"`` -> ``("viscous", "coulomb")`` (``""``/``"none"``: none).

    Parameters
    ----------
    text : str or sequence of str or None
        The friction kinds (None: viscous only).

    Returns
    -------
    tuple of str
        The kinds, in a fixed order.
    """
    if text is None:
        return ("viscous",)
    if isinstance(text, (list, tuple)):
        items = [str(x).strip() for x in text]
    else:
        items = [x.strip() for x in str(text).split(",")]
    items = [x for x in items if x and x != "none"]
    bad = [x for x in items if x not in FRICTION_KINDS]
    if bad:
        raise IdentificationError(f"--friction {text!r}: unknown kind {bad[0]!r}; use any of "
                                  f"{', '.join(FRICTION_KINDS)} (comma-separated) or none")
    return tuple(k for k in FRICTION_KINDS if k in items)


def viscous_theta(model: Model) -> dict[int, int]:
    """``{joint (0-based): theta index}`` of the ``FV_i`` base parameters.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The model.

    Returns
    -------
    dict
        Joint -> index.
    """
    out = {}
    for k, nm in enumerate(model.theta_names):
        if nm.startswith("FV") and nm[2:].isdigit():
            out[int(nm[2:]) - 1] = k
    return out


@dataclass
class Regression:
    """The stacked identification problem ``tau = W x`` over ``N`` samples of ``n`` joints.

    ``W = [Y[:, :, keep], C, O]``: the model's base regressor ``Y`` (``(N, n, n_theta)``)
    on the free base parameters ``keep``, then the Coulomb columns ``C`` (``tanh(q'/v_s)``
    on the diagonal) and the offset columns ``O`` (the identity) when asked for. The
    friction blocks are diagonal in the joints and never stored densely; :meth:`gram`,
    :meth:`predict` and :meth:`dense` work from ``Y`` and ``tanh(q'/v_s)``.

    Attributes
    ----------
    Y : numpy.ndarray
        ``(N, n, n_theta)`` base regressor.
    tau : numpy.ndarray
        ``(N, n)`` torques.
    keep : numpy.ndarray
        The free ``theta`` indices.
    fixed : numpy.ndarray
        The ``theta`` indices fixed at 0 (``FV`` without viscous friction).
    friction : tuple of str
        The friction kinds.
    v_s : float
        Coulomb smoothing velocity (rad/s).
    theta_names : tuple of str
        The base parameters' names.
    coulomb : numpy.ndarray or None
        ``(N, n)`` ``tanh(q'/v_s)``.
    """

    Y: np.ndarray                      # (N, n, n_theta)
    tau: np.ndarray                    # (N, n)
    keep: np.ndarray                   # free theta indices
    fixed: np.ndarray                  # theta indices fixed at 0 (FV without viscous)
    friction: tuple[str, ...]
    v_s: float
    theta_names: tuple[str, ...]
    coulomb: np.ndarray | None = None  # (N, n) tanh(q'/v_s)
    noise_gain: float = 1.0            # white-noise power kept by the parallel filter (1: none)
    rows: slice = field(default_factory=lambda: slice(None))  # the input samples kept (filter ends dropped)

    @property
    def N(self) -> int:
        return self.Y.shape[0]

    @property
    def n(self) -> int:
        return self.Y.shape[1]

    @property
    def has_coulomb(self) -> bool:
        return "coulomb" in self.friction

    @property
    def has_offset(self) -> bool:
        return "offset" in self.friction

    @property
    def extra_names(self) -> list[str]:
        out = []
        if self.has_coulomb:
            out += [f"FC{i}" for i in range(1, self.n + 1)]
        if self.has_offset:
            out += [f"OFF{i}" for i in range(1, self.n + 1)]
        return out

    @property
    def names(self) -> list[str]:
        return [self.theta_names[k] for k in self.keep] + self.extra_names

    @property
    def n_base(self) -> int:
        return self.keep.size

    @property
    def p(self) -> int:
        return self.n_base + len(self.extra_names)

    def split(self, x: ArrayLike) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(theta_free, fc, offset)`` of a solution vector (``None`` where absent).

        Parameters
        ----------
        x : array_like
            A solution.

        Returns
        -------
        tuple
            ``(theta_free, fc, offset)``.
        """
        x = np.asarray(x, float)
        k, n = self.n_base, self.n
        fc = x[k:k + n] if self.has_coulomb else None
        k += n if self.has_coulomb else 0
        off = x[k:k + n] if self.has_offset else None
        return x[: self.n_base], fc, off

    def full_theta(self, x: ArrayLike) -> np.ndarray:
        """The model's ``theta`` of a solution (fixed entries 0).

        Parameters
        ----------
        x : array_like
            A solution.

        Returns
        -------
        numpy.ndarray
            ``theta``.
        """
        th = np.zeros(len(self.theta_names))
        th[self.keep] = self.split(x)[0]
        return th

    def predict(self, x: ArrayLike) -> np.ndarray:
        """``W x``, shape ``(N, n)``.

        Parameters
        ----------
        x : array_like
            A solution.

        Returns
        -------
        numpy.ndarray
            ``(N, n)`` torques.
        """
        th, fc, off = self.split(x)
        tau = self.Y[:, :, self.keep] @ th if self.fixed.size else self.Y @ self.full_theta(x)
        if fc is not None:
            assert self.coulomb is not None  # has_coulomb: the columns were made
            tau = tau + self.coulomb * fc
        if off is not None:
            tau = tau + off
        return tau

    def gram(self, weights: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Normal equations of the (row-weighted) problem.

        Parameters
        ----------
        weights : array_like, shape (n,), optional
            Per-joint row weights ``w_i`` (rows of joint ``i`` multiplied by ``w_i``).

        Returns
        -------
        G : ndarray, shape (p, p)
            ``W_w^T W_w``.
        h : ndarray, shape (p,)
            ``W_w^T tau_w``.
        c : float
            ``tau_w^T tau_w``.
        """
        N, n = self.N, self.n
        w = np.ones(n) if weights is None else np.asarray(weights, float)
        Yw = self.Y if weights is None else self.Y * w[None, :, None]
        A = Yw.reshape(N * n, -1)
        tw = self.tau * w
        G_full = A.T @ A
        h_full = A.T @ tw.reshape(-1)
        idx = self.keep
        G = [[G_full[np.ix_(idx, idx)]]]
        h = [h_full[idx]]
        blocks = []                                     # (N, n) diagonal columns, weighted
        if self.has_coulomb:
            assert self.coulomb is not None  # has_coulomb: the columns were made
            blocks.append(self.coulomb * w)
        if self.has_offset:
            blocks.append(np.broadcast_to(w, (N, n)))
        if blocks:
            cross = [np.einsum("kip,ki->pi", Yw, B)[idx] for B in blocks]   # (n_base, n) each
            row = [G[0][0]] + cross
            G = [row]
            for a, Ba in enumerate(blocks):
                r = [cross[a].T]
                for _b, Bb in enumerate(blocks):
                    r.append(np.diag(np.einsum("ki,ki->i", Ba, Bb)))
                G.append(r)
                h.append(np.einsum("ki,ki->i", Ba, tw))
        return np.block(G), np.concatenate(h), float(tw.reshape(-1) @ tw.reshape(-1))

    def dense(self) -> np.ndarray:
        """``W`` as a dense ``(N n, p)`` matrix (small problems, tests).

        Returns
        -------
        numpy.ndarray
            ``W``.
        """
        N, n = self.N, self.n
        cols = [self.Y[:, :, self.keep]]
        eye = np.eye(n)
        if self.has_coulomb:
            assert self.coulomb is not None  # has_coulomb: the columns were made
            cols.append(self.coulomb[:, :, None] * eye[None])
        if self.has_offset:
            cols.append(np.broadcast_to(eye, (N, n, n)))
        return np.concatenate(cols, axis=2).reshape(N * n, -1)


def build_regression(model: Model, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, tau: ArrayLike,
                     friction: str | Sequence[str] | None = ("viscous",),
                     v_s: float = DEFAULT_V_S, batched: Batched | None = None,
                     lowpass: Callable[[np.ndarray], np.ndarray] | None = None) -> Regression:
    """Stack the base regressor over every sample (one batched call) with the friction
    columns of ``friction``.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``servogen.load``).
    q, qd, qdd, tau : array_like
        Shape (N, n).
    friction : str or sequence of str
        Sequence of {"viscous", "coulomb", "offset"} (or :func:`parse_friction`'s text).
    v_s : float
        Coulomb smoothing velocity (the plant's ``v_s``).
    lowpass : callable, optional
        Parallel filtering (``x -> filtered x`` along axis 0, linear): applied to the
        torques and to every column of ``W`` alike, so ``lowpass(tau) = lowpass(W) x``
        holds exactly for the true ``x`` whatever the filter does (at the edges, to the
        sign-like ``tanh(q'/v_s)``, near the cut-off); only the noise is filtered out.
        The share of a white noise's power it keeps (:func:`noise_gain`) is recorded, for
        the noise levels and covariances of the fit; its ``edge`` rows (an attribute,
        :class:`servogen.identify.data.ParallelFilter`) are dropped at each end after
        filtering, where the padded filter multiplies the noise (``rows`` the kept ones).
    batched : Batched, optional
        A batched regressor (made if not given).

    Returns
    -------
    Regression
        The problem.
    """
    kinds = parse_friction(friction)
    Y = stack_regressor(model, q, qd, qdd, batched)
    tau = np.asarray(tau, float)
    N = Y.shape[0]
    edge = int(getattr(lowpass, "edge", 0) or 0) if lowpass is not None else 0
    rows = slice(edge, N - edge) if N > 4 * edge else slice(None)
    if lowpass is not None:
        Y = np.ascontiguousarray(lowpass(Y)[rows])
        tau = lowpass(tau)[rows]
    fv = viscous_theta(model)
    fixed = np.array([] if "viscous" in kinds else sorted(fv.values()), int)
    keep = np.array([k for k in range(model.n_theta) if k not in set(fixed.tolist())], int)
    coulomb = None
    if "coulomb" in kinds:
        if not (np.isfinite(v_s) and v_s > 0):
            raise IdentificationError(f"v_s = {v_s!r}: the Coulomb smoothing velocity must be a positive number")
        coulomb = np.tanh(np.asarray(qd, float) * (1.0 / v_s))
        if lowpass is not None:
            coulomb = lowpass(coulomb)[rows]
    return Regression(Y, tau, keep, fixed, kinds, float(v_s),
                      tuple(model.theta_names), coulomb,
                      1.0 if lowpass is None else noise_gain(lowpass, N), rows)


def noise_gain(lowpass: Callable[[np.ndarray], np.ndarray], N: int) -> float:
    """``rho = sum_k h_k^2``: the share of a white noise's power that the linear filter
    ``lowpass`` keeps (its impulse response at the middle of ``N`` samples). A residual
    filtered in parallel is coloured noise of variance ``rho sigma^2``; the fit's noise
    level is ``sigma`` and its covariance ``sigma^2 (W_f^T W_f)^-1`` (the filtered columns
    lie in the pass band, where the filter is the identity).

    Parameters
    ----------
    lowpass : callable
        The linear filter (``x -> filtered x``).
    N : int
        The number of samples.

    Returns
    -------
    float
        ``rho``.
    """
    e = np.zeros(max(int(N), 1))
    e[e.size // 2] = 1.0
    h = np.asarray(lowpass(e), float)
    return float(min(max(h @ h, 1e-12), 1.0))
