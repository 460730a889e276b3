"""The excitation trajectory as a scenario reference: ``[reference] kind = "fourier"`` of a
declared-law scenario (a file written by ``servogen excite``, or the coefficients inline).

The law's graph computes ``q_d`` from its ``prm`` with the CasADi form of the one Fourier
function (:func:`servogen.control.trajectories.fourier_series`); here it is checked
against the NumPy form :func:`servogen.identify.fourier.fourier_reference` at times off
the sample grid, through the compiled fused loop and the MuJoCo plant's per-sample path;
bad input is one line, exit code 2."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from identify_data import random_reference

from servogen.cli import main
from servogen.control.laws import get_law, joint
from servogen.control.trajectories import FourierSeries, fourier_series
from servogen.errors import ScenarioError
from servogen.identify.fourier import FourierReference, fourier_reference, read_reference
from servogen.identify.tomlwrite import dumps
from servogen.sim.law_loop import run_law
from servogen.sim.law_scenario import LawScenario, make_law_run

ROBOT = "pelican"


def _traj(tmp_path, n=2, seed=0, K=3, f=0.5) -> tuple:
    ref = random_reference(n, np.random.default_rng(seed), K=K, f=f, amplitude=0.4)
    path = tmp_path / "traj.toml"
    path.write_text(dumps({"reference": ref.to_dict()}, "an excitation"))
    return ref, path


def _scenario(reference, law="computed-torque", engine="servogen", duration=0.5):
    return {"robot": ROBOT, "law": law, "duration": duration, "T": 1e-3,
            "params": {"K_p": 400.0, "K_d": 40.0}, "reference": reference,
            "plant": {"engine": engine, "substeps": 2}}


def test_fourier_series_casadi_form_is_the_numpy_form():
    """The one series, two array libraries: the graph (symbolic t, f, q0, a, b) equals the
    NumPy evaluation at fine times, with its rates."""
    ref = random_reference(3, np.random.default_rng(1), K=4, f=0.3)
    t, f = ca.SX.sym("t"), ca.SX.sym("f")
    q0, a, b = ca.SX.sym("q0", 3), ca.SX.sym("a", 3, 4), ca.SX.sym("b", 3, 4)
    F = ca.Function("F", [t, f, q0, a, b], list(fourier_series(t, f, q0, a, b, lib=ca)))
    for tk in np.linspace(0.0, 7.0, 71) + 1e-4:
        got = [np.asarray(v).ravel() for v in F(tk, ref.base_frequency, ref.q0, ref.a, ref.b)]
        for g, w in zip(got, fourier_reference(tk, ref.base_frequency, ref.q0, ref.a, ref.b)):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-13)
    # the trajectory object of the law loop evaluates the same function
    fs = FourierSeries(ref.base_frequency, ref.q0, ref.a, ref.b)
    out = np.empty((3, 3))
    fs.evaluate(2.345, out)
    np.testing.assert_array_equal(out, np.array(ref(2.345)))
    np.testing.assert_array_equal(fs.initial(0.0), ref(0.0)[0])


def test_the_law_graph_reference_is_the_fourier_reference_at_fine_times(tmp_path):
    """``joint_reference`` of the law's ``prm`` (every coefficient a run-time value) gives
    ``q_d, q_d', q_d''`` of ``fourier_reference`` at times between the samples."""
    ref, path = _traj(tmp_path)
    run = make_law_run(LawScenario(_scenario({"kind": "fourier", "file": str(path)})))
    assert isinstance(run.reference, FourierSeries)
    law = get_law("computed-torque")
    lay = law.param_layout(run.model, run.params, run.reference)
    prm, P = lay.symbol("prm")
    t = ca.SX.sym("t")
    F = ca.Function("ref", [t, prm], list(joint.joint_reference(t, P)))
    for tk in np.arange(0.0, 4.0, 0.0137):
        got = [np.asarray(v).ravel() for v in F(tk, run.prm)]
        for g, w in zip(got, ref(tk)):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-13)


@pytest.mark.parametrize("engine", ["servogen", "mujoco"])
def test_fused_loop_and_mujoco_plant_follow_the_fourier_reference(tmp_path, engine):
    """The compiled fused loop (servogen's plant) and the per-sample path (MuJoCo) record
    the law's ``q_d`` (its ``aux``): the reference at every sample; computed torque with
    the exact model tracks it closely from rest at ``q_d(0)``."""
    ref, path = _traj(tmp_path, seed=2)
    run = make_law_run(LawScenario(_scenario({"kind": "fourier", "file": str(path)}, engine=engine)))
    res = run_law(run)
    assert res.status == "ok" and res.meta["path"] == ("fused" if engine == "servogen" else "per-sample")
    t = res.signals["t"]
    np.testing.assert_allclose(res.signals["ref"], ref(t)[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.signals["q"][0], ref(0.0)[0], rtol=0, atol=0)
    assert np.abs(res.signals["q"] - ref(t)[0]).max() < 1e-3


def test_file_is_relative_to_the_scenario_and_inline_coefficients_are_the_same(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    ref, path = _traj(tmp_path / "a")
    sc_path = tmp_path / "a" / "run.toml"
    sc_path.write_text(dumps(_scenario({"kind": "fourier", "file": "traj.toml"}, law="pd-gravity"), "s"))
    monkeypatch.chdir(tmp_path)                     # not the scenario's folder
    from servogen.sim.scenarios import load_scenario

    r_file = make_law_run(load_scenario(str(sc_path))).reference
    inline = dict(ref.to_dict())
    r_inline = make_law_run(LawScenario(_scenario(inline, law="pd-gravity"))).reference
    for x, y in zip((r_file.base_frequency, r_file.q0, r_file.a, r_file.b),
                    (r_inline.base_frequency, r_inline.q0, r_inline.a, r_inline.b)):
        np.testing.assert_array_equal(x, y)
    # the file servogen excite writes reads back to the same coefficients
    back = read_reference(path)
    np.testing.assert_array_equal(back.a, r_file.a)


def test_harmonics_change_the_compiled_loop(tmp_path):
    """Two references with different numbers of harmonics are different ``prm`` sizes:
    each gets its own compiled loop (no stale library read with the wrong layout)."""
    r3, p3 = _traj(tmp_path, K=3)
    (tmp_path / "k5").mkdir()
    r5, p5 = _traj(tmp_path / "k5", K=5, seed=4)
    for ref, p in ((r3, p3), (r5, p5)):
        run = make_law_run(LawScenario(_scenario({"kind": "fourier", "file": str(p)}, duration=0.2)))
        res = run_law(run)
        np.testing.assert_allclose(res.signals["ref"], ref(res.signals["t"])[0], rtol=0, atol=1e-13)


def _write(tmp_path, reference_toml: str):
    (tmp_path / "traj.toml").write_text(dumps({"reference": FourierReference(
        0.5, [0.0, 0.1], [[0.1, -0.1], [0.2, -0.2]], [[0.0, 0.0], [0.0, 0.0]], 2.0).to_dict()}, "t"))
    (tmp_path / "other.toml").write_text('[reference]\nkind = "joint_sines"\n')
    p = tmp_path / "bad.toml"
    p.write_text(f'robot = "{ROBOT}"\nlaw = "computed-torque"\nduration = 0.1\n[reference]\n{reference_toml}\n')
    return p


@pytest.mark.parametrize("reference_toml, needle", [
    ('kind = "fourier"', "needs file"),
    ('kind = "fourier"\nfile = "missing.toml"', "no such file"),
    ('kind = "fourier"\nfile = "traj.toml"\nq0 = [0.0, 0.0]', "not both"),
    ('file = "traj.toml"', 'key of kind = "fourier"'),
    ('kind = "fourier"\nfile = "other.toml"', 'kind = "fourier" table'),
    ('kind = "fourier"\nbase_frequency = 0.5\nq0 = [0.0, 0.0]\na = [[1.0, 2.0], [1.0]]\nb = [[1.0, 2.0], [1.0, 2.0]]',
     "rows of [2, 1] values"),
    ('kind = "fourier"\nbase_frequency = 0.5\nq0 = [0.0, 0.0]\na = [[1.0, 2.0], [1.0, 2.0]]\nb = [[1.0], [1.0]]',
     "must be (n, K)"),
    ('kind = "fourier"\nbase_frequency = 0.5\nq0 = [0.0]\na = [[1.0]]\nb = [[1.0]]', "1 joints"),
    ('kind = "fourier"\nbase_frequency = -0.5\nq0 = [0.0, 0.0]\na = [[1.0], [1.0]]\nb = [[1.0], [1.0]]',
     "greater than 0"),
    ('kind = "fourier"\nbase_frequency = 0.5\nq0 = [0.0, 0.0]\na = [[1.0], ["x"]]\nb = [[1.0], [1.0]]', "a[1][0]"),
])
def test_bad_fourier_reference_is_one_line(tmp_path, capsys, reference_toml, needle):
    p = _write(tmp_path, reference_toml)
    assert main(["simulate", str(p), "--no-figures", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert needle in err, err
    assert not (tmp_path / "out").exists()


def test_fourier_is_refused_by_an_image_law():
    data = {"robot": "a465_planar", "law": "kelly-1996",
            "reference": {"kind": "fourier", "base_frequency": 0.5, "q0": [0.0, 0.0], "a": [[0.1], [0.1]],
                          "b": [[0.0], [0.0]]}}
    with pytest.raises(ScenarioError, match="image point"):
        make_law_run(LawScenario(data))


def test_slotine_li_starts_from_given_parameters():
    """``theta_hat0`` (e.g. identified parameters) is the adaptive law's first estimate, in
    its state and its ``prm``; a wrong count is one line naming the base parameters."""
    from servogen.errors import GainsError

    data = {"robot": ROBOT, "law": "slotine-li", "duration": 0.01,
            "reference": {"kind": "joint_sines", "offset": [0.1, 0.2]}}
    run0 = make_law_run(LawScenario(data))
    th = np.asarray(run0.model.theta_nominal) * 0.9 + 0.01
    run = make_law_run(LawScenario(dict(data, params={"theta_hat0": th.tolist()})))
    np.testing.assert_array_equal(run.initial()[0], th)
    lay = get_law("slotine-li").param_layout(run.model, run.params, run.reference)
    np.testing.assert_array_equal(lay.unpack(run.prm)["theta_hat0"], th)
    np.testing.assert_allclose(run0.initial()[0], 0.5 * np.asarray(run0.model.theta_nominal))
    with pytest.raises(GainsError, match="theta_hat0 has 2 values; give one per base parameter"):
        make_law_run(LawScenario(dict(data, params={"theta_hat0": [1.0, 2.0]})))
