"""From a sweep spec to its runs: the grid crossed with jointly sampled random axes.

Grid axes (``values``) give every combination; random axes (``uniform``, ``loguniform``,
``choice``) are drawn together, ``samples`` times, from one Latin hypercube
(``scipy.stats.qmc.LatinHypercube``, seeded: the same spec gives the same runs), and
every draw is crossed with every grid point. Each run's scenario is the base scenario with
``[set]`` and the run's axis values applied (dotted keys reach into tables) and validated
as the base's kind of scenario (the paper's, or a declared law's with its ``[params]``
checked by the law's own parameter model: :mod:`servogen.sweep.runners`); :func:`expand`
raises :class:`~servogen.errors.SweepSpecError` naming the axis and the value on the first
bad one, before anything runs.

This module knows scenarios as data only; it does not run, build or import Dask.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from servogen.errors import ServogenError, SweepSpecError
from servogen.sweep.runners import runner_for
from servogen.sweep.spec import SweepSpec

KINDS = {"paper": "a scenario of the paper's laws", "law": "a declared law's scenario"}


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep: its index, its axis values and its scenario (a plain dict).

    Attributes
    ----------
    run : int
        The run's index in the sweep.
    values : dict
        Axis key -> this run's value.
    scenario : dict
        The run's scenario tables.
    source : str
        The base scenario's file (relative robot paths resolve from it).
    """

    run: int
    values: dict[str, Any]
    scenario: dict[str, Any]
    source: str = "<dict>"  # the base scenario's file: relative robot paths resolve from it

    def label(self) -> str:
        """``key = value, ...`` for messages.

        Returns
        -------
        str
            The axis values.
        """
        return ", ".join(f"{k} = {v!r}" for k, v in self.values.items())


def set_dotted(data: dict[str, Any], key: str, value: Any, where: str) -> None:
    """Set ``data[a][b] = value`` for ``key = "a.b"`` (creating the table if missing).

    Parameters
    ----------
    data : dict
        The scenario's tables, changed in place.
    key : str
        A dotted key (``"gains.Gamma"``).
    value : object
        The value.
    where : str
        What sets it (an axis, ``[set]``), for the message.
    """
    parts = key.split(".")
    node = data
    for i, p in enumerate(parts[:-1]):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SweepSpecError(f"{where}: key {key!r}: {'.'.join(parts[:i + 1])!r} is not a "
                                 f"table (it is {nxt!r})")
        node = nxt
    node[parts[-1]] = value


def _flatten(d, prefix=""):
    """``{"measurement": {"noise_px": 0.2}}`` -> ``{"measurement.noise_px": 0.2}``."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _native(v):
    """numpy scalars to Python scalars (TOML types, JSON, parquet)."""
    return v.item() if isinstance(v, np.generic) else v


def random_values(spec: SweepSpec) -> list[dict[str, Any]]:
    """The ``samples`` draws of the random axes: a list of dicts ``key -> value``.

    One Latin hypercube of dimension ``len(random_axes)``, seeded by ``spec.seed``; column
    ``j`` maps to axis ``j``: ``uniform`` linearly, ``loguniform`` linearly in log,
    ``choice`` by equal bins.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.

    Returns
    -------
    list of dict
        One dict per draw (``[{}]`` without random axes).
    """
    axes = spec.random_axes
    if not axes:
        return [{}]
    from scipy.stats import qmc

    u = qmc.LatinHypercube(d=len(axes), seed=spec.seed).random(spec.samples)
    draws = []
    for row in u:
        d: dict[str, Any] = {}
        for a, x in zip(axes, row):
            # a random axis has exactly one of uniform, loguniform, choice (Axis's validator)
            if a.uniform is not None:
                lo, hi = a.uniform
                d[a.key] = float(lo + x * (hi - lo))
            elif a.loguniform is not None:
                lo, hi = a.loguniform
                d[a.key] = float(math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))))
            elif a.choice is not None:
                d[a.key] = _native(a.choice[min(int(x * len(a.choice)), len(a.choice) - 1)])
        draws.append(d)
    return draws


def grid_values(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every combination of the grid axes, first axis slowest: a list of dicts.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.

    Returns
    -------
    list of dict
        One dict per grid point.
    """
    axes = spec.grid_axes
    return [dict(zip([a.key for a in axes], combo))
            for combo in itertools.product(*[a.values or [] for a in axes])]


def _base(spec):
    from servogen.sim.scenarios import load_scenario

    try:
        sc = load_scenario(spec.base_path())
    except ServogenError as e:
        raise SweepSpecError(f"sweep spec {spec.source}: base = {spec.base!r}: {e}") from None
    data = copy.deepcopy(sc.data)
    for key, value in _flatten(spec.set).items():
        set_dotted(data, key, value, f"sweep spec {spec.source}: [set]")
    return data, sc.source, runner_for(sc.data)


def expand(spec: SweepSpec) -> list[RunPoint]:
    """The runs of ``spec``, each with a validated scenario; grid outer, draws inner.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.

    Returns
    -------
    list of RunPoint
        The runs, in order.

    Raises
    ------
    SweepSpecError
        a ``[set]`` key or an axis value the scenario rejects: the message names the axis
        (or ``[set]``), the value and the scenario's complaint.
    """
    base, source, runner = _base(spec)
    validate = runner.validate  # the base's kind of scenario, for every point
    try:
        validate(copy.deepcopy(base), source)
    except ServogenError as e:
        raise SweepSpecError(f"sweep spec {spec.source}: [set] makes an invalid scenario: "
                             f"{e}") from None
    # each axis value alone first: the error then names exactly one axis and one value
    draws = random_values(spec)
    for a in spec.axis:
        seen = (a.values or []) if a.is_grid else list(dict.fromkeys(d[a.key] for d in draws))
        for v in seen:
            data = copy.deepcopy(base)
            set_dotted(data, a.key, v, f"sweep spec {spec.source}: axis {a.key!r}")
            try:
                validate(data, source)
            except ServogenError as e:
                raise SweepSpecError(f"sweep spec {spec.source}: axis {a.key!r}, value {v!r}: "
                                     f"{_strip(e, source)}") from None
            if runner_for(data) is not runner:
                raise SweepSpecError(
                    f"sweep spec {spec.source}: axis {a.key!r}, value {v!r}: turns the base "
                    f"{KINDS[runner.kind]} into {KINDS[runner_for(data).kind]}; the runs of one "
                    "sweep are all the paper's scenarios or all declared laws' (split the sweep)")
    runs: list[RunPoint] = []
    for g in grid_values(spec):
        for d in draws:
            values = {a.key: (g if a.is_grid else d)[a.key] for a in spec.axis}
            data = copy.deepcopy(base)
            for k, v in values.items():
                set_dotted(data, k, v, f"sweep spec {spec.source}: axis {k!r}")
            data["name"] = f"{spec.name}-{len(runs)}"
            validate(data, source)  # combinations too
            runs.append(RunPoint(len(runs), values, data, source))
    return runs


def _strip(e, source):
    """The scenario's message without its (base file) prefix."""
    s = str(e)
    for prefix in (f"{source}: ", f"{source} "):  # "FILE: ..." or "FILE [params] of law ..."
        if s.startswith(prefix):
            return s[len(prefix):]
    return s
