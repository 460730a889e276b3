"""Progress lines on a terminal: :func:`progress_bar`, one definition for the simulator's
samples and the sweep's runs.

A `tqdm <https://tqdm.github.io>`_ bar on standard error, or None (callers write
``if bar is not None: bar.update(n)``). ``enabled=None`` decides by itself: on a terminal,
and only for work above ``auto_above`` units (a short run shows nothing). Knows nothing
of what progresses.
"""

from __future__ import annotations

import sys


def progress_bar(enabled, total, desc, unit="it", initial=0, auto_above=0, leave=True,
                 postfix=None):
    """A tqdm bar, or None.

    Parameters
    ----------
    enabled : bool or None
        True: always; False: never; None: when standard error is a terminal and ``total >
        auto_above``.
    total : int, units of the whole work
    desc : str, the bar's label
    unit : str, what a unit is (``"sample"``, ``"run"``)
    initial : int, units already done (a resumed sweep)
    auto_above : int, see ``enabled``
    leave : bool, keep the finished bar on the screen
    postfix : str or None, text after the counts (e.g. ``"failed 0"``)
    """
    if enabled is None:
        enabled = sys.stderr.isatty() and total > auto_above
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
               unit_scale=unit == "sample", leave=leave)
    if postfix:
        bar.set_postfix_str(postfix, refresh=False)
    return bar
