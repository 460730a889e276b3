"""Interruption and atomic writes (issue 15): SIGINT/SIGTERM during ``servogen simulate``
leave the partial result with status ``interrupted``; a failure while writing a result
file leaves the old file."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from runtime_model import get_model

from servogen.util.atomic import atomic_path, atomic_write, write_text
from servogen.util.interrupt import StopRequest, interruptible
from servogen.sim.result import Result
from servogen.sim.simulation import simulate

SERVOGEN = Path(sys.executable).with_name("servogen")


@pytest.fixture(scope="module")
def model():
    return get_model()


# ------------------------------------------------------------------ the context manager
def test_interruptible_records_the_signal_and_restores_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with interruptible() as stop:
        assert not stop and stop.exit_code == 0
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)  # the handler runs between bytecodes
        assert stop.requested and stop.signame == "SIGTERM" and stop.exit_code == 143
        with pytest.raises(KeyboardInterrupt):  # a second signal: stop at once
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
    assert signal.getsignal(signal.SIGTERM) is before


class _StopAfter(StopRequest):
    """A stop requested after ``n`` looks at it (a signal arriving mid-run)."""

    def __init__(self, n):
        super().__init__()
        self.n = n

    @property
    def requested(self):
        self.n -= 1
        if self.n < 0 and self.signum is None:
            self.signum = int(signal.SIGINT)
        return self.signum is not None


@pytest.mark.parametrize("path", ["fused", "per-sample"])
def test_a_stop_mid_run_keeps_the_samples_so_far(model, path):
    r = simulate("paper-circle", model=model, duration=20.0, path=path, compile=False,
                 stop=_StopAfter(2))
    assert r.status == "interrupted" and "SIGINT" in r.message
    assert len(r.t) == 3000 and r.t[-1] == pytest.approx(2.999)  # three blocks of 1000
    assert f"t = {r.t[-1]:.4f} s" in r.message
    assert np.all(np.isfinite(r.tau)) and r.metrics()["n_samples"] == 3000


def test_a_stop_during_the_demo_saves_that_run_and_skips_the_rest(model, tmp_path):
    import io

    from servogen.cli.simulate import run_demo

    summary = run_demo(tmp_path, stream=io.StringIO(), stop=_StopAfter(1), model=model,
                       duration=5.0, compile=False)
    assert list(summary) == ["paper-circle"] and summary["paper-circle"]["status"] == "interrupted"
    assert Result.load(tmp_path / "paper-circle").status == "interrupted"
    assert not (tmp_path / "paper-circle" / "figures").exists()
    assert not (tmp_path / "paper-circle-45").exists()


# ------------------------------------------------------------------ servogen simulate, killed
def _start(tmp_path, *args):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [str(SERVOGEN), "simulate", "paper-circle", "--duration", "3600", "--out", str(out),
         "--no-compile", "--no-progress", "--record-every", "10", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not out.exists():  # made just before the interruptible block
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    time.sleep(1.5)
    return proc, out


@pytest.mark.parametrize(("sig", "path", "code"), [(signal.SIGTERM, "fused", 143),
                                                    (signal.SIGINT, "per-sample", 130)])
def test_signal_during_simulate_writes_the_partial_result(tmp_path, sig, path, code):
    proc, out = _start(tmp_path, "--path", path)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr
    assert f"interrupted by {sig.name}" in lines[0] and str(out) in lines[0]
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and sig.name in doc["message"]
    r = Result.load(out)
    t_stop = float(doc["message"].split("t = ")[1].split(" s")[0])
    assert 0 < t_stop < 3600 and r.t[-1] == pytest.approx(t_stop)
    assert np.allclose(np.diff(r.t[:-1]), 0.01)  # every 10th sample up to the stop
    assert doc["metrics"]["n_samples"] == round(t_stop / 1e-3) + 1
    assert not list(out.glob(".*.tmp"))


# ------------------------------------------------------------------ atomic writes
_WRITER = r"""
import sys
from servogen.util.atomic import write_bytes
path, i = sys.argv[1], 0
while True:
    i += 1
    write_bytes(path, bytes([i % 251]) * 4_000_000)
"""


def test_a_killed_writer_leaves_a_complete_file(tmp_path):
    """SIGKILL at random moments of a process rewriting a 4 MB file: the file is always
    one complete version (4 MB of one byte value), never a truncated one."""
    f = tmp_path / "result.npz"
    rng = np.random.default_rng(0)
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(f)])
        while not f.exists():
            time.sleep(0.01)
        time.sleep(float(rng.uniform(0.05, 0.4)))
        proc.kill()
        proc.wait()
        data = f.read_bytes()
        assert len(data) == 4_000_000 and data.count(data[:1]) == len(data)
    for tmp in tmp_path.glob(".*.tmp"):  # what a SIGKILL leaves: a temporary, not the file
        tmp.unlink()


def test_atomic_write_failure_keeps_the_old_file(tmp_path):
    f = tmp_path / "x.json"
    write_text(f, "old")
    with pytest.raises(RuntimeError), atomic_write(f, "w") as h:
        h.write("new, half written")
        raise RuntimeError("killed mid-write")
    assert f.read_text() == "old"
    with pytest.raises(RuntimeError), atomic_path(f) as tmp:
        tmp.write_text("new")
        raise RuntimeError("writer failed")
    assert f.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]  # no temporary left
    with atomic_path(f) as tmp:
        tmp.write_text("new")
    assert f.read_text() == "new"


def test_result_and_figures_failing_mid_write_keep_the_old_files(tmp_path, monkeypatch, model):
    r = simulate("paper-circle", model=model, duration=0.2, compile=False)
    r.save(tmp_path)
    r.plot(tmp_path / "figures", which=["tracking"], formats=("png",))
    old = {p.name: p.read_bytes() for p in [tmp_path / "result.npz", tmp_path / "summary.json",
                                            tmp_path / "figures" / "tracking.png"]}

    def half_savez(f, **arrays):
        f.write(b"PK\x03\x04 half an archive")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", half_savez)  # result.npz is written uncompressed
    r2 = simulate("paper-circle", model=model, duration=0.3, compile=False)
    with pytest.raises(Exception, match="No space left"):
        r2.save(tmp_path)
    from matplotlib.figure import Figure

    def half_savefig(self, fname, **kw):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", half_savefig)
    with pytest.raises(OSError):
        r2.plot(tmp_path / "figures", which=["tracking"], formats=("png",))
    for p in [tmp_path / "result.npz", tmp_path / "summary.json",
              tmp_path / "figures" / "tracking.png"]:
        assert p.read_bytes() == old[p.name], p
    assert len(Result.load(tmp_path).t) == len(r.t)
    assert not list(tmp_path.rglob(".*.tmp"))
