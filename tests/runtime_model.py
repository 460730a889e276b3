"""The model the runtime/sim tests run against: ``servogen.load("a465_planar")``.

Falls back to the throwaway stand-in (tests/standin_model.py) only while the loader does
not exist yet (ImportError); a loader that exists but fails is a test failure.
"""

import functools
import warnings


@functools.lru_cache(maxsize=None)
def get_model(backend="casadi"):
    import servogen

    try:
        return servogen.load("a465_planar", backend=backend)
    except ImportError:
        from standin_model import StandinModel

        warnings.warn("servogen.export.loader missing: runtime tests use the stand-in model",
                      stacklevel=2)
        return StandinModel()
