"""The sweep specification: a TOML file naming a base scenario, overrides and axes.

::

    name = "paper-gamma"
    base = "paper-circle"             # a packaged scenario, or a file relative to this one
    samples = 500                     # draws of the random axes (Latin hypercube)
    seed = 1
    [set]                             # applied to every run; dotted keys reach into tables
    duration = 40.0
    "measurement.noise_px" = 0.2
    [[axis]]                          # grid axis: every value
    key = "gains.Gamma"
    values = [10.0, 100.0, 1000.0]
    [[axis]]                          # random axis: one of uniform | loguniform | choice
    key = "plant.pi_scale"
    uniform = [0.5, 2.0]

:func:`load_sweep` validates the file with pydantic (unknown keys are errors) and raises
:class:`~servogen.errors.SweepSpecError` naming the axis and the value. Whether a key is
a scenario key, and whether a value is valid for it, is checked when the runs are expanded
(:mod:`servogen.sweep.expand`). This module knows nothing of Dask or of running.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from servogen.errors import SweepSpecError
from servogen.util.json_text import write_schema
from servogen.util.names import name_problem
from servogen.util.toml_input import parse_toml
from servogen.util.validation import shown

Scalar = float | int | str | bool
ASK_RUNS = 100_000  # more runs than this need yes=True (--yes)
MAX_RUNS = 1_000_000  # never more: split the sweep (each run's scenario is held in memory)


class Axis(BaseModel):
    """One axis: a scenario ``key`` and either grid ``values`` or one distribution."""

    model_config = ConfigDict(extra="forbid")

    key: str = Field(min_length=1, description="scenario key, dotted for tables: gains.Gamma")
    values: list[Scalar | list[float]] | None = Field(
        None, description="grid axis: every value (all grid axes are crossed)")
    uniform: tuple[float, float] | None = Field(None, description="random axis: [lo, hi]")
    loguniform: tuple[float, float] | None = Field(
        None, description="random axis: [lo, hi], both > 0, uniform in log")
    choice: list[Scalar] | None = Field(None, description="random axis: one of these, equally likely")

    @model_validator(mode="after")
    def _one_kind(self):
        given = [k for k in ("values", "uniform", "loguniform", "choice")
                 if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"axis {self.key!r} needs exactly one of values, uniform, "
                             f"loguniform, choice; got {given or 'none'}")
        kind = given[0]
        v = getattr(self, kind)
        if kind in ("values", "choice") and len(v) == 0:
            raise ValueError(f"axis {self.key!r}: {kind} = [] is empty; give at least one value")
        if kind in ("uniform", "loguniform"):
            lo, hi = v
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"axis {self.key!r}: {kind} = [{lo!r}, {hi!r}] needs finite "
                                 "lo < hi")
            if kind == "loguniform" and lo <= 0:
                raise ValueError(f"axis {self.key!r}: loguniform = [{lo!r}, {hi!r}] needs lo > 0")
        return self

    @property
    def kind(self) -> str:
        """``"values"``, ``"uniform"``, ``"loguniform"`` or ``"choice"``."""
        return next(k for k in ("values", "uniform", "loguniform", "choice")
                    if getattr(self, k) is not None)

    @property
    def is_grid(self) -> bool:
        return self.values is not None


class SweepSpec(BaseModel):
    """A validated sweep specification (see the module docstring for the format)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, description="names the sweep and its default output folder")
    description: str = ""
    base: str = Field(min_length=1, description="packaged scenario name or scenario file "
                                                "(relative to the spec file)")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides for every run")
    axis: list[Axis] = Field(min_length=1, description="the axes: grid and random")
    samples: int | None = Field(None, ge=1, le=1_000_000,
                                description="draws of the random axes (at most a million)")
    seed: int = Field(0, ge=0, description="seed of the Latin hypercube (a non-negative integer)")
    source: str = Field("<dict>", exclude=True, description="where the spec came from")

    @field_validator("name")
    @classmethod
    def _name(cls, v):  # it names the output folder: never a path (util/names.py)
        problem = name_problem(v, kind="file")
        if problem:
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _samples(self):
        keys = [a.key for a in self.axis]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise ValueError(f"axis key(s) {dup} given more than once")
        random = [a.key for a in self.axis if not a.is_grid]
        if random and self.samples is None:
            raise ValueError(f"random axes {random} need samples = N (the number of draws)")
        if not random and self.samples is not None:
            raise ValueError("samples is given but no axis is random (uniform, loguniform, "
                             "choice)")
        return self

    @property
    def grid_axes(self) -> list[Axis]:
        return [a for a in self.axis if a.is_grid]

    @property
    def random_axes(self) -> list[Axis]:
        return [a for a in self.axis if not a.is_grid]

    @property
    def n_runs(self) -> int:
        """How many runs the spec makes (counted, not expanded): the grid's product times
        ``samples``."""
        n = self.samples or 1
        for a in self.grid_axes:
            n *= len(a.values or ())  # a grid axis has values (the validator)
        return n

    def base_path(self) -> str:
        """The base scenario as ``load_scenario`` takes it: a packaged name or a path.

        Returns
        -------
        str
            The name or path.
        """
        b = Path(self.base)
        if not b.is_absolute() and not self.source.startswith("<"):
            cand = Path(self.source).resolve().parent / b
            if cand.exists() or b.suffix == ".toml":
                return str(cand)
        return self.base

    def document(self) -> dict[str, Any]:
        """The spec as a JSON-serialisable dict (what ``sweep.json`` records).

        Returns
        -------
        dict
            The spec.
        """
        return self.model_dump(mode="json")

    def digest(self) -> str:
        """A hash of the spec's content: ``--resume`` refuses a folder of another sweep.

        Returns
        -------
        str
            16 hexadecimal digits.
        """
        import hashlib

        return hashlib.sha256(json.dumps(self.document(), sort_keys=True).encode()).hexdigest()[:16]


def check_run_count(spec: SweepSpec, yes: bool = False) -> int:
    """Refuse a spec of more than :data:`MAX_RUNS` runs, or more than :data:`ASK_RUNS`
    without ``yes``, before anything is expanded.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    yes : bool
        The user agreed to a large sweep.

    Returns
    -------
    int
        The number of runs.

    Raises
    ------
    SweepSpecError
        naming the count, how it comes about, and what to do.
    """
    n = spec.n_runs
    if n <= ASK_RUNS or (yes and n <= MAX_RUNS):
        return n
    how = " x ".join([str(len(a.values or ())) for a in spec.grid_axes]
                     + ([f"{spec.samples} samples"] if spec.samples else []))
    if n > MAX_RUNS:
        raise SweepSpecError(f"sweep spec {spec.source}: {n:,} runs ({how}), more than the "
                             f"limit of {MAX_RUNS:,}; split the sweep or use fewer values")
    raise SweepSpecError(f"sweep spec {spec.source}: {n:,} runs ({how}), more than "
                         f"{ASK_RUNS:,}; pass --yes (yes=True) to run them all, or use fewer "
                         "values")


def _message(err: ValidationError, data, source):
    """One line naming the axis (or field) and the value of the first pydantic error."""
    e = err.errors()[0]
    loc = list(e.get("loc", ()))
    where = ""
    if loc and loc[0] == "axis" and len(loc) > 1 and isinstance(loc[1], int):
        i = loc[1]
        axes = data.get("axis") if isinstance(data, dict) else None
        key = axes[i].get("key") if isinstance(axes, list) and isinstance(axes[i], dict) else None
        where = f"axis {i + 1}" + (f" ({key!r})" if key else "")
        loc = loc[2:]
    field = ".".join(str(x) for x in loc)
    if field:
        where = f"{where} {field}".strip()
    msg = e.get("msg", "invalid").removeprefix("Value error, ")
    if e.get("type") == "extra_forbidden":
        msg = "unknown key"
    value = e.get("input")
    got = "" if e.get("type") == "missing" or isinstance(value, dict) else f" (got {shown(value)})"
    if e.get("type") == "missing":
        msg = "is required"
    return f"sweep spec {source}: {where + ': ' if where else ''}{msg}{got}"


def parse_sweep(data: Any, source: str = "<dict>") -> SweepSpec:
    """Validate a sweep spec given as a dict (the TOML's tables); see :func:`load_sweep`.

    Parameters
    ----------
    data : dict
        The spec's tables.
    source : str
        Where they came from.

    Returns
    -------
    SweepSpec
        The spec.
    """
    if not isinstance(data, dict):
        raise SweepSpecError(f"sweep spec {source}: expected a table, got {data!r}")
    try:
        return SweepSpec.model_validate({**data, "source": source})
    except ValidationError as e:
        raise SweepSpecError(_message(e, data, source)) from None


def sweep_dir() -> Path:
    """The folder of the packaged sweeps.

    Returns
    -------
    pathlib.Path
        ``servogen/sim/sweeps/`` in the installed package.
    """
    return Path(str(resources.files("servogen.sim") / "sweeps"))


def list_sweeps() -> list[str]:
    """Names of the packaged sweeps.

    Returns
    -------
    list of str
        The names, sorted.
    """
    return sorted(p.stem for p in sweep_dir().glob("*.toml"))


def load_sweep(spec: str | Path | dict[str, Any] | SweepSpec) -> SweepSpec:
    """A :class:`SweepSpec` from a packaged name, a TOML path, a dict or a SweepSpec.

    Parameters
    ----------
    spec : str, path, dict or SweepSpec
        The sweep.

    Returns
    -------
    SweepSpec
        The validated spec.

    Raises
    ------
    SweepSpecError
        unknown name or file, invalid TOML, unknown key, bad value or empty axis; the
        message names the axis and the value.
    """
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, dict):
        return parse_sweep(spec)
    s = str(spec)
    path = Path(s)
    if not (path.suffix == ".toml" or path.is_file()):  # a folder named like a sweep: the sweep
        path = sweep_dir() / f"{s}.toml"
        if not path.exists():
            raise SweepSpecError(f"no sweep {s!r}: not a file, and not one of the packaged "
                                 f"sweeps {list_sweeps()}")
    if not path.is_file():
        raise SweepSpecError(f"sweep spec file {path} does not exist")
    try:
        data = parse_toml(path.read_text(), f"sweep spec {path}", SweepSpecError)
    except UnicodeDecodeError as e:
        raise SweepSpecError(f"sweep spec {path}: invalid TOML: {e}") from None
    return parse_sweep(data, str(path))


def json_schema() -> dict[str, Any]:
    """The JSON Schema of the sweep TOML (``docs/schemas/sweep.schema.json``).

    Returns
    -------
    dict
        The schema.
    """
    schema = SweepSpec.model_json_schema()
    schema.get("properties", {}).pop("source", None)
    schema["title"] = "servogen sweep specification"
    schema["$comment"] = "made by servogen.sweep.spec.json_schema(); do not edit"
    return schema


def write_json_schema(path: str | Path) -> Path:
    """Write :func:`json_schema` to ``path`` (deterministic: sorted keys, 2-space indent).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_schema(path, json_schema())
