"""``servogen generate`` (issue 27): the regenerate line of a URDF model is the command that
made it and running it works; the C is compiled into the per-user cache at generation so
the first ``servogen.load`` compiles nothing; ``--no-compile``; a missing compiler is one
line (exit 2) with the model kept; the snapping is reported on the command line and in the
manifest; slow steps print a progress line."""

from __future__ import annotations

import io
import json
import shlex
import subprocess
import time

import numpy as np
import pytest
from test_urdf_angles import arm

import servogen
import servogen.codegen.c_code as c_code
from servogen.cli import main as cli_main
from servogen.errors import CompilerError
from servogen.util.progress import step


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SERVOGEN_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    return tmp_path / "cache" / "build"


def _no_compiling(monkeypatch):
    """Make every compiler run fail (the flag probe, cached per process, is left alone)."""
    real = subprocess.run

    def run(cmd, *a, **k):
        if "-shared" in cmd:
            raise AssertionError(f"compiled: {cmd}")
        return real(cmd, *a, **k)

    monkeypatch.setattr(c_code.subprocess, "run", run)


def test_urdf_regenerate_line_is_the_command_and_works(tmp_path, cache, capsys):
    arm(tmp_path, "1.5708", "1.57079632679", name="my arm")           # a file name that needs quoting
    argv = ["generate", "my arm.urdf", "--base", "base", "--tip", "tool", "--name", "arm2", "--no-compile"]
    assert cli_main(argv) == 0
    out = capsys.readouterr().out
    assert "arm2: generated" in out and "C not compiled" in out
    assert "7 angle(s) within 0.0001 rad of a multiple of pi/2" in out and "--no-snap" in out
    d = tmp_path / "generated" / "arm2"
    want = "servogen generate 'my arm.urdf' --base base --tip tool --name arm2"
    man = json.loads((d / "manifest.json").read_text())
    assert man["regenerate"] == want
    assert man["angles"]["snap_tolerance"] == 1e-4 and len(man["angles"]["snapped"]) == 7
    assert f"regenerate with `{want}`." in (d / "README.md").read_text()
    for ext in ("c", "h"):
        text = (d / f"arm2.{ext}").read_text()
        assert f"regenerate with `{want}`." in text and "servogen generate arm2" not in text
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    # the line, run as written, makes the same model
    line = shlex.split(want)
    assert line[:2] == ["servogen", "generate"]
    assert cli_main([*line[1:], "--force", "--no-compile"]) == 0
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    capsys.readouterr()
    # with snapping off the line says so, and nothing is snapped
    assert cli_main([*argv, "--no-snap"]) == 0
    out = capsys.readouterr().out
    man = json.loads((d / "manifest.json").read_text())
    assert man["regenerate"] == want + " --no-snap" and man["angles"] == {"snap_tolerance": 0.0, "snapped": []}
    assert "angle(s)" not in out
    assert cli_main([*argv, "--snap-tolerance", "1e-05"]) == 0
    assert json.loads((d / "manifest.json").read_text())["regenerate"] == want + " --snap-tolerance 1e-05"


def test_preset_and_toml_regenerate_lines(tmp_path, cache):
    from servogen.model.generate import generate

    generate("pelican", tmp_path / "p" / "pelican")
    assert "regenerate with `servogen generate pelican` or `make generate`." in \
        (tmp_path / "p" / "pelican" / "README.md").read_text()
    (tmp_path / "my.toml").write_text('name = "two"\nkind = "planar"\n[[links]]\nlength = 0.4\nm = 3.0\nIzz = 0.05\n'
                                      '[[links]]\nlength = 0.3\nm = 1.0\nIzz = 0.01\n')
    assert cli_main(["generate", "my.toml", "--name", "three", "--no-compile"]) == 0
    text = (tmp_path / "generated" / "three" / "README.md").read_text()
    assert "regenerate with `servogen generate my.toml --name three`." in text and "make generate" not in text


def test_generate_compiles_into_the_cache_and_load_compiles_nothing(tmp_path, cache, capsys, monkeypatch):
    arm(tmp_path, "1.5708", "1.5708")
    assert cli_main(["generate", "arm.urdf", "--base", "base", "--tip", "tool"]) == 0
    out = capsys.readouterr().out
    libs = list(cache.glob("right_angles-*/libright_angles.so"))
    assert len(libs) == 1 and f"C compiled into {libs[0].parent}" in out
    _no_compiling(monkeypatch)
    m = servogen.load("right_angles")                  # compiled backend, from ./generated
    assert m.library == libs[0]
    ref = servogen.load("right_angles", backend="casadi")
    q = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(m.inverse_dynamics(q, q, q, m.pi_nominal), ref.inverse_dynamics(q, q, q, m.pi_nominal),
                               rtol=1e-13, atol=1e-13)
    # up to date: nothing derived, the library still there, nothing compiled
    assert cli_main(["generate", "arm.urdf", "--base", "base", "--tip", "tool"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_no_compile_leaves_the_cache_empty(tmp_path, cache, capsys):
    arm(tmp_path, "1.5708", "1.5708")
    assert cli_main(["generate", "arm.urdf", "--base", "base", "--tip", "tool", "--no-compile"]) == 0
    assert "C not compiled" in capsys.readouterr().out
    assert not list(cache.glob("**/*.so"))


def test_no_compiler_is_one_line_and_keeps_the_model(tmp_path, cache, monkeypatch):
    arm(tmp_path, "1.5708", "1.5708")

    def none():
        raise CompilerError("no C compiler found (looked for $CC, cc, gcc, clang)")

    monkeypatch.setattr(c_code, "find_compiler", none)
    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    assert cli_main(["generate", "arm.urdf", "--base", "base", "--tip", "tool"]) == 2
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "no C compiler" in lines[0] and "--no-compile" in lines[0]
    assert "Traceback" not in err.getvalue()
    assert (tmp_path / "generated" / "right_angles" / "manifest.json").is_file()
    assert servogen.load("right_angles", backend="casadi").n == 3


def test_bad_snap_tolerance_exits_2(tmp_path, cache, capsys):
    arm(tmp_path, "1.5708", "1.5708")
    assert cli_main(["generate", "arm.urdf", "--base", "base", "--tip", "tool", "--snap-tolerance", "-1"]) == 2
    assert "snap tolerance -1.0 rad is out of range" in capsys.readouterr().err


def test_progress_line_only_for_a_slow_step():
    out = io.StringIO()
    with step("quick", out, after=30.0):
        pass
    with step("slow", out, after=0.01):
        time.sleep(0.5)
    with step("silent", None, after=0.0):
        time.sleep(0.05)
    assert out.getvalue() == "slow ...\n"
