"""Sweeps: the spec and its errors, the expansion, rows against `servogen simulate`, the
package API (servogen.sweep). Cluster-against-cluster and kill-and-resume are in
test_sweep_cluster.py."""

from __future__ import annotations

import json
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from servogen.cli import main
from servogen.errors import SchedulerError, SweepSpecError
from servogen.sweep import expand as E
from servogen.sweep import spec as S
from servogen.sweep.results import TIMING

ROOT = Path(__file__).resolve().parents[1]

SMALL = """
name = "small"
base = "paper-circle"
[set]
duration = 1.0
[[axis]]
key = "law"
values = ["adaptive", "nonadaptive"]
[[axis]]
key = "camera.phi_deg"
values = [0.0, 45.0]
"""


def _write(tmp_path, text, name="spec.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


# ---------------------------------------------------------------- spec
def test_packaged_sweeps_load_and_expand():
    assert set(S.list_sweeps()) >= {"paper-gamma", "paper-misalignment", "paper-robustness"}
    g = E.expand(S.load_sweep("paper-gamma"))
    assert len(g) == 24
    assert {p.values["gains.Gamma"] for p in g} == {10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0}
    assert g[6].scenario["gains"]["Gamma"] == 30.0 and g[6].scenario["elbow"] == "up"
    assert g[6].scenario["camera"]["phi_deg"] == 0.0 and g[7].scenario["camera"]["phi_deg"] == 45.0
    r = E.expand(S.load_sweep("paper-robustness"))
    assert len(r) >= 500


def test_json_schema_file_is_current():
    committed = (ROOT / "docs" / "schemas" / "sweep.schema.json").read_text()
    assert json.loads(committed) == S.json_schema()


@pytest.mark.parametrize("text,match", [
    (SMALL + "\nbogus = 1\n", r"bogus.*unknown key"),
    (SMALL.replace('key = "law"', 'key = "law"\nstep = 2'), r"axis 1 \('law'\) step: unknown key"),
    (SMALL.replace('values = ["adaptive", "nonadaptive"]', "values = []"),
     r"axis 1 \('law'\).*empty"),
    ('name = "x"\nbase = "paper-circle"\naxis = []\n', r"axis.*at least 1"),
    ('name = "x"\nbase = "paper-circle"\n', r"axis: is required"),
    (SMALL.replace('values = ["adaptive", "nonadaptive"]', "uniform = [2.0, 1.0]"),
     r"axis 1 \('law'\).*lo < hi"),
    (SMALL.replace('values = [0.0, 45.0]', "uniform = [0.0, 45.0]"), r"need samples"),
])
def test_bad_spec_is_one_error(tmp_path, text, match):
    with pytest.raises(SweepSpecError, match=match):
        S.load_sweep(_write(tmp_path, text))


@pytest.mark.parametrize("old,new,match", [
    ('key = "camera.phi_deg"', 'key = "camera.phii_deg"',
     r"axis 'camera.phii_deg', value 0.0: unknown key 'phii_deg' in \[camera\]"),
    ('values = ["adaptive", "nonadaptive"]', 'values = ["adaptive", "pid"]',
     r"axis 'law', value 'pid': law = 'pid' is invalid: input should be 'adaptive' or"),
    ('values = [0.0, 45.0]', 'values = [0.0, "a lot"]',
     r"axis 'camera.phi_deg', value 'a lot': .*phi_deg"),
])
def test_bad_key_or_value_names_axis_and_value(tmp_path, old, new, match):
    spec = S.load_sweep(_write(tmp_path, SMALL.replace(old, new)))
    with pytest.raises(SweepSpecError, match=match):
        E.expand(spec)


def test_cli_bad_specs_exit_2_with_one_line(tmp_path, capsys):
    bad = _write(tmp_path, SMALL.replace('values = [0.0, 45.0]', "values = []"))
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "SweepSpecError" in err and "empty" in err
    assert main(["sweep", "no-such-sweep"]) == 2
    assert "no sweep 'no-such-sweep'" in capsys.readouterr().err


def test_cli_bad_value_found_before_running_exit_2(tmp_path, capsys):
    """A value the scenario rejects (Gamma = -1) is found when expanding; one that only the
    run's set-up rejects (|phi - phi'| >= pi/2) by the check on the workers. Neither runs."""
    cases = [(SMALL.replace('key = "law"', 'key = "gains.Gamma"').replace(
                 '["adaptive", "nonadaptive"]', "[100.0, -1.0]"),
              ("axis 'gains.Gamma', value -1.0", "Gamma = -1.0", "greater than 0")),
             (SMALL.replace('key = "law"', 'key = "camera_nominal.phi_offset"').replace(
                 '["adaptive", "nonadaptive"]', "[0.0, 2.0]"),
              ("camera_nominal.phi_offset = 2.0", "CameraMisalignmentError"))]
    for i, (text, parts) in enumerate(cases):
        out = tmp_path / f"o{i}"
        spec = _write(tmp_path, text, f"s{i}.toml")
        assert main(["sweep", str(spec), "--out", str(out), "--workers", "1",
                     "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        for part in parts:
            assert part in err, (part, err)
        assert not list(out.glob("runs.parquet/part-*"))


def test_unreachable_scheduler_is_a_clear_error_within_seconds(tmp_path, capsys):
    f = _write(tmp_path, SMALL)
    t0 = time.monotonic()
    assert main(["sweep", str(f), "--scheduler", "tcp://127.0.0.1:9", "--out",
                 str(tmp_path / "o")]) == 2
    assert time.monotonic() - t0 < 15
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "SchedulerError" in err and "127.0.0.1:9" in err
    from servogen.sweep.cluster import connect

    with pytest.raises(SchedulerError), connect("tcp://127.0.0.1:9", timeout=1.0):
        pass


# ---------------------------------------------------------------- expansion
def test_random_axes_latin_hypercube_deterministic_and_stratified(tmp_path):
    text = """
name = "r"
base = "paper-circle"
samples = 40
seed = 7
[[axis]]
key = "elbow"
values = ["down", "up"]
[[axis]]
key = "measurement.noise_px"
uniform = [0.0, 1.0]
[[axis]]
key = "measurement.frame_rate"
loguniform = [30.0, 1000.0]
[[axis]]
key = "law"
choice = ["adaptive", "nonadaptive"]
"""
    spec = S.load_sweep(_write(tmp_path, text))
    runs = E.expand(spec)
    assert len(runs) == 2 * 40 and [p.run for p in runs] == list(range(80))
    again = E.expand(S.load_sweep(_write(tmp_path, text, "b.toml")))
    assert [p.values for p in runs] == [p.values for p in again]
    other = E.expand(S.load_sweep(_write(tmp_path, text.replace("seed = 7", "seed = 8"), "c.toml")))
    assert [p.values for p in runs] != [p.values for p in other]
    draws = [p.values for p in runs if p.values["elbow"] == "down"]
    # the same draws are crossed with every grid point
    assert draws == [{**p.values, "elbow": "down"} for p in runs if p.values["elbow"] == "up"]
    noise = np.array([d["measurement.noise_px"] for d in draws])
    # Latin hypercube: exactly one draw in each of the 40 strata of each axis
    assert sorted(np.floor(noise * 40).astype(int)) == list(range(40))
    fr = np.array([d["measurement.frame_rate"] for d in draws])
    u = (np.log(fr) - np.log(30.0)) / (np.log(1000.0) - np.log(30.0))
    assert sorted(np.floor(u * 40).astype(int)) == list(range(40))
    laws = [d["law"] for d in draws]
    assert laws.count("adaptive") == laws.count("nonadaptive") == 20
    assert runs[3].scenario["measurement"]["noise_px"] == runs[3].values["measurement.noise_px"]


def test_set_accepts_quoted_and_table_dotted_keys(tmp_path):
    a = SMALL.replace("duration = 1.0", 'duration = 1.0\n"measurement.noise_px" = 0.2')
    b = SMALL.replace("duration = 1.0", "duration = 1.0\nmeasurement.noise_px = 0.2")
    for i, t in enumerate((a, b)):
        runs = E.expand(S.load_sweep(_write(tmp_path, t, f"{i}.toml")))
        assert runs[0].scenario["measurement"]["noise_px"] == 0.2
        assert runs[0].scenario["duration"] == 1.0
        assert runs[0].scenario["measurement"]["quantize"] is False  # the base's table kept


# ---------------------------------------------------------------- runs
def test_sweep_row_equals_servogen_simulate(tmp_path, client, capsys):
    import servogen

    df = servogen.sweep(S.parse_sweep(tomllib.loads(SMALL)), client=client)
    assert list(df["run"]) == [0, 1, 2, 3] and (df["status"] == "ok").all()
    import servogen.sweep.spec  # importing the package keeps servogen.sweep callable

    assert callable(servogen.sweep)
    row = df[(df["law"] == "nonadaptive") & (df["camera.phi_deg"] == 45.0)].iloc[0]
    out = tmp_path / "sim"
    assert main(["simulate", "paper-circle", "--phi", "45", "--law", "nonadaptive",
                 "--duration", "1", "--no-figures",
                 "--no-progress", "--out", str(out)]) == 0
    m = json.loads((out / "summary.json").read_text())["metrics"]
    for key in ("tracking_max_px", "tracking_rms_px", "observation_max_px"):
        assert row[f"{key}_u"] == m[key][0] and row[f"{key}_v"] == m[key][1], key
    assert [row["peak_torque_Nm_1"], row["peak_torque_Nm_2"]] == m["peak_torque_Nm"]
    names = json.loads((out / "summary.json").read_text())["meta"]["theta_names"]
    assert [row[f"theta_hat_final_{n}"] for n in names] == m["theta_hat_final"]
    assert row["n_samples"] == m["n_samples"] == 1001
    assert row["tracking_worst_px"] == max(m["tracking_max_px"])
    # and the other three points differ from it
    assert df["tracking_worst_px"].nunique() == 4


def test_failed_runs_are_rows_and_the_sweep_goes_on(tmp_path, client):
    text = """
name = "fail"
base = "paper-circle"
[set]
duration = 1.0
"camera.phi_deg" = 45.0
[[axis]]
key = "gains.Gamma"
values = [10.0, 100.0]
[[axis]]
key = "elbow"
values = ["up"]
"""
    out = tmp_path / "o"
    from servogen.sweep.run import sweep

    df = sweep(_write(tmp_path, text), client=client, out=out, figures=True)
    # Gamma = 10 at 45 deg blows up within one sample: the plant state turns NaN before the
    # image leaves y_bound, which the simulator reports as "non-finite" (docs/runtime.md)
    assert list(df["status"]) == ["non-finite", "ok"]
    assert df["message"][0].startswith("non-finite at sample") and df["message"][1] == ""
    assert np.isnan(df["tracking_worst_px"][0]) and df["tracking_worst_px"][1] > 0
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["state"] == "finished" and doc["totals"]["non-finite"] == 1
    assert doc["totals"]["ok"] == 1 and doc["versions"]["casadi"]
    assert doc["spec"]["axis"][0]["values"] == [10.0, 100.0]
    assert (out / "figures" / "line.png").stat().st_size > 1000
    assert (out / "figures" / "line.pdf").exists()
    pd.testing.assert_frame_equal(df, pd.read_parquet(out / "runs.parquet").sort_values(
        "run").reset_index(drop=True), check_dtype=False)
    with pytest.raises(SweepSpecError, match="already holds 2 runs.*--resume"):
        sweep(_write(tmp_path, text), client=client, out=out)
    # a complete sweep resumed runs nothing and keeps its rows
    df2 = sweep(_write(tmp_path, text), client=client, out=out, resume=True)
    pd.testing.assert_frame_equal(df.drop(columns=list(TIMING)),
                                  df2.drop(columns=list(TIMING)))
    with pytest.raises(SweepSpecError, match="another experiment.*the spec changed"):
        sweep(_write(tmp_path, text.replace("10.0, 100.0", "10.0, 300.0")), client=client,
              out=out, resume=True)


def test_figures_map_and_distribution(tmp_path):
    from servogen.sweep.figures import plot_sweep

    grid = S.load_sweep("paper-gamma")
    rows = [{"run": p.run, **p.values, "status": "ok" if p.values["gains.Gamma"] > 10 else
             "diverged", "tracking_worst_px": 0.1 * p.values["gains.Gamma"] ** 0.5}
            for p in E.expand(grid)]
    df = pd.DataFrame(rows)
    paths = plot_sweep(df, grid, tmp_path / "g")
    assert sorted(p.name for p in paths) == ["map.pdf", "map.png"]
    rs = S.load_sweep("paper-robustness")
    pts = E.expand(rs)[:60]
    df = pd.DataFrame([{"run": p.run, **p.values, "status": "ok" if p.run % 7 else "diverged",
                        "tracking_worst_px": 0.3 + p.values["measurement.noise_px"]}
                       for p in pts])
    paths = plot_sweep(df, rs, tmp_path / "r")
    assert sorted(p.name for p in paths) == ["distribution.pdf", "distribution.png",
                                             "scatter.pdf", "scatter.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_base_scenario_file_relative_to_the_spec(tmp_path):
    from servogen.sim.scenarios import scenario_dir

    sub = tmp_path / "specs"
    sub.mkdir()
    text = (scenario_dir() / "paper-circle.toml").read_text().replace(
        "radius = 60.0", "radius = 50.0")
    (sub / "mine.toml").write_text(text)
    spec = S.load_sweep(_write(sub, SMALL.replace('base = "paper-circle"', 'base = "mine.toml"')))
    runs = E.expand(spec)
    assert runs[0].scenario["trajectory"]["radius"] == 50.0
    assert runs[0].source == str(sub / "mine.toml")
    missing = S.load_sweep(_write(sub, SMALL.replace('base = "paper-circle"',
                                                     'base = "nope.toml"'), "m.toml"))
    with pytest.raises(SweepSpecError, match=r"base = 'nope.toml'.*does not exist"):
        E.expand(missing)
