"""servogen.sweep — many closed-loop runs of one scenario, on Dask, into one table.

``servogen.sweep(spec, client=None) -> pandas.DataFrame`` (this package is callable: it
runs :func:`servogen.sweep.run.sweep`). Modules: :mod:`~servogen.sweep.spec` (the TOML
format), :mod:`~servogen.sweep.expand` (spec to runs), :mod:`~servogen.sweep.cluster`
(the Dask client: LocalCluster or scheduler, TLS), :mod:`~servogen.sweep.execute` (the
phases on Dask), :mod:`~servogen.sweep.results` (parquet, sweep.json),
:mod:`~servogen.sweep.digest` (what a resume must match), :mod:`~servogen.sweep.figures`,
:mod:`~servogen.cli.sweep` (``servogen sweep``). Needs the ``sweep`` extra
(dask[distributed], pandas, pyarrow, scipy).
"""

import sys
import types

from servogen.sweep.run import sweep
from servogen.sweep.spec import SweepSpec, list_sweeps, load_sweep


class _CallableModule(types.ModuleType):
    """``servogen.sweep`` is both this package and the function :func:`sweep`."""

    def __call__(self, spec, client=None, **kwargs):
        return sweep(spec, client=client, **kwargs)


sys.modules[__name__].__class__ = _CallableModule

__all__ = ["SweepSpec", "list_sweeps", "load_sweep", "sweep"]
