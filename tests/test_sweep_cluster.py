"""Sweeps across processes: a scheduler and a worker started as subprocesses give the same
rows as a LocalCluster; a sweep killed with SIGTERM and resumed has every row once."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from servogen.sweep.results import TIMING, read_runs, read_sweep_json
from servogen.sweep.run import sweep

SPEC = """
name = "small-cluster"
base = "paper-circle"
[set]
duration = 1.0
[[axis]]
key = "gains.Gamma"
values = [100.0, 1000.0]
[[axis]]
key = "elbow"
values = ["down", "up"]
"""


def _spec(tmp_path, text=SPEC):
    f = tmp_path / "spec.toml"
    f.write_text(text)
    return f


def _popen(args, log):
    return subprocess.Popen([sys.executable, *args], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc, timeout=15):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture
def scheduler(tmp_path):
    """``dask scheduler`` on loopback (random port) plus one ``dask worker``; torn down."""
    sfile = tmp_path / "scheduler.json"
    with open(tmp_path / "cluster.log", "w") as log:
        yield from _cluster(tmp_path, sfile, log)


def _cluster(tmp_path, sfile, log):
    procs = [_popen(["-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                     "0", "--no-dashboard", "--scheduler-file", str(sfile)], log)]
    try:
        t_end = time.monotonic() + 60
        while not sfile.exists():
            assert procs[0].poll() is None, (tmp_path / "cluster.log").read_text()
            assert time.monotonic() < t_end, "scheduler did not start within 60 s"
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, give it a moment
        import json

        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(_popen(["-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                             "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"], log))
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)


@pytest.mark.slow
def test_local_cluster_and_separate_scheduler_give_identical_rows(tmp_path, scheduler):
    spec = _spec(tmp_path)
    local = sweep(spec, workers=1, out=tmp_path / "local")
    remote = sweep(spec, scheduler=scheduler, out=tmp_path / "remote")
    assert len(local) == 4 and (local["status"] == "ok").all()
    pd.testing.assert_frame_equal(local.drop(columns=list(TIMING)),
                                  remote.drop(columns=list(TIMING)))
    doc = read_sweep_json(tmp_path / "remote")
    assert doc["engine"]["scheduler"] == scheduler and doc["state"] == "finished"


LAW_SPEC = """
name = "law-cluster"
base = "a465-kelly-1996"
[set]
duration = 2.0
settle = 1.0
[[axis]]
key = "params.phi_nominal"
values = [0.0, 0.5]
[[axis]]
key = "params.K_v"
values = [2.0, [5.0, 3.0]]
"""


@pytest.mark.slow
def test_a_law_sweep_on_a_separate_scheduler_gives_the_local_rows(tmp_path, scheduler):
    """A declared law's sweep (kelly-1996) on ``dask scheduler`` + ``dask worker``
    processes: the rows of a LocalCluster, and one compiled library for the four runs."""
    spec = _spec(tmp_path, LAW_SPEC)
    local = sweep(spec, workers=1, out=tmp_path / "local")
    remote = sweep(spec, scheduler=scheduler, out=tmp_path / "remote")
    assert len(local) == 4 and (local["status"] == "ok").all(), local["message"]
    assert "image_error_worst_px" in local
    pd.testing.assert_frame_equal(local.drop(columns=list(TIMING)),
                                  remote.drop(columns=list(TIMING)))
    doc = read_sweep_json(tmp_path / "remote")
    assert doc["engine"]["scheduler"] == scheduler and doc["libraries"] == 1


@pytest.mark.slow
def test_killed_sweep_resumes_with_every_row_once(tmp_path):
    n = 24
    # runs long enough (10 s each) that the stop comes while most are still to run: the
    # rows already computed when it comes are kept (written), the others cancelled
    spec = _spec(tmp_path, SPEC.replace('values = ["down", "up"]', 'values = ["down", "up"]\n'
                                        '[[axis]]\nkey = "theta_hat0_factor"\n'
                                        f"values = {[0.3 + 0.1 * i for i in range(n // 4)]}")
                 .replace("duration = 1.0", "duration = 10.0"))
    out = tmp_path / "o"
    parts = out / "runs.parquet"
    with open(tmp_path / "sweep.log", "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "servogen.cli", "sweep", str(spec),
                                 "--out", str(out), "--workers", "1", "--no-progress",
                                 "--no-figures"], stdout=log, stderr=subprocess.STDOUT)
        try:
            t_end = time.monotonic() + 120
            while not (parts.is_dir() and len(list(parts.glob("part-*.parquet"))) >= 2):
                assert proc.poll() is None, (tmp_path / "sweep.log").read_text()
                assert time.monotonic() < t_end, "no rows within 120 s"
                time.sleep(0.02)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(60)
        finally:
            _stop(proc)
    assert rc != 0
    before = read_runs(out)
    assert 2 <= len(before) < n, f"{len(before)} rows: not killed part-way"
    assert before["run"].is_unique
    assert read_sweep_json(out)["state"] == "interrupted"
    after = sweep(spec, workers=1, out=out, resume=True)
    assert sorted(after["run"]) == list(range(n))  # every row exactly once
    assert (after["status"] == "ok").all()
    kept = after[after["run"].isin(before["run"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, before.reset_index(drop=True))
    assert read_sweep_json(out)["resumed_with"] == len(before)
    files = list(Path(parts).iterdir())
    assert all(f.name.startswith("part-") and f.suffix == ".parquet" for f in files)


# ---------------------------------------------------------------- TLS
def _certificates(d):
    """A throw-away CA and a certificate for 127.0.0.1 it signed (openssl)."""
    import shutil

    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")

    def ssl(*args):
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=servogen-test-ca")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr",
        "-subj", "/CN=127.0.0.1")
    (d / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "node.pem", "-days", "2", "-extfile", "ext.cnf")
    tls = ["--tls-ca-file", "ca.pem", "--tls-cert", "node.pem", "--tls-key", "node.key"]
    return [a if not a.endswith((".pem", ".key")) else str(d / a) for a in tls]


@pytest.fixture
def tls_scheduler(tmp_path):
    """A TLS ``dask scheduler`` and worker on 127.0.0.1 with a self-signed CA."""
    d = tmp_path / "certs"
    d.mkdir()
    tls = _certificates(d)
    sfile = tmp_path / "scheduler.json"
    log = open(tmp_path / "cluster.log", "w")
    procs = [_popen(["-m", "distributed.cli.dask_scheduler", "--protocol", "tls", "--host",
                     "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                     str(sfile), *tls], log)]
    try:
        t_end = time.monotonic() + 60
        while not sfile.exists():
            assert procs[0].poll() is None, (tmp_path / "cluster.log").read_text()
            assert time.monotonic() < t_end, "scheduler did not start within 60 s"
            time.sleep(0.1)
        time.sleep(0.2)
        import json

        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        procs.append(_popen(["-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                             "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", *tls],
                            log))
        yield address, d
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()


@pytest.mark.slow
def test_a_tls_scheduler_with_a_security_file(tmp_path, tls_scheduler, capsys):
    from servogen.cli import main

    address, certs = tls_scheduler
    sec = tmp_path / "security.toml"
    sec.write_text(f'[tls]\nca_file = "{certs}/ca.pem"\nclient_cert = "certs/node.pem"\n'
                   'client_key = "certs/node.key"\n')  # absolute, and relative to the file
    spec = _spec(tmp_path, SPEC.replace('values = ["down", "up"]', 'values = ["up"]'))
    assert main(["sweep", str(spec), "--scheduler", address, "--security", str(sec), "--out",
                 str(tmp_path / "o"), "--no-progress", "--no-figures"]) == 0
    df = read_runs(tmp_path / "o")
    assert len(df) == 2 and (df["status"] == "ok").all(), df["message"].tolist()
    assert read_sweep_json(tmp_path / "o")["engine"]["scheduler"] == address
    capsys.readouterr()
    # without certificates, and over plain tcp:// to the TLS port: one line each, exit 2
    t0 = time.monotonic()
    assert main(["sweep", str(spec), "--scheduler", address, "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tls:// needs certificates" in err[0]
    plain = address.replace("tls://", "tcp://")
    assert main(["sweep", str(spec), "--scheduler", plain, "--out", str(tmp_path / "q")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "SchedulerError" in err[0] and plain in err[0]
    assert time.monotonic() - t0 < 60  # a hang bound, not a timing
