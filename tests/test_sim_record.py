"""Long runs (issue 15): record_every keeps every n-th sample while the running checks see
every sample; pixel noise runs fused; runs end as singular / non-finite with their
samples, never with NaN torques; the measurement's memory does not grow with the run."""

import json
import subprocess
import sys

import numpy as np
import pytest
from runtime_model import get_model

from servogen.errors import ScenarioError
from servogen.control.bounds import Bounds
from servogen.sim.camera import Measurement
from servogen.sim.record import Recorder, n_recorded, signal_widths
from servogen.sim.simulation import simulate

NOISY = {"name": "noisy", "gains": {"Gamma": 1000.0}, "measurement": {"noise_px": 0.5}}


@pytest.fixture(scope="module")
def model():
    return get_model()


def test_recorder_keeps_every_nth_and_checks_every_sample():
    """Blocks of random sizes: the kept rows are k = 0, r, 2r... and the last; the running
    numbers equal NumPy's over the whole (undecimated) run."""
    rng = np.random.default_rng(4)
    n, p, N, r, settle = 2, 3, 2357, 10, 0.9
    full = {k: rng.normal(size=(N,) if w == 0 else (N, w)) for k, w in signal_widths(n, p).items()}
    full["t"] = np.arange(N) * 1e-3
    bounds = Bounds(L=[-3] * 3, l=[-2] * 3, m=[-1] * 3, M=[1] * 3, u=[2] * 3, U=[3] * 3)
    rec = Recorder(N, n, p, record_every=r, block=97, bounds=bounds, settle=settle)
    k = 0
    while k < N:
        m = min(int(rng.integers(1, 98)), N - k)
        rec.add({name: a[k:k + m] for name, a in full.items()}, m)
        k += m
    sig = rec.signals()
    keep = list(range(0, N, r)) + ([N - 1] if (N - 1) % r else [])
    for name, a in full.items():
        np.testing.assert_array_equal(sig[name], a[keep], err_msg=name)
    assert len(sig["t"]) <= n_recorded(N, r)
    run = rec.running()
    sel = full["t"] >= settle - 1e-12
    e = full["y"][sel] - full["y_d"][sel]
    np.testing.assert_allclose(run["tracking_max_px"], np.abs(e).max(axis=0), rtol=1e-15)
    np.testing.assert_allclose(run["tracking_rms_px"], np.sqrt((e * e).mean(axis=0)), rtol=1e-12)
    np.testing.assert_allclose(run["peak_torque_Nm"], np.abs(full["tau"]).max(axis=0))
    th = full["theta_hat"]
    margin = np.minimum((th - bounds.L).min(axis=0), (bounds.U - th).min(axis=0))
    np.testing.assert_allclose(run["theta_hat_margin"], margin)
    assert run["theta_hat_in_bounds"] == bool(np.all(margin >= 0))
    assert run["n_samples"] == N


@pytest.mark.parametrize("path", ["fused", "per-sample"])
def test_record_every_decimates_and_metrics_use_every_sample(model, path):
    full = simulate(NOISY, model=model, duration=2.0, path=path, compile=False)
    dec = simulate(NOISY, model=model, duration=2.0, path=path, compile=False, record_every=7)
    assert full.status == dec.status == "ok" and full.meta["path"] == path
    keep = list(range(0, 2001, 7)) + [2000]
    assert len(dec.t) == len(keep)
    for key in ("t", "q", "y", "y_meas", "tau", "theta_hat", "zeta_1"):
        np.testing.assert_array_equal(dec.signals[key], full.signals[key][keep], err_msg=key)
    mf, md = full.metrics(), dec.metrics()
    for key in ("tracking_max_px", "observation_max_px", "peak_torque_Nm", "tracking_rms_px"):
        np.testing.assert_allclose(md[key], mf[key], rtol=1e-12, err_msg=key)
    # and those are the maxima over every sample, which the decimated record misses
    sel = full.t >= mf["settle_time"]
    np.testing.assert_allclose(mf["tracking_max_px"],
                               np.abs(full.y[sel] - full.y_d[sel]).max(axis=0))
    assert md["n_samples"] == 2001 and md["n_recorded"] == len(keep)
    assert md["theta_hat_in_bounds"] and min(md["theta_hat_margin"]) > 0


def test_noise_runs_fused_and_agrees_with_the_per_sample_loop(model):
    res = {p: simulate(NOISY, model=model, duration=1.5, path=p, compile=False)
           for p in ("fused", "per-sample")}
    assert res["fused"].meta["path"] == "fused"
    noise = res["per-sample"].y_meas - res["per-sample"].y
    assert 0.4 < noise.std() < 0.6  # the noise is there
    for key in ("tau", "theta_hat", "y_hat", "y", "y_meas", "q"):
        np.testing.assert_allclose(res["fused"].signals[key], res["per-sample"].signals[key],
                                   rtol=0, atol=1e-9, err_msg=key)


def _naive_measure(meas, T, ks, y_true):
    """The measurement as first written: every frame kept (a reference)."""
    rng = np.random.default_rng(meas.seed)
    every = 1 if meas.frame_rate is None else max(1, round(1.0 / (meas.frame_rate * T)))
    delay = round(meas.latency / T)
    frames = np.zeros((len(ks), 2))
    out = []
    for k in ks:
        if k % every == 0:
            frames[k] = y_true[k] + (rng.normal(0.0, meas.noise_px, 2) if meas.noise_px else 0)
            if meas.quantize:
                frames[k] = np.round(frames[k])
        c = k - delay
        c = 0 if c < 0 else (c // every) * every
        out.append(frames[c].copy())
    return np.array(out)


@pytest.mark.parametrize("kw", [dict(noise_px=0.3, frame_rate=30.0, latency=0.05),
                                dict(frame_rate=250.0, latency=0.0123, quantize=True),
                                dict(latency=0.002), dict(noise_px=1.0)])
def test_measurement_ring_buffer_matches_keeping_every_frame(kw):
    T, N = 1e-3, 400
    y_true = np.random.default_rng(1).uniform(100, 300, (N, 2))
    meas = Measurement(seed=3, **kw)
    meas.reset(T, N)
    got = np.array([meas.measure(k, y_true[k]).copy() for k in range(N)])
    np.testing.assert_array_equal(got, _naive_measure(Measurement(seed=3, **kw), T, range(N),
                                                      y_true))
    assert meas._frames.size <= 2 * (round(kw.get("latency", 0) / T) + 2)


def test_run_size_is_checked(model):
    with pytest.raises(ScenarioError, match="more than 1e"):
        simulate("paper-circle", model=model, duration=1e300, compile=False)
    with pytest.raises(ScenarioError, match="record_every >= "):
        simulate("paper-circle", model=model, duration=1e6, compile=False)


@pytest.fixture(scope="module")
def pelican():
    return get_model_named("pelican")


def get_model_named(name):
    import servogen

    return servogen.load(name, backend="casadi")


@pytest.mark.parametrize("path", ["fused", "per-sample"])
def test_reaching_the_singularity_ends_as_singular_with_time_and_q(pelican, path):
    """pelican, non-adaptive (was a BoundsError: its nominal MY1 is 0): the arm falls to
    stretched; the run ends as ``singular`` with the time and q, no NaN torque."""
    sc = {"name": "pelican", "robot": "pelican", "law": "nonadaptive",
          "trajectory": {"radius": 20.0}}
    r = simulate(sc, model=pelican, duration=3.0, path=path, compile=False)
    assert r.status == "singular" and r.meta["path"] == path
    stop = r.meta["stop"]
    assert 0.5 < stop["t"] < 3.0 and len(stop["q"]) == 2
    assert abs(np.sin(stop["q"][1])) < 0.02 <= np.abs(np.sin(r.q[:, 1])).min()
    assert f"t = {stop['t']:.6g} s" in r.message and "q = " in r.message
    assert np.all(np.isfinite(r.tau)) and r.t[-1] < stop["t"]
    assert json.loads(json.dumps(r.metrics()))["stop"]["q"] == stop["q"]


def test_singular_stop_is_the_same_sample_in_both_loops(pelican):
    sc = {"robot": "pelican", "law": "nonadaptive", "trajectory": {"radius": 20.0}}
    ends = [simulate(sc, model=pelican, duration=3.0, path=p, compile=False).meta["stop"]
            for p in ("fused", "per-sample")]
    assert ends[0]["sample"] == ends[1]["sample"]


@pytest.mark.parametrize("path", ["fused", "per-sample"])
def test_diverging_run_keeps_finite_samples(model, path):
    r = simulate("paper-circle", model=model, duration=1.0, theta_update="explicit",
                 compile=False, path=path,
                 gains=dict(alpha_2=500.0, zeta_0=10.0, zeta_2=10.0, Gamma=1000.0))
    assert r.status in ("non-finite", "diverged") and f"{r.status} at sample" in r.message
    assert 10 < len(r.t) < 1000 and np.all(np.isfinite(r.tau))
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.theta_hat))


_RSS = """
import resource, sys
from servogen.sim.simulation import simulate
r = simulate({{"name": "m", "gains": {{"Gamma": 1000.0}}, "measurement": {{"noise_px": 0.5}}}},
             duration={duration}, record_every=100, progress=False)
assert r.status == "ok", r.message
assert r.metrics()["theta_hat_in_bounds"] and min(r.metrics()["theta_hat_margin"]) > 0
print(len(r.t), r.metrics()["n_samples"], resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_rss(duration):
    out = subprocess.run([sys.executable, "-c", _RSS.format(duration=duration)], check=True,
                         capture_output=True, text=True).stdout.split()
    return [int(v) for v in out]


def test_memory_does_not_grow_with_duration():
    """10 and 20 simulated minutes (record_every=100, noise): the record is 1/100 of the
    samples and the peak RSS of the 20-minute run is within 15 MB of the 10-minute one
    (a full record of the extra 10 minutes would be 115 MB)."""
    rows10, n10, rss10 = _peak_rss(600.0)
    rows20, n20, rss20 = _peak_rss(1200.0)
    assert (n10, n20) == (600001, 1200001)
    assert (rows10, rows20) == (6001, 12001)
    assert rss20 - rss10 < 15 * 1024, (rss10, rss20)  # kB


@pytest.mark.slow
def test_one_hour_run_with_noise_in_bounded_memory():
    """3.6 M samples at T = 1 ms with pixel noise: ok, theta_hat in its bounds at every
    sample, 36 001 rows kept, peak RSS within 15 MB of a 40 s run's."""
    rows, n, rss = _peak_rss(3600.0)
    _, _, rss40 = _peak_rss(40.0)
    assert (n, rows) == (3600001, 36001)
    assert rss - rss40 < 15 * 1024, (rss40, rss)
