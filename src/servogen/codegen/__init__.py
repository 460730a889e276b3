"""Code generation below any robot: CasADi graph helpers (:mod:`~servogen.codegen.linalg`,
:mod:`~servogen.codegen.reciprocals`), SymPy → CasADi conversion
(:mod:`~servogen.codegen.sympy_to_casadi`), servogen's inline C math
(:mod:`~servogen.codegen.c_math`), C source (:mod:`~servogen.codegen.c_code`), compiling and
loading shared libraries (:mod:`~servogen.codegen.compile`, :mod:`~servogen.codegen.driver`).

Knows nothing of robots, models, laws or simulation.
"""
