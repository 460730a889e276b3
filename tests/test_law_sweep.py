"""Sweeps of declared-law scenarios (servogen.sweep.runners.LawRunner): rows equal single
`servogen simulate` runs of the same points, for a joint-space law (slotine-li on the
Pelican) and for kelly-1996; axes over the law's parameters, reference, plant and camera;
a bad key or value is one line and exit 2 before anything compiles; a diverged run is a
row; the packaged law sweeps expand to one library each."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pandas as pd
import pytest
import test_law_plugin

from servogen.cli import main
from servogen.errors import SweepSpecError
from servogen.sim.law_loop import run_law, run_law_per_sample
from servogen.sim.law_scenario import LawScenario, make_law_run
from servogen.sim.scenarios import load_scenario
from servogen.sweep import expand as E
from servogen.sweep import spec as S
from servogen.sweep.execute import library_key
from servogen.sweep.results import TIMING

plugin_law = test_law_plugin.user_law  # the fixture: a law in a temporary package

PELICAN_SL = """
name = "pelican-sl"
robot = "pelican"
law = "slotine-li"
duration = 1.0
T = 0.001
settle = 0.5
[params]
Lambda = 10.0
K_D = [20.0, 5.0]
Gamma = 5.0
[reference]
kind = "joint_sines"
offset = [0.3, 1.2]
amplitude = [0.2, 0.1]
frequency = [0.5, 0.7]
[plant]
substeps = 4
pi_scale = 1.2
"""

JOINT_SWEEP = """
name = "sl-two"
base = "pelican-sl.toml"
[set]
"reference.amplitude" = [0.25, 0.1]
"plant.noise_q" = 1e-4
"plant.torque_limits" = [15.0, 15.0]
[[axis]]
key = "params.Lambda"
values = [10.0, [20.0, 5.0]]
"""

KELLY_SWEEP = """
name = "kelly-two"
base = "a465-kelly-1996"
[set]
duration = 2.0
settle = 1.0
"params.K_v" = 5.0
[[axis]]
key = "camera.phi"
values = [0.0, 0.2]
"""


def _write(folder, text, name="spec.toml"):
    f = folder / name
    f.write_text(text)
    return f


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


def _toml(data):
    """A scenario's tables as TOML (scalars, lists and one level of tables)."""
    val = lambda v: json.dumps(v) if not isinstance(v, float) else repr(v)
    lines = [f"{k} = {val(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += [f"[{k}]", *(f"{kk} = {val(vv)}" for kk, vv in v.items())]
    return "\n".join(lines) + "\n"


def _simulate_point(tmp_path, point, i):
    """``servogen simulate`` of a sweep point's scenario, written as its own file: the
    ``summary.json``."""
    sc = tmp_path / f"point{i}.toml"
    sc.write_text(_toml(point.scenario))
    assert tomllib.loads(sc.read_text()) == point.scenario
    out = tmp_path / f"sim{i}"
    assert main(["simulate", str(sc), "--no-figures", "--out", str(out)]) in (0, 1)
    return json.loads((out / "summary.json").read_text())


def _same(a, b):
    return (a is None and (b is None or (isinstance(b, float) and math.isnan(b)))) or a == b


# ---------------------------------------------------------------- runs against simulate
def test_joint_law_sweep_rows_equal_simulate(tmp_path, client):
    import servogen

    _write(tmp_path, PELICAN_SL, "pelican-sl.toml")
    spec = S.load_sweep(_write(tmp_path, JOINT_SWEEP))
    points = E.expand(spec)
    assert points[1].scenario["params"]["Lambda"] == [20.0, 5.0]
    assert points[0].scenario["reference"]["amplitude"] == [0.25, 0.1]
    assert library_key(points[0]) == library_key(points[1])  # gains are prm: one library
    df = servogen.sweep(spec, client=client, out=tmp_path / "o", figures=True)
    assert list(df["run"]) == [0, 1] and (df["status"] == "ok").all(), df["message"]
    assert list(df["params.Lambda"]) == ["10.0", "[20.0, 5.0]"]  # a mixed axis: JSON text
    theta = [c for c in df.columns if c.startswith("theta_hat_final_")]
    names = servogen.load("pelican", backend="casadi").theta_names  # its base parameters
    assert theta == [f"theta_hat_final_{n}" for n in names]
    for i, p in enumerate(points):
        s = _simulate_point(tmp_path, p, i)
        m, row = s["metrics"], df.iloc[i]
        assert m["n_samples"] == row["n_samples"] == 1000
        for key in ("joint_error_max", "joint_error_rms"):
            assert [row[f"{key}_{j + 1}"] for j in range(2)] == m[key], key
        assert row["joint_error_worst"] == max(m["joint_error_max"])
        assert [row["peak_torque_1"], row["peak_torque_2"]] == m["peak_torque"]
        assert row["saturated_fraction"] == m["saturated_fraction"]
        assert [row[c] for c in theta] == m["state_final"]  # theta_hat at the end, by name
        assert [c.removeprefix("theta_hat_final_") for c in theta] == s["meta"]["theta_names"]
    assert df["joint_error_worst"].nunique() == 2
    assert (df["saturated_fraction"] > 0).all() and df["peak_torque_1"].max() == 15.0
    assert (tmp_path / "o" / "figures" / "line.png").stat().st_size > 1000


def test_kelly_sweep_over_the_true_camera_equals_simulate(tmp_path, client):
    import servogen

    spec = S.parse_sweep(tomllib.loads(KELLY_SWEEP))
    points = E.expand(spec)
    assert points[1].scenario["camera"] == {"phi": 0.2}
    assert library_key(points[0]) == library_key(points[1])  # the camera is a plant input
    df = servogen.sweep(spec, client=client)
    assert (df["status"] == "ok").all(), df["message"]
    assert "tracking_worst_px" not in df and "joint_error_worst" not in df
    for i, p in enumerate(points):
        m, row = _simulate_point(tmp_path, p, i)["metrics"], df.iloc[i]
        for key in ("image_error_max_px", "image_error_rms_px"):
            assert [row[f"{key}_u"], row[f"{key}_v"]] == m[key], key
        assert row["image_error_worst_px"] == max(m["image_error_max_px"])
        assert [row["peak_torque_1"], row["peak_torque_2"]] == m["peak_torque"]
        assert row["n_samples"] == m["n_samples"] == 2000
    # the rotated camera moves the target and the start in the plane: another run
    assert df["image_error_worst_px"].nunique() == 2


def test_a_diverged_law_run_is_a_row_with_its_metrics_so_far(tmp_path, client):
    """pd-gravity with K_d far beyond the sampling limit (T K_d / H_ii >> 2) blows up within
    a few samples: the joint error passes q_error_bound (100 rad) before the state turns
    non-finite, as the paper's runs pass y_bound."""
    from servogen.sweep.run import sweep

    text = """
name = "pd-diverge"
base = "pelican-pd-gravity"
[set]
duration = 1.0
settle = 0.5
[[axis]]
key = "params.K_d"
values = [[7.0, 3.0], 5000.0]
"""
    df = sweep(_write(tmp_path, text), client=client, out=tmp_path / "o", figures=True)
    assert list(df["status"]) == ["ok", "diverged"]
    bad = df.iloc[1]
    assert bad["message"].startswith("diverged at sample 3 (t = 0.0030 s): joint error")
    assert bad["n_samples"] == 3 and np.isnan(bad["joint_error_worst"])
    assert bad["peak_torque_2"] > 1e6  # the peak so far
    doc = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert doc["totals"]["diverged"] == 1 and doc["totals"]["ok"] == 1


def test_the_law_loops_agree_on_divergence():
    base = load_scenario("pelican-pd-gravity")
    data = dict(base.data, duration=1.0, params={"K_p": 30.0, "K_d": 5000.0})
    run = make_law_run(LawScenario(data, base.source))
    a, b, c = run_law(run), run_law(run, compile=False), run_law_per_sample(run)
    assert a.status == b.status == c.status == "diverged"
    assert len(a.signals["t"]) == len(b.signals["t"]) == len(c.signals["t"]) == 3
    assert a.message.startswith("diverged at sample 3") and c.message.startswith(
        "diverged at sample 3")
    # an image law beyond y_bound: its true image leaves the bound at the first sample
    k = load_scenario("a465-kelly-1996")
    r = run_law(make_law_run(LawScenario(dict(k.data, duration=0.01, y_bound=50.0), k.source)))
    assert r.status == "diverged" and "more than 50 px from the image centre" in r.message


# ---------------------------------------------------------------- bad keys and values
@pytest.mark.parametrize("key,values,parts", [
    ("params.Lambdaa", "[5.0]", ("axis 'params.Lambdaa', value 5.0", "[params] of law "
                                 "'slotine-li'", "unknown key 'Lambdaa'")),
    ("params.K_D", "[10.0, -1.0]", ("axis 'params.K_D', value -1.0", "K_D", "greater than 0")),
    ("reference.amplitud", "[0.1]", ("axis 'reference.amplitud'", "unknown key 'amplitud'")),
    ("plant.pi_scale", "[1.0, 0.0]", ("axis 'plant.pi_scale', value 0.0", "pi_scale")),
    ("gains.Gamma", "[1.0]", ("axis 'gains.Gamma'", "unknown key 'gains'")),
    ("duration", "[-1.0]", ("axis 'duration', value -1.0", "greater than 0")),
])
def test_cli_unknown_or_bad_law_key_is_one_line_exit_2(tmp_path, capsys, key, values, parts):
    text = f'name = "bad"\nbase = "puma560-slotine-li"\n[[axis]]\nkey = "{key}"\nvalues = {values}\n'
    out = tmp_path / "o"
    assert main(["sweep", str(_write(tmp_path, text)), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for part in parts:
        assert part in err, (part, err)
    assert not out.exists()  # refused while expanding: no cluster, no folder, no compile


def test_kelly_camera_keys_are_checked(tmp_path):
    for key, value, part in (("camera.phii", 0.1, "unknown key 'phii' in [camera]; the "
                                                  "camera's keys are alpha, focal"),
                             ("camera.o3", 0.001, "[camera] camera o3 = 0.001 must be > focal")):
        text = (f'name = "c"\nbase = "a465-kelly-1996"\n[[axis]]\nkey = "{key}"\n'
                f"values = [{value}]\n")
        with pytest.raises(SweepSpecError) as e:
            E.expand(S.load_sweep(_write(tmp_path, text)))
        assert f"axis '{key}', value {value}: {part}" in str(e.value), str(e.value)


def test_a_per_joint_list_of_the_wrong_length_stops_at_the_check(tmp_path, capsys, monkeypatch):
    """Only the robot knows its joints: the check on the workers (make_law_run, the model
    loaded without compiling) names the run, before any library is built."""
    build = tmp_path / "build"
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(build))
    text = ('name = "len"\nbase = "pelican-pd-gravity"\n[[axis]]\nkey = "params.K_p"\n'
            "values = [[30.0, 30.0], [1.0, 2.0, 3.0]]\n")
    out = tmp_path / "o"
    assert main(["sweep", str(_write(tmp_path, text)), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "run 1 (params.K_p = [1.0, 2.0, 3.0])" in err and "K_p has 3 values" in err, err
    assert not list(out.glob("runs.parquet/part-*"))
    assert not (build / "sweep" / "laws").exists()  # nothing compiled


def test_an_axis_may_not_switch_the_kind_of_scenario(tmp_path):
    """A sweep's rows are of one kind: the paper's law on a declared law's base is refused
    (by the law's parameters here; a base that met them would be refused as a switch)."""
    text = ('name = "k"\nbase = "pelican-pd-gravity"\n[[axis]]\nkey = "law"\n'
            'values = ["arteaga-adaptive"]\n')
    with pytest.raises(SweepSpecError, match=r"axis 'law', value 'arteaga-adaptive': "):
        E.expand(S.load_sweep(_write(tmp_path, text)))
    text = text.replace("pelican-pd-gravity", "paper-circle").replace("arteaga-adaptive",
                                                                       "slotine-li")
    with pytest.raises(SweepSpecError, match=r"axis 'law', value 'slotine-li': law = "):
        E.expand(S.load_sweep(_write(tmp_path, text)))


# ---------------------------------------------------------------- packaged, figures
def test_packaged_law_sweeps_expand_to_one_library_each():
    assert {"kelly-camera-rotation", "puma560-slotine-li-gains"} <= set(S.list_sweeps())
    k = E.expand(S.load_sweep("kelly-camera-rotation"))
    assert len(k) == 52
    assert sorted({p.values["params.phi_nominal"] for p in k}) == [
        round(-1.5 + 0.25 * i, 2) for i in range(13)]
    assert len({library_key(p) for p in k}) == 1
    s = E.expand(S.load_sweep("puma560-slotine-li-gains"))
    assert len(s) == 6 and s[5].scenario["params"]["Gamma"] == 8.0
    assert s[5].scenario["params"]["K_D"] == [200.0, 200.0, 150.0, 90.0, 90.0, 90.0]  # the base's
    assert len({library_key(p) for p in s}) == 1


def test_figures_plot_the_law_rows_metric(tmp_path):
    from servogen.sweep.figures import plot_sweep

    spec = S.load_sweep("kelly-camera-rotation")
    df = pd.DataFrame([{"run": p.run, **p.values,
                        "status": "ok" if abs(p.values["params.phi_nominal"]) < 1.4 else "diverged",
                        "image_error_worst_px": 0.01 + abs(p.values["params.phi_nominal"])}
                       for p in E.expand(spec)])
    assert sorted(p.name for p in plot_sweep(df, spec, tmp_path / "k")) == ["map.pdf", "map.png"]
    spec = S.load_sweep("puma560-slotine-li-gains")
    df = pd.DataFrame([{"run": p.run, **p.values, "status": "ok", "joint_error_worst": 1e-3}
                       for p in E.expand(spec)])
    assert sorted(p.name for p in plot_sweep(df, spec, tmp_path / "s")) == ["map.pdf", "map.png"]


@pytest.mark.slow
def test_packaged_slotine_li_gains_sweep_tracks(tmp_path):
    """The packaged joint-space sweep, whole: every run tracks within 10 mrad after 2.5 s
    (measured: 1.3-3.6 mrad) and moves theta_hat."""
    from servogen.sweep.run import sweep

    df = sweep("puma560-slotine-li-gains", workers=2, out=tmp_path / "o", figures=True)
    assert len(df) == 6 and (df["status"] == "ok").all(), df["message"]
    assert df["joint_error_worst"].max() < 1e-2
    th0 = 0.5 * np.asarray(_theta_nominal())  # theta_hat(0) = 0.5 theta
    th = df[[c for c in df.columns if c.startswith("theta_hat_final_")]].to_numpy()
    assert th.shape == (6, len(th0)) and np.all(np.abs(th - th0).max(axis=1) > 1e-3)
    assert (tmp_path / "o" / "figures" / "map.png").is_file()
    again = sweep("puma560-slotine-li-gains", workers=1)
    pd.testing.assert_frame_equal(df.drop(columns=list(TIMING)), again.drop(columns=list(TIMING)))


def _theta_nominal():
    import servogen

    return servogen.load("puma560_motors", backend="casadi").theta_nominal


def test_a_laws_graph_is_built_once_for_every_value_of_its_gains():
    import servogen
    from servogen.control.laws import get_law
    from servogen.control.trajectories import JointSines
    from servogen.sim.law_loop import step_graph

    model = servogen.load("pelican")
    law = get_law("slotine-li")
    ref = JointSines(offset=[0.3, 1.2], amplitude=0.1, frequency=0.5)
    a = step_graph(law, model, law.parameters(model, Lambda=10.0, Gamma=5.0), ref)
    b = step_graph(law, model, law.parameters(model, Lambda=20.0, Gamma=1.0), ref)
    assert a is b  # the gains are prm
    c = step_graph(law, model, law.parameters(model, Lambda=10.0, theta_L=-100.0), ref)
    assert c is not a  # another structure of the parameters: its own graph
    other = get_law("pd-gravity")
    assert step_graph(other, model, other.parameters(model), ref) is not a


def test_a_plugin_law_sweeps_without_changing_servogen(plugin_law, tmp_path):
    """The user's law of tests/test_law_plugin.py (an entry point in a temporary package)
    in a two-run sweep over its own gain, on an in-process Dask worker (the temporary
    package is on this process's path only)."""
    from distributed import Client, LocalCluster

    from servogen.sweep.run import sweep

    (tmp_path / "mine.toml").write_text(
        'robot = "pelican"\nlaw = "my-pd"\nduration = 2.0\nsettle = 1.5\nq0 = [0.0, 0.0]\n'
        '[params]\nK_p = 30.0\nK_d = [7.0, 3.0]\n'
        '[reference]\nkind = "joint_sines"\noffset = [0.5, 1.0]\namplitude = 0.0\n')
    spec = _write(tmp_path, 'name = "mine"\nbase = "mine.toml"\n[[axis]]\nkey = "params.K_p"\n'
                            "values = [30.0, 60.0]\n")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        df = sweep(spec, client=c)
    assert (df["status"] == "ok").all(), df["message"]
    assert df["joint_error_worst"].max() < 1e-2 and df["joint_error_worst"].nunique() == 2
    with pytest.raises(SweepSpecError, match=r"axis 'params.K_i', value 1.0: \[params\] of law "
                                             r"'my-pd': unknown key 'K_i'"):
        E.expand(S.load_sweep(_write(tmp_path, 'name = "m"\nbase = "mine.toml"\n[[axis]]\n'
                                               'key = "params.K_i"\nvalues = [1.0]\n', "b.toml")))
