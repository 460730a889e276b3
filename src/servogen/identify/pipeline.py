"""``servogen identify``: data -> regression -> solution -> checks -> files.

:func:`identify` runs the whole chain on a loaded model and returns an
:class:`IdentificationResult`; :func:`write_outputs` writes ``identified.toml``,
``theta.json`` and the figures into a folder.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from servogen.errors import DescriptionError, IdentificationError, OutputError
from servogen.identify.consistency import mass_matrix_check, pseudo_inertia_check
from servogen.identify.data import JointData, load_data
from servogen.identify.limits import joint_types
from servogen.identify.regressor import DEFAULT_V_S, Regression, build_regression, parse_friction
from servogen.identify.solve import Solution, solve
from servogen.identify.standard import (
    StandardLayout,
    clean_for_description,
    description_with_pi,
    phi_of_pi,
    pi_of_phi,
    rotor_map,
    standard_layout,
)

if TYPE_CHECKING:
    from servogen.model.loader import Model

PSD_TOL = 1e-9   # a pseudo-inertia eigenvalue below -PSD_TOL counts as a violation
DESCRIPTION_RTOL = 1e-8   # identified.toml must reproduce theta to this (relative to max |theta|)


@dataclass
class IdentificationResult:
    """Everything :func:`identify` found (see :mod:`servogen.identify.report` for the files).

    Attributes
    ----------
    model : servogen.model.loader.Model
        The model.
    method : str
        ``"ols"``, ``"wls"`` or ``"sdp"``.
    data : servogen.identify.data.JointData
        The identification data.
    regression : servogen.identify.regressor.Regression
        The problem.
    solution : servogen.identify.solve.Solution
        The fit.
    layout : servogen.identify.standard.StandardLayout
        The standard-parameter layout.
    theta : numpy.ndarray
        The base parameters (fixed ones 0).
    fc : numpy.ndarray
        Coulomb coefficients (identified, else CAD).
    offset : numpy.ndarray or None
        Torque offsets.
    pi : numpy.ndarray or None
        The physical vector of the description.
    description : dict or None
        The identified robot's description.
    description_note : str
        Why there is none, or how it was made.
    consistency : dict
        The checks (mass matrices, pseudo-inertias).
    validation : dict or None
        The prediction errors on held-out data.
    validation_data : tuple or None
        ``(t, tau, predicted)``.
    extras : dict
        Anything else recorded.
    """

    model: Model
    method: str
    data: JointData
    regression: Regression
    solution: Solution
    layout: StandardLayout
    theta: np.ndarray                     # the model's base parameters (fixed ones 0)
    fc: np.ndarray                        # Coulomb coefficients (identified, else CAD)
    offset: np.ndarray | None
    pi: np.ndarray | None                 # physical vector for the description
    description: dict | None
    description_note: str
    consistency: dict
    validation: dict | None = None
    validation_data: tuple | None = None  # (t, tau, predicted)
    extras: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The content of ``theta.json``.

        Returns
        -------
        dict
            The document.
        """
        sol, reg, m = self.solution, self.regression, self.model
        cad_theta = m.theta_nominal
        cad = {nm: float(cad_theta[k]) for k, nm in enumerate(m.theta_names)}
        fc_cad = _cad_fc(m)
        params = []
        for j, nm in enumerate(sol.names):
            kind = "coulomb" if nm.startswith("FC") else "offset" if nm.startswith("OFF") else "base"
            c = cad.get(nm)
            if kind == "coulomb":
                c = float(fc_cad[int(nm[2:]) - 1])
            params.append({"name": nm, "value": float(sol.x[j]), "std": float(sol.std[j]), "kind": kind,
                           "cad": c, "expression": m.theta_expressions[m.theta_names.index(nm)]
                           if kind == "base" else None})
        d = self.data
        doc = {
            "robot": m.name, "method": self.method, "friction": list(reg.friction), "v_s": reg.v_s,
            "data": {"source": d.source, "samples": d.N, "sample_rate_hz": d.sample_rate,
                     "estimated": list(d.estimated), "filter": d.filter or None},
            "parameters": params,
            "fixed": [m.theta_names[k] for k in reg.fixed],
            "condition_number": sol.cond, "condition_number_scaled": sol.cond_scaled,
            "rank_deficient": list(sol.solver.get("deficient", []) or []),
            "residual_rms": sol.residual_rms.tolist(),
            "residual_rms_relative": (sol.residual_rms / np.maximum(np.sqrt((reg.tau ** 2).mean(axis=0)),
                                                                    1e-300)).tolist(),
            "noise_sigma": sol.sigma.tolist(), "weights": sol.weights.tolist(),
            "theta": dict(zip(m.theta_names, self.theta.tolist())),
            "fc": self.fc.tolist(), "offset": None if self.offset is None else self.offset.tolist(),
            "rotor_inertia": None if sol.rotor is None else sol.rotor.tolist(),
            "consistency": self.consistency,
            "description": {"file": "identified.toml" if self.description else None,
                            "note": self.description_note},
            "solver": {k: v for k, v in sol.solver.items() if k != "deficient"},
        }
        if self.validation is not None:
            doc["validation"] = self.validation
        return doc


def _cad_fc(model) -> np.ndarray:
    per = model.n_pi // model.n
    names = [nm[:-1] for nm in model.pi_names[:per]]
    return model.pi_nominal.reshape(model.n, per)[:, names.index("fc")] if "fc" in names else np.zeros(model.n)


def _v_s(v_s, data: JointData) -> float:
    if v_s is not None:
        return float(v_s)
    if data.v_s is not None:
        return float(data.v_s)
    return DEFAULT_V_S


def identify(model: Model, data: str | Path | JointData, method: str = "sdp",
             friction: str | Sequence[str] | None = ("viscous", "coulomb"),
             v_s: float | None = None, cutoff: float | None = None,
             validate: str | Path | JointData | None = None, prior_weight: float = 0.0,
             mass_min: ArrayLike | None = None, mass_max: ArrayLike | None = None,
             rotor: bool = False, configurations: int = 10_000,
             seed: int = 0) -> IdentificationResult:
    """Identify ``model``'s parameters from recorded data.

    Parameters
    ----------
    model : servogen.model.loader.Model
        The robot's model (``servogen.load``).
    data : str, Path or JointData
        The identification data (:mod:`.data`).
    method : {"ols", "wls", "sdp"}
        The fitting method: ordinary or weighted least squares, or the physically consistent semidefinite fit.
    friction : sequence or str
        Of ``viscous``, ``coulomb``, ``offset`` (:mod:`.regressor`).
    v_s : float, optional
        Coulomb smoothing velocity (default: the result's plant, else 0.01 rad/s).
    cutoff : float, optional
        Filter cut-off, Hz, when rates are estimated.
    validate : str, Path or JointData, optional
        Held-out data: prediction error with the identified parameters.
    prior_weight, mass_min, mass_max : float, array_like, array_like
        SDP options (:func:`servogen.identify.solve.sdp`).
    rotor : bool
        SDP: each link may carry a rotor inertia ``Ir_i >= 0`` about its joint's axis on
        top of a consistent rigid body (:func:`~servogen.identify.standard.rotor_map`; a
        geared arm's motors, as ``puma560_motors`` models them).
    configurations : int
        Random configurations of the mass-matrix check.
    seed : int
        The seed of the random configurations.

    Returns
    -------
    IdentificationResult
        What was found.
    """
    friction = parse_friction(friction)
    d = data if isinstance(data, JointData) else load_data(data, model.n, cutoff)
    if d.robot and d.robot != model.name:
        raise IdentificationError(f"{d.source}: recorded with robot {d.robot!r}, identifying {model.name!r}")
    vs = _v_s(v_s, d)
    reg = build_regression(model, d.q, d.qd, d.qdd, d.tau, friction, vs, lowpass=d.lowpass())
    layout = standard_layout(model)
    phi0 = phi_of_pi(layout, model.pi_nominal)
    opts = {"prior_weight": prior_weight, "mass_min": mass_min, "mass_max": mass_max,
            "rotor": rotor_map(model, layout) if rotor else None} if method == "sdp" else {}
    sol = solve(reg, method, layout, phi0, **opts)
    theta = reg.full_theta(sol.x)
    _, fc, off = reg.split(sol.x)
    fc = np.asarray(fc) if fc is not None else _cad_fc(model)

    # consistency
    types = joint_types(model)
    prange = (d.q.min(axis=0), d.q.max(axis=0)) if "prismatic" in types else None
    cons = {"mass_matrix": mass_matrix_check(model, theta, count=configurations, prismatic_range=prange, seed=seed)}
    if sol.phi is not None:
        rigid = sol.phi if sol.rotor is None else sol.phi - opts["rotor"] @ sol.rotor
        pic = pseudo_inertia_check(layout, rigid, PSD_TOL)
        pic["of"] = ("the identified standard parameters" if method == "sdp" else
                     "the standard parameters nearest the CAD values that reproduce theta (OLS/WLS give "
                     "base parameters only)") + ("" if sol.rotor is None else
                                                 ", less the rotor inertias (the rigid links)")
        cons["pseudo_inertia"] = pic

    # the description
    desc, note, pi = None, "", None
    if sol.phi is not None:
        pi = clean_for_description(layout, pi_of_phi(layout, sol.phi, fc))
        src = (f"Identified by servogen identify (method {method}, friction {','.join(friction) or 'none'}) "
               f"from {d.source} ({d.N} samples); geometry of {model.name}.")
        cand = description_with_pi(model, pi, f"{model.name}_identified", src)
        from servogen.robots import from_dict

        dth = float(np.abs(model.base_parameters(pi) - theta).max())
        tol = DESCRIPTION_RTOL * max(float(np.abs(theta).max()), 1.0)
        try:
            from_dict(cand, origin="identified description")
            valid = ""
        except DescriptionError as e:
            valid = str(e)
        if valid or dth > tol:
            why = valid or (f"the nearest valid description changes the base parameters by {dth:.3g} "
                            f"(masses or inertias would have to be clipped)")
            note = (f"not written: {why}; the {method.upper()} base parameters are not physically consistent "
                    "(use --method sdp)")
        else:
            desc = cand
            note = (f"inertials and friction of the identified parameters; its base parameters reproduce the "
                    f"identified ones to {dth:.3g} (max abs)")
    res = IdentificationResult(model, method, d, reg, sol, layout, theta, fc, off, pi, desc, note, cons)
    if validate is not None:
        dv = validate if isinstance(validate, JointData) else load_data(validate, model.n, cutoff)
        regv = build_regression(model, dv.q, dv.qd, dv.qdd, dv.tau, friction, _v_s(v_s, dv),
                                lowpass=dv.lowpass())
        pred = regv.predict(sol.x)
        r = regv.tau - pred
        rms = np.sqrt((r * r).mean(axis=0))
        ref = np.sqrt((regv.tau ** 2).mean(axis=0))
        res.validation = {"source": dv.source, "samples": dv.N, "residual_rms": rms.tolist(),
                          "residual_rms_relative": (rms / np.maximum(ref, 1e-300)).tolist(),
                          "torque_rms": ref.tolist()}
        res.validation_data = (dv.t[regv.rows], regv.tau, pred)
    return res


def write_outputs(res: IdentificationResult, out_dir: str | Path,
                  figures: bool = True) -> list[Path]:
    """Write ``identified.toml`` (when valid), ``theta.json``, ``report.png`` and, with
    validation data, ``validation.png`` into ``out_dir``.

    Parameters
    ----------
    res : IdentificationResult
        The result.
    out_dir : str or Path
        The folder.
    figures : bool
        Draw the PNG figures.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    from servogen.identify.report import plot_fit, write_json
    from servogen.identify.tomlwrite import dumps
    from servogen.util.atomic import write_text

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create the output folder {out}: {e.strerror or e}") from None
    written = []
    if res.description is not None:
        header = (f"{res.description.get('name', res.description.get('chain', {}).get('name'))}: robot "
                  f"description identified by servogen identify ({res.method}).\n"
                  "Load it with `servogen generate identified.toml`.")
        written.append(write_text(out / "identified.toml", dumps(res.description, header)))
    written.append(write_json(out / "theta.json", res.summary()))
    if figures:
        sol = res.solution
        pred = res.regression.predict(sol.x)
        title = (f"{res.model.name}: {res.method.upper()} fit, cond {sol.cond:.3g}, "
                 f"{res.data.N} samples ({res.data.source})")
        written.append(plot_fit(out / "report.png", res.data.t[res.regression.rows], res.regression.tau, pred,
                                sol.names, sol.x, sol.std, title))
        if res.validation_data is not None:
            t, tau, p = res.validation_data
            assert res.validation is not None  # set with validation_data
            title = f"{res.model.name}: validation of the {res.method.upper()} fit on {res.validation['source']}"
            written.append(plot_fit(out / "validation.png", t, tau, p, sol.names, sol.x, sol.std, title))
    return written


def format_summary(res: IdentificationResult) -> list[str]:
    """The lines ``servogen identify`` prints.

    Parameters
    ----------
    res : IdentificationResult
        The result.

    Returns
    -------
    list of str
        The lines.
    """
    sol = res.solution
    mm = res.consistency["mass_matrix"]
    lines = [f"{res.model.name}: {res.method.upper()} over {res.data.N} samples, {sol.x.size} parameters, "
             f"condition number {sol.cond:.4g} (unit columns {sol.cond_scaled:.4g}); "
             f"solver {sol.solver.get('status')} in {sol.solver.get('time_s', math.nan):.2f} s",
             "  residual rms per joint: " + ", ".join(f"{v:.4g}" for v in sol.residual_rms),
             f"  mass matrix positive definite at {100 * mm['positive_definite_share']:.2f} % of "
             f"{mm['configurations']} random configurations"]
    pic = res.consistency.get("pseudo_inertia")
    if pic is not None:
        bad = pic["non_psd_links"]
        lines.append("  pseudo-inertia: " + (f"not PSD for links {', '.join(map(str, bad))}" if bad else
                                             "PSD for every link") +
                     ("" if res.method == "sdp" else " (of the realisation nearest the CAD values)") +
                     ("" if sol.rotor is None else " (rigid links; rotor inertias " +
                      ", ".join(f"{v:.4g}" for v in sol.rotor) + ")"))
    if res.validation is not None:
        lines.append("  validation residual rms per joint: " +
                     ", ".join(f"{v:.4g}" for v in res.validation["residual_rms"]))
    lines.append(f"  description: {res.description_note}")
    return lines
