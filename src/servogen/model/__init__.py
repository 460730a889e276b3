"""The generated-model contract: the functions every robot has
(:mod:`~servogen.model.functions`), generation into a folder with its manifest
(:mod:`~servogen.model.generate`) and loading with a backend (:mod:`~servogen.model.loader`,
:mod:`~servogen.model.sympy_backend`).

Imports :mod:`servogen.robots` and :mod:`servogen.derive` only to generate; loading a model
never imports SymPy.
"""
