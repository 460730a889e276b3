"""Build and run an exported controller folder with its own Makefile: the harness, the
benchmark, the sanitizer build.

Used by ``servogen export-controller --measure``, the tests and the benchmarks; knows the
folder only through its Makefile targets and the programs' output formats.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from servogen.errors import CompilerError

#: Flags the exported Makefile uses by default (``CFLAGS ?= -std=c99 $(OPT) $(WARN)``).
DEFAULT_CFLAGS = "-std=c99 -O2 -Wall -Wextra -pedantic"
#: The warning-free check: the default flags with warnings as errors.
STRICT_CFLAGS = DEFAULT_CFLAGS + " -Werror"


def _run(cmd: list[str], cwd: Path, what: str) -> subprocess.CompletedProcess[str]:
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    except OSError as e:
        raise CompilerError(f"{what}: could not run {cmd[0]!r}: {e}") from None
    if proc.returncode != 0:
        raise CompilerError(f"{what} failed (exit {proc.returncode}) in {cwd}.\ncommand: "
                            f"{' '.join(cmd)}\n--- output ---\n{proc.stdout}{proc.stderr}")
    return proc


def make(folder: Path | str, *targets: str, cflags: str = STRICT_CFLAGS,
         cc: str | None = None) -> subprocess.CompletedProcess[str]:
    """``make TARGETS CFLAGS=... [CC=...]`` in ``folder``; returns the completed process.

    Parameters
    ----------
    folder : path
        The exported folder.
    *targets : str
        The make targets.
    cflags : str
        The compiler flags.
    cc : str, optional
        The compiler.

    Returns
    -------
    subprocess.CompletedProcess
        The process.
    """
    if shutil.which("make") is None:
        raise CompilerError("`make` not found; install it (e.g. "
                            "`apt-get install make`) or build with CMake")
    cmd = ["make", "--no-print-directory", *targets, f"CFLAGS={cflags}"]
    if cc:
        cmd.append(f"CC={cc}")
    return _run(cmd, Path(folder), f"make {' '.join(targets)}")


def run_harness(folder: Path | str, duration: float) -> str:
    """Run ``./harness DURATION`` in ``folder``; returns its CSV text.

    Parameters
    ----------
    folder : path
        The exported folder (built).
    duration : float
        Seconds of closed loop.

    Returns
    -------
    str
        The CSV.
    """
    return _run(["./harness", repr(float(duration))], Path(folder), "harness").stdout


def run_bench(folder: Path | str, samples: int = 10000, repeats: int = 15,
              cflags: str = DEFAULT_CFLAGS) -> dict[str, Any]:
    """Build ``bench_prog`` with ``cflags`` and run it; returns a dict of medians and
    minima in ns (``controller_step_ns``, ``plant_step_ns``, each ``(median, min)``), the
    flags, the compiler's first version line, the CPU and the load average.

    Parameters
    ----------
    folder : path
        The exported folder.
    samples : int
        Steps per timing.
    repeats : int
        Timings.
    cflags : str
        The compiler flags.

    Returns
    -------
    dict
        The measurements.
    """
    make(folder, "bench_prog", cflags=cflags)
    out = _run(["./bench_prog", str(samples), str(repeats)], Path(folder), "bench").stdout
    res = {"cflags": cflags, "samples": samples, "repeats": repeats}
    for key in ("controller_step_ns", "plant_step_ns"):
        m = re.search(rf"{key} median ([0-9.]+) min ([0-9.]+)", out)
        if m is None:  # (was an AttributeError on None)
            raise CompilerError(f"bench: no '{key} median ... min ...' line in its output:\n{out}")
        res[key] = (float(m.group(1)), float(m.group(2)))
    cc = os.environ.get("CC", "cc")
    try:
        res["compiler"] = subprocess.run([cc, "--version"], capture_output=True, check=False,
                                         text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        res["compiler"] = cc
    res["cpu"] = _cpu()
    res["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return res


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def measured_text(res: Mapping[str, Any]) -> str:
    """The README's "Cost per step" paragraph for a :func:`run_bench` result.

    Parameters
    ----------
    res : dict
        A :func:`run_bench` result.

    Returns
    -------
    str
        The paragraph.
    """
    c, p = res["controller_step_ns"], res["plant_step_ns"]
    return (
        f"Measured at export with `make bench` ({res['samples']} samples of a closed loop "
        f"replayed {res['repeats']} times), `{res['compiler']}`, `CFLAGS={res['cflags']}`, "
        f"{res['cpu']}, load average {res['load']:.2f}:\n\n"
        "| call | median | min |\n|---|---|---|\n"
        f"| `_step` (controller) | {c[0]:.0f} ns | {c[1]:.0f} ns |\n"
        f"| `_plant_step` (RK4 substeps of one sample) | {p[0]:.0f} ns | {p[1]:.0f} ns |\n")
