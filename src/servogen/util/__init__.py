"""Small mechanisms every layer shares, each written once: atomic writes and folder locks
(:mod:`~servogen.util.atomic`), stop requests (:mod:`~servogen.util.interrupt`), progress
lines (:mod:`~servogen.util.progress`), input validation messages
(:mod:`~servogen.util.validation`), the per-user cache on disk (:mod:`~servogen.codegen.cache`),
the registry of in-process caches (:mod:`~servogen.util.process_caches`) and helper
processes that import ahead (:mod:`~servogen.util.prefork`).

Imports only :mod:`servogen.errors` (and the standard library, pydantic, platformdirs).
"""
