"""Sweeps under faults (issue 28): a Ctrl-C is one line with the rows kept; the folder is
locked; ``--resume`` refuses what is not the same experiment and sets aside parts it
cannot trust; the number of runs and of workers is bounded; cluster addresses are checked
and every connection step has a time limit; TLS with a security file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from servogen.sweep.results import read_runs, read_sweep_json

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

LONG = """
name = "faults"
base = "paper-circle"
[set]
duration = 20.0
[[axis]]
key = "gains.Gamma"
values = [100.0, 1000.0, 300.0, 30.0]
[[axis]]
key = "theta_hat0_factor"
values = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(SRC) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _sweep_proc(spec, out, log, *extra):
    """``servogen sweep`` in its own process group with SIGINT at its default (as on a
    terminal: a Ctrl-C reaches every process of the group, the workers included)."""
    return subprocess.Popen(
        [sys.executable, "-m", "servogen.cli", "sweep", str(spec), "--out", str(out),
         "--no-progress", "--no-figures", *extra],
        stdout=log, stderr=subprocess.STDOUT, env=_env(), start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_parts(proc, out, n, logfile, timeout=180):
    parts = out / "runs.parquet"
    t_end = time.monotonic() + timeout
    while len(list(parts.glob("part-*.parquet"))) < n:
        assert proc.poll() is None, Path(logfile).read_text()
        assert time.monotonic() < t_end, f"fewer than {n} parts within {timeout} s"
        time.sleep(0.05)


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_is_one_line_and_keeps_the_rows(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(LONG)
    out, logfile = tmp_path / "o", tmp_path / "sweep.log"
    with open(logfile, "w") as log:
        proc = _sweep_proc(spec, out, log, "--workers", "2")
        try:
            _wait_parts(proc, out, 2, logfile)
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
            rc = proc.wait(60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    text = logfile.read_text()
    assert rc == 130, text
    lines = text.splitlines()
    assert len(lines) == 1, text  # no Dask or worker traceback
    assert lines[0].startswith("servogen sweep: interrupted by SIGINT: ")
    assert "--resume" in lines[0] and str(out) in lines[0]
    kept = read_runs(out)
    assert 2 <= len(kept) < 24 and kept["run"].is_unique
    assert f"{len(kept)} of 24 runs kept" in lines[0]
    doc = read_sweep_json(out)
    assert doc["state"] == "interrupted" and doc["stopped_by"] == "SIGINT"
    assert not (out / "figures").exists()


def test_a_stop_request_in_the_api_returns_the_rows_so_far(tmp_path):
    """``sweep(..., stop=)`` with the stop already asked for: nothing runs, the state is
    interrupted, sweep.json says so (no cluster is needed to decide it: a fake client)."""
    from servogen.sweep.run import sweep
    from servogen.util.interrupt import StopRequest

    class Fake:
        class scheduler:
            address = "tcp://fake:1"

        def scheduler_info(self):
            return {"workers": {"w": {}}}

        def map(self, f, points, **kw):
            raise AssertionError("nothing is submitted after a stop")

    stop = StopRequest()
    stop.request(signal.SIGINT)
    spec = tmp_path / "spec.toml"
    spec.write_text(LONG)
    df = sweep(spec, client=Fake(), out=tmp_path / "o", stop=stop)
    assert df.attrs["state"] == "interrupted" and len(df) == 0
    assert read_sweep_json(tmp_path / "o")["state"] == "interrupted"


def test_the_workers_build_folder_is_in_the_one_cache(monkeypatch, tmp_path):
    from servogen.model.loader import build_root
    from servogen.sweep.execute import default_build_dir

    monkeypatch.delenv("SERVOGEN_BUILD_DIR", raising=False)
    monkeypatch.setenv("SERVOGEN_CACHE", str(tmp_path / "cache"))
    assert Path(default_build_dir()) == build_root() / "sweep" == tmp_path / "cache/build/sweep"
    monkeypatch.setenv("SERVOGEN_BUILD_DIR", str(tmp_path / "b"))
    assert Path(default_build_dir()) == tmp_path / "b" / "sweep"
