"""The model the runtime/sim tests run against: ``servogen.load("a465_planar")``.

If the preset has not been generated into ``generated/`` yet, it is generated into a
temporary folder (``servogen.export.generate.generate``) and loaded from there by path —
still the real loader and the real generated functions. The stand-in
(tests/standin_model.py) is used only while the loader module does not exist at all.
"""

import functools
import tempfile
import warnings
from pathlib import Path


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
    except FileNotFoundError:
        from servogen.export.generate import generate

        out = Path(tempfile.mkdtemp(prefix="servogen-test-gen-")) / "a465_planar"
        generate("a465_planar", out)
        return servogen.load(str(out), backend=backend)
