"""A CasADi period function looped in C and loaded with ``ctypes``: the compiled fused loop's
driver.

:func:`driver_c` writes ``NAME_run``, which calls the period ``m`` times, feeding its
accumulated states back by pointer and writing its record signal-major;
:class:`CompiledLoop` loads it from the shared library. Knows nothing of laws, plants or
simulation: only the period's argument layout (accumulated states first, then per-sample
inputs, then two per-run inputs).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from servogen.errors import NonFiniteError

if TYPE_CHECKING:
    import casadi as ca
    import numpy as np


def driver_c(period: ca.Function, name: str) -> str:
    """C of ``int NAME_run(const double** in, double** out, long m, long ld)``: ``period``
    over ``m`` samples, in a plain loop. ``in``/``out`` point at the arrays of
    :func:`servogen.sim.fused.run_fused` (accumulated states first, then per-sample inputs, then ``prm`` and
    ``pp``; one row of each state output per sample, the record signal-major: sample
    ``k``'s value ``i`` at ``i * ld + k``, the recorder's layout). The states feed back by
    pointer (sample ``k`` reads the row ``k - 1`` it wrote), per-run values are read in
    place: no copies, unlike CasADi's ``mapaccum`` (nested loops of copies, ``prm``
    repeated per sample).

    Parameters
    ----------
    period : casadi.Function
        The period function.
    name : str
        The driver's C prefix.

    Returns
    -------
    str
        The C source.
    """
    n_acc = period.n_out() - 1
    nrec = period.nnz_out(n_acc)
    lines = []
    for i in range(period.n_in()):
        nz = period.nnz_in(i)
        if i < n_acc:
            lines.append(f"    arg[{i}] = k ? out[{i}] + {nz} * (k - 1) : in[{i}];")
        elif i < period.n_in() - 2:
            lines.append(f"    arg[{i}] = in[{i}] + {nz} * k;")
        else:
            lines.append(f"    arg[{i}] = in[{i}];")
    for j in range(n_acc):
        lines.append(f"    res[{j}] = out[{j}] + {period.nnz_out(j)} * k;")
    lines.append(f"    res[{n_acc}] = rec;")
    sz = [max(1, int(v)) for v in (period.sz_arg(), period.sz_res(), period.sz_iw(), period.sz_w())]
    body = "\n".join(lines)
    return f"""
/* servogen's fused loop (servogen.codegen.driver.driver_c): {period.name()} over m samples */
CASADI_SYMBOL_EXPORT int {name}_run(const casadi_real** in, casadi_real** out, long m, long ld) {{
  const casadi_real* arg[{sz[0]}];
  casadi_real* res[{sz[1]}];
  casadi_int iw[{sz[2]}];
  casadi_real w[{sz[3]}];
  casadi_real rec[{nrec}];
  long k, i;
  for (k = 0; k < m; k++) {{
{body}
    if ({period.name()}(arg, res, iw, w, 0)) return 1;
    for (i = 0; i < {nrec}; i++) out[{n_acc}][i * ld + k] = rec[i];
  }}
  return 0;
}}
"""


class CompiledLoop:
    """The compiled fused loop: :func:`driver_c`'s ``NAME_run`` loaded with ``ctypes``.

    Parameters
    ----------
    lib : str
        The shared library's path.
    name : str
        The driver's C prefix.
    n_in, n_out : int
        The numbers of inputs and outputs.
    """

    def __init__(self, lib: str, name: str, n_in: int, n_out: int) -> None:
        import ctypes

        self._ct = ctypes
        self._run = getattr(ctypes.CDLL(lib), f"{name}_run")
        self._run.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p),
                              ctypes.c_long, ctypes.c_long]
        self._run.restype = ctypes.c_int
        self.n_in, self.n_out = n_in, n_out

    def bind(self, args: Sequence[np.ndarray], outs: Sequence[np.ndarray],
             chunk: int) -> Callable[[int], None]:
        """``call(m)``: run ``m <= chunk`` samples on the (C-contiguous float64) arrays
        ``args`` and ``outs`` (sized for ``chunk`` samples, the last, the record,
        ``(width, chunk)``), which must outlive it.

        Parameters
        ----------
        args, outs : sequence of numpy.ndarray
            The input and output arrays.
        chunk : int
            The most samples per call.

        Returns
        -------
        callable
            ``call(m)``.
        """
        ct = self._ct
        ins = (ct.c_void_p * self.n_in)(*(a.ctypes.data for a in args))
        res = (ct.c_void_p * self.n_out)(*(a.ctypes.data for a in outs))
        run = self._run

        def call(m: int) -> None:
            if not 0 < m <= chunk:
                raise ValueError(f"{m} samples: the loop is bound for 1 to {chunk}")
            if run(ins, res, m, chunk):
                raise NonFiniteError("the compiled fused loop failed")
        return call
