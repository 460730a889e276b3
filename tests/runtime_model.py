"""The model the runtime/sim tests run against: ``servogen.load("a465_planar")`` from the
committed ``generated/`` artifacts (the SX-interpreter backend unless asked otherwise)."""

import functools


@functools.lru_cache(maxsize=None)
def get_model(backend="casadi"):
    import servogen

    return servogen.load("a465_planar", backend=backend)
