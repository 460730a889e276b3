"""Operation counts of the ways to generate the dynamics derivatives (issue 25).

    python benchmarks/measure_derivatives.py [--robots puma560 ur5 panda] [--json FILE]

For each robot the contract's own functions are built (``build_functions``) and each
formulation of the derivatives is written from their SX graphs, then passed through the
same ``ca.cse``, shared-reciprocal and negation passes as the generated functions; the table gives
``n_instructions`` (``n_nodes`` in parentheses):

- inverse dynamics ``(d tau/d q, d tau/d q')``: ``ca.jacobian`` (forward mode) and
  reverse mode (``ca.jtimes(..., True)`` with identity seeds) of the ``inverse_dynamics``
  graph in ``pi``, forward mode of ``inverse_dynamics_theta`` at ``theta =
  base_parameters(pi)``, and the derivative recursion (Carpentier and Mansard's algorithm
  as a program, :mod:`servogen.derive.rnea_derivatives`) in ``theta = beta(pi)`` (what
  servogen generates);
- forward dynamics ``(d q''/d q, d q''/d q', d q''/d tau)``: ``ca.jacobian`` of the
  ``forward_dynamics`` graph (AD through the LDLᵀ solve), against ``-H^-1 d ID/d x``
  with forward-mode ``d ID/d x``, reusing the LDLᵀ factor of ``H(pi)`` with ``H^-1``
  assembled symmetric and multiplied, or with the factor's substitutions applied column
  by column to ``-d ID/d x``, and the derivative recursion's ``d ID/d x``, ``H`` and bias
  in ``theta = beta(pi)`` (what servogen generates, :mod:`servogen.codegen.derivatives`).

Prints a Markdown table; counts, not tests.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import casadi as ca

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def finished(name, ins, outs):
    """``outs`` as a generated function is: dense, ``ca.cse``, shared reciprocals, negations
    folded."""
    from servogen.codegen.negations import fold_negations
    from servogen.codegen.reciprocals import shared_reciprocals

    outs = [ca.cse(ca.densify(e)) for e in outs]
    return fold_negations(shared_reciprocals(ca.Function(name, ins, outs)))


def counts(funcs, n):
    """{formulation: (n_instructions, n_nodes)} from a robot's contract functions."""
    from servogen.codegen.derivatives import forward_dynamics_parts, ldl_inverse, operation_count, products
    from servogen.codegen.linalg import ldl_factor, ldl_substitute

    ID, FD, M = funcs["inverse_dynamics"], funcs["forward_dynamics"], funcs["inertia"]
    IDth, beta = funcs["inverse_dynamics_theta"], funcs["base_parameters"]
    q, qd, qdd, tau = (ca.SX.sym(k, n) for k in ("q", "qd", "qdd", "tau"))
    pi = ca.SX.sym("pi", ID.size1_in(3))
    t = ID(q, qd, qdd, pi)
    H = M(q, pi)
    bias = ID(q, qd, ca.SX.zeros(n), pi)
    a = FD(q, qd, tau, pi)
    eye = ca.SX.eye(n)
    rows = {}

    def put(key, f):          # an MX function (the 7-joint arms' FD derivatives): its SX part and products
        rows[key] = operation_count(f)

    def forward_mode(x):                     # d ID/d q, d ID/d q' at q'' = x (partials, then x)
        return tuple(ca.substitute([ca.jacobian(t, q), ca.jacobian(t, qd)], [qdd], [x]))

    for key, name in (("inverse_dynamics", "inverse_dynamics"), ("forward_dynamics", "forward_dynamics"),
                      ("inertia", "inertia")):
        put(key, funcs[name])
    put("ID: forward mode (ca.jacobian)", finished("d", [q, qd, qdd, pi], [ca.jacobian(t, q), ca.jacobian(t, qd)]))
    put("ID: reverse mode", finished("d", [q, qd, qdd, pi], [ca.jtimes(t, q, eye, True).T,
                                                             ca.jtimes(t, qd, eye, True).T]))
    tth = IDth(q, qd, qdd, beta(pi))
    put("ID: forward mode in theta = beta(pi)", finished("d", [q, qd, qdd, pi],
                                                         [ca.jacobian(tth, q), ca.jacobian(tth, qd)]))
    put("ID: derivative recursion in theta = beta(pi) (generated)", funcs["inverse_dynamics_derivatives"])
    put("FD: AD of the FD graph", finished("d", [q, qd, tau, pi],
                                          [ca.jacobian(a, q), ca.jacobian(a, qd), ca.jacobian(a, tau)]))
    put("FD: -H^-1 dID (forward mode), symmetric H^-1", finished(
        "d", [q, qd, tau, pi], list(products(*forward_dynamics_parts(H, bias, tau, forward_mode)))))
    L, dinv = ldl_factor(H)
    acc = ldl_substitute(L, dinv, tau - bias)
    dq, dqd = forward_mode(acc)
    X = ldl_substitute(L, dinv, ca.horzcat(-dq, -dqd, eye))
    put("FD: -H^-1 dID (forward mode), substitutions per column", finished(
        "d", [q, qd, tau, pi], [X[:, :n], X[:, n:2 * n], X[:, 2 * n:]]))
    put("FD: -H^-1 dID, the derivative recursion in theta = beta(pi) (generated)",
        funcs["forward_dynamics_derivatives"])
    Hi = ldl_inverse(L, dinv)
    put("H^-1 alone (symmetric, from the factor)", finished("d", [q, pi], [Hi]))
    put("base_parameters (the map beta)", funcs["base_parameters"])
    return rows


def robot_functions(name, work):
    from servogen.derive.recursive import derive_recursive
    from servogen.model.functions import build_functions

    if name in ("ur5", "panda"):
        from bench_urdf import ROBOTS, erd_file

        from servogen.robots.urdf import load_urdf

        rel, base, tip, _ = ROBOTS[name]
        robot = load_urdf(erd_file(rel), base=base, tip=tip, name=name)
    else:
        robot = name
    model = derive_recursive(robot)
    return build_functions(model)[0], model.n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=["puma560", "ur5", "panda"])
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = {}
    for name in a.robots:
        funcs, n = robot_functions(name, None)
        res[name] = counts(funcs, n)
        print(f"  {name}: done", file=sys.stderr, flush=True)
    keys = list(next(iter(res.values())))
    print("| function / formulation | " + " | ".join(res) + " |")
    print("|---|" + "---:|" * len(res))
    for k in keys:
        print(f"| {k} | " + " | ".join(f"{res[r][k][0]} ({res[r][k][1]})" for r in res) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
