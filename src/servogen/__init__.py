"""servogen — robot-control mathematics turned into fast, trustworthy numeric code.

Data flows one way: description (:mod:`servogen.robots`) → derivation
(:mod:`servogen.derive`, SymPy) → export (:mod:`servogen.model`, CasADi and C) →
``generated/`` → runtime (:mod:`servogen.control`) → simulation (:mod:`servogen.sim`).
Importing this package does not import SymPy.
"""

from servogen._version import __version__


def load(robot, backend="compiled", **kwargs):
    """Load a generated robot model; see :func:`servogen.model.loader.load`.

    Parameters
    ----------
    robot : str or path
        A preset or generated model's name (``"a465_planar"``), or a folder holding
        ``manifest.json``.
    backend : {"compiled", "casadi", "sympy"}
        Which implementation evaluates the functions.
    **kwargs
        Passed on to :func:`servogen.model.loader.load`.

    Returns
    -------
    servogen.model.loader.Model
        The loaded model.
    """
    from servogen.model.loader import load as _load

    return _load(robot, backend=backend, **kwargs)


def sweep(spec, client=None, **kwargs):
    """Run a sweep, one row per run; see :func:`servogen.sweep.run.sweep`."""
    from servogen.sweep.run import sweep as _sweep

    return _sweep(spec, client=client, **kwargs)


__all__ = ["__version__", "load", "sweep"]
