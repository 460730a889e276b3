"""The committed generated/ folders are exactly what the generator makes today (golden);
generation is deterministic and cached; ``servogen generate`` works on a user TOML robot.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

import servogen
from servogen.cli import main as cli_main
from servogen.model.generate import generate, input_key

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"  # the packaged presets


def tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def differing(a: Path, b: Path) -> list[str]:
    ta, tb = tree(a), tree(b)
    return sorted(k for k in set(ta) | set(tb) if ta.get(k) != tb.get(k))


def assert_golden(name, tmp_path):
    committed = GENERATED / name
    assert (committed / "manifest.json").is_file(), f"generated/{name} is missing: run `make generate`"
    rep = generate(name, tmp_path / name, force=True)
    assert rep.regenerated
    diff = differing(tmp_path / name, committed)
    assert not diff, (
        f"generated/{name} is stale: run `make generate` (or `servogen generate {name} --force`) "
        f"and commit. Differing files: {', '.join(diff)}"
    )


@pytest.mark.parametrize("name", ["a465_planar", "pelican"])
def test_committed_artifacts_are_current(name, tmp_path):
    assert_golden(name, tmp_path)


@pytest.mark.slow
def test_committed_puma560_is_current(tmp_path):  # about a minute
    assert_golden("puma560", tmp_path)


def test_generation_is_deterministic(tmp_path):
    a = generate("pelican", tmp_path / "a" / "pelican", force=True)
    b = generate("pelican", tmp_path / "b" / "pelican", force=True)
    assert a.regenerated and b.regenerated
    assert tree(a.out_dir) == tree(b.out_dir)
    assert not differing(a.out_dir, b.out_dir)


def test_generation_is_cached_and_force_regenerates(tmp_path):
    out = tmp_path / "a465_planar"
    first = generate("a465_planar", out)
    assert first.regenerated and set(first.timings) >= {"derive", "convert", "write"}
    mtimes = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    second = generate("a465_planar", out)
    assert second.regenerated is False and second.timings == {}
    assert "up to date" in second.line() and "--force" in second.line()
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == mtimes
    # the cache key is the description and the versions, recorded in the manifest
    man = json.loads((out / "manifest.json").read_text())
    assert man["input_key"] == input_key(servogen.robots.load_robot("a465_planar"))
    forced = generate("a465_planar", out, force=True)
    assert forced.regenerated
    assert tree(out) == {str(p.relative_to(out)): p.read_bytes() for p in mtimes}  # same bytes again
    assert not (tmp_path / "a465_planar.tmp").exists()


def test_stale_manifest_is_regenerated(tmp_path):
    out = tmp_path / "a465_planar"
    generate("a465_planar", out)
    man = json.loads((out / "manifest.json").read_text())
    man["input_key"] = "0" * 64
    (out / "manifest.json").write_text(json.dumps(man))
    assert generate("a465_planar", out).regenerated
    (out / "manifest.json").write_text("{ not json")
    assert generate("a465_planar", out).regenerated
    assert not differing(out, GENERATED / "a465_planar")


TWO_LINK_TOML = '''\
name = "my_arm"
kind = "planar"
gravity = true
g0 = 9.81
target = [0.02, 0.0]
source = "a test arm"

[[links]]
length = 0.4
m = 3.0
cx = 0.2
cy = 0.01
Izz = 0.05
fv = 0.4
fc = 0.1

[[links]]
length = 0.3
m = 1.2
cx = 0.12
cy = 0.0
Izz = 0.01
fv = 0.2
fc = 0.05
zeros = ["cy"]
'''


def test_cli_generates_a_loadable_user_robot(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(tmp_path / "build"))
    toml = tmp_path / "my.toml"
    toml.write_text(TWO_LINK_TOML)
    out = tmp_path / "out"
    assert cli_main(["generate", str(toml), "--out", str(out)]) == 0
    assert "my_arm: generated" in capsys.readouterr().out
    folder = out / "my_arm"
    names = {p.name for p in folder.iterdir()}
    assert {"my_arm.c", "my_arm.h", "manifest.json", "README.md", "inverse_dynamics.casadi",
            "regressor_y.casadi"} <= names
    man = json.loads((folder / "manifest.json").read_text())
    assert man["robot"] == "my_arm" and man["n"] == 2 and "cy1" in man["layouts"]["pi"]
    assert set(man["functions"]) == {p[:-7] for p in names if p.endswith(".casadi")}
    assert cli_main(["generate", str(toml), "--out", str(out)]) == 0
    assert "up to date" in capsys.readouterr().out

    models = {b: servogen.load(folder, backend=b) for b in ("compiled", "casadi", "sympy")}
    ref = models["casadi"]
    assert ref.name == "my_arm" and ref.path == folder
    assert Path(models["compiled"].library).is_relative_to(tmp_path / "build")
    for name in ref.function_names:
        rng = np.random.default_rng([1, zlib.crc32(name.encode())])  # per function: the draws
        for _ in range(2):                                           # don't shift as functions are added
            args = []
            for d in man["functions"][name]["inputs"]:
                r = d["shape"][0]
                if d["name"] == "q":
                    v = np.array([rng.uniform(-3, 3), rng.uniform(0.4, 2.7)])
                elif d["name"] == "pi":
                    v = ref.pi_nominal * rng.uniform(0.8, 1.2, r)
                elif d["name"] == "cam":
                    v = np.array([72727, 0.008, 1.2, rng.uniform(-3, 3), 0.413, 0.137, 320, 240])
                else:
                    v = rng.uniform(-1, 1, r)
                args.append(v)
            want = np.asarray(ref.call(name, *args))  # several outputs: stacked
            scale = max(np.max(np.abs(want)), 1e-300)
            for b in ("compiled", "sympy"):
                got = np.asarray(models[b].call(name, *args))
                assert np.max(np.abs(got - want)) <= 1e-12 * scale, f"my_arm.{name} {b} vs casadi"
    # the TOML's cy1 is kept: theta has the MY1 combination
    assert any(t.startswith("MY1") for t in ref.theta_names)
    q, qd, qdd = np.array([0.2, 1.0]), np.array([0.3, -0.4]), np.array([1.0, 2.0])
    tau = ref.inverse_dynamics(q, qd, qdd, ref.pi_nominal)
    np.testing.assert_allclose(ref.regressor(q, qd, qdd) @ ref.theta_nominal, tau, rtol=1e-12)


def test_cli_subprocess_and_usage_errors(tmp_path):
    toml = tmp_path / "my.toml"
    toml.write_text(TWO_LINK_TOML)
    env = {**os.environ, "SERVOGEN_BUILD_DIR": str(tmp_path / "build")}
    run = lambda *a: subprocess.run([sys.executable, "-m", "servogen.cli", "generate", *a],  # noqa: E731
                                    cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    p = run("my.toml", "--out", "gen")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "gen" / "my_arm" / "manifest.json").is_file()
    p = run()
    assert p.returncode == 2 and "name a preset, a TOML file, or --all" in p.stderr


def test_output_path_containing_the_c_file_name(tmp_path):
    """CasADi rejects an output prefix containing '<name>.c'; the generator must not care
    what the user's folder is called (this once failed when a temporary name began with c)."""
    out = tmp_path / "work.a465_planar.c_files" / "a465_planar"
    assert generate("a465_planar", out, force=True).regenerated
    assert not differing(out, GENERATED / "a465_planar")
