"""Bad input to scenarios and to ``servogen simulate`` ends in one clear line and exit
code 2 (issue 15's cases), and the committed JSON Schema is the scenario model's."""

import json
from pathlib import Path

import pytest
from runtime_model import get_model

import servogen
import servogen.sim.run as run_setup
from servogen.cli import main
from servogen.errors import CameraError, ScenarioError, ServogenError
from servogen.sim.scenarios import (
    ScenarioModel,
    load_scenario,
    scenario_dir,
    scenario_json_schema,
    scenario_json_schema_text,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def standin_loader(monkeypatch):
    m = get_model()
    monkeypatch.setattr(run_setup, "load_model", lambda robot, backend: m)


def _edit(tmp_path, table, key, value):
    """paper-circle with ``[table] key = value`` (table None: top level)."""
    lines = (scenario_dir() / "paper-circle.toml").read_text().splitlines()
    if table is None:
        lines = [f"{key} = {value}"] + [ln for ln in lines if ln.split("=")[0].strip() != key]
        f = tmp_path / "bad.toml"
        f.write_text("\n".join(lines) + "\n")
        return f
    out, cur, done = [], None, False
    for ln in lines:
        s = ln.split("#")[0].strip()
        if s.startswith("["):
            if cur == table and not done:
                out.append(f"{key} = {value}")
                done = True
            cur = s.strip("[]")
        if cur == table and s.split("=")[0].strip() == key:
            out.append(f"{key} = {value}")
            done = True
            continue
        out.append(ln)
    if not done:
        if cur != table:
            out.append(f"[{table}]")
        out.append(f"{key} = {value}")
    f = tmp_path / "bad.toml"
    f.write_text("\n".join(out) + "\n")
    return f


def test_committed_json_schema_is_current():
    committed = (REPO / "docs" / "schemas" / "scenario.schema.json").read_text()
    assert committed == scenario_json_schema_text(), (
        "docs/schemas/scenario.schema.json is stale: run "
        "`python tools/write_schemas.py`")
    schema = scenario_json_schema()
    assert schema["additionalProperties"] is False
    assert {"camera", "gains", "trajectory", "plant", "measurement"} <= set(schema["properties"])


def test_packaged_scenarios_and_defaults_validate():
    for name in ("paper-circle", "paper-circle-45", "paper-circle-misaligned"):
        load_scenario(name)
    d = ScenarioModel()
    assert (d.duration, d.T, d.substeps, d.path) == (40.0, 1e-3, 10, "fused")


def test_default_backend_agrees_with_load():
    import inspect

    assert ScenarioModel().backend == inspect.signature(servogen.load).parameters[
        "backend"].default == "compiled"


def test_removed_spellings_are_unknown_keys(tmp_path):
    """``lam`` (once either the focal length or the forgetting rate) and ``whole_step``
    are no longer keys: each is refused, naming the key."""
    for table, key, value in (("gains", "lam", "2.0"), ("camera", "lam", "0.009"),
                              (None, "whole_step", "true")):
        with pytest.raises((ScenarioError, CameraError), match=f"unknown key '{key}'"):
            load_scenario(_edit(tmp_path, table, key, value))
    s = load_scenario(_edit(tmp_path, "gains", "forgetting", "2.0"))
    assert s.section("gains", given_only=True)["forgetting"] == 2.0
    s = load_scenario(_edit(tmp_path, "camera", "focal", "0.009"))
    assert s.section("camera")["focal"] == 0.009


@pytest.mark.parametrize("table,key,value,match,kind", [
    (None, "substeps", "0", r"substeps = 0 .*greater than or equal to 1", ScenarioError),
    (None, "duration", "-1.0", r"duration = -1.0 .*greater than 0", ScenarioError),
    (None, "T", "0.0", r"T = 0.0 .*greater than 0", ScenarioError),
    ("trajectory", "omega", '"x"', r"\[trajectory\] omega = 'x' .*valid number", ScenarioError),
    ("camera", "alpha", "0.0", r"\[camera\] alpha = 0.0 .*greater than 0", CameraError),
    ("camera", "focal", "-1.0", r"\[camera\] focal = -1.0 .*greater than 0", CameraError),
    ("camera", "o3", "0.001", r"o3 = 0.001 must be > focal", CameraError),
    ("measurement", "noise_px", "-1.0", (r"\[measurement\] noise_px = -1.0 .*greater than or "
                                         "equal to 0"), ScenarioError),
    ("measurement", "frame_rate", "0.0", r"frame_rate = 0.0 .*greater than 0", ScenarioError),
    ("measurement", "latency", "-0.1", r"latency = -0.1", ScenarioError),
    ("gains", "K_p", "nan", r"\[gains\] K_p = nan .*finite", ScenarioError),
    ("gains", "Kd", "3.0", r"'Kd' in \[gains\]", ScenarioError),
])
def test_bad_scenario_values_name_file_table_key_value(tmp_path, table, key, value, match,
                                                       kind):
    f = _edit(tmp_path, table, key, value)
    with pytest.raises(kind, match=match) as e:
        load_scenario(f)
    assert "bad.toml" in str(e.value) and "\n" not in str(e.value)


def test_binary_and_malformed_files(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(bytes(range(256)))
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        load_scenario(f)
    f.write_text("duration = = 3\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "none.toml")


def _cli(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.err


@pytest.mark.parametrize("args,match", [
    (["--duration", "-1"], "--duration = -1.0"), (["--duration", "nan"], "--duration = nan"),
    (["--duration", "inf"], "--duration = inf"), (["--duration", "0"], "--duration = 0.0"),
    (["--phi", "nan"], "--phi = nan"), (["--phi-nominal", "inf"], "--phi-nominal = inf"),
])
def test_cli_numbers_are_checked(args, match, capsys, tmp_path):
    rc, err = _cli(["simulate", "paper-circle", "--out", str(tmp_path), *args], capsys)
    assert rc == 2 and match in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("table,key,value,match", [
    (None, "substeps", "0", "substeps = 0"), ("trajectory", "omega", '"x"', "omega = 'x'"),
    ("camera", "alpha", "0.0", "alpha = 0.0"), ("camera", "o3", "0.004", "must be > focal"),
    ("measurement", "noise_px", "-1.0", "noise_px = -1.0"),
])
def test_cli_bad_scenario_values(table, key, value, match, capsys, tmp_path):
    f = _edit(tmp_path, table, key, value)
    rc, err = _cli(["simulate", str(f), "--out", str(tmp_path / "out")], capsys)
    assert rc == 2 and match in err and len(err.strip().splitlines()) == 1


def test_cli_binary_scenario_and_unwritable_out(capsys, tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\x00\x01\xff\xfe" * 64)
    rc, err = _cli(["simulate", str(f)], capsys)
    assert rc == 2 and "not a UTF-8 text file" in err and len(err.strip().splitlines()) == 1
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    rc, err = _cli(["simulate", "paper-circle", "--duration", "0.01", "--out",
                    str(blocker / "sub")], capsys)
    assert rc == 2 and "OutputError" in err and str(blocker / "sub") in err


def test_cli_unexpected_exception_is_a_bug_with_debug_traceback(monkeypatch, capsys):
    import servogen.cli.listing as cl

    def boom(args=None, stream=None):
        raise KeyError("oops")

    monkeypatch.setattr(cl, "run_list", boom)
    rc, err = _cli(["list"], capsys)
    assert rc == 70 and "bug" in err and "report" in err and "Traceback" not in err
    rc, err = _cli(["list", "--debug"], capsys)
    assert rc == 70 and "Traceback" in err


def test_cli_help_and_list(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    out = capsys.readouterr().out
    assert e.value.code == 0
    assert "Nothing imports" not in out and "servogen simulate paper-circle" in out
    assert "servogen list" in out
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert any(ln.strip().startswith("a465_planar ") for ln in out)
    assert any(ln.strip().startswith("paper-circle ") for ln in out)
    assert any(ln.startswith("sweeps") for ln in out)


def test_every_servogen_error_descends_from_the_root():
    import inspect

    import servogen.errors as E

    classes = [c for _, c in inspect.getmembers(E, inspect.isclass)
               if c.__module__ == E.__name__ and issubclass(c, BaseException)]
    assert len(classes) > 10
    assert all(issubclass(c, ServogenError) for c in classes)


def test_ok_run_through_cli(capsys, tmp_path, standin_loader):
    rc, _ = _cli(["simulate", "paper-circle", "--duration", "0.05", "--out", str(tmp_path),
                  "--no-figures", "--no-compile"], capsys)
    assert rc == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["meta"]["path"] == "fused" and doc["meta"]["compile"] is False


def test_substeps_are_bounded(tmp_path):
    """The plant step is one unrolled graph of 4 x substeps stages: a huge value would
    build for minutes (found by the mutation test), so it is refused up front."""
    from servogen.errors import ScenarioError
    from servogen.sim.run import make_run

    with pytest.raises(ScenarioError, match="substeps = 10001"):
        make_run("paper-circle", substeps=10001, compile=False, duration=0.01)
    with pytest.raises(ScenarioError, match="substeps.*10000000.*10000"):
        load_scenario(_edit(tmp_path, None, "substeps", 10**7))


def test_simulate_refuses_a_declared_law_scenario():
    """make_run/simulate set up the paper's two laws; a declared law's scenario (which
    load_scenario returns as a LawScenario) is a ScenarioError naming the law and the way
    to run it (it was an AttributeError: 'LawScenario' object has no attribute 'get')."""
    with pytest.raises(ScenarioError, match="declared law.*make_law_run"):
        run_setup.make_run("puma560-slotine-li-mujoco")
