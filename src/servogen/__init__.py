"""servogen — robot-control mathematics turned into fast, trustworthy numeric code.

Data flows one way: description (:mod:`servogen.robots`) → derivation
(:mod:`servogen.derive`, SymPy) → export (:mod:`servogen.model`, CasADi and C) →
``generated/`` → runtime (:mod:`servogen.control`) → simulation (:mod:`servogen.sim`).
Importing this package does not import SymPy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from servogen._version import __version__

if TYPE_CHECKING:
    from pathlib import Path

    import pandas as pd

    from servogen.model.loader import Model
    from servogen.sweep.spec import SweepSpec


def load(robot: str | Path, backend: str = "compiled", **kwargs: Any) -> Model:
    """Load a generated robot model; see :func:`servogen.model.loader.load`.

    Parameters
    ----------
    robot : str or Path
        A preset or generated model's name (``"a465_planar"``), or a folder holding
        ``manifest.json``.
    backend : {"compiled", "casadi", "sympy"}
        Which implementation evaluates the functions.
    **kwargs : Any
        Passed on to :func:`servogen.model.loader.load`.

    Returns
    -------
    servogen.model.loader.Model
        The loaded model.
    """
    from servogen.model.loader import load as _load

    return _load(robot, backend=backend, **kwargs)


def sweep(spec: str | Path | dict[str, Any] | SweepSpec, client: Any = None,
          **kwargs: Any) -> pd.DataFrame:
    """Run a sweep, one row per run; see :func:`servogen.sweep.run.sweep`.

    Parameters
    ----------
    spec : str, Path, dict or SweepSpec
        A packaged sweep name (``"paper-gamma"``), a TOML file, or its content.
    client : distributed.Client, optional
        Run on this client (default: a new local cluster).
    **kwargs : Any
        Passed on to :func:`servogen.sweep.run.sweep` (``out``, ``workers``...).

    Returns
    -------
    pandas.DataFrame
        One row per run.
    """
    from servogen.sweep.run import sweep as _sweep

    return _sweep(spec, client=client, **kwargs)


__all__ = ["__version__", "load", "sweep"]
