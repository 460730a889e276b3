"""Single-threaded BLAS for identification's many small dense problems.

The excitation optimiser and the fits make many LAPACK calls on matrices of a few dozen
rows (eigen-decompositions, Cholesky, SVD); a threaded BLAS synchronises its threads on
each, which on a busy machine makes a 42x42 ``eigh`` 50 times slower (35 ms instead of
0.7 ms, measured). :func:`single_threaded_blas` limits BLAS/LAPACK to one thread with
``threadpoolctl`` (a no-op when it is not installed).
"""

from __future__ import annotations

import contextlib
from typing import Any


def single_threaded_blas() -> contextlib.AbstractContextManager[Any]:
    """A context manager limiting BLAS/LAPACK to one thread.

    Returns
    -------
    contextlib.AbstractContextManager
        ``threadpoolctl.threadpool_limits(1)``, or a no-op without threadpoolctl.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(1)
