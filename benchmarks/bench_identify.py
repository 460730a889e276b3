"""Identification (issue 24): accuracy, physical consistency, excitation quality, speed.

    python benchmarks/bench_identify.py [--json FILE] [--no-panda]

- noise-free PUMA 560 (the preset's parameters, fv = 0.5, fc = 0.3 on every joint): an
  optimised excitation (``design_excitation``, defaults: 10 s, 5 harmonics, ``cond``),
  1 kHz samples with exact rates; the largest relative error of the base parameters
  (over the non-zero ones; the zero ones in absolute terms) for OLS and SDP;
- noisy PUMA 560: Gaussian noise of 0.001 rad on ``q`` and 1 % of each joint's RMS torque
  on ``tau``, rates estimated by the zero-phase filter (2 Hz), SDP fit; validated on a
  held-out trajectory (a second excitation, another seed, other noise): per joint the
  RMS of measured minus predicted torque (the regressor of the estimated states, no
  filtering of the torque) divided by the injected noise (target <= 1.2), and the share
  of 10,000 random configurations where the identified mass matrix is positive definite
  (target 100 %), also for OLS;
- excitation condition number for the PUMA 560 and a 7-joint arm (the Franka Panda of
  example-robot-data, generated from its URDF, its URDF joint limits; skipped with
  ``--no-panda`` or if generating it takes over 2 minutes);
- times: stacking 100,000 samples of the PUMA regressor with Coulomb columns (target
  <= 1 s; best of 3) and the SDP fit of the noisy problem (target <= 10 s).

Prints a Markdown table; measurements, not tests (the machine may be shared).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _rel_errors(x, x_true):
    nz = np.abs(x_true) > 1e-12
    rel = float(np.max(np.abs(x[nz] - x_true[nz]) / np.abs(x_true[nz])))
    absz = float(np.max(np.abs(x[~nz]))) if (~nz).any() else 0.0
    return rel, absz


def _puma_truth(m):
    pi = m.pi_nominal.copy()
    per = m.n_pi // m.n
    pi[10::per] = 0.5
    pi[11::per] = 0.3
    return pi


def bench_noise_free(m, exc, log):
    from servogen.identify.regressor import build_regression
    from servogen.identify.solve import ols, sdp
    from servogen.identify.standard import phi_of_pi, standard_layout
    from servogen.identify.synthetic import measure

    pi = _puma_truth(m)
    d = measure(m, exc.reference, 1000.0, pi)
    reg = build_regression(m, d["q"], d["qd"], d["qdd"], d["tau"], ("viscous", "coulomb"))
    x_true = np.concatenate([m.base_parameters(pi), pi[11::12]])
    L = standard_layout(m)
    o = ols(reg)
    s = sdp(reg, L, phi_of_pi(L, m.pi_nominal))
    out = {"samples": reg.N, "ols": _rel_errors(o.x, x_true), "sdp": _rel_errors(s.x, x_true),
           "sdp_status": s.solver["status"], "sdp_polished": s.solver["polished"]}
    log(f"noise-free: {out}")
    return out


def bench_noisy(m, exc_train, exc_test, log):
    from servogen.identify.consistency import mass_matrix_check
    from servogen.identify.data import prepare, raw_signals
    from servogen.identify.regressor import build_regression
    from servogen.identify.solve import ols, sdp
    from servogen.identify.standard import phi_of_pi, standard_layout
    from servogen.identify.synthetic import measure

    pi = _puma_truth(m)
    L = standard_layout(m)

    def data(exc, seed):
        d = measure(m, exc.reference, 1000.0, pi, noise_q=1e-3, noise_tau=0.01, seed=seed)
        cols = {"t": d["t"], "q": d["q"], "tau": d["tau"]}
        return d, prepare(raw_signals(cols, m.n), cutoff=2.0)

    d_tr, jd = data(exc_train, 11)
    reg = build_regression(m, jd.q, jd.qd, jd.qdd, jd.tau, ("viscous", "coulomb"), lowpass=jd.lowpass())
    t0 = time.perf_counter()
    s = sdp(reg, L, phi_of_pi(L, m.pi_nominal))
    t_sdp = time.perf_counter() - t0
    o = ols(reg)
    d_te, jv = data(exc_test, 12)
    regv = build_regression(m, jv.q, jv.qd, jv.qdd, jv.tau, ("viscous", "coulomb"))   # no filtering
    trim = jv.filter["trimmed_samples_per_end"]
    tau_true = d_te["tau_true"][trim:len(d_te["t"]) - trim]
    sig = d_te["sigma_tau"]
    out = {"samples": reg.N, "parameters": reg.p, "sdp_time_s": t_sdp, "sdp_status": s.solver["status"]}
    for name, sol in (("sdp", s), ("ols", o)):
        pred = regv.predict(sol.x)
        out[f"{name}_ratio_measured"] = (np.sqrt(((jv.tau - pred) ** 2).mean(axis=0)) / sig).tolist()
        out[f"{name}_ratio_true"] = (np.sqrt(((tau_true - pred) ** 2).mean(axis=0)) / sig).tolist()
        out[f"{name}_pd_share"] = mass_matrix_check(m, reg.full_theta(sol.x))["positive_definite_share"]
    log(f"noisy: {out}")
    return out


def bench_stack(m, log):
    from servogen.identify.regressor import Batched, build_regression

    rng = np.random.default_rng(0)
    N = 100_000
    q, qd, qdd, tau = (rng.normal(size=(N, m.n)) for _ in range(4))
    f = Batched(m, "regressor")
    build_regression(m, q[:100], qd[:100], qdd[:100], tau[:100], ("viscous", "coulomb"), batched=f)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        reg = build_regression(m, q, qd, qdd, tau, ("viscous", "coulomb"), batched=f)
        best = min(best, time.perf_counter() - t0)
    log(f"stack {N}: {best:.3f} s, Y {reg.Y.shape}")
    return {"samples": N, "time_s": best, "shape": list(reg.Y.shape)}


def _panda(work: Path, log, limit_s=120.0):
    """The Franka Panda from example-robot-data (fingers dropped: tip panda_link8)."""
    import servogen
    from servogen.model.generate import generate
    from servogen.robots import load_urdf

    rel = "robots/panda_description/urdf/panda.urdf"
    urdf = None
    for f in importlib.metadata.files("example-robot-data") or ():
        if str(f).endswith(rel):
            urdf = Path(f.locate())
    if urdf is None:
        return None, None, "example-robot-data not installed"
    t0 = time.perf_counter()
    chain = load_urdf(urdf, base="panda_link0", tip="panda_link8", name="panda")
    generate(chain, work / "panda")
    dt = time.perf_counter() - t0
    log(f"panda generated in {dt:.1f} s")
    if dt > limit_s:
        return None, None, f"generation took {dt:.0f} s (> {limit_s:.0f} s)"
    return servogen.load(work / "panda"), urdf, f"generated in {dt:.1f} s"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    ap.add_argument("--no-panda", action="store_true", help="skip the 7-joint arm")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))

    import servogen
    from servogen.identify.excitation import design_excitation
    from servogen.identify.limits import resolve_limits

    t_all = time.perf_counter()
    m = servogen.load("puma560")
    t0 = time.perf_counter()
    exc = design_excitation(m)
    t_exc = time.perf_counter() - t0
    log(f"puma excitation: cond {exc.condition_number:.3f} in {t_exc:.1f} s")
    exc2 = design_excitation(m, seed=1)
    res = {"excitation_puma": {"cond": exc.condition_number, "time_s": t_exc, "harmonics": 5,
                               "duration_s": 10.0, "held_out_cond": exc2.condition_number}}
    res["noise_free"] = bench_noise_free(m, exc, log)
    res["noisy"] = bench_noisy(m, exc, exc2, log)
    res["stack"] = bench_stack(m, log)
    if not args.no_panda:
        with tempfile.TemporaryDirectory() as tmp:
            pm, urdf, note = _panda(Path(tmp), log)
            if pm is not None:
                lim = resolve_limits(pm, urdf=urdf)
                t0 = time.perf_counter()
                e7 = design_excitation(pm, limits=lim)
                res["excitation_panda"] = {"cond": e7.condition_number, "time_s": time.perf_counter() - t0,
                                           "n_theta": pm.n_theta, "note": note}
                log(f"panda excitation: cond {e7.condition_number:.3f}")
            else:
                res["excitation_panda"] = {"skipped": note}
    res["total_s"] = time.perf_counter() - t_all
    print(markdown(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    return res


def markdown(r) -> str:
    nf, nz, st = r["noise_free"], r["noisy"], r["stack"]
    ep, e7 = r["excitation_puma"], r.get("excitation_panda", {})
    fmt = lambda v: ", ".join(f"{x:.2f}" for x in v)  # noqa: E731
    rows = [
        ("noise-free PUMA 560, max relative base-parameter error, OLS", f"{nf['ols'][0]:.1e}", "1e-6"),
        ("noise-free PUMA 560, max relative base-parameter error, SDP", f"{nf['sdp'][0]:.1e}", "1e-6"),
        ("noisy PUMA 560, held-out torque RMS error / injected noise, SDP (joints 1-6)",
         fmt(nz["sdp_ratio_measured"]), "<= 1.2"),
        ("same, against the noise-free torque (prediction error alone)", fmt(nz["sdp_ratio_true"]), ""),
        ("same, OLS", fmt(nz["ols_ratio_measured"]), ""),
        ("mass matrix positive definite, 10,000 configurations, SDP",
         f"{100 * nz['sdp_pd_share']:.2f} %", "100 %"),
        ("same, OLS", f"{100 * nz['ols_pd_share']:.2f} %", ""),
        (f"excitation condition number, PUMA 560 (10 s, 5 harmonics; {ep['time_s']:.1f} s)",
         f"{ep['cond']:.2f}", ""),
        ("excitation condition number, Franka Panda (7 joints" +
         (f", {e7['n_theta']} base parameters; {e7['time_s']:.1f} s)" if "cond" in e7 else ")"),
         f"{e7['cond']:.2f}" if "cond" in e7 else f"skipped: {e7.get('skipped', 'not run')}", ""),
        (f"stack {st['samples']:,} PUMA samples (regressor + Coulomb columns)", f"{st['time_s']:.2f} s", "<= 1 s"),
        (f"SDP fit, {nz['samples']:,} samples, {nz['parameters']} parameters", f"{nz['sdp_time_s']:.2f} s", "<= 10 s"),
    ]
    lines = ["| measurement | value | target |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
