"""A CasADi function evaluated in place on NumPy arrays: :func:`bind_buffer`.

``casadi.Function.buffer()`` gives a buffer whose arguments and results point at memory the
caller owns, and a trigger that evaluates the function there without any conversion: what
every per-sample call (the controller's step, the RK4 plant step, a compiled model
function) and the fused loops' whole-chunk calls use.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np


def bind_buffer(f: ca.Function, args: Sequence[np.ndarray], outs: Sequence[np.ndarray],
                ) -> tuple[Any, Callable[[], None]]:
    """``f``'s buffer bound to the contiguous float64 arrays ``args`` (its inputs, in order)
    and ``outs`` (its outputs); returns ``(buffer, trigger)``: ``trigger()`` evaluates ``f``
    on the arrays' current values into ``outs``. Keep the buffer as long as the trigger: the
    trigger alone does not keep it alive.

    Parameters
    ----------
    f : casadi.Function
        The function.
    args : sequence of numpy.ndarray
        Its inputs' memory (each of the input's size).
    outs : sequence of numpy.ndarray
        Its outputs' memory.

    Returns
    -------
    tuple
        ``(buffer, trigger)``.
    """
    buf, trigger = f.buffer()
    # ``a.data``: the array's memoryview (numpy's stubs give ndarray no buffer protocol
    # before Python 3.12); casadi's stub asks for a byte size the SWIG wrapper takes from
    # the buffer itself
    for i, a in enumerate(args):
        buf.set_arg(i, a.data)  # type: ignore[call-arg]
    for j, a in enumerate(outs):
        buf.set_res(j, a.data)  # type: ignore[call-arg]
    return buf, trigger


__all__ = ["bind_buffer"]
