"""The peer: SymPyBotics (github cdsousa/SymPyBotics) on the PUMA 560, for `make bench`.

Run by ``benchmarks/run.py`` under a *separate* Python that has SymPyBotics' own
requirements (``numpy < 2`` for its base-parameter step, ``sympy``), with SymPyBotics on
``PYTHONPATH``; none of its code is part of servogen. Prints one JSON object: the C
source of its inverse dynamics and base regressor, their code as (steps, outputs) in
``srepr`` (for counting operations on the same footing), the base-parameter count and
the time of derivation + base parameters + code text.

    PYTHONPATH=/path/to/SymPyBotics /path/to/peer-python benchmarks/peer_sympybotics.py DH_JSON
"""

from __future__ import annotations

import json
import sys
import time

import sympy
import sympybotics


def main(dh_json: str) -> None:
    dh = json.loads(dh_json)           # [[alpha, a, d, theta_offset], ...] as strings, standard DH
    t0 = time.perf_counter()
    rbtdef = sympybotics.RobotDef("puma560", [(al, a, d, f"q+{off}") for al, a, d, off in dh],
                                  dh_convention="standard")
    rbtdef.frictionmodel = {"viscous"}
    rbtdef.gravityacc = sympy.Matrix([0.0, 0.0, -9.81])
    rbt = sympybotics.RobotDynCode(rbtdef, verbose=False)
    t_derive = time.perf_counter() - t0
    rbt.calc_base_parms()
    t_base = time.perf_counter() - t0 - t_derive
    tau_c = sympybotics.robotcodegen.robot_code_to_func("C", rbt.invdyn_code, "tau_out", "peer_tau", rbtdef)
    Yb_c = sympybotics.robotcodegen.robot_code_to_func("C", rbt.Hb_code, "Yb_out", "peer_regressor", rbtdef)
    t_total = time.perf_counter() - t0

    def code(c):
        steps, outs = c
        return {"steps": [[sympy.srepr(s), sympy.srepr(e)] for s, e in steps],
                "outputs": [sympy.srepr(e) for e in (outs[0] if isinstance(outs, list) else outs)]}

    print(json.dumps({
        "tau_c": tau_c, "regressor_c": Yb_c,
        "tau_code": code(rbt.invdyn_code), "regressor_code": code(rbt.Hb_code),
        "dynparms": [str(p) for p in rbtdef.dynparms()],
        "q": [str(s) for s in rbtdef.q], "dq": [str(s) for s in rbtdef.dq], "ddq": [str(s) for s in rbtdef.ddq],
        "n_base": int(rbt.dyn.n_base),
        "seconds": {"derive": t_derive, "base_parameters": t_base, "total": t_total},
        "versions": {"sympy": sympy.__version__, "numpy": __import__("numpy").__version__},
    }))


if __name__ == "__main__":
    main(sys.argv[1])
