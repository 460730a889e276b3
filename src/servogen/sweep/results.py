"""Sweep results on disk: ``DIR/runs.parquet`` (one row per run) and ``DIR/sweep.json``.

``runs.parquet`` is a folder of parquet part files (a pyarrow dataset; ``pandas.
read_parquet(DIR / "runs.parquet")`` reads it whole). Each batch of finished runs is
written as one part, atomically (:mod:`servogen.util.atomic`: written aside, then
renamed), so a killed sweep keeps every batch it finished and never a half-written one;
``--resume`` checks the parts (:func:`scan_parts`: a part that cannot be read, that is not
named ``part-NNNNN.parquet``, whose columns or runs are not this sweep's, or that repeats
runs of an earlier part is moved to ``DIR/set-aside/``) and runs only the runs missing.

Columns: ``run``; one per axis, named by its key; ``status``, ``message``; the metrics of
``Result.metrics()`` with vectors split per component, and ``run_time_s`` (the whole run in
its worker, set-up included). The metrics by the kind of run (:func:`metric_columns`,
:func:`law_metric_columns`):

- the paper's scenarios: ``tracking_max_px_u``, ``peak_torque_Nm_1``,
  ``theta_hat_final_<name>``..., ``tracking_worst_px`` (the larger image coordinate of
  ``tracking_max_px``);
- a declared joint-space law: ``joint_error_max_<i>``, ``joint_error_rms_<i>`` (rad, or m
  for a prismatic joint), ``joint_error_worst`` (the largest), ``peak_torque_<i>`` (N m or
  N), ``saturated_fraction``, the law's final state (``theta_hat_final_<name>`` for an
  adaptive law's ``theta_hat``);
- a declared image-space law (``kelly-1996``): ``image_error_max_px_u/_v``,
  ``image_error_rms_px_u/_v``, ``image_error_worst_px``, and the same torque and state
  columns.

:data:`WORST` names the one number per run the figures and the summary show. This module
knows nothing of Dask or of how runs are made.
"""

from __future__ import annotations

import json
import platform
import re
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from servogen.errors import Status, SweepSpecError
from servogen.util.atomic import atomic_path, write_text
from servogen.util.json_text import dumps

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

RUNS = "runs.parquet"
SWEEP_JSON = "sweep.json"
SET_ASIDE = "set-aside"  # parts --resume does not trust, moved out of runs.parquet/
PART = re.compile(r"^part-(\d{5,})\.parquet$")  # what RunsWriter writes, and nothing else
PER_COORD = ("tracking_max_px", "tracking_rms_px", "observation_max_px", "observation_rms_px")
TIMING = ("wall_time_s", "run_time_s")  # differ from run to run: not part of a row's identity


def metric_columns(n_joints: int, theta_names: Sequence[str]) -> list[str]:
    """The metric columns (after ``run``, the axes, ``status`` and ``message``).

    Parameters
    ----------
    n_joints : int
        The robot's joints.
    theta_names : sequence of str
        Its base parameters.

    Returns
    -------
    list of str
        The columns.
    """
    cols = ["tracking_worst_px"]
    for m in PER_COORD:
        cols += [f"{m}_u", f"{m}_v"]
    cols += [f"peak_torque_Nm_{i + 1}" for i in range(n_joints)]
    cols += ["theta_hat_in_bounds"]
    cols += [f"theta_hat_final_{n}" for n in theta_names]
    cols += ["settle_time", "t_end", "n_samples", "wall_time_s", "run_time_s"]
    return cols


def metrics_row(m: Mapping[str, Any], theta_names: Sequence[str]) -> dict[str, Any]:
    """Flatten ``Result.metrics()`` into row columns (vectors split per component).

    Parameters
    ----------
    m : dict
        A run's metrics.
    theta_names : sequence of str
        The base parameters' names.

    Returns
    -------
    dict
        Column -> value.
    """
    row: dict[str, Any] = {}
    for key in PER_COORD:
        v = m.get(key)
        row[f"{key}_u"], row[f"{key}_v"] = (None, None) if v is None else (v[0], v[1])
    tm = m.get("tracking_max_px")
    row["tracking_worst_px"] = None if tm is None else float(max(tm))
    for i, v in enumerate(m.get("peak_torque_Nm") or ()):
        row[f"peak_torque_Nm_{i + 1}"] = v
    row["theta_hat_in_bounds"] = m.get("theta_hat_in_bounds")
    for name, v in zip(theta_names, m.get("theta_hat_final") or ()):
        row[f"theta_hat_final_{name}"] = v
    for key in ("settle_time", "t_end", "n_samples", "wall_time_s"):
        row[key] = m.get(key)
    return row


WORST = {"tracking_worst_px": "worst |y - y_d| after settling (px)",
         "image_error_worst_px": "worst |y - y_d| after settling (px)",
         "joint_error_worst": "worst |q - q_d| after settling (rad or m)"}
"""The worst-error column of each kind of row, and what it is."""


def worst_column(columns: Collection[str]) -> str:
    """The :data:`WORST` column among ``columns`` (``tracking_worst_px`` if none).

    Parameters
    ----------
    columns : collection of str
        The columns of the rows.

    Returns
    -------
    str
        The column.
    """
    return next((c for c in WORST if c in columns), "tracking_worst_px")


def _state_columns(blocks, theta_names):
    """A law's final state as columns: a ``theta_hat`` block of the base parameters' size
    by their names, others ``<block>_final`` (one value) or ``<block>_final_<i>``."""
    cols = []
    for name, size in blocks:
        if size == len(theta_names) and name.startswith("theta_hat"):
            cols += [f"{name}_final_{t}" for t in theta_names]
        elif size == 1:
            cols.append(f"{name}_final")
        else:
            cols += [f"{name}_final_{i + 1}" for i in range(size)]
    return cols


def law_metric_columns(reference_kind: str, n_joints: int,
                       state_blocks: Sequence[tuple[str, int]],
                       theta_names: Sequence[str]) -> list[str]:
    """The metric columns of a declared law's run: the errors by its reference kind
    (``"joint"``: per joint; ``"image"``: per image coordinate, px), the torques, the
    saturated fraction, the law's final state (``state_blocks``: ``(name, size)`` of its
    state layout).

    Parameters
    ----------
    reference_kind : {"joint", "image"}
        The law's reference kind.
    n_joints : int
        The robot's joints.
    state_blocks : sequence of tuple of (str, int)
        ``(name, size)`` of the law's state.
    theta_names : sequence of str
        The base parameters' names.

    Returns
    -------
    list of str
        The columns.
    """
    if reference_kind == "image":
        cols = ["image_error_worst_px"]
        for m in ("image_error_max_px", "image_error_rms_px"):
            cols += [f"{m}_u", f"{m}_v"]
    else:
        cols = ["joint_error_worst"]
        for m in ("joint_error_max", "joint_error_rms"):
            cols += [f"{m}_{i + 1}" for i in range(n_joints)]
    cols += [f"peak_torque_{i + 1}" for i in range(n_joints)]
    cols += ["saturated_fraction", *_state_columns(state_blocks, theta_names)]
    cols += ["settle_time", "t_end", "n_samples", "wall_time_s", "run_time_s"]
    return cols


def law_metrics_row(m: Mapping[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
    """Flatten a declared law's ``Result.metrics()`` into the columns of
    :func:`law_metric_columns` (``meta``: the result's, for the state's names).

    Parameters
    ----------
    m : dict
        The run's metrics.
    meta : dict
        The result's description.

    Returns
    -------
    dict
        Column -> value.
    """
    row: dict[str, Any] = {}
    image = "image_error_max_px" in m
    keys = ("image_error_max_px", "image_error_rms_px") if image else ("joint_error_max",
                                                                      "joint_error_rms")
    for key in keys:
        v = m.get(key)
        if image:
            row[f"{key}_u"], row[f"{key}_v"] = (None, None) if v is None else (v[0], v[1])
        else:
            for i, x in enumerate(v or ()):
                row[f"{key}_{i + 1}"] = x
    worst = m.get(keys[0])
    row["image_error_worst_px" if image else "joint_error_worst"] = (
        None if worst is None else float(max(worst)))
    for i, v in enumerate(m.get("peak_torque") or ()):
        row[f"peak_torque_{i + 1}"] = v
    row["saturated_fraction"] = m.get("saturated_fraction")
    blocks = meta.get("state_blocks") or ()
    for c, v in zip(_state_columns(blocks, meta.get("theta_names", ())),
                    m.get("state_final") or ()):
        row[c] = v
    for key in ("settle_time", "t_end", "n_samples", "wall_time_s"):
        row[key] = m.get(key)
    return row


def _axis_type(values):
    import pyarrow as pa

    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    if vals and all(isinstance(v, list) for v in vals):
        return pa.list_(pa.float64())
    return pa.string()


def schema(axis_values: Mapping[str, Sequence[Any]], columns: Sequence[str]) -> pa.Schema:
    """The pyarrow schema of a sweep's rows; ``axis_values``: key -> the values it takes;
    ``columns``: the metric columns (:func:`metric_columns`, :func:`law_metric_columns`).

    Parameters
    ----------
    axis_values : dict
        Axis key -> the values it takes (their types make the columns').
    columns : sequence of str
        The metric columns.

    Returns
    -------
    pyarrow.Schema
        The schema.
    """
    import pyarrow as pa

    fields = [pa.field("run", pa.int64())]
    fields += [pa.field(k, _axis_type(v)) for k, v in axis_values.items()]
    fields += [pa.field("status", pa.string()), pa.field("message", pa.string())]
    for c in columns:
        typ = pa.bool_() if c == "theta_hat_in_bounds" else (
            pa.int64() if c == "n_samples" else pa.float64())
        fields.append(pa.field(c, typ))
    return pa.schema(fields)


def rows_table(rows: Sequence[Mapping[str, Any]], schema: pa.Schema) -> pa.Table:
    """The rows as a ``pyarrow.Table`` of ``schema``; an axis of mixed values (a scalar
    and a per-joint list: a string column) holds each value as JSON text.

    Parameters
    ----------
    rows : sequence of dict
        The rows.
    schema : pyarrow.Schema
        Their schema.

    Returns
    -------
    pyarrow.Table
        The table.
    """
    import pyarrow as pa

    text = {f.name for f in schema if f.type == pa.string()} - {"status", "message"}

    def cell(k, v):
        return json.dumps(v) if k in text and v is not None and not isinstance(v, str) else v

    return pa.Table.from_pylist([{k: cell(k, r.get(k)) for k in schema.names} for r in rows],
                                schema=schema)


class RunsWriter:
    """Append rows to ``DIR/runs.parquet/`` in batches, one atomically written part each.

    Parameters
    ----------
    out : str or pathlib.Path
        Folder of the sweep.
    schema : pyarrow.Schema
        The rows' schema (:func:`schema`).
    total : int, optional
        The sweep's number of runs (for the default ``batch``).
    batch : int, optional
        Rows per part (default: about a twentieth of ``total``, 1 to 32).
    every_s : float
        Also write a part when this many seconds have passed.
    """

    def __init__(self, out: str | Path, schema: pa.Schema, total: int | None = None,
                 batch: int | None = None, every_s: float = 10.0):
        if batch is None:
            batch = max(1, min(32, (total or 640) // 20))
        self.dir = Path(out) / RUNS
        self.dir.mkdir(parents=True, exist_ok=True)
        self.schema = schema
        self.batch, self.every_s = int(batch), float(every_s)
        self.rows: list[Mapping[str, Any]] = []
        self._last = time.monotonic()
        self._next = 1 + max((int(m.group(1)) for p in self.dir.iterdir()
                              if (m := PART.match(p.name))), default=-1)

    def add(self, row: Mapping[str, Any]) -> None:
        """Add one row; write a part when the batch is full or ``every_s`` has passed.

        Parameters
        ----------
        row : dict
            The row.
        """
        self.rows.append(row)
        if len(self.rows) >= self.batch or time.monotonic() - self._last >= self.every_s:
            self.flush()

    def flush(self) -> Path | None:
        """Write the pending rows as one part (nothing if none).

        Returns
        -------
        pathlib.Path or None
            The part written.
        """
        import pyarrow.parquet as pq

        self._last = time.monotonic()
        if not self.rows:
            return None
        table = rows_table(self.rows, self.schema)
        path = self.dir / f"part-{self._next:05d}.parquet"
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        self._next += 1
        self.rows = []
        return path


def part_files(out: str | Path) -> list[Path]:
    """The part files of ``out/runs.parquet`` (named as :class:`RunsWriter` names them).

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.

    Returns
    -------
    list of pathlib.Path
        The parts, by name.
    """
    d = Path(out) / RUNS
    return sorted(p for p in d.iterdir() if PART.match(p.name)) if d.is_dir() else []


def read_runs(out: str | Path) -> pd.DataFrame:
    """All rows written so far in ``out`` (a DataFrame sorted by ``run``; empty if none).

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.

    Returns
    -------
    pandas.DataFrame
        The rows.
    """
    import pandas as pd
    import pyarrow.dataset as ds

    parts = part_files(out)
    if not parts:
        return pd.DataFrame()
    table = ds.dataset([str(p) for p in parts], format="parquet").to_table()
    return table.to_pandas().sort_values("run", kind="stable").reset_index(drop=True)


def done_runs(out: str | Path) -> set[int]:
    """The run indices already in ``out/runs.parquet``.

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.

    Returns
    -------
    set of int
        The runs.
    """
    import pyarrow.dataset as ds

    parts = part_files(out)
    if not parts:
        return set()
    col = ds.dataset([str(p) for p in parts], format="parquet").to_table(columns=["run"])
    return set(col.column("run").to_pylist())


def has_rows(out: str | Path) -> bool:
    """Whether ``out/runs.parquet`` holds anything but hidden files (parts or not).

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.

    Returns
    -------
    bool
        Whether there is anything.
    """
    d = Path(out) / RUNS
    return d.is_dir() and any(not p.name.startswith((".", "_")) for p in d.iterdir())


def scan_parts(out: str | Path, n_runs: int, axis_keys: Sequence[str],
               notice: Callable[[str], object] | None = None) -> set[int]:
    """Check every file of ``out/runs.parquet`` before a resume; returns the runs done.

    A file is kept when it is named ``part-NNNNN.parquet``, reads whole as parquet, has the
    columns ``run``, ``status``, ``message`` and every axis key, and holds runs in
    ``[0, n_runs)`` that no earlier part holds (parts in name order). Any other file is
    moved into ``out/set-aside/`` (a later one of the same name gets a numbered suffix),
    and ``notice(line)`` is called with one line saying which and why. The folder then
    holds only parts whose rows are read once each by ``pandas.read_parquet``.

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.
    n_runs : int
        The sweep's number of runs.
    axis_keys : sequence of str
        Its axes' keys.
    notice : callable, optional
        ``notice(line)``, per file set aside.

    Returns
    -------
    set of int
        The runs done.
    """
    import pyarrow.parquet as pq

    d = Path(out) / RUNS
    if not d.is_dir():
        return set()
    need = {"run", "status", "message", *axis_keys}
    done: set[int] = set()
    for p in sorted(d.iterdir()):
        if p.name.startswith((".", "_")):
            continue  # hidden: pyarrow and pandas skip them (stale temporary files)
        why = None
        if not PART.match(p.name) or not p.is_file() or p.is_symlink():
            why = "not a part this sweep writes"
        else:
            try:
                table = pq.read_table(p)
                missing = sorted(need - set(table.column_names))
                runs = table.column("run").to_pylist() if "run" in table.column_names else []
            except Exception as e:  # noqa: BLE001 - any unreadable file is set aside
                why = f"unreadable ({type(e).__name__}: {str(e).splitlines()[0][:100]})"
            else:
                if missing:
                    why = f"not this sweep's columns (no {', '.join(missing)})"
                elif any(not isinstance(r, int) or not 0 <= r < n_runs for r in runs):
                    why = f"runs outside this sweep's 0..{n_runs - 1}"
                elif len(set(runs)) != len(runs) or done & set(runs):
                    why = "repeats runs of an earlier part"
        if why is None:
            done |= set(runs)
            continue
        dest = _set_aside(out, p)
        if notice is not None:
            notice(f"set aside {RUNS}/{p.name}: {why}; moved to {dest}")
    return done


def _set_aside(out, p):
    import os

    dest_dir = Path(out) / SET_ASIDE
    dest_dir.mkdir(exist_ok=True)
    dest, i = dest_dir / p.name, 1
    while dest.exists() or dest.is_symlink():
        dest, i = dest_dir / f"{p.name}.{i}", i + 1
    os.replace(p, dest)
    return dest


def versions() -> dict[str, str | None]:
    """Versions of the tools a sweep's numbers depend on.

    Returns
    -------
    dict
        Tool -> version.
    """
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version(),
                                  "platform": platform.platform()}
    for pkg in ("servogen", "numpy", "casadi", "scipy", "pandas", "pyarrow", "dask",
                "distributed", "pydantic"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    if out["servogen"] is None:  # run from a source tree
        from servogen._version import __version__

        out["servogen"] = __version__
    return out


def totals(df: pd.DataFrame) -> dict[str, int]:
    """Counts of runs by status.

    Parameters
    ----------
    df : pandas.DataFrame
        The rows.

    Returns
    -------
    dict
        Status -> count.
    """
    counts = {str(s): 0 for s in Status}
    if len(df):
        for s, n in df["status"].value_counts().items():
            counts[str(s)] = int(n)
    counts["total"] = len(df)
    return counts


def write_sweep_json(out: str | Path, doc: Mapping[str, Any]) -> Path:
    """Write ``out/sweep.json`` atomically.

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.
    doc : dict
        The record.

    Returns
    -------
    pathlib.Path
        The file.
    """
    text = dumps(doc, indent=2, default=_jsonable) + "\n"  # standard JSON
    return write_text(Path(out) / SWEEP_JSON, text)


def read_sweep_json(out: str | Path) -> dict[str, Any] | None:
    """``out/sweep.json`` as a dict, or None when there is none.

    Parameters
    ----------
    out : str or pathlib.Path
        The sweep's folder.

    Returns
    -------
    dict or None
        The record.

    Raises
    ------
    SweepSpecError
        the file is not a sweep's record (not UTF-8 JSON, not an object with a digest).
    """
    path = Path(out) / SWEEP_JSON
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise SweepSpecError(f"{path} is not a sweep record ({type(e).__name__}: "
                             f"{str(e).splitlines()[0][:100]}); the runs beside it cannot be "
                             "checked to be this sweep's: choose another --out") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("digest"), str):
        raise SweepSpecError(f"{path} is not a sweep record (no digest); the runs beside it "
                             "cannot be checked to be this sweep's: choose another --out")
    return doc


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
