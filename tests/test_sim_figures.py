"""The figures of a Result (issue 21, item 6): what each shows, checked on its structure
(axes, lines, labels, titles), and the decimation that keeps drawing fast."""

import numpy as np
import pytest

from servogen.sim.figures import COST, FIGURES, MAX_POINTS, decimate, plot_result, share_out
from servogen.sim.result import Result


def _result(n=40001, T=1e-3, phi=45.0, phi_nominal=45.0, nominal=(1.0,) * 6, settle=15.0):
    """A 40 s run: a transient of a few px, then 0.3 px of steady error."""
    t = np.arange(n) * T
    yd = np.stack([265 + 60 * np.sin(0.2 * t), 185 - 60 * np.cos(0.2 * t)], axis=1)
    err = np.exp(-2 * t)[:, None] * [3.0, -2.5] + 0.3 * np.sin(7 * t)[:, None]
    th = np.ones((n, 6)) * np.asarray(nominal) + 0.1
    sig = {"t": t, "q": np.zeros((n, 2)), "qd": np.zeros((n, 2)), "y": yd + err, "y_d": yd,
           "y_hat": yd + 0.4 * err, "tau": np.ones((n, 2)) * [1.0, -2.0], "theta_hat": th,
           "sigma": np.zeros((n, 2)), "zeta_1": np.ones(n)}
    L = [0.05 * abs(v) if v else -5.0 for v in nominal]
    U = [5.0 * abs(v) if v else 5.0 for v in nominal]
    meta = {"duration": float(t[-1]), "settle": settle,
            "bounds": {"L": L, "U": U, "l": L, "m": L, "M": U, "u": U},
            "scenario": {"name": "synthetic"}, "law": "adaptive", "phi_deg": phi,
            "phi_nominal_deg": phi_nominal, "theta_nominal": list(nominal),
            "theta_names": [f"p{i}" for i in range(6)]}
    return Result(sig, meta)


@pytest.fixture(scope="module")
def figs():
    return plot_result(_result(phi_nominal=45.0 - np.degrees(0.5)))


def _texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else []


def _settle_lines(ax, ts=15.0):
    return [ln for ln in ax.get_lines() if np.allclose(ln.get_xdata(), ts)
            and ln.get_linestyle() == "--"]


def test_titles_give_phi_prime_when_misaligned(figs):
    for fig in figs.values():
        title = fig._suptitle.get_text()
        assert "phi = 45 deg" in title and "phi' = 16.4 deg" in title, title
    aligned = plot_result(_result(n=2001, T=0.01), which=["path"])["path"]
    assert "phi'" not in aligned._suptitle.get_text()


@pytest.mark.parametrize("name", ["tracking", "observation"])
def test_error_figures_label_the_settling_line_and_zoom_after_it(figs, name):
    axs = figs[name].get_axes()
    assert len(axs) == 4  # (full run, after settling) x two coordinates
    full, zoom = axs[0::2], axs[1::2]
    for ax in full:
        assert _settle_lines(ax), "the settling line"
    assert any("metrics from t = 15 s" in s for s in _texts(full[0]))
    want = "\\hat y" if name == "observation" else "y_{d,"
    assert all(want in ax.get_ylabel() for ax in full), [ax.get_ylabel() for ax in full]
    assert "z 1" not in full[0].get_ylabel()
    r = _result()
    sel = r.t >= 15.0
    e = (r.y - (r.y_hat if name == "observation" else r.y_d))[sel]
    for i, ax in enumerate(zoom):
        lo, hi = ax.get_xlim()
        assert lo == pytest.approx(15.0) and hi == pytest.approx(40.0)  # after settling
        peak = np.max(np.abs(e[:, i]))
        ylo, yhi = ax.get_ylim()
        assert yhi < 2.0 * peak  # zoomed: the transient (> 2 px) is off this scale
        assert f"= {peak:.3g} px" in ax.get_title()


def test_a_run_shorter_than_the_settling_time_has_no_zoom():
    figs = plot_result(_result(n=5001, settle=15.0), which=["tracking"])
    assert len(figs["tracking"].get_axes()) == 2


def test_theta_hat_draws_the_bounds_and_keeps_the_legend_off_the_data(figs):
    ax = figs["theta_hat"].get_axes()[0]
    levels = {round(float(ln.get_ydata()[0]), 6) for ln in ax.get_lines()
              if len(set(np.ravel(ln.get_ydata()))) == 1 and ln.get_linestyle() == "--"}
    assert {0.05, 5.0} <= levels, levels
    assert any(s.startswith("bounds [L, U]") for s in _texts(ax))
    box = ax.get_legend().get_bbox_to_anchor().transformed(ax.transAxes.inverted())
    assert box.x0 >= 1.0  # anchored right of the axes, outside the data area


def test_theta_hat_with_a_zero_nominal_parameter_stays_finite():
    fig = plot_result(_result(n=2001, T=0.01, nominal=(1.0, 0.0, 2.0, 1.0, 1.0, 1.0)),
                      which=["theta_hat"])["theta_hat"]
    for ln in fig.get_axes()[0].get_lines():
        assert np.all(np.isfinite(np.asarray(ln.get_ydata(), float)))


def test_image_shows_the_error_sizes_on_a_log_scale(figs):
    axs = figs["image"].get_axes()
    assert len(axs) == 3
    assert axs[2].get_yscale() == "log" and _settle_lines(axs[2])
    assert any("tracking" in s for s in _texts(axs[2]))
    assert any("observation" in s for s in _texts(axs[2]))


def test_path_marks_start_and_end(figs):
    ax = figs["path"].get_axes()[0]
    labels = _texts(ax)
    assert any(s.startswith("start") for s in labels) and any(s.startswith("end") for s in labels)
    r = _result()
    end = [ln for ln in ax.get_lines() if ln.get_label().startswith("end")][0]
    np.testing.assert_allclose(np.ravel(end.get_xydata()), r.y[-1])
    assert ax.yaxis_inverted()  # image v grows downwards


def test_decimation_keeps_the_extremes_and_the_ends():
    rng = np.random.default_rng(1)
    for N in (100, 2 * MAX_POINTS + 1, 25001, 40001, 123457):
        t = np.arange(N) * 1e-3
        y = rng.standard_normal(N)
        y[N // 3] = 50.0      # a spike
        y[-2] = -40.0         # near the end (the remainder of the buckets)
        td, yd = decimate(t, y)
        assert len(td) <= max(N, 2 * MAX_POINTS + 2)
        assert td[0] == t[0] and td[-1] == t[-1] and np.all(np.diff(td) > 0)
        assert yd.max() == 50.0 and yd.min() == -40.0
        assert np.all(np.isin(yd, y))  # samples, never invented values
        # every bucket is drawn: no gap longer than two buckets
        assert np.max(np.diff(td)) <= 2 * (-(-N // MAX_POINTS)) * 1e-3 + 1e-9


def test_files_png_by_default_in_the_cli(tmp_path, monkeypatch):
    from runtime_model import get_model

    import servogen.sim.run as run_setup
    from servogen.cli import main

    m = get_model()
    monkeypatch.setattr(run_setup, "load_model", lambda robot, backend: m)
    out = tmp_path / "X"
    assert main(["simulate", "paper-circle", "--duration", "0.2", "--out", str(out),
                 "--no-compile", "--no-progress"]) == 0
    names = sorted(p.name for p in (out / "figures").iterdir())
    assert names == sorted(f"{n}.png" for n in
                           ("image", "tracking", "observation", "path", "torques", "theta_hat"))
    assert main(["simulate", "paper-circle", "--duration", "0.2", "--out", str(out),
                 "--no-compile", "--no-progress", "--pdf"]) == 0
    assert len(list((out / "figures").glob("*.pdf"))) == 6


def test_figures_drawn_by_helper_processes_are_the_same_files(tmp_path):
    import sys

    from servogen.util import prefork

    if not sys.platform.startswith("linux"):
        pytest.skip("the helper forks on Linux")
    r = _result(n=4001, T=0.01)
    with prefork.start("servogen.sim.figures:warm_up", fork=True) as helper:
        shared = plot_result(r, out_dir=tmp_path / "shared", formats=("png",), helper=helper)
    alone = plot_result(r, out_dir=tmp_path / "alone", formats=("png",))
    assert sorted(shared) == sorted(alone) == sorted(FIGURES)
    for name in FIGURES:
        assert shared[name][0].read_bytes() == alone[name][0].read_bytes(), name
    assert not list((tmp_path / "shared").glob(".*"))  # no temporary file left


def test_the_figures_are_shared_out_by_cost():
    groups = share_out(list(FIGURES), 2)
    assert sorted(sum(groups, [])) == sorted(FIGURES)
    cost = [sum(COST[n] for n in g) for g in groups]
    assert len(groups) == 2 and abs(cost[0] - cost[1]) <= 1
    assert share_out(["path"], 2) == [["path"]]


def test_the_cli_draws_the_same_figures_with_and_without_its_helper(tmp_path, monkeypatch):
    import sys

    from runtime_model import get_model

    import servogen.sim.run as run_setup
    from servogen.cli import main
    from servogen.util import prefork

    if not sys.platform.startswith("linux"):
        pytest.skip("the helper forks on Linux")
    m = get_model()
    monkeypatch.setattr(run_setup, "load_model", lambda robot, backend: m)
    argv = ["simulate", "paper-circle", "--duration", "0.3", "--no-compile", "--no-progress"]
    used = []
    start = prefork.start

    def forced(warm=None, fork=None):
        helper = start(warm, fork=fork if fork is False else True)
        used.append(helper.pid)
        return helper

    monkeypatch.setattr(prefork, "start", forced)
    assert main([*argv, "--out", str(tmp_path / "helped")]) == 0
    assert used and used[0]  # the figures were drawn by the helper's processes
    monkeypatch.setattr(prefork, "start", lambda warm=None, fork=None: start(warm, fork=False))
    assert main([*argv, "--out", str(tmp_path / "alone")]) == 0
    for name in FIGURES:
        png = f"figures/{name}.png"
        assert (tmp_path / "helped" / png).read_bytes() == (tmp_path / "alone" / png).read_bytes()
