"""The ``simulate`` CLI module: parser, a short run writing results and figures."""

import argparse
import io
import json

import pytest
from runtime_model import get_model

import servogen.sim.run as run_setup
from servogen.cli.simulate import add_simulate_parser, run_demo, run_simulate


def _parse(argv):
    p = argparse.ArgumentParser(prog="servogen")
    sub = p.add_subparsers(dest="command", required=True)
    add_simulate_parser(sub)
    return p.parse_args(["simulate", *argv])


def test_parser_options():
    a = _parse(["paper-circle", "--phi", "45", "--phi-nominal", "20", "--law", "nonadaptive",
                "--duration", "2", "--out", "x", "--path", "fused"])
    assert (a.scenario, a.phi, a.phi_nominal, a.law, a.duration, a.out, a.path) == (
        "paper-circle", 45.0, 20.0, "nonadaptive", 2.0, "x", "fused")
    with pytest.raises(SystemExit):
        _parse(["paper-circle", "--law", "pid"])


@pytest.fixture
def standin_loader(monkeypatch):
    m = get_model()
    monkeypatch.setattr(run_setup, "load_model", lambda robot, backend: m)


def test_run_simulate_writes_results_and_figures(tmp_path, standin_loader):
    a = _parse(["paper-circle", "--phi", "45", "--duration", "0.5", "--out", str(tmp_path),
                "--path", "fused", "--no-progress", "--pdf"])
    out = io.StringIO()
    assert run_simulate(a, stream=out) == 0
    assert "max |y - y_d|" in out.getvalue()
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["meta"]["phi_deg"] == pytest.approx(45.0)
    assert doc["meta"]["phi_nominal_deg"] == pytest.approx(45.0)
    assert (tmp_path / "result.npz").exists()
    assert (tmp_path / "figures" / "path.pdf").exists()
    assert (tmp_path / "figures" / "tracking.png").exists()


def test_path_runtime_is_the_former_name_of_per_sample(tmp_path, standin_loader):
    """``--path runtime`` (documented before ``per-sample``) still runs the per-sample loop."""
    a = _parse(["paper-circle", "--duration", "0.05", "--out", str(tmp_path), "--path",
                "runtime", "--no-progress", "--no-figures"])
    assert run_simulate(a, stream=io.StringIO()) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["meta"]["path"] == "per-sample"


@pytest.mark.slow
def test_run_demo(tmp_path, standin_loader):
    out = io.StringIO()
    summary = run_demo(tmp_path, stream=out, duration=0.3, path="fused", progress=False)
    assert set(summary) == {"paper-circle", "paper-circle-45", "paper-circle-misaligned"}
    assert "figures:" in out.getvalue()
    assert (tmp_path / "paper-circle-misaligned" / "figures" / "image.png").exists()


def test_cli_reports_bad_input_as_one_message(capsys):
    """Bad input at the command line is a one-line message and exit code 2, no traceback."""
    from servogen.cli import main

    assert main(["simulate", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "ScenarioError" in err and "no-such-scenario" in err and "Traceback" not in err
    assert main(["simulate", "paper-circle", "--phi", "100", "--phi-nominal", "0"]) == 2
    assert "phi" in capsys.readouterr().err
    assert main(["generate", "/nonexistent/robot.toml"]) == 2
    assert "/nonexistent/robot.toml" in capsys.readouterr().err
