"""``sweep(spec, client=None, ...) -> DataFrame``: a sweep from its spec to its rows.

Loads and expands the spec (:mod:`~servogen.sweep.spec`, :mod:`~servogen.sweep.expand`),
runs the points on Dask (:mod:`~servogen.sweep.execute`), appends rows to
``out/runs.parquet`` as they finish and writes ``out/sweep.json``
(:mod:`~servogen.sweep.results`), and draws the figures (:mod:`~servogen.sweep.figures`).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from servogen.errors import StopRequested, SweepSpecError
from servogen.util.atomic import clean_stale, writable_folder
from servogen.util.interrupt import interruptible
from servogen.util.lock import folder_lock
from servogen.util.progress import progress_bar

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client
    from distributed.security import Security

    from servogen.sweep.spec import SweepSpec
    from servogen.util.interrupt import StopRequest


def sweep(spec: str | Path | dict[str, Any] | SweepSpec, client: Client | None = None,
          out: str | Path | None = None, resume: bool = False, progress: bool | None = False,
          workers: int | None = None, scheduler: str | None = None, figures: bool = False,
          build_dir: str | Path | None = None, stop: StopRequest | None = None,
          yes: bool = False, security: Security | str | Path | None = None,
          notice: Callable[[str], object] | None = None) -> pd.DataFrame:
    """Run a sweep and return one row per run (a ``pandas.DataFrame`` sorted by ``run``).

    Parameters
    ----------
    spec : str, pathlib.Path, dict or SweepSpec
        A packaged sweep name (``"paper-gamma"``), a TOML file, or its content.
    client : distributed.Client, optional
        Run on this client; otherwise on ``scheduler`` (``"tcp://HOST:PORT"``) or on a new
        LocalCluster of ``workers`` single-threaded processes (default: one per core).
    workers : int, optional
        The number of single-threaded worker processes of the LocalCluster (default: one
        per core); not with ``client`` or ``scheduler``.
    scheduler : str, optional
        The address of a running Dask scheduler (``"tcp://HOST:PORT"``, ``"tls://..."``).
    out : str or pathlib.Path, optional
        Write ``runs.parquet`` (appended in batches as runs finish) and ``sweep.json``
        there; without it nothing is written.
    resume : bool
        With ``out``: run only the runs missing from ``out/runs.parquet``. Refused when
        the folder's ``sweep.json`` is missing (beside rows), unreadable, or of another
        experiment (:mod:`servogen.sweep.digest`: the spec, the base scenario file and the
        files it names, the servogen version); parts that cannot be trusted are set aside
        (:func:`servogen.sweep.results.scan_parts`).
    yes : bool
        Run more than :data:`servogen.sweep.spec.ASK_RUNS` runs (never more than
        :data:`servogen.sweep.spec.MAX_RUNS`).
    security : distributed.security.Security, str or pathlib.Path, optional
        TLS for ``scheduler = "tls://..."`` (see :func:`servogen.sweep.cluster.security`).
    notice : callable, optional
        Called with one line for each thing the user should know (a part set aside);
        default: printed on standard error.
    progress : bool or None
        A progress bar (None: on a terminal).
    figures : bool
        With ``out``: draw the figures into ``out/figures/``.
    build_dir : str or pathlib.Path, optional
        The folder for the compiled libraries on the workers (default: each worker's
        user cache, see :func:`servogen.sweep.execute.default_build_dir`).
    stop : servogen.util.interrupt.StopRequest, optional
        Checked while the sweep waits for its workers (about every 0.1 s); a stop ends it
        with the rows finished so far written and kept, ``sweep.json``'s state
        ``interrupted``, no figures, and the rows so far returned (``df.attrs["state"] ==
        "interrupted"``). Default: the sweep records SIGINT and SIGTERM itself
        (:func:`servogen.util.interrupt.interruptible`) while it runs.

    Returns
    -------
    pandas.DataFrame
        One row per run; ``df.attrs["state"]`` is ``"finished"`` or ``"interrupted"``.

    Raises
    ------
    SweepSpecError
        a bad spec, key or value (naming the axis and the value), or an ``out`` that
        holds another sweep.
    SchedulerError
        ``scheduler`` is not a valid address or cannot be reached.
    OutputError
        ``out`` is in use by another sweep (:func:`servogen.util.lock.folder_lock`) or
        cannot be written.
    """
    from servogen.sweep.cluster import check_workers, connect
    from servogen.sweep.digest import digest, experiment, what_changed
    from servogen.sweep.execute import check, prepare, run_all
    from servogen.sweep.expand import expand
    from servogen.sweep.results import RunsWriter, read_runs, schema, versions, write_sweep_json
    from servogen.sweep.runners import runner_for
    from servogen.sweep.spec import check_run_count, load_sweep

    if progress is None:  # decided now: starting a cluster may replace sys.stderr
        progress = sys.stderr.isatty()
    t_start = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    spec = load_sweep(spec)
    check_run_count(spec, yes)  # counted before anything is expanded
    if client is None and not scheduler:
        workers = check_workers(workers)
    points = expand(spec)
    t_expand = time.perf_counter() - t_start
    parts = experiment(spec, points)
    done = set()
    axis_values = {a.key: [p.values[a.key] for p in points] for a in spec.axis}
    rows, failures = [], 0
    doc = {"name": spec.name, "description": spec.description, "digest": digest(parts),
           "digest_parts": parts, "spec": spec.document(), "spec_source": spec.source,
           "versions": versions(), "started": started, "state": "running",
           "runs": len(points)}
    timings = {"expand_s": t_expand}
    writer = None
    bar = None
    own = interruptible() if stop is None else contextlib.nullcontext(stop)
    if out is not None:
        out = writable_folder(Path(out))  # a file in the way, a read-only disk: one line
    lock = folder_lock(out, "servogen sweep") if out is not None else contextlib.nullcontext()
    with own as stop, lock:
        if out is not None:
            done = _resumable(out, resume, doc, spec, len(points), what_changed,
                              notice or _stderr)
        doc["resumed_with"] = len(done)
        todo = [p for p in points if p.run not in done]
        try:
            cm: contextlib.AbstractContextManager[Client]
            if client is None:
                cm = connect(scheduler, workers, security=security)
            else:
                cm = contextlib.nullcontext(client)
            with cm as cl:
                doc["engine"] = {"scheduler": cl.scheduler.address if scheduler or client
                                 else "LocalCluster", "workers": len(cl.scheduler_info().get(
                                     "workers", {})) or workers}
                t = time.perf_counter()
                columns, checked = check(cl, todo or points[:1], build_dir, stop=stop)
                timings["check_s"] = time.perf_counter() - t
                sch = schema(axis_values, columns or runner_for(
                    points[0].scenario).default_columns())
                if out is not None:
                    writer = RunsWriter(out, sch, total=len(points))
                    write_sweep_json(out, doc)
                t = time.perf_counter()
                doc["libraries"] = prepare(cl, todo, build_dir, stop=stop) if todo else 0
                timings["prepare_s"] = time.perf_counter() - t
                bar = progress_bar(progress, len(points), "sweep", unit="run",
                                   initial=len(done))

                def on_row(row):
                    nonlocal failures
                    rows.append(row)
                    failures += row["status"] != "ok"
                    if writer is not None:
                        writer.add(row)
                    if bar is not None:
                        bar.set_postfix_str(f"failed {failures}", refresh=False)
                        bar.update(1)

                t = time.perf_counter()
                run_all(cl, todo, on_row, build_dir, checked, stop=stop)
                timings["runs_s"] = time.perf_counter() - t
            doc["state"] = "interrupted" if stop.requested else "finished"
        except StopRequested:  # during the check or the prepare: no row yet
            doc["state"] = "interrupted"
        except (KeyboardInterrupt, SystemExit):  # a second stop request: at once
            doc["state"] = "interrupted"
            raise
        except BaseException:
            doc["state"] = "failed"
            raise
        finally:
            if bar is not None:
                bar.close()
            if writer is not None:
                writer.flush()
            if out is not None and "engine" in doc:
                timings["total_s"] = time.perf_counter() - t_start
                if stop.requested:
                    doc["stopped_by"] = stop.signame or "a stop request"
                _finish_doc(doc, timings, rows, out)
                write_sweep_json(out, doc)
    interrupted = doc["state"] == "interrupted"
    if out is not None:
        df = read_runs(out)
        if figures and not interrupted:
            from servogen.sweep.figures import plot_sweep

            plot_sweep(df, spec, Path(out) / "figures")
    elif not rows:
        import pandas as pd

        df = pd.DataFrame()
    else:
        from servogen.sweep.results import rows_table

        df = rows_table(rows, sch).to_pandas()
        df = df.sort_values("run", kind="stable").reset_index(drop=True)
    df.attrs["state"] = doc["state"]
    df.attrs["runs"] = len(points)
    return df


def _stderr(line):
    print(f"servogen sweep: {line}", file=sys.stderr)


def _resumable(out, resume, doc, spec, n_runs, what_changed, notice):
    """With ``out`` locked: the runs already done there, after the checks of a resume.

    Removes what killed writers left (:func:`servogen.util.atomic.clean_stale`); refuses
    a folder with rows unless ``resume``, and a resume without a readable ``sweep.json``
    of the same experiment; sets aside the parts it cannot trust.
    """
    from servogen.sweep.results import RUNS, done_runs, has_rows, read_sweep_json, scan_parts

    for d in (out, out / RUNS):
        clean_stale(d)
    rows = has_rows(out)
    if rows and not resume:
        try:
            n = len(done_runs(out))
        except Exception:  # noqa: BLE001 - unreadable parts: --resume sets them aside
            n = 0
        held = f"{n} runs" if n else "files in runs.parquet/"
        raise SweepSpecError(f"{out} already holds {held} of a sweep; pass --resume to "
                             "complete it, or choose another --out")
    if not resume:
        return set()
    prev = read_sweep_json(out)  # a file that is not a sweep record: refused
    if prev is None:
        if rows:
            raise SweepSpecError(f"--resume: {out} holds runs but no sweep.json: they cannot "
                                 "be checked to be this sweep's; choose another --out")
        return set()
    if prev.get("digest") != doc["digest"]:
        raise SweepSpecError(
            f"--resume: {out} holds sweep {prev.get('name')!r} of another experiment "
            f"(digest {prev.get('digest')} != {doc['digest']}: "
            f"{what_changed(prev.get('digest_parts'), doc['digest_parts'])} changed); "
            "choose another --out")
    return scan_parts(out, n_runs, [a.key for a in spec.axis], notice)


def _finish_doc(doc, timings, rows, out):
    from servogen.sweep.results import read_runs, totals

    df = read_runs(out)
    doc["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
    doc["totals"] = totals(df)
    n = len(rows)
    if n:
        loop = [r.get("wall_time_s") or 0.0 for r in rows]
        whole = [r.get("run_time_s") or 0.0 for r in rows]
        timings["runs_this_session"] = n
        if timings.get("runs_s"):
            timings["runs_per_s"] = n / timings["runs_s"]
        timings["mean_loop_s"] = sum(loop) / n
        timings["mean_run_s"] = sum(whole) / n
        timings["mean_overhead_s"] = (sum(whole) - sum(loop)) / n
    doc["timings"] = timings
