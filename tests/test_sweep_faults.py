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
HANG_S = 60  # a bound that only a hang fails (the hangs: 90 s and more); no timing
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


# ---------------------------------------------------------------- the cluster's address
SMALL = """
name = "small"
base = "paper-circle"
[set]
duration = 1.0
[[axis]]
key = "gains.Gamma"
values = [100.0, 1000.0]
"""


@pytest.mark.parametrize("address,match", [
    ("foo://x:1", "scheme foo:// is not supported"),
    ("tcp://", "is not a scheduler address"),
    (":notaport", "is not a scheduler address"),
    ("inproc://x", "is not a scheduler address"),
    ("http://", "is not a scheduler address"),
    ("ucx://127.0.0.1:1", "scheme ucx:// is not supported"),
    ("tcp://127.0.0.1:70000", "port 70000 is outside"),
    ("tls://127.0.0.1:1", "tls:// needs certificates"),
])
def test_bad_scheduler_addresses_are_one_line_at_once(tmp_path, capsys, monkeypatch, address,
                                                      match):
    import distributed

    from servogen.cli import main
    from servogen.sweep import cluster

    def no(*a, **k):
        raise AssertionError("no connection is attempted for a bad address")

    monkeypatch.setattr(distributed, "Client", no)
    monkeypatch.setattr(cluster, "probe", no)

    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL)
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--scheduler", address, "--out", str(tmp_path / "o")]) == 2
    assert time.monotonic() - t0 < HANG_S
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "SchedulerError" in err[0] and match in err[0], err


def test_check_address_normalises():
    from servogen.sweep.cluster import check_address

    assert check_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert check_address(" TLS://host-1.example:1 ") == "tls://host-1.example:1"
    assert check_address("tcp://[::1]:8786") == "tcp://[::1]:8786"


def _server(kind):
    """A loopback server that is not a Dask scheduler: an HTTP server, or one that accepts
    and never says anything; returns (process, port)."""
    code = {
        "http": "import http.server as h, sys; s = h.HTTPServer(('127.0.0.1', 0), "
                "h.BaseHTTPRequestHandler); print(s.server_port, flush=True); "
                "s.timeout = 30; [s.handle_request() for _ in range(20)]",
        "silent": "import socket, time; s = socket.socket(); s.bind(('127.0.0.1', 0)); "
                  "s.listen(8); print(s.getsockname()[1], flush=True); c = []; "
                  "s.settimeout(30); c.append(s.accept()); time.sleep(30)",
    }[kind]
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    return proc, int(proc.stdout.readline())


@pytest.mark.parametrize("kind", ["http", "silent"])
def test_a_server_that_is_not_a_scheduler_is_an_error_within_the_limit(kind):
    from servogen.errors import SchedulerError
    from servogen.sweep.cluster import connect

    proc, port = _server(kind)
    try:
        t0 = time.monotonic()
        with pytest.raises(SchedulerError, match=f"127.0.0.1:{port}"), connect(
                f"tcp://127.0.0.1:{port}", timeout=2.0):
            pass
        assert time.monotonic() - t0 < HANG_S  # the limit (2 s) covers every step
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("text,match", [
    ("", "needs exactly one table"),
    ("[tls]\nca_file = 'ca.pem'\n", "needs ca_file and client_cert"),
    ("[tls]\nca_file = 'nope.pem'\nclient_cert = 'c.pem'\n", "ca_file = 'nope.pem' is not a file"),
    ("[tls]\nca_file = 'ca.pem'\nclient_cert = 'c.pem'\nbogus = 1\n", "unknown key"),
    ("[tls]\nca_file = 'ca.pem'\nclient_cert = 'c.pem'\nrequire_encryption = 'yes'\n",
     "require_encryption"),
    ("[tls\n", "not a TOML file"),
])
def test_bad_security_files_are_one_line(tmp_path, text, match):
    from servogen.errors import SchedulerError
    from servogen.sweep.cluster import load_security

    (tmp_path / "ca.pem").write_text("x")
    (tmp_path / "c.pem").write_text("x")
    f = tmp_path / "sec.toml"
    f.write_text(text)
    with pytest.raises(SchedulerError, match=match) as info:
        load_security(f)
    assert "\n" not in str(info.value)
    with pytest.raises(SchedulerError, match="cannot be read"):
        load_security(tmp_path / "missing.toml")


def test_a_security_file_builds_dasks_security(tmp_path):
    from servogen.sweep.cluster import load_security

    for n in ("ca.pem", "c.pem", "c.key"):
        (tmp_path / n).write_text("x")
    f = tmp_path / "sec.toml"
    f.write_text("[tls]\nca_file = 'ca.pem'\nclient_cert = 'c.pem'\nclient_key = 'c.key'\n")
    sec = load_security(f)
    assert sec.tls_ca_file == str(tmp_path / "ca.pem") and sec.require_encryption
    assert sec.tls_client_cert == str(tmp_path / "c.pem")
    assert sec.tls_client_key == str(tmp_path / "c.key")


# ---------------------------------------------------------------- caps
@pytest.mark.parametrize("workers", [0, -1, 10**3])
def test_workers_out_of_range_are_refused_before_anything(tmp_path, capsys, workers):
    from servogen.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL)
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--workers", str(workers), "--out",
                 str(tmp_path / "o")]) == 2
    assert time.monotonic() - t0 < HANG_S
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--workers {workers}" in err[0] and "1 to" in err[0]
    assert not (tmp_path / "o").exists()


def test_check_workers():
    from servogen.sweep.cluster import check_workers, max_workers

    assert check_workers(None) == (os.cpu_count() or 1)
    assert check_workers(1) == 1 and check_workers(max_workers()) == max_workers()
    with pytest.raises(Exception, match="--workers"):
        check_workers(max_workers() + 1)


def _grid(n_axes, n_values):
    axes = "".join(f'[[axis]]\nkey = "{k}"\nvalues = {[0.3 + 0.01 * i for i in range(n_values)]}\n'
                   for k in ["theta_hat0_factor", "gains.Gamma", "gains.K_p", "gains.K_v",
                             "gains.L_p", "gains.L_v", "camera.phi_deg"][:n_axes])
    return f'name = "big"\nbase = "paper-circle"\n{axes}'


def test_too_many_runs_are_refused_before_expanding(tmp_path, capsys, monkeypatch):
    from servogen.cli import main
    from servogen.sweep import expand as E

    monkeypatch.setattr(E, "expand", lambda spec: pytest.fail("expanded"))
    spec = tmp_path / "big.toml"
    spec.write_text(_grid(7, 10))  # 10^7 runs
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--yes", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "10,000,000 runs" in err[0] and "limit of 1,000,000" in err[0]
    spec.write_text(_grid(6, 10))  # 10^6: needs --yes
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1,000,000 runs (10 x 10 x 10 x 10 x 10 x 10)" in err[0]
    assert "--yes" in err[0]
    assert time.monotonic() - t0 < HANG_S


def test_run_count_is_the_expansions_length():
    from servogen.sweep.expand import expand
    from servogen.sweep.spec import load_sweep

    for name in ("paper-gamma", "paper-robustness"):
        spec = load_sweep(name)
        assert spec.n_runs == len(expand(spec))


# ---------------------------------------------------------------- folder, resume, parts
BASE = """
name = "my-base"
duration = 1.0
"""

ON_FILE = """
name = "on-file"
base = "base.toml"
[[axis]]
key = "gains.Gamma"
values = [10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0]
"""


@pytest.fixture
def fake_dask(monkeypatch):
    """The sweep's Dask phases replaced by in-process ones: rows without running anything
    (``status ok``, the axis values); ``fake_dask.stop_after = k`` raises
    KeyboardInterrupt after k rows (a sweep killed part-way)."""
    import contextlib

    from servogen.sweep import cluster, execute

    class Client:
        class scheduler:
            address = "tcp://fake:1"

        def scheduler_info(self):
            return {"workers": {"w": {}}}

    class Ctl:
        stop_after = None
        ran = []

    def run_all(cl, points, on_row, build_dir=None, checked=(), stop=None):
        for i, p in enumerate(points):
            if Ctl.stop_after is not None and i == Ctl.stop_after:
                raise KeyboardInterrupt
            Ctl.ran.append(p.run)
            on_row({"run": p.run, **p.values, "status": "ok", "message": "",
                    "tracking_worst_px": float(p.run)})
        return len(points)

    monkeypatch.setattr(cluster, "connect", lambda *a, **k: contextlib.nullcontext(Client()))
    from servogen.sweep.results import metric_columns

    columns = metric_columns(2, ["a"])  # the rows of a two-joint paper scenario
    monkeypatch.setattr(execute, "check", lambda cl, pts, bd=None, stop=None: (columns, set()))
    monkeypatch.setattr(execute, "prepare", lambda cl, pts, bd=None, stop=None: 1)
    monkeypatch.setattr(execute, "run_all", run_all)
    return Ctl


def _on_file(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    spec = tmp_path / "spec.toml"
    spec.write_text(ON_FILE)
    return spec


def _killed(spec, out, fake_dask, after=3):
    from servogen.sweep.run import sweep

    fake_dask.stop_after = after
    with pytest.raises(KeyboardInterrupt):
        sweep(spec, out=out, workers=1)
    fake_dask.stop_after = None
    fake_dask.ran.clear()


def test_a_second_sweep_into_the_same_folder_is_refused_while_the_first_runs(tmp_path,
                                                                              fake_dask):
    from servogen.errors import OutputError
    from servogen.sweep.run import sweep
    from servogen.util.lock import folder_lock

    spec, out = _on_file(tmp_path), tmp_path / "o"
    out.mkdir()
    with folder_lock(out, "servogen sweep"), pytest.raises(OutputError, match="in use by "
                                                            "servogen sweep"):
        sweep(spec, out=out)
    assert fake_dask.ran == [] and not (out / "runs.parquet").exists()
    df = sweep(spec, out=out)  # once the first is gone
    assert sorted(df["run"]) == list(range(6))


@pytest.mark.slow
def test_two_sweep_processes_started_together_never_duplicate_runs(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SMALL.replace("values = [100.0, 1000.0]", "values = [100.0, 300.0, 1000.0]"))
    out = tmp_path / "o"
    logs = [tmp_path / f"{i}.log" for i in (1, 2)]
    procs = []
    for i, logfile in enumerate(logs):
        with open(logfile, "w") as log:
            procs.append(_sweep_proc(spec, out, log, "--workers", "1"))
        if not i:
            time.sleep(0.5)
    rcs = [p.wait(300) for p in procs]
    texts = [f.read_text() for f in logs]
    assert sorted(rcs) == [0, 2], texts
    loser = texts[rcs.index(2)].strip().splitlines()
    assert len(loser) == 1 and "in use by servogen sweep" in loser[0]
    import pandas as pd

    df = pd.read_parquet(out / "runs.parquet")
    assert sorted(df["run"]) == [0, 1, 2]


def test_resume_refuses_an_edited_base_scenario(tmp_path, fake_dask, capsys):
    from servogen.cli import main

    spec, out = _on_file(tmp_path), tmp_path / "o"
    _killed(spec, out, fake_dask)
    (tmp_path / "base.toml").write_text(BASE.replace("duration = 1.0", "duration = 2.0"))
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another experiment" in err[0]
    assert f"the base scenario file {tmp_path / 'base.toml'}" in err[0]
    assert fake_dask.ran == []


def test_resume_refuses_another_servogen_version(tmp_path, fake_dask, monkeypatch):
    from servogen import _version
    from servogen.errors import SweepSpecError
    from servogen.sweep.run import sweep

    spec, out = _on_file(tmp_path), tmp_path / "o"
    _killed(spec, out, fake_dask)
    monkeypatch.setattr(_version, "__version__", "99.0.0")
    with pytest.raises(SweepSpecError, match=r"servogen version \(.* -> 99.0.0\)"):
        sweep(spec, out=out, resume=True)


def test_resume_refuses_a_changed_spec_with_sweep_json_deleted(tmp_path, fake_dask):
    from servogen.errors import SweepSpecError
    from servogen.sweep.run import sweep

    spec, out = _on_file(tmp_path), tmp_path / "o"
    _killed(spec, out, fake_dask)
    (out / "sweep.json").unlink()
    spec.write_text(ON_FILE.replace("10.0, 30.0", "11.0, 30.0"))
    with pytest.raises(SweepSpecError, match="holds runs but no sweep.json"):
        sweep(spec, out=out, resume=True)
    assert fake_dask.ran == []


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe", b"[1, 2]", b'{"name": 1}'])
def test_resume_refuses_garbage_in_sweep_json_in_one_line(tmp_path, fake_dask, capsys,
                                                          content):
    from servogen.cli import main

    spec, out = _on_file(tmp_path), tmp_path / "o"
    _killed(spec, out, fake_dask)
    (out / "sweep.json").write_bytes(content)
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a sweep record" in err[0], err


def test_resume_sets_aside_parts_it_cannot_trust_and_reads_each_run_once(tmp_path,
                                                                        fake_dask):
    import shutil

    import pandas as pd

    from servogen.sweep.results import SET_ASIDE
    from servogen.sweep.run import sweep

    spec, out = _on_file(tmp_path), tmp_path / "o"
    _killed(spec, out, fake_dask, after=4)
    parts = out / "runs.parquet"
    names = sorted(p.name for p in parts.iterdir())
    assert len(names) >= 2, names  # 6 runs: one row per part
    first, second = parts / names[0], parts / names[1]
    kept = set().union(*(pd.read_parquet(parts / n)["run"] for n in names if n != second.name))
    shutil.copy(first, parts / f"{first.stem} (copy).parquet")  # a stray copy
    shutil.copy(first, parts / "part-00090.parquet")  # the same runs again
    second.write_bytes(second.read_bytes()[:40])  # truncated
    (parts / ".part-00007.parquet.999999.deadbeef.tmp").write_bytes(b"x")  # a killed writer's
    other = pd.DataFrame({"run": [5], "x": [1.0]})
    other.to_parquet(parts / "part-00091.parquet")  # another table
    lines = []
    df = sweep(spec, out=out, resume=True, notice=lines.append)
    assert sorted(df["run"]) == list(range(6))  # every run once
    # the truncated part's run ran again; the kept ones did not
    assert sorted(fake_dask.ran) == sorted(set(range(6)) - kept)
    assert len(lines) == 4, lines
    said = "\n".join(lines)
    assert f"{first.stem} (copy).parquet: not a part this sweep writes" in said
    assert "part-00090.parquet: repeats runs of an earlier part" in said
    assert f"{second.name}: unreadable" in said
    assert "part-00091.parquet: not this sweep's columns" in said
    assert sorted(p.name for p in (out / SET_ASIDE).iterdir()) == sorted(
        [f"{first.stem} (copy).parquet", "part-00090.parquet", second.name,
         "part-00091.parquet"])
    assert not list(parts.glob(".*.tmp"))
    whole = pd.read_parquet(out / "runs.parquet")  # what a user reads
    assert sorted(whole["run"]) == list(range(6))


def test_without_resume_a_folder_with_any_part_is_refused(tmp_path, fake_dask):
    from servogen.errors import SweepSpecError
    from servogen.sweep.run import sweep

    spec, out = _on_file(tmp_path), tmp_path / "o"
    (out / "runs.parquet").mkdir(parents=True)
    (out / "runs.parquet" / "part-00001 (copy).parquet").write_bytes(b"junk")
    with pytest.raises(SweepSpecError, match="already holds files in runs.parquet/ .*--resume"):
        sweep(spec, out=out)


def test_the_digest_covers_a_fourier_reference_file(tmp_path):
    """A joint law's ``kind = "fourier"`` reference reads its coefficients from a file:
    editing that file makes ``--resume`` see another experiment."""
    from servogen.sweep.digest import experiment, what_changed
    from servogen.sweep.expand import RunPoint
    from servogen.sweep.spec import SweepSpec

    base = tmp_path / "base.toml"
    base.write_text("# the base scenario\n")
    traj = tmp_path / "traj.toml"
    traj.write_text('[reference]\nkind = "fourier"\nbase_frequency = 0.1\n')
    scenario = {"robot": "puma560", "reference": {"kind": "fourier", "file": "traj.toml"}}
    spec = SweepSpec.model_validate({"name": "f", "base": str(base),
                                     "axis": [{"key": "gains.Gamma", "values": [1.0]}]})
    points = [RunPoint(0, {"gains.Gamma": 1.0}, scenario, str(base))]
    before = experiment(spec, points)
    assert str(traj.resolve()) in before["files"]
    traj.write_text('[reference]\nkind = "fourier"\nbase_frequency = 0.2\n')
    after = experiment(spec, points)
    assert after["files"] != before["files"]
    assert str(traj.resolve()) in what_changed(before, after)
