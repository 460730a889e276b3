"""A wheel built with ``python -m build``, installed in a fresh venv outside the repository,
works from an empty folder: it loads a preset (compiled into the per-user cache), simulates
the paper briefly, generates a TOML robot into ./generated and loads it by name — and
writes nothing into site-packages.

The venv is a plain one (no system site-packages); the wheel is installed without
dependencies, which come from this interpreter's environment through a ``.pth`` file
(fast, no download of numpy & co.).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEPS = ("numpy", "sympy", "mpmath", "casadi", "matplotlib", "tqdm", "pydantic", "pydantic_core",
        "platformdirs", "typing_extensions", "annotated_types", "typing_inspection")

TOML = """\
name = "wheel_arm"
kind = "planar"
[[links]]
length = 0.4
m = 3.0
cx = 0.2
Izz = 0.05
fv = 0.2
[[links]]
joint = "prismatic"
length = 0.3
m = 1.2
cx = 0.12
Izz = 0.01
"""

CHECK_PRESET = """
import sys, servogen
m = servogen.load("a465_planar")
print(m.path)
print(m.library)
print(m.inverse_dynamics([0.3, 1.0], [0.1, 0.2], [0.0, 0.0], m.pi_nominal).tolist())
print("sympy" in sys.modules)
"""

CHECK_MINE = """
import servogen
m = servogen.load("wheel_arm")
print(m.path)
q = [0.3, 0.05]
tau = m.inverse_dynamics(q, q, q, m.pi_nominal)
Y = m.regressor(q, q, q)
print(float(abs(Y @ m.theta_nominal - tau).max()))
"""


def _dep_dirs() -> list[str]:
    import importlib

    out = []
    for name in DEPS:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        f = Path(mod.__file__).resolve()
        d = f.parents[1] if f.name == "__init__.py" else f.parent
        if str(d) not in out:
            out.append(str(d))
    return out


def _run(args, cwd, env, timeout=300):
    p = subprocess.run(args, cwd=cwd, env=env, check=False, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{args} failed ({p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def _files(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_from_an_empty_folder(tmp_path):
    src = tmp_path / "src_copy"
    shutil.copytree(REPO / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    shutil.copytree(REPO / "generated", src / "generated", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / f, src / f)
    dist = tmp_path / "dist"
    p = subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(src)],
                       check=False, capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and any(w in p.stdout + p.stderr for w in ("NewConnectionError", "Could not find a version")):
        pytest.skip("python -m build needs the package index for its build environment")
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    (wheel,) = dist.glob("servogen-*.whl")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, os.environ)
    py = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--quiet", str(wheel)],
         tmp_path, os.environ)
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp_path, os.environ).strip())
    (site / "_servogen_test_deps.pth").write_text("\n".join(_dep_dirs()) + "\n")
    installed = _files(site / "servogen")
    assert "generated/a465_planar/manifest.json" in installed

    empty = tmp_path / "empty"
    empty.mkdir()
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("SERVOGEN_") and k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(SERVOGEN_CACHE=str(cache), MPLBACKEND="Agg", PATH=f"{venv / 'bin'}:{env.get('PATH', '')}")

    out = _run([str(py), "-c", CHECK_PRESET], empty, env).splitlines()
    assert Path(out[0]) == site / "servogen" / "generated" / "a465_planar"
    assert Path(out[1]).is_file() and cache in Path(out[1]).parents
    assert out[3] == "False"                      # loading a preset does not import SymPy

    _run([str(venv / "bin" / "servogen"), "simulate", "paper-circle", "--duration", "0.3", "--out", "res"], empty, env)
    assert (empty / "res" / "result.npz").is_file() and (empty / "res" / "summary.json").is_file()

    (empty / "my.toml").write_text(TOML)
    _run([str(venv / "bin" / "servogen"), "generate", "my.toml"], empty, env)
    assert (empty / "generated" / "wheel_arm" / "manifest.json").is_file()
    out = _run([str(py), "-c", CHECK_MINE], empty, env).splitlines()
    assert Path(out[0]) == empty / "generated" / "wheel_arm"
    assert float(out[1]) < 1e-12

    assert _files(site / "servogen") == installed, "something was written into site-packages"
    assert not any(p.suffix in (".so", ".dylib", ".dll") for p in (REPO / "src").rglob("*"))
