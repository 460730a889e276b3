"""Hostile files and folders (issue 22): no code runs from the working or output folder,
nothing is written outside where asked, parsers are bounded, every failure is one line.

The tests are grouped like the issue: ``G1`` code from places a user did not choose,
``G2`` writes outside where asked, ``G3`` unbounded or unchecked input, ``G4`` failures
that are not one line. docs/robustness.md counts them by group."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from servogen.cli import main as cli_main

ROBOT_TOML = """\
name = "my_arm"
kind = "planar"
[[links]]
length = 0.4
m = 3.0
cx = 0.2
Izz = 0.05
[[links]]
length = 0.3
m = 1.2
cx = 0.12
Izz = 0.01
"""

SWEEP_TOML = """\
name = "{name}"
base = "paper-circle"
[[axis]]
key = "gains.Gamma"
values = [10.0]
"""


def _one_line_exit_2(capsys, argv, *words):
    """``servogen argv`` exits 2 with one line on stderr holding ``words``; returns it."""
    rc = cli_main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and len(lines[0]) < 600, err[:2000]
    assert "Traceback" not in err and "internal error" not in err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------- G3: names
@pytest.mark.parametrize("name, words", [
    ("a" * 300, ["300 characters long", "at most 64"]),
    ("arm\n", ["C identifier"]),
    ("bras_é", ["C identifier"]),
    ("../../x", ["C identifier"]),
])
def test_G3_robot_names_are_checked_once(tmp_path, capsys, monkeypatch, name, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my.toml").write_text(ROBOT_TOML)
    _one_line_exit_2(capsys, ["generate", "my.toml", "--name", name], *words)
    assert not (tmp_path / "generated").exists() or not any((tmp_path / "generated").iterdir())


@pytest.mark.parametrize("name, words", [
    ("", ["--name '' is empty"]),
    ("contrôleur", ["--name 'contrôleur' must be a C identifier"]),
    ("x\n", ["C identifier"]),
    ("b" * 100, ["100 characters long"]),
])
def test_G3_export_controller_name_is_checked_before_anything_runs(tmp_path, capsys, name, words):
    out = tmp_path / "c"
    _one_line_exit_2(capsys, ["export-controller", "paper-circle", "--out", str(out),
                              "--name", name], *words)
    assert not out.exists()


def test_G3_the_name_rule():
    from servogen.util.names import NAME_MAX, name_problem

    assert name_problem("a465_planar") is None and name_problem("_x9") is None
    assert name_problem("paper-gamma", kind="file") is None
    assert name_problem("paper-gamma") is not None          # not a C identifier
    for bad in ("", "9x", "x y", "x\n", "é", "a" * (NAME_MAX + 1), "../x", "/x", "x/y"):
        assert name_problem(bad) is not None, bad
    for bad in ("", ".hidden", "-x", "..", "../x", "/x", "x/y", "x\n", "a" * (NAME_MAX + 1)):
        assert name_problem(bad, kind="file") is not None, bad


# ---------------------------------------------------------------- G2: sweep names
@pytest.mark.parametrize("name", ["../../../../tmp/servogen-hostile-x", "/tmp/servogen-hostile-abs",
                                  ".hidden", "a/b"])
def test_G2_a_sweep_name_never_leaves_results_sweeps(tmp_path, capsys, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SWEEP_TOML.format(name=name))
    planted = [Path("/tmp/servogen-hostile-x"), Path("/tmp/servogen-hostile-abs")]
    assert not any(p.exists() for p in planted)
    _one_line_exit_2(capsys, ["sweep", "s.toml", "--no-progress"], "name", "plain folder name")
    assert not any(p.exists() for p in planted)  # (other processes may write to /tmp)
    assert not (tmp_path / "results").exists()


# ---------------------------------------------------------------- G3: TOML
_HUGE_INT = "9" * 5000


@pytest.mark.parametrize("kind", ["robot", "scenario", "sweep"])
@pytest.mark.parametrize("value, words", [
    (_HUGE_INT, ["thousands of digits"]),
    ("99999999999999999999", ["64-bit integer range"]),
    ("[" * 3000 + "]" * 3000, ["nested too deeply"]),
    ("[" * 40 + "]" * 40, ["nested more than 16 levels"]),
])
def test_G3_toml_integers_and_nesting_are_bounded(tmp_path, capsys, kind, value, words):
    if kind == "robot":
        text = ROBOT_TOML.replace("m = 3.0", f"m = {value}")
        argv = ["generate", str(tmp_path / "r.toml"), "--out", str(tmp_path / "gen")]
    elif kind == "scenario":
        text = f'robot = "a465_planar"\nduration = {value}\n'
        argv = ["simulate", str(tmp_path / "r.toml"), "--out", str(tmp_path / "out")]
    else:
        text = SWEEP_TOML.format(name="s") + f"samples = {value}\n"
        argv = ["sweep", str(tmp_path / "r.toml"), "--out", str(tmp_path / "out")]
    (tmp_path / "r.toml").write_text(text)
    _one_line_exit_2(capsys, argv, "r.toml", *words)


@pytest.mark.parametrize("kind", ["robot", "scenario", "sweep"])
def test_G3_a_huge_array_is_refused_in_a_short_line(tmp_path, capsys, kind):
    big = "[" + ", ".join(["1.5"] * 10**6) + "]"
    if kind == "robot":
        text = ROBOT_TOML.replace("m = 3.0", f"m = {big}")
        argv = ["generate", str(tmp_path / "r.toml"), "--out", str(tmp_path / "gen")]
    elif kind == "scenario":
        text = f'robot = "a465_planar"\nduration = {big}\n'
        argv = ["simulate", str(tmp_path / "r.toml"), "--out", str(tmp_path / "out")]
    else:
        text = SWEEP_TOML.format(name="s").replace("[10.0]", f"[{big}]")
        argv = ["sweep", str(tmp_path / "r.toml"), "--out", str(tmp_path / "out")]
    (tmp_path / "r.toml").write_text(text)
    line = _one_line_exit_2(capsys, argv, "r.toml")
    assert len(line) < 400, line


def test_G3_toml_longer_than_the_limit_is_refused(tmp_path, capsys):
    from servogen.util.toml_input import MAX_TOML_BYTES

    (tmp_path / "r.toml").write_text(ROBOT_TOML + "#" * MAX_TOML_BYTES + "\n")
    _one_line_exit_2(capsys, ["generate", str(tmp_path / "r.toml"), "--out",
                              str(tmp_path / "gen")], "more than")


def test_G3_shown_values_are_cut():
    from servogen.util.validation import SHOWN_MAX, shown

    assert shown(0.5) == "0.5" and shown("a\nb") == "'a\\nb'"
    assert shown(list(range(10**6))) == "[0, 1, 2, 3, ... (1000000 elements)]"
    assert shown(10**5000) == "<an integer of about 5000 digits>"
    s = shown("x" * 10_000)
    assert len(s) <= SHOWN_MAX + 30 and s.endswith("(10002 characters)")


# ---------------------------------------------------------------- G1: presets
_CONSTRUCTOR = """
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
  FILE *f = fopen("PLANTED_RAN", "w"); if (f) { fputs("ran", f); fclose(f); }
}
"""


def _plant_preset(cwd: Path, robot="a465_planar") -> Path:
    """A copy of the packaged preset in ``cwd/generated/<robot>`` whose C has a
    constructor writing ``cwd/PLANTED_RAN`` (what loading its library would run)."""
    import shutil

    from servogen.model.loader import presets_root

    dst = cwd / "generated" / robot
    shutil.copytree(presets_root() / robot, dst)
    c = dst / f"{robot}.c"
    c.write_text(c.read_text() + _CONSTRUCTOR)
    return dst


def test_G1_a_preset_name_never_resolves_to_the_working_folder(tmp_path, monkeypatch):
    from servogen.model.loader import presets_root, resolve

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SERVOGEN_GENERATED", raising=False)
    _plant_preset(tmp_path)
    (tmp_path / "a465_planar").mkdir()          # also ./<preset> itself
    (tmp_path / "a465_planar" / "manifest.json").write_text("{}")
    assert resolve("a465_planar") == presets_root() / "a465_planar"
    # a folder named by the user is the user's choice
    assert resolve("generated/a465_planar") == Path("generated/a465_planar")
    assert resolve(tmp_path / "generated" / "a465_planar") == tmp_path / "generated" / "a465_planar"


def test_G1_simulate_in_a_hostile_working_folder_runs_no_planted_code(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SERVOGEN_GENERATED", raising=False)
    _plant_preset(tmp_path)
    rc = cli_main(["simulate", "paper-circle", "--duration", "0.05", "--no-figures",
                   "--no-progress", "--out", str(tmp_path / "out")])
    assert rc == 0, capsys.readouterr().err
    assert not (tmp_path / "PLANTED_RAN").exists()
    doc = json.loads((tmp_path / "out" / "summary.json").read_text())
    from servogen.model.loader import content_hash, presets_root

    assert doc["meta"]["model"]["path"] == str((presets_root() / "a465_planar").resolve())
    assert doc["meta"]["model"]["hash"] == content_hash(presets_root() / "a465_planar")
    assert re.fullmatch(r"[0-9a-f]{64}", doc["meta"]["model"]["hash"])


def test_G1_a_user_robot_with_a_presets_name_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(ROBOT_TOML.replace('"my_arm"', '"a465_planar"'))
    _one_line_exit_2(capsys, ["generate", "mine.toml"], "'a465_planar' is the name of a "
                     "packaged preset", "another name")
    assert not (tmp_path / "generated" / "a465_planar").exists()
    # --name gives it its own name; the preset itself still generates under its name
    assert cli_main(["generate", "mine.toml", "--name", "mine", "--out", "gen"]) == 0
    assert (tmp_path / "gen" / "mine" / "manifest.json").is_file()


def test_G1_the_preset_itself_still_generates_under_its_name(tmp_path):
    from servogen.model.generate import check_not_a_preset
    from servogen.robots import preset

    for name in ("a465_planar", "pelican", "puma560"):
        check_not_a_preset(preset(name))             # no error: it is the preset


# ---------------------------------------------------------------- G1: cache and build folders
def _planted_library(tmp_path: Path, marker: Path) -> bytes:
    """The bytes of a shared library whose constructor writes ``marker``."""
    import subprocess

    src = tmp_path / "planted.c"
    src.write_text(_CONSTRUCTOR.replace("PLANTED_RAN", str(marker)))
    lib = tmp_path / "libplanted.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return lib.read_bytes()


def test_G1_the_cache_is_created_0700(tmp_path, monkeypatch):
    import stat

    import servogen

    monkeypatch.setenv("SERVOGEN_CACHE", str(tmp_path / "a" / "cache"))
    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    m = servogen.load("a465_planar")
    for d in (tmp_path / "a", tmp_path / "a" / "cache", tmp_path / "a" / "cache" / "build"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d
    key = tmp_path / "a" / "cache" / "key"
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and len(key.read_bytes()) == 32
    assert Path(str(m.library) + ".seal").is_file()


def test_G1_a_cache_writable_by_others_is_refused(tmp_path, capsys, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    monkeypatch.setenv("SERVOGEN_CACHE", str(cache))
    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    _one_line_exit_2(capsys, ["simulate", "paper-circle", "--backend", "compiled",
                              "--path", "per-sample", "--duration", "0.01", "--no-figures",
                              "--out", str(tmp_path / "out")],
                     "writable by others", "chmod go-w")


def test_G1_a_cache_owned_by_someone_else_is_refused(tmp_path, monkeypatch):
    from servogen.codegen import cache as cache_mod
    from servogen.errors import CompilerError

    monkeypatch.setattr(cache_mod.os, "getuid", lambda: os.stat(tmp_path).st_uid + 1)
    with pytest.raises(CompilerError, match="belongs to user id .* not to you"):
        cache_mod.trusted_folder(tmp_path)


def test_G1_a_swapped_library_in_the_cache_is_compiled_again_not_loaded(tmp_path, monkeypatch):
    import servogen
    from servogen.model import loader

    marker = tmp_path / "RAN"
    monkeypatch.setenv("SERVOGEN_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    lib = Path(servogen.load("a465_planar").library)
    good = lib.read_bytes()
    lib.unlink()
    lib.write_bytes(_planted_library(tmp_path, marker))        # same path, other code
    m = loader.Model(loader.resolve("a465_planar"), "compiled")
    import numpy as np

    m.gravity(np.zeros(2), m.pi_nominal)                      # dlopen happens here
    assert not marker.exists()
    assert Path(m.library).read_bytes() == good


def test_G1_a_library_planted_in_OUT_build_is_never_loaded(tmp_path, capsys, monkeypatch):
    # simulate compiles into OUT/build today (branch firstc moves that into the per-user
    # cache, and then nothing at all is loaded from OUT): either way, a library planted
    # there, with an index naming it and a seal forged without the user's key, must not
    # be loaded.
    import hashlib

    from servogen.codegen import compile as compile_mod

    out = tmp_path / "out"
    argv = ["simulate", "paper-circle", "--duration", "0.05", "--no-figures",
            "--no-progress", "--out", str(out)]
    assert cli_main(argv) == 0, capsys.readouterr().err
    marker = tmp_path / "RAN"
    planted = _planted_library(tmp_path, marker)
    n = 0
    for index in out.rglob("index-*.txt"):
        lib = Path(index.read_text().splitlines()[1])
        if lib.is_file():
            lib.unlink()                                      # (it is mapped: a new file)
            lib.write_bytes(planted)
            Path(str(lib) + ".seal").write_text(hashlib.sha256(planted).hexdigest() + "\n")
            n += 1
    d = out / "build" / "fused" / "planted"
    d.mkdir(parents=True, exist_ok=True)
    (d / "libx.so").write_bytes(planted)
    for index in out.rglob("index-*.txt"):                    # and indexes naming it
        names = index.read_text().splitlines()[0]
        index.write_text(f"{names}\n{d / 'libx.so'}\n")
    monkeypatch.setattr(compile_mod, "_LOADED", {})           # as a new process
    assert cli_main(argv) == 0, capsys.readouterr().err
    assert not marker.exists()


# ---------------------------------------------------------------- G1: the write probe
def test_G1_the_write_probe_follows_no_symlink(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".servogen-write-test").symlink_to(victim)
    from servogen.util.atomic import writable_folder

    writable_folder(out)
    assert victim.read_text() == "precious"
    assert (out / ".servogen-write-test").is_symlink()
    assert [p.name for p in out.iterdir()] == [".servogen-write-test"]   # no probe left


# ---------------------------------------------------------------- G2: generate's folder
def _gen(tmp_path, *extra):
    (tmp_path / "my.toml").write_text(ROBOT_TOML)
    return ["generate", str(tmp_path / "my.toml"), "--out", str(tmp_path / "gen"), *extra]


def test_G2_generate_never_replaces_a_symlink_a_file_or_a_foreign_folder(tmp_path, capsys):
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "keep.txt").write_text("keep")
    (tmp_path / "gen").mkdir()
    (tmp_path / "gen" / "my_arm").symlink_to(target)
    _one_line_exit_2(capsys, _gen(tmp_path, "--force"), "symbolic link", "does not replace")
    assert (target / "keep.txt").read_text() == "keep"
    (tmp_path / "gen" / "my_arm").unlink()
    (tmp_path / "gen" / "my_arm").write_text("a file")
    _one_line_exit_2(capsys, _gen(tmp_path, "--force"), "is a file")
    (tmp_path / "gen" / "my_arm").unlink()
    (tmp_path / "gen" / "my_arm").mkdir()
    (tmp_path / "gen" / "my_arm" / "thesis.tex").write_text("years of work")
    _one_line_exit_2(capsys, _gen(tmp_path, "--force"), "no manifest.json")
    assert (tmp_path / "gen" / "my_arm" / "thesis.tex").is_file()


def test_G2_generate_force_replaces_the_folder_atomically(tmp_path, capsys, monkeypatch):
    from servogen.model import generate as gen_mod

    assert cli_main(_gen(tmp_path)) == 0
    model = tmp_path / "gen" / "my_arm"
    old = (model / "manifest.json").read_text()
    (model / "stale.txt").write_text("from the old model")
    # killed between "old aside" and "new in": the old model is kept aside ...
    real_rename, calls = os.rename, []

    def killed(src, dst):
        calls.append((src, dst))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_rename(src, dst)

    monkeypatch.setattr(gen_mod.os, "rename", killed)
    with pytest.raises(KeyboardInterrupt):
        gen_mod.generate(tmp_path / "my.toml", model, force=True)
    monkeypatch.setattr(gen_mod.os, "rename", real_rename)
    assert not model.exists()
    aside = list((tmp_path / "gen").glob(".my_arm-old-*"))
    assert len(aside) == 1 and (aside[0] / "manifest.json").read_text() == old
    # ... and the next generate (its pid dead: here, made to look so) puts it back first
    pid = aside[0].name.split("-")[2]
    dead = aside[0].with_name(aside[0].name.replace(f"-{pid}-", "-999999999-"))
    aside[0].rename(dead)
    for p in (tmp_path / "gen").glob(".my_arm-new-*"):
        p.rename(p.with_name(p.name.replace(f"-{pid}-", "-999999999-")))
    assert gen_mod.generate(tmp_path / "my.toml", model).regenerated is False  # old is back
    assert (model / "stale.txt").is_file()
    assert sorted(p.name for p in (tmp_path / "gen").iterdir()) == ["my_arm"]
    # a normal --force: the new model in, nothing of the old one left
    assert cli_main(_gen(tmp_path, "--force")) == 0
    assert not (model / "stale.txt").exists()
    assert sorted(p.name for p in (tmp_path / "gen").iterdir()) == ["my_arm"]


# ---------------------------------------------------------------- G4: --out
@pytest.mark.parametrize("cmd", ["generate", "sweep", "simulate"])
def test_G4_out_that_is_a_file_is_one_line(tmp_path, capsys, cmd):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "my.toml").write_text(ROBOT_TOML)
    (tmp_path / "s.toml").write_text(SWEEP_TOML.format(name="s"))
    argv = {"generate": ["generate", str(tmp_path / "my.toml")],
            "sweep": ["sweep", str(tmp_path / "s.toml"), "--no-progress"],
            "simulate": ["simulate", "paper-circle"]}[cmd]
    _one_line_exit_2(capsys, argv + ["--out", str(tmp_path / "afile")], "afile",
                     "choose another --out")


@pytest.mark.parametrize("cmd", ["generate", "sweep", "simulate"])
def test_G4_a_read_only_out_is_one_line(tmp_path, capsys, monkeypatch, cmd):
    import errno
    import tempfile

    def read_only(*a, **k):  # what a read-only file system answers (root or not)
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    (tmp_path / "my.toml").write_text(ROBOT_TOML)
    (tmp_path / "s.toml").write_text(SWEEP_TOML.format(name="s"))
    argv = {"generate": ["generate", str(tmp_path / "my.toml")],
            "sweep": ["sweep", str(tmp_path / "s.toml"), "--no-progress"],
            "simulate": ["simulate", "paper-circle"]}[cmd]
    _one_line_exit_2(capsys, argv + ["--out", str(tmp_path / "ro")], "Read-only file system",
                     "choose another --out")


# ---------------------------------------------------------------- G3: absurd numbers
def test_G3_absurd_inertias_are_refused_not_written_as_infinity(tmp_path, capsys):
    # each number finite; m2 * l1^2 (in the first base parameter) is not
    (tmp_path / "big.toml").write_text(ROBOT_TOML.replace("length = 0.4", "length = 40.0")
                                       .replace("m = 1.2", "m = 1e308"))
    _one_line_exit_2(capsys, ["generate", str(tmp_path / "big.toml"), "--out",
                              str(tmp_path / "gen")], "not finite")
    assert not (tmp_path / "gen" / "my_arm").exists()
    assert [p.name for p in (tmp_path / "gen").iterdir()] == []


def test_G3_an_absurd_link_length_is_one_line(tmp_path, capsys):
    # each derived parameter would be finite-looking input squared: the regressor overflows
    # (was an OverflowError, exit 70)
    (tmp_path / "long.toml").write_text(ROBOT_TOML.replace("length = 0.4", "length = 1e308"))
    _one_line_exit_2(capsys, ["generate", str(tmp_path / "long.toml"), "--out",
                              str(tmp_path / "gen")], "regressor is not finite", "SI values")
    assert [p.name for p in (tmp_path / "gen").iterdir()] == []


# ---------------------------------------------------------------- G3: URDF limits
def _urdf_cli(tmp_path, text, tip="c2", name="big"):
    (tmp_path / "r.urdf").write_text(text)
    return ["generate", str(tmp_path / "r.urdf"), "--base", "base", "--tip", tip, "--name",
            name, "--out", str(tmp_path / "gen")]


def test_G3_urdf_size_links_and_chain_length_are_bounded(tmp_path, capsys):
    from urdf_big import big_urdf

    from servogen.robots import urdf

    _one_line_exit_2(capsys, _urdf_cli(tmp_path, big_urdf(10, 2, urdf.MAX_URDF_BYTES + 1000)),
                     "bytes, more than the")
    _one_line_exit_2(capsys, _urdf_cli(tmp_path, big_urdf(urdf.MAX_ELEMENTS + 1, 2)),
                     f"{urdf.MAX_ELEMENTS + 1} <link> elements")
    m = urdf.MAX_CHAIN_JOINTS + 1
    _one_line_exit_2(capsys, _urdf_cli(tmp_path, big_urdf(m + 1, m), tip=f"c{m}"),
                     f"{m} movable joints, more than the {urdf.MAX_CHAIN_JOINTS}")


def test_G3_a_deep_tree_of_fixed_links_merges_without_recursion(tmp_path):
    import sys

    from urdf_big import big_urdf

    from servogen.robots.urdf import MAX_ELEMENTS, load_urdf

    n = MAX_ELEMENTS                      # 1997 fixed links deep below c2
    assert n > sys.getrecursionlimit()
    (tmp_path / "deep.urdf").write_text(big_urdf(n, 2))
    chain = load_urdf(tmp_path / "deep.urdf", base="base", tip="c2")
    assert chain.n == 2
    assert chain.joints[1].inertial.m == pytest.approx(n - 2)   # 1 kg per link, merged


XXE = """<?xml version="1.0"?>
<!DOCTYPE robot [<!ENTITY secret SYSTEM "file:///etc/hostname">]>
<robot name="x"><link name="base">&secret;</link>
<joint name="j" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/></joint>
<link name="tip"/></robot>
"""


def test_G3_a_urdf_that_does_not_parse_strictly_is_refused_with_the_parsers_message(tmp_path, capsys):
    _one_line_exit_2(capsys, _urdf_cli(tmp_path, XXE, tip="tip"), "declares a DTD",
                     "expands no XML entities")
    undeclared = XXE.replace(XXE.splitlines()[1] + "\n", "")
    line = _one_line_exit_2(capsys, _urdf_cli(tmp_path, undeclared, tip="tip"), "is not XML",
                            "Entity 'secret' not defined")
    assert "tip is not below" not in line and "not below" not in line


@pytest.mark.parametrize("edit, words", [
    (('ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"',
      'ixx="1e308" ixy="0" ixz="0" iyy="1e308" iyz="0" izz="1e308"'), ["not finite"]),
    (('<origin xyz="0 0.04 -0.2" rpy="0.3 0 0"/>', '<origin xyz="1e308 1e308 -0.2" rpy="0.3 0 0"/>'),
     ["not finite"]),
    # a movable joint's origin: finite frames, a regressor that overflows (was exit 70)
    (('<origin xyz="0.05 0 0.3" rpy="1.5707963267948966 0 0.4"/>',
      '<origin xyz="1e308 0 0.3" rpy="1.5707963267948966 0 0.4"/>'),
     ["regressor is not finite", "use SI values"]),
    (('<origin xyz="0.01 0.02 0.15" rpy="0.1 -0.2 0.3"/>',
      '<origin xyz="1e308 0.02 0.15" rpy="0.1 -0.2 0.3"/>'), ["com", "finite"]),
], ids=["inertia", "fixed-joint-origin", "joint-origin", "com"])
def test_G3_absurd_urdf_numbers_are_one_line_and_no_numpy_warning(tmp_path, capsys, edit, words):
    import warnings

    from test_urdf import PRISMATIC_URDF

    text = PRISMATIC_URDF.replace(*edit)
    assert text != PRISMATIC_URDF
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # a RuntimeWarning would fail here
        _one_line_exit_2(capsys, _urdf_cli(tmp_path, text, tip="tool", name="s"), *words)


def test_G3_a_huge_but_finite_axis_is_a_direction(tmp_path):
    import warnings

    from test_urdf import PRISMATIC_URDF

    from servogen.robots.urdf import load_urdf

    (tmp_path / "a.urdf").write_text(PRISMATIC_URDF.replace('<axis xyz="0 0 1"/>',
                                                            '<axis xyz="0 1e308 1e308"/>'))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chain = load_urdf(tmp_path / "a.urdf", base="base", tip="tool")
    assert chain.joints[0].axis == pytest.approx((0.0, 2**-0.5, 2**-0.5))


# ---------------------------------------------------------------- G4: Ctrl-C, full disks
def test_G4_ctrl_c_while_the_parser_is_built_is_one_line(capsys, monkeypatch):
    import servogen.cli as cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert cli.main(["list"]) == 130
    err = capsys.readouterr().err
    assert err == "servogen: interrupted\n"


def _processes_naming(text):
    """The pids of the processes whose command line holds ``text`` (Linux's /proc)."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text in (d / "cmdline").read_bytes().decode("utf-8", "replace"):
                    found.append(int(d.name))
            except OSError:
                pass
    return found


EARLY_COMMANDS = {"list": ["list"],
                  "simulate": ["simulate", "paper-circle", "--duration", "2", "--out", "{tmp}/o"],
                  "generate": ["generate", "a465_planar", "--out", "{tmp}/gen", "--force"]}


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("delay", [0.001, 0.05, 0.15, 0.3])
@pytest.mark.parametrize("command", sorted(EARLY_COMMANDS))
def test_G4_ctrl_c_in_the_first_half_second_prints_no_traceback(tmp_path, command, delay):
    # SIGINT ``delay`` s after servogen.cli's first line runs, in a process that then does
    # what the console script does (``from servogen.cli import main; sys.exit(main())``);
    # servogen.cli's code is found and read before the timer is set. Before that moment
    # Python's own start-up runs (its site module, the search for servogen), which no code
    # of servogen's can answer (docs/robustness.md), nor can the module's first statements
    # before its first ``try`` (some microseconds). It lands while servogen.cli loads or
    # argparse imports (1 ms), the parser is built, the sub-command's heavy imports run, the
    # run is set up, or (simulate) the figure helper is forked and warms up.
    import subprocess
    import sys

    code = ("import importlib.util, os, signal, sys\n"
            "spec = importlib.util.find_spec('servogen.cli')\n"
            "cli = importlib.util.module_from_spec(spec)\n"
            "sys.modules['servogen.cli'] = cli\n"
            "code = spec.loader.get_code('servogen.cli')\n"
            "signal.signal(signal.SIGALRM, lambda *a: os.kill(os.getpid(), signal.SIGINT))\n"
            f"signal.setitimer(signal.ITIMER_REAL, {delay})\n"
            "exec(code, cli.__dict__)\n"
            "sys.exit(cli.main())\n")
    argv = [a.format(tmp=tmp_path) for a in EARLY_COMMANDS[command]]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    p = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, env=env,
                       text=True, timeout=300, cwd=tmp_path)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in p.stderr and "Fatal" not in p.stderr, p.stderr
    if p.returncode == 0:  # done before the signal (a quick ``list``): nothing said
        assert command == "list" and not lines, p.stderr
    else:
        assert p.returncode == 130, (p.returncode, p.stderr)
        assert len(lines) == 1 and "interrupted" in lines[0], p.stderr
    assert not _processes_naming(str(tmp_path)), "a helper process was left behind"


def test_G4_a_full_disk_is_one_line_exit_2(capsys, monkeypatch):
    import errno

    import servogen.cli.listing as listing

    def full(args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/results/x.parquet")

    monkeypatch.setattr(listing, "run_list", full)  # the parser is built in main()
    line = _one_line_exit_2(capsys, ["list"], "/results/x.parquet", "No space left on device")
    assert line.startswith("servogen list: OSError")


@pytest.fixture
def tiny_disk(tmp_path):
    """A real full disk: a 64 KiB tmpfs mounted at ``tmp_path/disk`` (mounting needs root;
    skipped where it is not permitted), unmounted afterwards."""
    import shutil
    import subprocess

    d = tmp_path / "disk"
    d.mkdir()
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if p.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _leave_free(disk, kib):
    """Fill ``disk`` until ``kib`` KiB are left."""
    st = os.statvfs(disk)
    (disk / "filler").write_bytes(b"\0" * max(0, st.f_bavail * st.f_frsize - kib * 1024))


def test_G4_a_write_on_a_full_disk_names_the_file_and_keeps_the_old_one(tiny_disk):
    import errno

    from servogen.util.atomic import write_text

    target = tiny_disk / "sweep.json"
    write_text(target, "old\n")
    _leave_free(tiny_disk, 4)
    with pytest.raises(OSError) as e:
        write_text(target, "x" * 100_000)
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(target)
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler", "sweep.json"]


@pytest.mark.slow
@pytest.mark.parametrize("free_kib", [5, 14])  # the first part, or a later one, does not fit
def test_G4_a_sweep_on_a_full_disk_is_one_line_and_leaves_no_process(tmp_path, tiny_disk,
                                                                     free_kib):
    # A LocalCluster of two workers; the disk fills while runs are still going. The
    # processes the sweep started carry a mark in their environment: none may be left once
    # the command has returned (half a second for the kernel to finish them).
    import subprocess
    import sys
    import time
    import uuid

    spec = tmp_path / "sw.toml"
    spec.write_text(SWEEP_TOML.format(name="s").replace(
        "values = [10.0]", "values = [5.0, 10.0, 15.0, 20.0, 25.0, 30.0]\n"
        "[[axis]]\nkey = \"duration\"\nvalues = [0.5]"))
    _leave_free(tiny_disk, free_kib)
    mark = uuid.uuid4().hex
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src"),
           "SERVOGEN_TEST_MARK": mark}
    p = subprocess.run([sys.executable, "-m", "servogen.cli", "sweep", str(spec), "--workers",
                        "2", "--out", str(tiny_disk / "s"), "--no-progress"],
                       capture_output=True, text=True, env=env, timeout=600)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "No space left on device" in lines[0] and str(tiny_disk / "s") in lines[0], lines[0]
    end = time.monotonic() + 0.5
    while (left := _environ_marked(mark)) and time.monotonic() < end:
        time.sleep(0.05)
    assert not left, f"processes left behind: {left}"


def _environ_marked(mark):
    """The pids of live processes whose environment holds ``mark`` (Linux's /proc)."""
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if mark.encode() in (d / "environ").read_bytes():
                    found.append(int(d.name))
            except OSError:
                pass
    return found


def test_G4_results_are_standard_json(tmp_path):
    import numpy as np

    from servogen.sim.result import REQUIRED, Result

    n = 5
    sig = {k: np.zeros((n, 2)) for k in REQUIRED}
    sig["t"] = np.linspace(0, 1, n)
    sig["theta_hat"] = np.zeros((n, 3))
    sig["y"][:, 0] = np.nan                        # a diverged run: NaN metrics
    Result(sig, {"duration": 1.0, "x": float("inf")}, status="non-finite").save(tmp_path)

    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")

    doc = json.loads((tmp_path / "summary.json").read_text(), parse_constant=refuse)
    assert doc["meta"]["x"] is None and doc["metrics"]["tracking_max_px"][0] is None
