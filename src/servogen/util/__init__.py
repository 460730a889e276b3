"""Small mechanisms every layer shares, each written once: atomic writes and folder locks
(:mod:`~servogen.util.atomic`), stop requests (:mod:`~servogen.util.interrupt`), progress
lines (:mod:`~servogen.util.progress`), input validation messages
(:mod:`~servogen.util.validation`) and the per-user cache (:mod:`~servogen.codegen.cache`).

Imports only :mod:`servogen.errors` (and the standard library, pydantic, platformdirs).
"""
