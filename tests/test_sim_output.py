"""``servogen simulate``'s output folder (issue 21, items 2–4): compiled code in the
per-user cache, never in the folder; one writer per folder; a run's files as one set;
no folder left by a run that failed before writing."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from runtime_model import get_model

import servogen.sim.run as run_setup
from servogen.cli import main
from servogen.errors import InputFileError
from servogen.sim.result import Result
from servogen.util.atomic import SET_LIST
from servogen.util.lock import LOCK_NAME

SET = {"result.npz", "summary.json", SET_LIST, LOCK_NAME}


@pytest.fixture
def standin_loader(monkeypatch):
    m = get_model()
    monkeypatch.setattr(run_setup, "load_model", lambda robot, backend: m)


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_compiled_code_goes_to_the_cache_not_the_results(tmp_path, monkeypatch, capsys):
    """Two runs into two new folders: the C libraries are built once, in the cache
    (``$SERVOGEN_BUILD_DIR``); each folder holds its results only."""
    build = tmp_path / "cache"
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(build))
    monkeypatch.chdir(tmp_path)
    for out in ("one", "two"):
        assert main(["simulate", "paper-circle", "--duration", "0.2", "--out", out,
                     "--no-progress", "--no-figures", "--compile"]) == 0
        assert set(_files(tmp_path / out)) == SET, _files(tmp_path / out)
    libs = sorted(p.name for p in build.rglob("*.so"))
    assert any(n.startswith("libfused_") for n in libs), libs
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cache", "one", "two"]
    assert "results in two" in capsys.readouterr().out


def _hold_lock(folder):
    code = ("import sys, time; from servogen.util.lock import folder_lock\n"
            f"with folder_lock({str(folder)!r}, 'servogen simulate paper-circle'):\n"
            "    print('held', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_writer_gets_one_line_and_exit_2(tmp_path, capsys, standin_loader):
    out = tmp_path / "X"
    out.mkdir()
    proc = _hold_lock(out)
    try:
        t0 = time.monotonic()
        code = main(["simulate", "paper-circle-45", "--duration", "0.2", "--out", str(out),
                     "--no-compile", "--no-progress"])
        refused_after = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "in use by servogen simulate paper-circle (pid " in err[0] and str(out) in err[0]
    assert _files(out) == [LOCK_NAME]  # nothing of the second run written
    assert refused_after < 30  # refused before the run, not after it


def test_a_run_replaces_the_previous_set(tmp_path, standin_loader):
    """A run with figures, then one without into the same folder: no figure of the first
    run is left beside the second run's result."""
    out = tmp_path / "X"
    base = ["simulate", "paper-circle", "--duration", "0.2", "--out", str(out), "--no-compile",
            "--no-progress"]
    assert main(base) == 0
    assert (out / "figures" / "image.png").is_file()
    assert main([*base, "--phi", "45", "--no-figures"]) == 0
    assert set(_files(out)) == SET
    assert Result.load(out).meta["phi_deg"] == pytest.approx(45.0)


def test_load_refuses_an_incomplete_set(tmp_path, standin_loader):
    out = tmp_path / "X"
    assert main(["simulate", "paper-circle", "--duration", "0.1", "--out", str(out),
                 "--no-compile", "--no-progress", "--no-figures"]) == 0
    assert len(Result.load(out).t) == 101
    (out / "summary.json").unlink()  # what a writer killed mid-set leaves
    with pytest.raises(InputFileError, match="result.npz without summary.json"):
        Result.load(out)
    with pytest.raises(InputFileError, match="no result here"):
        Result.load(tmp_path)


@pytest.mark.parametrize("argv", [
    ["simulate", "paper-circl"],                                   # a typo: no scenario
    ["simulate", "paper-circle", "--duration", "1e12"],            # refused by the set-up
    ["simulate", "paper-circle", "--phi", "100", "--phi-nominal", "0"],
])
def test_a_failed_run_leaves_no_folder(tmp_path, monkeypatch, capsys, argv, standin_loader):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--no-compile", "--no-progress"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # no results/<name>/
    out = tmp_path / "given" / "deeper"
    assert main([*argv, "--no-compile", "--out", str(out)]) == 2
    assert list(tmp_path.iterdir()) == []


def test_the_demo_writes_each_run_as_a_set(tmp_path, standin_loader):
    import io

    from servogen.cli.simulate import run_demo

    run_demo(tmp_path, stream=io.StringIO(), duration=0.2, compile=False, progress=False)
    for name in ("paper-circle", "paper-circle-45", "paper-circle-misaligned"):
        r = Result.load(tmp_path / name)
        assert r.status == "ok" and np.all(np.isfinite(r.tau))
        assert (tmp_path / name / "figures" / "tracking.png").is_file()
    assert not list(tmp_path.rglob("*.so")) and not (tmp_path / "build").exists()
    assert (tmp_path / "demo-summary.json").is_file()


# ------------------------------------------------------------------ misuse (item 4)
def test_a_robot_description_given_as_the_scenario(tmp_path, monkeypatch, capsys):
    from importlib import resources

    monkeypatch.chdir(tmp_path)
    arm = tmp_path / "arm.toml"
    arm.write_text((resources.files("servogen.robots") / "presets" / "a465_planar.toml")
                   .read_text())
    assert main(["simulate", "arm.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "arm.toml is a robot description" in err[0], err
    assert 'robot = "arm.toml"' in err[0] and "unknown key" not in err[0]
    (tmp_path / "arm.urdf").write_text("<robot name='a'/>")
    assert main(["simulate", "arm.urdf"]) == 2
    assert "servogen generate arm.urdf" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.toml", "arm.urdf"]
    # the scenario line the message shows works
    (tmp_path / "s.toml").write_text('robot = "arm.toml"\nduration = 0.05\n')
    from servogen.sim.scenarios import load_scenario

    assert load_scenario(tmp_path / "s.toml").get("robot") == "arm.toml"


def test_the_epilog_does_not_invite_a_robot_file_as_scenario():
    from servogen.cli import EPILOG

    line = next(ln for ln in EPILOG.splitlines() if "simulate my" in ln)
    assert "scenario" in line


def test_the_law_needs_a_two_joint_planar_arm(tmp_path, capsys):
    """puma560 under the paper's law: one line naming the law, the robot and what the law
    needs, before the bounds (which used to fail first, misleadingly)."""
    sc = tmp_path / "puma.toml"
    sc.write_text('robot = "puma560"\n')
    for law in ("adaptive", "nonadaptive"):
        assert main(["simulate", str(sc), "--law", law, "--no-compile",
                     "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "UnsupportedRobotError" in err[0], err
        assert f"law 'arteaga-{law}'" in err[0] and "'puma560' is a 6-joint spatial arm" in err[0]
        assert "two-joint planar arm" in err[0]
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ servogen list (item 5)
def test_list_wraps_whole_descriptions_and_each_scenario_says_what_differs():
    import io

    from servogen.cli.listing import catalog, run_list

    cat = catalog()
    scen = dict(cat["scenarios"])
    assert list(scen)[0] == "paper-circle"
    assert len(set(scen.values())) == len(scen)  # each its own description
    assert "45 deg" in scen["paper-circle-45"] and "0.5 rad" in scen["paper-circle-misaligned"]
    assert "elbow up" in scen["paper-circle-elbow-up"]
    assert "MuJoCo" in scen["paper-circle-rendered"]
    pres = dict(cat["presets"])
    assert pres["pelican"].endswith("Table 5.1 as reimplemented.")  # not cut at a line end
    out = io.StringIO()
    run_list(stream=out, width=70)
    text = out.getvalue()
    assert all(len(line) <= 70 for line in text.splitlines()), text
    flat = " ".join(text.split())
    for rows in cat.values():
        for name, desc in rows:
            assert f"{name} {desc}" in flat  # whole, in order, after its name


def test_the_command_line_imports_no_robot_schema_until_generate():
    """Building the parser (every command does) stays light: ``servogen simulate`` of a
    generated model never imports the robot-description schema (0.2 s of pydantic)."""
    code = ("import sys; from servogen.cli import build_parser; build_parser(); "
            "print('servogen.robots.schema' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.stdout.strip() == "False", out.stderr
