"""``servogen excite`` and ``servogen identify`` end to end: the files, the round trip
identified.toml -> ``servogen generate`` -> regressor x theta = predicted torque, the
filtered path on noisy data, and every bad input as one line with exit code 2."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from arms import PLANAR_SLIDER
from identify_data import noise_free_columns, random_consistent_pi, random_reference

import servogen
from servogen.cli import main
from servogen.identify.data import write_csv
from servogen.identify.synthetic import measure


def _write_columns(path, cols):
    names = list(cols)
    np.savetxt(path, np.column_stack([cols[k] for k in names]), delimiter=",", header=",".join(names),
               comments="", fmt="%.17g")
    return path


def _one_line_error(capsys, rc, *needles):
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1, err
    for nd in needles:
        assert nd in err, err
    return err


@pytest.fixture(scope="module")
def planar_data(tmp_path_factory):
    m = servogen.load("a465_planar")
    rng = np.random.default_rng(21)
    pi = random_consistent_pi(m, rng)
    d = tmp_path_factory.mktemp("identify_planar")
    train = _write_columns(d / "train.csv", noise_free_columns(m, random_reference(2, rng), 100.0, pi))
    test = _write_columns(d / "test.csv", noise_free_columns(m, random_reference(2, rng), 100.0, pi))
    return m, pi, train, test


def test_identify_round_trip_through_generate(planar_data, tmp_path, capsys):
    m, pi, train, test = planar_data
    out = tmp_path / "out"
    rc = main(["identify", "a465_planar", str(train), "--validate", str(test), "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "positive definite at 100.00 %" in text and "PSD for every link" in text
    for f in ("identified.toml", "theta.json", "report.png", "validation.png"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "theta.json").read_text())
    assert doc["method"] == "sdp" and doc["consistency"]["mass_matrix"]["positive_definite_share"] == 1.0
    assert doc["consistency"]["pseudo_inertia"]["non_psd_links"] == []
    assert max(doc["validation"]["residual_rms_relative"]) < 1e-6
    theta_true = m.base_parameters(pi)
    got = {p["name"]: p["value"] for p in doc["parameters"]}
    for k, nm in enumerate(m.theta_names):
        assert got[nm] == pytest.approx(theta_true[k], rel=1e-6)
    assert all(p["std"] >= 0 for p in doc["parameters"])

    # identified.toml is a description servogen generates a model from ...
    desc = tomllib.loads((out / "identified.toml").read_text())
    assert desc["name"] == "a465_planar_identified" and desc["links"][0]["zeros"] == ["cy"]
    gen = tmp_path / "gen"
    assert main(["generate", str(out / "identified.toml"), "--out", str(gen)]) == 0
    capsys.readouterr()
    m2 = servogen.load(gen / "a465_planar_identified", backend="casadi")
    # ... whose regressor times its theta is the torque the identification predicts
    cols = np.genfromtxt(test, delimiter=",", names=True)
    q = np.column_stack([cols["q_1"], cols["q_2"]])
    qd = np.column_stack([cols["qd_1"], cols["qd_2"]])
    qdd = np.column_stack([cols["qdd_1"], cols["qdd_2"]])
    fc2 = np.array([L["fc"] for L in desc["links"]])
    fc = np.array([got["FC1"], got["FC2"]])
    np.testing.assert_allclose(fc2, fc, rtol=1e-12)
    for k in range(0, len(q), 97):
        pred = m.regressor(q[k], qd[k], qdd[k]) @ np.array([got[nm] for nm in m.theta_names]) \
            + fc * np.tanh(qd[k] / 0.01)
        tau2 = m2.regressor(q[k], qd[k], qdd[k]) @ m2.theta_nominal + fc2 * np.tanh(qd[k] / 0.01)
        np.testing.assert_allclose(tau2, pred, rtol=0, atol=1e-9 * (1 + np.abs(pred).max()))


@pytest.mark.parametrize("method", ["ols", "wls"])
def test_least_squares_methods_from_the_cli(planar_data, tmp_path, capsys, method):
    m, pi, train, _ = planar_data
    rc = main(["identify", "a465_planar", str(train), "--method", method, "--no-figures",
               "--friction", "viscous,coulomb,offset", "--out", str(tmp_path)])
    assert rc == 0
    doc = json.loads((tmp_path / "theta.json").read_text())
    got = {p["name"]: p["value"] for p in doc["parameters"]}
    assert abs(got["OFF1"]) < 1e-9 and abs(got["OFF2"]) < 1e-9
    for k, nm in enumerate(m.theta_names):
        assert got[nm] == pytest.approx(m.base_parameters(pi)[k], rel=1e-8)
    # the truth is consistent, so the nearest realisation is a valid description
    assert (tmp_path / "identified.toml").is_file()


def test_filtered_path_on_noisy_result_npz(tmp_path, capsys):
    """A result.npz-like file (2-D q, qd, tau; no qdd): qdd by filtering and
    differentiation, noise on q and tau; the parameters come out within a few percent."""
    m = servogen.load("pelican")
    rng = np.random.default_rng(3)
    pi = random_consistent_pi(m, rng, fc=(0.05, 0.1))
    ref = random_reference(2, rng, K=5, f=0.1, amplitude=0.5)
    d = measure(m, ref, 500.0, pi, noise_q=2e-4, noise_tau=0.005, seed=4)
    np.savez(tmp_path / "result.npz", t=d["t"], q=d["q"], qd=d["qd"], tau=d["tau"], y=np.zeros(3))
    rc = main(["identify", "pelican", str(tmp_path), "--no-figures", "--out", str(tmp_path / "o")])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((tmp_path / "o" / "theta.json").read_text())
    assert doc["data"]["estimated"] == ["qdd"] and doc["data"]["filter"]["cutoff_hz"] == 2.0
    got = np.array([p["value"] for p in doc["parameters"]][: m.n_theta])
    th = m.base_parameters(pi)
    big = np.abs(th) > 0.05 * np.abs(th).max()
    assert np.max(np.abs(got[big] - th[big]) / np.abs(th[big])) < 0.05


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    from servogen.model.generate import generate
    from servogen.robots import from_toml_text

    robot = from_toml_text(PLANAR_SLIDER)
    out = tmp_path_factory.mktemp("identify_slider_cli") / robot.name
    generate(robot, out)
    return out


def test_excite_then_identify_a_prismatic_arm(slider, tmp_path, capsys):
    traj = tmp_path / "traj.toml"
    assert main(["excite", str(slider), "--duration", "6", "--harmonics", "3", "--starts", "1",
                 "--out", str(traj)]) == 0
    line = capsys.readouterr().out
    assert "condition number" in line
    doc = tomllib.loads(traj.read_text())
    assert doc["reference"]["kind"] == "fourier" and len(doc["reference"]["a"]) == 2
    m = servogen.load(slider)
    from servogen.identify import read_reference

    ref = read_reference(traj)
    t = np.linspace(0, ref.duration, 20001)
    q, qd, _ = ref(t)
    assert np.abs(q[:, 1]).max() <= 0.2 + 1e-12 and np.abs(qd[:, 1]).max() <= 0.5 + 1e-12  # prismatic
    pi = random_consistent_pi(m, np.random.default_rng(9))
    cols = noise_free_columns(m, ref, 100.0, pi)
    data = _write_columns(tmp_path / "d.csv", cols)
    assert main(["identify", str(slider), str(data), "--no-figures", "--out", str(tmp_path / "o")]) == 0
    got = json.loads((tmp_path / "o" / "theta.json").read_text())["parameters"]
    th = m.base_parameters(pi)
    for k in range(m.n_theta):
        assert got[k]["value"] == pytest.approx(th[k], rel=1e-6)


# ---- bad input: one line, exit code 2 -------------------------------------------------------

def _cols(n_samples=200, seed=0):
    m = servogen.load("pelican")
    rng = np.random.default_rng(seed)
    return noise_free_columns(m, random_reference(2, rng), n_samples / 10.0, m.pi_nominal)


def test_missing_column(tmp_path, capsys):
    cols = _cols()
    del cols["tau_2"]
    p = _write_columns(tmp_path / "d.csv", cols)
    rc = main(["identify", "pelican", str(p), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "IdentificationError", "missing column tau_2")


def test_mismatched_lengths(tmp_path, capsys):
    c = _cols()
    np.savez(tmp_path / "d.npz", t=c["t"], q=np.column_stack([c["q_1"], c["q_2"]]),
             tau=np.column_stack([c["tau_1"], c["tau_2"]])[:-5])
    rc = main(["identify", "pelican", str(tmp_path / "d.npz"), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "different lengths", "tau: 196")


def test_non_finite_value(tmp_path, capsys):
    cols = _cols()
    cols["q_1"][17] = np.nan
    p = _write_columns(tmp_path / "d.csv", cols)
    rc = main(["identify", "pelican", str(p), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "q_1 is nan at sample 17")


def test_too_few_samples(tmp_path, capsys):
    cols = {k: v[:3] for k, v in _cols().items()}
    p = _write_columns(tmp_path / "d.csv", cols)
    rc = main(["identify", "pelican", str(p), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "too few samples", "6 equations for 10 parameters")


def test_rank_deficient_names_the_unexcited_parameters(tmp_path, capsys):
    cols = _cols()
    cols["q_2"][:] = 0.3                      # joint 2 never moves
    cols["qd_2"][:] = 0.0
    cols["qdd_2"][:] = 0.0
    p = _write_columns(tmp_path / "d.csv", cols)
    rc = main(["identify", "pelican", str(p), "--method", "ols", "--out", str(tmp_path / "o")])
    err = _one_line_error(capsys, rc, "rank-deficient", "not excited")
    assert "FV2" in err and "FC2" in err and "FV1" not in err


def test_solver_failure(tmp_path, capsys):
    p = _write_columns(tmp_path / "d.csv", _cols())
    rc = main(["identify", "pelican", str(p), "--mass-min", "5", "--mass-max", "1", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "SDP solver (Clarabel) failed")


@pytest.mark.parametrize("name, content, needle", [
    ("d.txt", "t,q_1\n0,0\n", "unknown data format"),
    ("d.csv", "", "empty CSV"),
    ("d.csv", "t,q_1,q_2,tau_1,tau_2\n0,1,2,3,x\n", "'x' is not a number"),
    ("d.csv", "t,q_1,q_2,tau_1,tau_2\n0,1,2,3,4\n0,1,2,3,4\n1,1,2,3,4\n", "not strictly increasing"),
])
def test_bad_files(tmp_path, capsys, name, content, needle):
    p = tmp_path / name
    p.write_text(content)
    rc = main(["identify", "pelican", str(p), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, needle)


def test_bad_options(tmp_path, capsys):
    p = _write_columns(tmp_path / "d.csv", _cols())
    rc = main(["identify", "pelican", str(p), "--friction", "viscous,stiction", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "unknown kind 'stiction'")
    rc = main(["identify", "pelican", str(p), "--mass-min", "1,2,3", "--no-figures", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "--mass-min", "one per link (2)")
    rc = main(["identify", "pelican", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "does not exist")
    rc = main(["excite", "pelican", "--duration", "10", "--base-frequency", "0.15", "--out", str(tmp_path / "t.toml")])
    _one_line_error(capsys, rc, "whole number of periods")
    rc = main(["excite", "pelican", "--qd-max", "1,2,3", "--out", str(tmp_path / "t.toml")])
    _one_line_error(capsys, rc, "--qd-max")


def test_non_uniform_sampling_without_rates(tmp_path, capsys):
    cols = _cols()
    cols["t"] = np.sort(np.random.default_rng(0).uniform(0, 10, cols["t"].size))
    del cols["qd_1"], cols["qd_2"], cols["qdd_1"], cols["qdd_2"]
    p = _write_columns(tmp_path / "d.csv", cols)
    rc = main(["identify", "pelican", str(p), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, rc, "not uniform")


def test_write_csv_layout(tmp_path):
    t = np.arange(4) * 0.1
    q = np.arange(8.0).reshape(4, 2)
    write_csv(tmp_path / "x.csv", t, q, -q, qd=q + 1)
    head = (tmp_path / "x.csv").read_text().splitlines()[0]
    assert head == "t,q_1,q_2,qd_1,qd_2,tau_1,tau_2"


@pytest.mark.slow
def test_puma_round_trip_through_generate(tmp_path, capsys):
    """PUMA 560: noisy data from an optimised excitation, SDP, identified.toml, generate,
    and the regenerated model predicts the identified torques."""
    m = servogen.load("puma560")
    from servogen.identify.excitation import design_excitation

    exc = design_excitation(m, starts=1)
    pi = random_consistent_pi(m, np.random.default_rng(1))
    d = measure(m, exc.reference, 200.0, pi, noise_q=1e-4, noise_tau=0.002, seed=2)
    write_csv(tmp_path / "d.csv", d["t"], d["q"], d["tau"])
    out = tmp_path / "o"
    assert main(["identify", "puma560", str(tmp_path / "d.csv"), "--cutoff", "4", "--no-figures",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "theta.json").read_text())
    assert doc["consistency"]["mass_matrix"]["positive_definite_share"] == 1.0
    assert doc["consistency"]["pseudo_inertia"]["non_psd_links"] == []
    assert main(["generate", str(out / "identified.toml"), "--out", str(tmp_path / "gen")]) == 0
    capsys.readouterr()
    m2 = servogen.load(tmp_path / "gen" / "puma560_identified", backend="casadi")
    got = {p["name"]: p["value"] for p in doc["parameters"]}
    theta = np.array([got[nm] for nm in m.theta_names])
    np.testing.assert_allclose(m2.theta_nominal, theta, rtol=0, atol=1e-9 * np.abs(theta).max())
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, qd, qdd = rng.normal(size=(3, 6))
        np.testing.assert_allclose(m2.regressor(q, qd, qdd) @ m2.theta_nominal, m.regressor(q, qd, qdd) @ theta,
                                   rtol=0, atol=1e-8)


def test_parquet_input(planar_data, tmp_path, capsys):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    m, pi, train, _ = planar_data
    cols = np.genfromtxt(train, delimiter=",", names=True)
    table = pa.table({k: cols[k] for k in cols.dtype.names})
    pq.write_table(table, tmp_path / "d.parquet")
    assert main(["identify", "a465_planar", str(tmp_path / "d.parquet"), "--method", "ols", "--no-figures",
                 "--out", str(tmp_path / "o")]) == 0
    got = json.loads((tmp_path / "o" / "theta.json").read_text())["parameters"]
    assert got[0]["value"] == pytest.approx(m.base_parameters(pi)[0], rel=1e-9)


def test_chain_description_round_trips_through_the_toml_writer():
    """identified.toml of a URDF model holds a [chain] table: the writer's nested tables
    read back into the same chain."""
    from dataclasses import asdict

    from servogen.identify.tomlwrite import dumps
    from servogen.robots import from_dict, preset
    from servogen.robots.description import chain_from_description

    chain = chain_from_description(preset("puma560"))
    d = json.loads(json.dumps({"chain": asdict(chain)}))
    back = tomllib.loads(dumps(d, "a header\nline 2"))
    assert back == d
    assert from_dict(back) == chain


def test_chain_model_identified_description_generates(tmp_path, capsys):
    """A model generated from a chain (as from a URDF): identified.toml is a [chain]
    description, and generating it reproduces the identified base parameters."""
    from arms import PLANAR_2

    from servogen.model.generate import generate
    from servogen.robots import from_toml_text
    from servogen.robots.description import chain_from_description

    chain = chain_from_description(from_toml_text(PLANAR_2))
    generate(chain, tmp_path / "arm")
    m = servogen.load(tmp_path / "arm", backend="casadi")
    pi = random_consistent_pi(m, np.random.default_rng(4))
    cols = noise_free_columns(m, random_reference(2, np.random.default_rng(5)), 100.0, pi)
    data = _write_columns(tmp_path / "d.csv", cols)
    assert main(["identify", str(tmp_path / "arm"), str(data), "--no-figures", "--out", str(tmp_path / "o")]) == 0
    desc = tomllib.loads((tmp_path / "o" / "identified.toml").read_text())
    assert set(desc) == {"chain"} and desc["chain"]["name"] == "arm_identified"
    assert main(["generate", str(tmp_path / "o" / "identified.toml"), "--out", str(tmp_path / "gen")]) == 0
    capsys.readouterr()
    m2 = servogen.load(tmp_path / "gen" / "arm_identified", backend="casadi")
    np.testing.assert_allclose(m2.theta_nominal, m.base_parameters(pi), rtol=1e-6, atol=1e-12)
