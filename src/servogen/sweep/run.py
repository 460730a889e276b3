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
from datetime import UTC, datetime
from pathlib import Path

from servogen.errors import StopRequested, SweepSpecError
from servogen.util.interrupt import interruptible
from servogen.util.progress import progress_bar


def sweep(spec, client=None, out=None, resume=False, progress=False, workers=None,
          scheduler=None, figures=False, build_dir=None, stop=None):
    """Run a sweep and return one row per run (a ``pandas.DataFrame`` sorted by ``run``).

    Parameters
    ----------
    spec : str, path, dict or SweepSpec
        A packaged sweep name (``"paper-gamma"``), a TOML file, or its content.
    client : distributed.Client, optional
        Run on this client; otherwise on ``scheduler`` (``"tcp://HOST:PORT"``) or on a new
        LocalCluster of ``workers`` single-threaded processes (default: one per core).
    out : folder, optional
        Write ``runs.parquet`` (appended in batches as runs finish) and ``sweep.json``
        there; without it nothing is written.
    resume : bool
        With ``out``: run only the runs missing from ``out/runs.parquet``.
    progress : bool or None
        A progress bar (None: on a terminal).
    figures : bool
        With ``out``: draw the figures into ``out/figures/``.
    build_dir : folder for the compiled libraries on the workers (default: each worker's
        user cache, see :func:`servogen.sweep.execute.default_build_dir`)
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
        ``scheduler`` cannot be reached.
    """
    from servogen.sweep.execute import check, connect, prepare, run_all
    from servogen.sweep.expand import expand
    from servogen.sweep.results import (
        RunsWriter,
        done_runs,
        read_runs,
        read_sweep_json,
        schema,
        versions,
        write_sweep_json,
    )
    from servogen.sweep.spec import load_sweep

    if progress is None:  # decided now: starting a cluster may replace sys.stderr
        progress = sys.stderr.isatty()
    t_start = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    spec = load_sweep(spec)
    points = expand(spec)
    t_expand = time.perf_counter() - t_start
    done = set()
    if out is not None:
        out = Path(out)
        done = done_runs(out)
        prev = read_sweep_json(out)
        if done and not resume:
            raise SweepSpecError(f"{out} already holds {len(done)} runs of a sweep; pass "
                                 "--resume to complete it, or choose another --out")
        if resume and prev and prev.get("digest") != spec.digest():
            raise SweepSpecError(f"--resume: {out} holds sweep {prev.get('name')!r} with a "
                                 f"different spec (digest {prev.get('digest')} != "
                                 f"{spec.digest()}); choose another --out")
        out.mkdir(parents=True, exist_ok=True)
    todo = [p for p in points if p.run not in done]
    axis_values = {a.key: [p.values[a.key] for p in points] for a in spec.axis}
    rows, failures = [], 0
    doc = {"name": spec.name, "description": spec.description, "digest": spec.digest(),
           "spec": spec.document(), "spec_source": spec.source, "versions": versions(),
           "started": started, "state": "running", "runs": len(points),
           "resumed_with": len(done)}
    timings = {"expand_s": t_expand}
    writer = None
    bar = None
    own = interruptible() if stop is None else contextlib.nullcontext(stop)
    with own as stop:
        try:
            if client is None:
                cm = connect(scheduler, workers)
            else:
                cm = contextlib.nullcontext(client)
            with cm as cl:
                doc["engine"] = {"scheduler": cl.scheduler.address if scheduler or client
                                 else "LocalCluster", "workers": len(cl.scheduler_info().get(
                                     "workers", {})) or workers}
                t = time.perf_counter()
                info, checked = check(cl, todo or points[:1], build_dir, stop=stop)
                timings["check_s"] = time.perf_counter() - t
                n_joints, theta_names = info or (2, [])
                sch = schema(axis_values, n_joints, theta_names)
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

            plot_sweep(df, spec, out / "figures")
    elif not rows:
        import pandas as pd

        df = pd.DataFrame()
    else:
        import pyarrow as pa

        df = pa.Table.from_pylist([{k: r.get(k) for k in sch.names} for r in rows],
                                  schema=sch).to_pandas()
        df = df.sort_values("run", kind="stable").reset_index(drop=True)
    df.attrs["state"] = doc["state"]
    df.attrs["runs"] = len(points)
    return df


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
