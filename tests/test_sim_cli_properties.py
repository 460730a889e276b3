"""Property-based: random ``servogen`` command lines (``simulate``, ``list``, ``generate``
with random options and values; tiny durations so runs are fast; never ``generate --all``)
exit with 0 or 2 and never print a traceback."""

import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servogen.cli import main

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["0", "-0", "-1", "1e300", "-1e300", "nan", "inf", "-inf", "x", "", "1,5",
                     "0x10", "45", "-45", "89.9", "1e-320"]))
DURATIONS = st.sampled_from(["0.002", "0.004", "1e-9", "0", "-1", "nan", "inf", "-inf",
                             "1e300", "1e6", "x", "", "0.003s"])
INTS = st.one_of(st.integers(-10, 10**12).map(str), st.sampled_from(["x", "", "1.5", "nan"]))
WORDS = st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)


def _option(draw, tmp):
    name = draw(st.sampled_from(["--phi", "--phi-nominal", "--duration", "--law", "--path",
                                 "--backend", "--record-every", "--out", "--whole-step",
                                 "--no-progress", "--bogus", "--debug", "--plant",
                                 "--camera"]))
    if name in ("--phi", "--phi-nominal"):
        return [name, draw(NUMBERS)]
    if name == "--duration":
        return [name, draw(DURATIONS)]
    if name == "--law":
        return [name, draw(st.sampled_from(["adaptive", "nonadaptive", "pid", ""]))]
    if name == "--path":
        return [name, draw(st.sampled_from(["fused", "per-sample", "runtime", "gpu"]))]
    if name == "--backend":
        return [name, draw(st.sampled_from(["compiled", "casadi", "fortran"]))]
    if name == "--plant":
        return [name, draw(st.sampled_from(["servogen", "mujoco", "bullet"]))]
    if name == "--camera":  # not "rendered": rendering is slow and may be unavailable
        return [name, draw(st.sampled_from(["model", "pinhole"]))]
    if name == "--record-every":
        return [name, draw(INTS)]
    if name == "--out":
        return [name, draw(st.sampled_from([str(tmp / "out"), "/proc/no/such/dir",
                                            str(tmp / "a-file"), ""]))]
    return [name]


@st.composite
def command_lines(draw, tmp):
    cmd = draw(st.sampled_from(["simulate", "simulate", "simulate", "list", "generate"]))
    if cmd == "list":
        return ["list", *draw(st.lists(st.sampled_from(["--bogus", "x", "--debug"]), max_size=2))]
    target = draw(st.one_of(
        st.sampled_from(["paper-circle", "paper-circle-45", "no-such-thing", "",
                         str(tmp / "binary.toml"), str(tmp / "bad.toml"), str(tmp),
                         str(tmp / "missing.toml"), "/dev/null"]),
        WORDS))
    if cmd == "generate":  # never --all, never a real preset (that derives a robot)
        opts = draw(st.lists(st.sampled_from([["--force"], ["--out", str(tmp / "gen")],
                                              ["--out", "/proc/x"], ["--bogus"]]), max_size=2))
        return ["generate", target, *[a for o in opts for a in o]]
    opts = [a for _ in range(draw(st.integers(0, 4))) for a in _option(draw, tmp)]
    if "--duration" not in opts:
        opts += ["--duration", "0.003"]  # keep every run short
    return ["simulate", target, *opts, "--no-compile", "--no-figures"]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "binary.toml").write_bytes(os.urandom(64) + b"\x00\xff")
    (tmp_path / "bad.toml").write_text("duration = [\n[camera\nalpha = -1\n")
    (tmp_path / "a-file").write_text("not a folder")
    return tmp_path


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_command_lines_exit_0_or_2_without_traceback(workdir, capsys, data):
    argv = data.draw(command_lines(workdir), label="argv")
    if "generate" in argv and any(a in argv for a in ("a465_planar", "pelican", "puma560")):
        return
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as e:  # argparse: usage errors exit 2, --help 0
        code = e.code
    err = capsys.readouterr().err
    assert code in (0, 2), (argv, code, err)
    if "--debug" not in argv:
        assert "Traceback" not in err, (argv, err)
    assert "internal error" not in err, (argv, err)
