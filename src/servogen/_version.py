"""servogen's version, in a module of its own: modules that record it (generated manifests,
sweep.json) import it from here, not from the ``servogen`` package, so the package's
facade functions (``servogen.load``, ``servogen.sweep``) import no cycle."""

__version__ = "0.1.0"
