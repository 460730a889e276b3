"""The Dask cluster a sweep runs on: a LocalCluster on this machine, or a running scheduler.

:func:`connect` gives a ``distributed.Client``. For a running scheduler the address is
checked first (:func:`check_address`: ``tcp://HOST:PORT`` or ``tls://HOST:PORT``), then
the scheduler is asked who it is with a hard time limit on every step (TCP connection,
TLS handshake, Dask's handshake, the reply: :func:`probe`) before a ``Client`` is made —
a port where something else listens is a one-line :class:`~servogen.errors.SchedulerError`
within the time limit, never a hang. ``tls://`` takes a ``distributed.security.Security``:
from a security file (:func:`load_security`) or Dask's own configuration
(``distributed.comm.tls.*``).

**Security**: Dask's protocol carries pickles — whoever reaches a scheduler's or a
worker's port runs code as the workers' user. Bind them to localhost or a private network,
and use TLS with client certificates across machines (docs/sweeps.md, "Security").

A LocalCluster's workers are single-threaded processes on 127.0.0.1 that ignore SIGINT
(a terminal's Ctrl-C reaches the whole process group; the sweep's process alone acts on
it). Knows nothing of runs or files.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import re
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from servogen.errors import SchedulerError, SweepSpecError

if TYPE_CHECKING:
    from distributed import Client
    from distributed.security import Security

SCHEMES = ("tcp", "tls")
CONNECT_TIMEOUT_S = 5.0  # every step of reaching a scheduler
_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|"
                      r"[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})$")
# run in each LocalCluster worker process as it starts (Dask's preload of a script's text)
WORKER_IGNORES_SIGINT = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
START = ("start one with `dask scheduler --host HOST` and workers with `dask worker "
         "tcp://HOST:8786`, or leave out --scheduler to use this machine")


def max_workers() -> int:
    """The most LocalCluster workers: 4 per core (each a single-threaded process).

    Returns
    -------
    int
        The count.
    """
    return 4 * (os.cpu_count() or 1)


def check_workers(workers: int | None) -> int:
    """The LocalCluster's worker count: ``None`` is one per core; 1 to :func:`max_workers`
    is taken as given.

    Parameters
    ----------
    workers : int or None
        The count asked for.

    Returns
    -------
    int
        The count to start.

    Raises
    ------
    SweepSpecError
        0, a negative count, or more than :func:`max_workers`.
    """
    cores = os.cpu_count() or 1
    if workers is None:
        return cores
    if isinstance(workers, bool) or not isinstance(workers, int) or not (
            1 <= workers <= max_workers()):
        raise SweepSpecError(f"--workers {workers!r}: give 1 to {max_workers()} worker "
                             f"processes (4 per core, {cores} cores here), or leave it out "
                             "for one per core")
    return workers


def check_address(address: str) -> str:
    """``address`` as ``scheme://host:port`` (a bare ``host:port`` is ``tcp://``).

    Parameters
    ----------
    address : str
        The scheduler's address.

    Returns
    -------
    str
        ``scheme://host:port``.

    Raises
    ------
    SchedulerError
        not of that form, a scheme other than ``tcp`` and ``tls``, or a port outside
        1..65535.
    """
    text = str(address).strip()
    m = _ADDRESS.match(text)
    if not m:
        raise SchedulerError(f"--scheduler {str(address)!r} is not a scheduler address; give "
                             "tcp://HOST:PORT or tls://HOST:PORT (e.g. tcp://127.0.0.1:8786)")
    scheme = (m.group("scheme") or "tcp").lower()
    if scheme not in SCHEMES:
        raise SchedulerError(f"--scheduler {str(address)!r}: scheme {scheme}:// is not "
                             "supported; give tcp://HOST:PORT, or tls://HOST:PORT with "
                             "--security FILE")
    port = int(m.group("port"))
    if not 1 <= port <= 65535:
        raise SchedulerError(f"--scheduler {str(address)!r}: port {port} is outside 1..65535")
    return f"{scheme}://{m.group('host')}:{port}"


def load_security(path: str | Path) -> Security:
    """A ``distributed.security.Security`` from a security file (TOML)::

        [tls]
        ca_file = "ca.pem"          # the certificate authority that signed the scheduler's
        client_cert = "client.pem"  # this client's certificate ...
        client_key = "client.key"   # ... and its key (leave out if in client_cert)
        require_encryption = true   # refuse tcp:// (default true)

    Relative paths are taken from the file's folder; every file must exist.

    Parameters
    ----------
    path : str or pathlib.Path
        The security file.

    Returns
    -------
    distributed.security.Security
        The TLS settings.

    Raises
    ------
    SchedulerError
        the file is missing, not TOML, has unknown keys or names missing files.
    """
    from distributed.security import Security

    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except OSError as e:
        raise SchedulerError(f"--security {path}: cannot be read: {e.strerror or e}") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise SchedulerError(f"--security {path}: not a TOML file ({e})") from None
    tls = data.get("tls")
    if set(data) - {"tls"} or not isinstance(tls, dict):
        raise SchedulerError(f"--security {path}: needs exactly one table [tls] (with ca_file, "
                             "client_cert, client_key); got "
                             f"{sorted(data) or 'nothing'}")
    known = {"ca_file", "client_cert", "client_key", "require_encryption"}
    if set(tls) - known:
        raise SchedulerError(f"--security {path}: unknown key(s) {sorted(set(tls) - known)} in "
                             f"[tls]; known: {sorted(known)}")
    kw = {}
    for key, arg in (("ca_file", "tls_ca_file"), ("client_cert", "tls_client_cert"),
                     ("client_key", "tls_client_key")):
        if key not in tls:
            continue
        v = tls[key]
        f = Path(v) if isinstance(v, str) else None
        if f is not None and not f.is_absolute():
            f = path.resolve().parent / f
        if f is None or not f.is_file():
            raise SchedulerError(f"--security {path}: [tls] {key} = {v!r} is not a file")
        kw[arg] = str(f)
    if "tls_ca_file" not in kw or "tls_client_cert" not in kw:
        raise SchedulerError(f"--security {path}: [tls] needs ca_file and client_cert")
    req = tls.get("require_encryption", True)
    if not isinstance(req, bool):
        raise SchedulerError(f"--security {path}: [tls] require_encryption = {req!r} must be "
                             "true or false")
    return Security(require_encryption=req, **kw)


def security(value: Security | str | Path | None, address: str) -> Security:
    """The ``Security`` for ``address``: ``value`` (a Security, a security file or None:
    Dask's configuration).

    Parameters
    ----------
    value : distributed.security.Security, str, pathlib.Path or None
        What the user gave.
    address : str
        The scheduler's address (``tls://`` needs TLS settings).

    Returns
    -------
    distributed.security.Security
        The settings (from Dask's configuration when ``value`` is None).
    """
    from distributed.security import Security

    if value is None:
        sec = Security()  # Dask's configuration (distributed.comm.tls.*)
    elif isinstance(value, Security):
        sec = value
    else:
        sec = load_security(value)
    # Security sets its fields with setattr over __slots__ names, which mypy cannot see
    certs = (sec.tls_client_cert, sec.tls_ca_file)  # type: ignore[attr-defined]
    if address.startswith("tls://") and not any(certs):
        raise SchedulerError(f"--scheduler {address}: tls:// needs certificates: give "
                             "--security FILE (docs/sweeps.md, 'Security') or set Dask's "
                             "distributed.comm.tls configuration")
    if address.startswith("tcp://") and sec.require_encryption:
        raise SchedulerError(f"--scheduler {address}: the security configuration requires "
                             "encryption; give tls://HOST:PORT")
    return sec


async def _identity(address, sec, timeout):
    from distributed.comm import connect as comm_connect

    args = sec.get_connection_args("client")
    comm = await asyncio.wait_for(comm_connect(address, timeout=timeout, **args), timeout)
    try:
        await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def probe(address: str, sec: Security, timeout: float = CONNECT_TIMEOUT_S) -> dict[str, Any]:
    """Ask the server at ``address`` who it is: the TCP connection, the TLS and Dask
    handshakes and the reply all within ``timeout`` s; returns its identity (a dict).

    Parameters
    ----------
    address : str
        The scheduler's address.
    sec : distributed.security.Security
        The TLS settings.
    timeout : float
        Seconds for the whole exchange.

    Returns
    -------
    dict
        The scheduler's identity.

    Raises
    ------
    SchedulerError
        nothing answers, something that is not a Dask scheduler answers, or TLS fails.
    """
    async def run():
        return await asyncio.wait_for(_identity(address, sec, timeout), timeout)

    try:
        reply = asyncio.run(run())
    except (TimeoutError, asyncio.TimeoutError):
        raise SchedulerError(f"no Dask scheduler answers at {address} within {timeout:g} s "
                             "(nothing listens there, a firewall, a server that is not a Dask "
                             f"scheduler, or tls:// and tcp:// mixed up); {START}") from None
    except Exception as e:  # noqa: BLE001 - refused, reset, TLS, garbage: all one line
        text = str(e).splitlines()[0][:160] if str(e) else ""
        raise SchedulerError(f"cannot reach the Dask scheduler at {address} "
                             f"({type(e).__name__}{': ' + text if text else ''}); "
                             f"{START}") from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise SchedulerError(f"the server at {address} is not a Dask scheduler (it says "
                             f"{kind!r}); give the scheduler's address")
    return reply


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None,
            timeout: float = CONNECT_TIMEOUT_S,
            security: Security | str | Path | None = None) -> Iterator[Client]:
    """A ``distributed.Client``: on ``scheduler`` (``tcp://HOST:PORT``, ``tls://HOST:PORT``
    with ``security``), or on a new LocalCluster of ``workers`` single-threaded processes
    (default: one per core; see :func:`check_workers`).

    Parameters
    ----------
    scheduler : str, optional
        A running scheduler's address.
    workers : int, optional
        The LocalCluster's worker count.
    timeout : float
        Seconds to connect.
    security : distributed.security.Security, str or pathlib.Path, optional
        TLS settings for a ``tls://`` scheduler.

    Yields
    ------
    distributed.Client
        The client (closed, with its cluster, on exit).

    Raises
    ------
    SchedulerError
        a bad address, or the scheduler does not answer within ``timeout`` seconds.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        address = check_address(scheduler)
        sec = globals()["security"](security, address)
        probe(address, sec, timeout)
        try:
            client = Client(address, timeout=f"{timeout}s", set_as_default=False,
                            security=sec)
        except (OSError, TimeoutError, ValueError) as e:
            raise SchedulerError(f"cannot reach the Dask scheduler at {address} within "
                                 f"{timeout:g} s ({type(e).__name__}: {e}); {START}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = check_workers(workers)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0",
                           silence_logs=logging.ERROR, preload=[WORKER_IGNORES_SIGINT])
    client = Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
