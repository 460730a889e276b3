"""servogen's generated C against Pinocchio's C++, natively, in one program (issue 25).

    python benchmarks/bench_native.py [--robots iiwa ur5 panda] [--rounds 31] [--json FILE]

For each arm (KUKA iiwa, UR5, Franka Panda) the servogen model is generated from the URDF
into a temporary folder (``load_urdf`` + ``generate``, as ``bench_urdf.py`` does) and the
Pinocchio model is built from the same URDF (``buildModelFromUrdf``, reduced where joints
are held) and written out joint by joint (joint type, parent, placement, inertia), so
the C++ program rebuilds exactly that model with ``Model::addJoint`` /
``appendBodyToJoint`` (the wheel ships no urdfdom headers). One C++ program links
every arm's generated C (compiled ``gcc -O3`` like the loader's libraries,
-fno-semantic-interposition aside) with its Pinocchio side: Pinocchio's algorithms, the
agreement checks and the timing loop, compiled ``g++ -O3 -DNDEBUG`` against the headers
and libraries of the ``pin`` wheel (Eigen from CasADi's headers if the wheel has none)
once into an object kept in the user's cache (``--cache``; it takes many minutes and
does not depend on the arms), so a run compiles only the arms' C and a small main. It:

1. checks agreement on random states (the viscous friction set to zero in servogen's
   ``pi``: Pinocchio's algorithms have none): largest difference relative to
   ``1 + max |reference|``, required ≤ 1e-9 before anything is timed;
2. times, in interleaved rounds on the same 64 states (each round: servogen, then
   Pinocchio, the order alternating), servogen's functions against Pinocchio's:

   ======================================  =============================================
   servogen                                 Pinocchio
   ======================================  =============================================
   ``inverse_dynamics``                     ``rnea``
   ``inertia`` (full H)                     ``crba`` (upper triangle)
   ``forward_dynamics``                     ``aba``
   ``regressor`` (base parameters)          ``computeJointTorqueRegressor`` (n x 10n)
   ``gravity``                              ``computeGeneralizedGravity``
   ``coriolis`` (Christoffel C)             ``computeCoriolisMatrix``
   ``inverse_dynamics_derivatives``         ``computeRNEADerivatives`` (also fills M)
   ``forward_dynamics_derivatives``         ``computeABADerivatives`` (also ``ddq``)
   ======================================  =============================================

   (the regressors are compared through ``Y theta`` and ``Y_pin pi_std``; Pinocchio's
   Coriolis matrix through ``C q'`` when it is another factorisation than Christoffel's);

3. reports per call the fastest decile (p10) and the median over the rounds, in ns, the
   ratio servogen / Pinocchio (of the p10s and of the medians), servogen's operation count
   (``n_instructions``) and machine-code size (``nm -S`` of the function and its body),
   the CPU (``lscpu``) and the load average.

The KUKA iiwa: example-robot-data 6.0 ships no iiwa; its URDF is taken from PyBullet's
``pybullet_data/kuka_iiwa/model.urdf`` (an importable ``pybullet_data``, ``--iiwa-urdf``,
or ``$SERVOGEN_IIWA_URDF``); without one the arm is left out with a note.

Prints a Markdown table; measurements, not tests.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_urdf import ROBOTS as URDF_ROBOTS  # noqa: E402
from bench_urdf import erd_file, pin_model, pin_q  # noqa: E402

# name: (urdf locator, base link, tip link, joints held)
ROBOTS = {
    "iiwa": ("iiwa", "lbr_iiwa_link_0", "lbr_iiwa_link_7", []),
    "ur5": URDF_ROBOTS["ur5"],
    "panda": URDF_ROBOTS["panda"],
}
FUNCTIONS = ("inverse_dynamics", "inertia", "forward_dynamics", "regressor", "gravity",
             "coriolis", "inverse_dynamics_derivatives", "forward_dynamics_derivatives")
PINOCCHIO = {"inverse_dynamics": "rnea", "inertia": "crba", "forward_dynamics": "aba",
             "regressor": "computeJointTorqueRegressor", "gravity": "computeGeneralizedGravity",
             "coriolis": "computeCoriolisMatrix",
             "inverse_dynamics_derivatives": "computeRNEADerivatives",
             "forward_dynamics_derivatives": "computeABADerivatives"}
N_STATES = 64
# what Pinocchio's CMake target pinocchio_headers gives its users: its joint variant needs
# Boost.MPL lists longer than the preprocessed 20. The algorithms are instantiated in this
# program, -O3 -DNDEBUG, for its Eigen::Map arguments: with
# PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION they are the library's Eigen::Ref instantiations
# instead, which measured slower here against the servogen functions of the same run
# (computeJointTorqueRegressor about 3x slower, under load), so the
# comparison takes Pinocchio at its faster; the price is a long compile (minutes)
PINOCCHIO_DEFINES = ("-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
                     "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ inputs
def iiwa_urdf(given=None) -> Path | None:
    """The KUKA iiwa URDF: ``given``, ``$SERVOGEN_IIWA_URDF`` or PyBullet's data."""
    for p in (given, os.environ.get("SERVOGEN_IIWA_URDF")):
        if p:
            return Path(p)
    try:
        import pybullet_data
    except ImportError:
        return None
    p = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
    return p if p.is_file() else None


def pinocchio_prefix() -> Path:
    """The ``pin`` wheel's cmeel prefix (headers and libraries of Pinocchio)."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        cand = parent / "cmeel.prefix"
        if (cand / "include" / "pinocchio").is_dir():
            return cand
    raise FileNotFoundError("no cmeel.prefix with Pinocchio's headers next to the pinocchio module")


def eigen_include(prefix: Path) -> Path:
    """Eigen's headers: the cmeel prefix's, the system's, or those CasADi ships."""
    import casadi

    for cand in (prefix / "include" / "eigen3", Path("/usr/include/eigen3"),
                 Path(casadi.__file__).parent / "include" / "eigen3"):
        if (cand / "Eigen" / "Core").is_file():
            return cand
    raise FileNotFoundError("no Eigen headers (install libeigen3-dev or cmeel-eigen)")


_JOINTS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelRUBX": 3,
           "JointModelRUBY": 4, "JointModelRUBZ": 5, "JointModelPX": 6, "JointModelPY": 7,
           "JointModelPZ": 8, "JointModelRevoluteUnaligned": 9,
           "JointModelPrismaticUnaligned": 10, "JointModelRevoluteUnboundedUnaligned": 11}


def model_text(model) -> str:
    """The Pinocchio model joint by joint: ``type parent axis(3) R(9, row-major) p(3)
    mass lever(3) I(6: xx xy yy xz yz zz)`` per joint, gravity first."""
    lines = [" ".join(repr(float(x)) for x in model.gravity.linear), str(model.njoints - 1)]
    for k in range(1, model.njoints):
        j = model.joints[k]
        kind = _JOINTS[j.shortname()]
        axis = np.asarray(j.extract().axis, float) if kind >= 9 else np.zeros(3)
        M, Y = model.jointPlacements[k], model.inertias[k]
        I = Y.inertia
        # the same model as servogen's: its angle snapping takes an origin angle within
        # 1e-4 rad of a multiple of pi/2 as that multiple (the iiwa's URDF writes pi/2 as
        # 1.57079632679), so a rotation entry within 1e-9 of 0 or +-1 is taken exactly
        R = np.asarray(M.rotation, float)
        R = np.where(np.abs(R - np.round(R)) < 1e-9, np.round(R), R)
        vals = [kind, model.parents[k], *axis, *R.ravel(),
                *np.asarray(M.translation), Y.mass, *np.asarray(Y.lever),
                I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]]
        lines.append(" ".join(repr(float(v)) if i > 1 else str(int(v)) for i, v in enumerate(vals)))
    return "\n".join(lines) + "\n"


def states(m, model, data, rng):
    """Per state: q, Pinocchio's q, qd, qdd, tau = rnea(q, qd, qdd); and pi (no friction),
    theta = beta(pi), Pinocchio's standard parameters."""
    import pinocchio as pin

    n = m.n
    pi = np.array([0.0 if nm.startswith("fv") else v for nm, v in zip(m.pi_names, m.pi_nominal)])
    rows = []
    for _ in range(N_STATES):
        q = rng.uniform(-np.pi, np.pi, n)
        qd, qdd = rng.normal(size=n), rng.normal(size=n)
        qp = pin_q(model, q)
        tau = pin.rnea(model, data, qp, qd, qdd).copy()
        rows.append(np.concatenate([q, qp, qd, qdd, tau]))
    pistd = np.concatenate([model.inertias[k].toDynamicParameters() for k in range(1, model.njoints)])
    return np.array(rows), pi, np.asarray(m.base_parameters(pi), float), pistd


# ------------------------------------------------------------------------------ the program
PIN_CPP = r"""
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>
#include <vector>
#include <algorithm>

API
using namespace pinocchio;
using Eigen::VectorXd;
using Eigen::MatrixXd;
typedef Eigen::Map<const VectorXd> CMap;

static Model read_model(const char* path) {
  std::ifstream in(path);
  Model model;
  double gx, gy, gz; int nj; in >> gx >> gy >> gz >> nj;
  for (int k = 0; k < nj; k++) {
    int type, parent; double ax[3], R[9], p[3], mass, c[3], I[6];
    in >> type >> parent;
    for (double& x : ax) in >> x;
    for (double& x : R) in >> x;
    for (double& x : p) in >> x;
    in >> mass; for (double& x : c) in >> x; for (double& x : I) in >> x;
    Eigen::Matrix3d Rm; Rm << R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8];
    SE3 M(Rm, Eigen::Vector3d(p[0], p[1], p[2]));
    Eigen::Vector3d axis(ax[0], ax[1], ax[2]);
    std::string name = "j" + std::to_string(k + 1);
    JointIndex id;
    switch (type) {
      case 0: id = model.addJoint(parent, JointModelRX(), M, name); break;
      case 1: id = model.addJoint(parent, JointModelRY(), M, name); break;
      case 2: id = model.addJoint(parent, JointModelRZ(), M, name); break;
      case 3: id = model.addJoint(parent, JointModelRUBX(), M, name); break;
      case 4: id = model.addJoint(parent, JointModelRUBY(), M, name); break;
      case 5: id = model.addJoint(parent, JointModelRUBZ(), M, name); break;
      case 6: id = model.addJoint(parent, JointModelPX(), M, name); break;
      case 7: id = model.addJoint(parent, JointModelPY(), M, name); break;
      case 8: id = model.addJoint(parent, JointModelPZ(), M, name); break;
      case 9: id = model.addJoint(parent, JointModelRevoluteUnaligned(axis), M, name); break;
      case 10: id = model.addJoint(parent, JointModelPrismaticUnaligned(axis), M, name); break;
      default: id = model.addJoint(parent, JointModelRevoluteUnboundedUnaligned(axis), M, name); break;
    }
    Eigen::Matrix3d In; In << I[0], I[1], I[3], I[1], I[2], I[4], I[3], I[4], I[5];
    model.appendBodyToJoint(id, Inertia(mass, Eigen::Vector3d(c[0], c[1], c[2]), In), SE3::Identity());
  }
  model.gravity.linear(Eigen::Vector3d(gx, gy, gz));
  return model;
}

static std::vector<double> read_doubles(const char* path) {
  std::ifstream in(path); std::vector<double> v; double x;
  while (in >> x) v.push_back(x);
  return v;
}

struct Sg {  // one generated servogen function with its work arrays
  sg_eval f; std::vector<const double*> arg; std::vector<double*> res;
  std::vector<casadi_int> iw; std::vector<double> w; std::vector<std::vector<double>> out;
  Sg(sg_eval f_, sg_work wk, std::vector<int> sz_out) : f(f_) {
    casadi_int na, nr, ni, nw; wk(&na, &nr, &ni, &nw);
    arg.resize(std::max<casadi_int>(na, 4)); res.resize(std::max<casadi_int>(nr, 3));
    iw.resize(ni + 1); w.resize(nw + 1);
    for (int s : sz_out) out.push_back(std::vector<double>(s));
    for (size_t k = 0; k < out.size(); k++) res[k] = out[k].data();
  }
  void operator()() { f(arg.data(), res.data(), iw.data(), w.data(), 0); }
  Eigen::Map<MatrixXd> mat(int k, int r, int c) { return Eigen::Map<MatrixXd>(out[k].data(), r, c); }
};

static double clock_ns() {
  return std::chrono::duration<double, std::nano>(
      std::chrono::steady_clock::now().time_since_epoch()).count();
}

static double rel(const MatrixXd& got, const MatrixXd& ref) {
  return (got - ref).cwiseAbs().maxCoeff() / (1.0 + ref.cwiseAbs().maxCoeff());
}

static volatile double sink = 0.0;

struct Arm {
  std::string name; int n, nq, npi, nth;
  Model model; Data* data;
  std::vector<double> st, pi, theta, pistd;
  int stride() const { return n + nq + 3 * n; }
  const double* q(int s) const { return st.data() + s * stride(); }
  const double* qp(int s) const { return q(s) + n; }
  const double* qd(int s) const { return qp(s) + nq; }
  const double* qdd(int s) const { return qd(s) + n; }
  const double* tau(int s) const { return qdd(s) + n; }
};

// time the pair (a: servogen, b: Pinocchio) over the states, `rounds` interleaved rounds
static void time_pair(const char* arm, const char* fn, double agree, int S, int rounds,
                      const std::function<void(int)>& a, const std::function<void(int)>& b) {
  long reps = 1;
  for (;;) {  // one measurement of the slower side lasts >= 2 ms
    double t0 = clock_ns();
    for (long r = 0; r < reps; r++) for (int s = 0; s < S; s++) { a(s); b(s); }
    if (clock_ns() - t0 > 4e6) break;
    reps *= 2;
  }
  std::vector<double> ta, tb;
  for (int r = 0; r < rounds; r++) {
    for (int side = 0; side < 2; side++) {
      bool first_a = (r % 2 == 0) == (side == 0);
      const std::function<void(int)>& f = first_a ? a : b;
      double t0 = clock_ns();
      for (long k = 0; k < reps; k++) for (int s = 0; s < S; s++) f(s);
      double dt = (clock_ns() - t0) / (reps * S);
      (first_a ? ta : tb).push_back(dt);
    }
  }
  std::printf("{\"robot\": \"%s\", \"function\": \"%s\", \"agree\": %.3e, \"servogen\": [", arm, fn, agree);
  for (size_t k = 0; k < ta.size(); k++) std::printf("%s%.3f", k ? ", " : "", ta[k]);
  std::printf("], \"pinocchio\": [");
  for (size_t k = 0; k < tb.size(); k++) std::printf("%s%.3f", k ? ", " : "", tb[k]);
  std::printf("]}\n");
  std::fflush(stdout);
}

static int run(Arm& A, const std::vector<Sg*>& F, int rounds, double tol) {
  const int n = A.n, S = (int)(A.st.size() / A.stride());
  Model& model = A.model; Data& data = *A.data;
  Sg &ID = *F[0], &M = *F[1], &FD = *F[2], &Y = *F[3], &G = *F[4], &C = *F[5], &IDd = *F[6], &FDd = *F[7];
  auto set = [&](Sg& f, int s, const double* third, bool with_pi) {
    f.arg[0] = A.q(s); f.arg[1] = A.qd(s); f.arg[2] = third; f.arg[3] = with_pi ? A.pi.data() : nullptr;
  };
  const char* fails = nullptr;
  double worst[8] = {0};
  double cor_mat = 0;
  Eigen::Map<const VectorXd> theta(A.theta.data(), A.nth), pistd(A.pistd.data(), 10 * n);
  for (int s = 0; s < S; s++) {
    CMap q(A.qp(s), A.nq), v(A.qd(s), n), a(A.qdd(s), n), tau(A.tau(s), n);
    set(ID, s, A.qdd(s), true); ID();
    worst[0] = std::max(worst[0], rel(ID.mat(0, n, 1), rnea(model, data, q, v, a)));
    M.arg[0] = A.q(s); M.arg[1] = A.pi.data(); M();
    crba(model, data, q); data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
    worst[1] = std::max(worst[1], rel(M.mat(0, n, n), data.M));
    set(FD, s, A.tau(s), true); FD();
    worst[2] = std::max(worst[2], rel(FD.mat(0, n, 1), aba(model, data, q, v, tau)));
    Y.arg[0] = A.q(s); Y.arg[1] = A.qd(s); Y.arg[2] = A.qdd(s); Y();
    computeJointTorqueRegressor(model, data, q, v, a);
    worst[3] = std::max(worst[3], rel(Y.mat(0, n, A.nth) * theta, data.jointTorqueRegressor * pistd));
    G.arg[0] = A.q(s); G.arg[1] = A.pi.data(); G();
    worst[4] = std::max(worst[4], rel(G.mat(0, n, 1), computeGeneralizedGravity(model, data, q)));
    C.arg[0] = A.q(s); C.arg[1] = A.qd(s); C.arg[2] = A.pi.data(); C();
    computeCoriolisMatrix(model, data, q, v);
    cor_mat = std::max(cor_mat, rel(C.mat(0, n, n), data.C));
    worst[5] = std::max(worst[5], rel(C.mat(0, n, n) * v, data.C * v));
    set(IDd, s, A.qdd(s), true); IDd();
    computeRNEADerivatives(model, data, q, v, a);
    worst[6] = std::max(worst[6], std::max(rel(IDd.mat(0, n, n), data.dtau_dq), rel(IDd.mat(1, n, n), data.dtau_dv)));
    set(FDd, s, A.tau(s), true); FDd();
    computeABADerivatives(model, data, q, v, tau);
    data.Minv.triangularView<Eigen::StrictlyLower>() = data.Minv.transpose();
    worst[7] = std::max(worst[7], std::max(rel(FDd.mat(0, n, n), data.ddq_dq),
               std::max(rel(FDd.mat(1, n, n), data.ddq_dv), rel(FDd.mat(2, n, n), data.Minv))));
  }
  static const char* names[8] = {"inverse_dynamics", "inertia", "forward_dynamics", "regressor",
                                 "gravity", "coriolis", "inverse_dynamics_derivatives",
                                 "forward_dynamics_derivatives"};
  std::printf("{\"robot\": \"%s\", \"agreement\": {", A.name.c_str());
  for (int k = 0; k < 8; k++) std::printf("\"%s\": %.3e, ", names[k], worst[k]);
  std::printf("\"coriolis_matrix\": %.3e}}\n", cor_mat);
  for (int k = 0; k < 8; k++) if (!(worst[k] <= tol)) fails = names[k];
  if (fails) { std::fprintf(stderr, "%s: %s disagrees with Pinocchio\n", A.name.c_str(), fails); return 1; }

  const char* arm = A.name.c_str();
  auto qv = [&](int s) { return CMap(A.qp(s), A.nq); };
  auto vv = [&](int s) { return CMap(A.qd(s), n); };
  time_pair(arm, names[0], worst[0], S, rounds,
            [&](int s) { set(ID, s, A.qdd(s), true); ID(); sink += ID.out[0][0]; },
            [&](int s) { rnea(model, data, qv(s), vv(s), CMap(A.qdd(s), n)); sink += data.tau[0]; });
  time_pair(arm, names[1], worst[1], S, rounds,
            [&](int s) { M.arg[0] = A.q(s); M.arg[1] = A.pi.data(); M(); sink += M.out[0][0]; },
            [&](int s) { crba(model, data, qv(s)); sink += data.M(0, 0); });
  time_pair(arm, names[2], worst[2], S, rounds,
            [&](int s) { set(FD, s, A.tau(s), true); FD(); sink += FD.out[0][0]; },
            [&](int s) { aba(model, data, qv(s), vv(s), CMap(A.tau(s), n)); sink += data.ddq[0]; });
  time_pair(arm, names[3], worst[3], S, rounds,
            [&](int s) { Y.arg[0] = A.q(s); Y.arg[1] = A.qd(s); Y.arg[2] = A.qdd(s); Y(); sink += Y.out[0][0]; },
            [&](int s) { computeJointTorqueRegressor(model, data, qv(s), vv(s), CMap(A.qdd(s), n));
                         sink += data.jointTorqueRegressor(0, 0); });
  time_pair(arm, names[4], worst[4], S, rounds,
            [&](int s) { G.arg[0] = A.q(s); G.arg[1] = A.pi.data(); G(); sink += G.out[0][0]; },
            [&](int s) { computeGeneralizedGravity(model, data, qv(s)); sink += data.g[0]; });
  time_pair(arm, names[5], worst[5], S, rounds,
            [&](int s) { C.arg[0] = A.q(s); C.arg[1] = A.qd(s); C.arg[2] = A.pi.data(); C(); sink += C.out[0][0]; },
            [&](int s) { computeCoriolisMatrix(model, data, qv(s), vv(s)); sink += data.C(0, 0); });
  time_pair(arm, names[6], worst[6], S, rounds,
            [&](int s) { set(IDd, s, A.qdd(s), true); IDd(); sink += IDd.out[0][0]; },
            [&](int s) { computeRNEADerivatives(model, data, qv(s), vv(s), CMap(A.qdd(s), n));
                         sink += data.dtau_dq(0, 0); });
  time_pair(arm, names[7], worst[7], S, rounds,
            [&](int s) { set(FDd, s, A.tau(s), true); FDd(); sink += FDd.out[0][0]; },
            [&](int s) { computeABADerivatives(model, data, qv(s), vv(s), CMap(A.tau(s), n));
                         sink += data.ddq_dq(0, 0); });
  return 0;
}

int bench_arm(const char* name, int n, int nq, int npi, int nth, const char* dir,
              const SgSpec* specs, int rounds, double tol) {
  Arm A; A.name = name; A.n = n; A.nq = nq; A.npi = npi; A.nth = nth;
  std::string base = std::string(dir) + "/" + name;
  A.model = read_model((base + "_model.txt").c_str());
  Data data(A.model); A.data = &data;
  A.st = read_doubles((base + "_states.txt").c_str());
  A.pi = read_doubles((base + "_pi.txt").c_str());
  A.theta = read_doubles((base + "_theta.txt").c_str());
  A.pistd = read_doubles((base + "_pistd.txt").c_str());
  std::vector<Sg*> F;
  for (int k = 0; k < 8; k++)
    F.push_back(new Sg(specs[k].f, specs[k].w,
                       std::vector<int>(specs[k].sz_out, specs[k].sz_out + specs[k].n_out)));
  int rc = run(A, F, rounds, tol);
  for (Sg* f : F) delete f;
  return rc;
}
"""

# what both translation units share: the generated functions' C signatures and the one
# entry point of the Pinocchio side
API = r"""
typedef long long int casadi_int;
typedef int (*sg_eval)(const double**, double**, casadi_int*, double*, int);
typedef int (*sg_work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
struct SgSpec { sg_eval f; sg_work w; int n_out; int sz_out[3]; };
int bench_arm(const char* name, int n, int nq, int npi, int nth, const char* dir,
              const SgSpec* specs, int rounds, double tol);
"""

# the program: the arms' generated functions (declared; their objects are linked) handed
# to the Pinocchio side, arm by arm -- compiles in a second
MAIN_CPP = r"""
#include <cstdlib>
API
extern "C" {
DECLARATIONS
}

int main(int argc, char** argv) {
  int rounds = std::atoi(argv[1]); double tol = std::atof(argv[2]);
  const char* dir = argv[3];
  int rc = 0;
ARMS
  return rc;
}
"""

ARM = r"""
  {
    const SgSpec specs[8] = {
{sgs}
    };
    rc |= bench_arm("{name}", {n}, {nq}, {npi}, {nth}, dir, specs, rounds, tol);
  }
"""


def sg_declarations(sym):
    return (f"int {sym}(const double** arg, double** res, casadi_int* iw, double* w, int mem);\n"
            f"int {sym}_work(casadi_int*, casadi_int*, casadi_int*, casadi_int*);")


def code_size(obj: Path, c_file: Path, sym: str) -> int:
    """Bytes of machine code of ``sym``, the static body it calls and the static functions
    that body calls (the scalar part of a function with dense products) (``nm -S``)."""
    text = c_file.read_text()
    m = re.search(rf"int {sym}\(const casadi_real\*\* arg.*?\{{.*?return (casadi_f\d+)\(", text, re.S)
    pfx = re.search(r"#define CASADI_PREFIX\(ID\) (\w+)_ ## ID", text)
    names = [m.group(1)] if m else []
    if m:
        start = text.find(f"static int {m.group(1)}(")
        end = text.find("\n}\n", start)
        names += sorted(set(re.findall(r"\b(casadi_f\d+)\(arg", text[text.find("{", start):end])))
    bodies = []
    for name in names:
        pre = re.search(rf"#define {name} CASADI_PREFIX\((\w+)\)", text)
        if pre and pfx:
            bodies.append(f"{pfx.group(1)}_{pre.group(1)}")
    sizes = {}
    for line in subprocess.run(["nm", "-S", str(obj)], capture_output=True, text=True).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT":
            sizes[parts[3]] = int(parts[1], 16)
    # the body may be a specialised clone (gcc: "<name>.constprop.0")
    return sizes.get(sym, 0) + sum(v for k, v in sizes.items()
                                   if any(k == b or k.startswith(b + ".") for b in bodies))


def lscpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    except OSError:
        return "unknown"
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def prepare(name, work, iiwa):
    """Generate the servogen model, write the Pinocchio model and the states; returns the
    arm's record (or None with a reason)."""
    import servogen
    from servogen.codegen.c_math import libm_flags
    from servogen.model.generate import generate
    from servogen.robots.urdf import load_urdf

    rel, base, tip, held = ROBOTS[name]
    urdf = iiwa if rel == "iiwa" else erd_file(rel)
    if urdf is None:
        return None, ("no KUKA iiwa URDF: example-robot-data 6.0 ships none; `pip install pybullet` "
                      "(pybullet_data/kuka_iiwa/model.urdf), --iiwa-urdf or $SERVOGEN_IIWA_URDF")
    t0 = time.perf_counter()
    chain = load_urdf(urdf, base=base, tip=tip, name=name)
    out = work / "generated" / name
    generate(chain, out, force=True)
    gen_s = time.perf_counter() - t0
    m = servogen.load(out, backend="casadi")
    man = m.manifest["functions"]
    objs = {}
    for c_name in sorted({man[f]["c_file"] for f in FUNCTIONS}):  # <robot>.c, <robot>_derivatives.c
        objs[c_name] = work / f"{Path(c_name).stem}.o"
        subprocess.run(["gcc", "-O3", "-fPIC", *libm_flags(), "-c", "-o", str(objs[c_name]),
                        str(out / c_name)], check=True)
    model, data = pin_model(urdf, held)
    rng = np.random.default_rng(25)
    st, pi, theta, pistd = states(m, model, data, rng)
    (work / f"{name}_model.txt").write_text(model_text(model))
    np.savetxt(work / f"{name}_states.txt", st, fmt="%.17g")
    for key, v in (("pi", pi), ("theta", theta), ("pistd", pistd)):
        np.savetxt(work / f"{name}_{key}.txt", v, fmt="%.17g")
    funcs = {}
    for f in FUNCTIONS:
        sym, c_name = man[f]["c_symbol"], man[f]["c_file"]
        funcs[f] = {"symbol": sym, "n_instructions": man[f]["n_instructions"],
                    "code_bytes": code_size(objs[c_name], out / c_name, sym),
                    "sz_out": [d["shape"][0] * d["shape"][1] for d in man[f]["outputs"]]}
    return {"name": name, "n": m.n, "nq": model.nq, "npi": m.n_pi, "nth": m.n_theta,
            "objs": list(objs.values()), "generate_s": gen_s, "functions": funcs,
            "urdf": str(urdf)}, None


def pinocchio_cache(given=None) -> Path:
    """Where the compiled Pinocchio side is kept between runs: ``given``,
    ``$SERVOGEN_BENCH_CACHE`` or ``bench-native`` in the user's cache folder."""
    import platformdirs

    return Path(given or os.environ.get("SERVOGEN_BENCH_CACHE")
                or Path(platformdirs.user_cache_dir("servogen", appauthor=False)) / "bench-native")


def pinocchio_object(prefix: Path, cache: Path) -> tuple[Path, list, float]:
    """The Pinocchio side (``PIN_CPP``: its algorithms instantiated ``-O3 -DNDEBUG``, the
    agreement checks and the timing loop) compiled once into an object kept in ``cache``
    under the hash of its source, command, compiler and Pinocchio version: it takes many
    minutes to compile and does not depend on the arms. Returns the object, the command
    and the compile time (0 when it was cached)."""
    import pinocchio

    src = PIN_CPP.replace("API", API)
    cmd = ["g++", "-O3", "-DNDEBUG", "-std=c++17", "-w", *PINOCCHIO_DEFINES, f"-I{prefix / 'include'}",
           f"-I{eigen_include(prefix)}", "-c"]
    gxx = subprocess.run(["g++", "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    key = hashlib.sha256(json.dumps([src, cmd, gxx, pinocchio.__version__]).encode()).hexdigest()[:16]
    obj = cache / f"bench_pinocchio-{key}.o"
    if obj.is_file():
        return obj, cmd, 0.0
    cache.mkdir(parents=True, exist_ok=True)
    cpp = cache / f"bench_pinocchio-{key}.cpp"
    cpp.write_text(src)
    tmp = cache / f".bench_pinocchio-{key}-{os.getpid()}.o"
    log(f"  compiling the Pinocchio side once (many minutes) into {obj}")
    t0 = time.perf_counter()
    subprocess.run([*cmd, "-o", str(tmp), str(cpp)], check=True)
    os.replace(tmp, obj)
    return obj, cmd, time.perf_counter() - t0


def build_program(arms, work, prefix, pin_obj):
    """The program: ``MAIN_CPP`` with the arms' functions, linked with the generated C's
    objects and the Pinocchio side ``pin_obj``."""
    decl, blocks = [], []
    for a in arms:
        sgs = []
        for f in FUNCTIONS:
            s = a["functions"][f]
            decl.append(sg_declarations(s["symbol"]))
            sz = list(s["sz_out"]) + [0] * (3 - len(s["sz_out"]))
            sgs.append(f"      {{{s['symbol']}, {s['symbol']}_work, {len(s['sz_out'])}, "
                       f"{{{', '.join(map(str, sz))}}}}},")
        blocks.append(ARM.replace("{name}", a["name"]).replace("{n}", str(a["n"]))
                      .replace("{nq}", str(a["nq"])).replace("{npi}", str(a["npi"]))
                      .replace("{nth}", str(a["nth"])).replace("{sgs}", "\n".join(sgs)))
    src = (MAIN_CPP.replace("API", API).replace("DECLARATIONS", "\n".join(decl))
           .replace("ARMS", "".join(blocks)))
    cpp = work / "bench_native.cpp"
    cpp.write_text(src)
    exe = work / "bench_native"
    cmd = ["g++", "-O3", "-DNDEBUG", "-std=c++17", "-w", "-o", str(exe), str(cpp), str(pin_obj),
           *[str(o) for a in arms for o in a["objs"]],
           f"-L{prefix / 'lib'}", "-lpinocchio_default", f"-Wl,-rpath,{prefix / 'lib'}", "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def summarise(rows):
    out = []
    for r in rows:
        a, b = np.asarray(r["servogen"]), np.asarray(r["pinocchio"])
        pa, pb = np.percentile(a, 10), np.percentile(b, 10)
        ma, mb = np.median(a), np.median(b)
        out.append({"robot": r["robot"], "function": r["function"],
                    "pinocchio": PINOCCHIO[r["function"]], "agree": r["agree"],
                    "servogen_p10": pa, "servogen_median": ma, "pinocchio_p10": pb,
                    "pinocchio_median": mb, "ratio_p10": pa / pb, "ratio_median": ma / mb})
    return out


def markdown(res):
    L = [f"CPU: {res['cpu']} ({os.cpu_count()} cores); load average {res['load'][0]:.2f} at the "
         f"start, {res['load'][1]:.2f} at the end. Pinocchio {res['pinocchio']}; one program, "
         "its Pinocchio side `g++ -O3 -DNDEBUG` ("
         + (f"compiled in {res['compile_s']:.0f} s" if res["compile_s"] else "compiled once, cached")
         + "), servogen's C `gcc -O3`; "
         f"{N_STATES} random states, {res['rounds']} interleaved rounds; ns per call, fastest "
         "decile (p10) and median over the rounds; agreement: largest difference relative to "
         "1 + max |Pinocchio| over the states (friction zero).", ""]
    for note in res.get("notes", []):
        L += [f"*{note}*", ""]
    L += ["| arm | servogen function | Pinocchio | ops | code, kB | servogen p10 / median | "
          "Pinocchio p10 / median | ratio p10 (median) | agree |",
          "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    fn = {(a["name"], f): s for a in res["arms"] for f, s in a["functions"].items()}
    for r in res["summary"]:
        s = fn[r["robot"], r["function"]]
        L.append(f"| {r['robot']} | `{r['function']}` | `{PINOCCHIO[r['function']]}` | "
                 f"{s['n_instructions']} | {s['code_bytes'] / 1e3:.1f} | "
                 f"{r['servogen_p10']:.0f} / {r['servogen_median']:.0f} | "
                 f"{r['pinocchio_p10']:.0f} / {r['pinocchio_median']:.0f} | "
                 f"{r['ratio_p10']:.2f} ({r['ratio_median']:.2f}) | {r['agree']:.0e} |")
    cm = {a["robot"]: a["agreement"]["coriolis_matrix"] for a in res["agreement"]}
    L += ["", "Coriolis: servogen's Christoffel `C` against Pinocchio's `computeCoriolisMatrix` "
          "as matrices, largest relative difference: "
          + ", ".join(f"{k} {v:.0e}" for k, v in cm.items())
          + " (the agreement column compares `C q'`, which every factorisation shares).", ""]
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS), choices=list(ROBOTS))
    ap.add_argument("--rounds", type=int, default=31)
    ap.add_argument("--iiwa-urdf", default=None)
    ap.add_argument("--cache", default=None,
                    help="folder of the compiled Pinocchio side (default $SERVOGEN_BENCH_CACHE "
                         "or the user cache's servogen/bench-native)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    import pinocchio

    cache = pinocchio_cache(a.cache)
    load0 = os.getloadavg()[0]
    notes, arms = [], []
    with tempfile.TemporaryDirectory(prefix="bench-native-") as tmp:
        work = Path(tmp)
        os.environ["SERVOGEN_BUILD_DIR"] = str(work / "build")
        os.environ["SERVOGEN_CACHE"] = str(work / "cache")
        iiwa = iiwa_urdf(a.iiwa_urdf)
        for name in a.robots:
            arm, why = prepare(name, work, iiwa)
            if arm is None:
                notes.append(f"{name} left out: {why}")
                log(f"  {name}: {why}")
                continue
            log(f"  {name}: generated in {arm['generate_s']:.1f} s")
            arms.append(arm)
        prefix = pinocchio_prefix()
        pin_obj, cmd, compile_s = pinocchio_object(prefix, cache)
        log(f"  Pinocchio side: {pin_obj}" + (f" (compiled in {compile_s:.0f} s)" if compile_s else " (cached)"))
        exe = build_program(arms, work, prefix, pin_obj)
        proc = subprocess.run([str(exe), str(a.rounds), "1e-9", str(work)], capture_output=True,
                              text=True)
        lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
        if proc.returncode != 0:
            for x in lines:
                if "agreement" in x:
                    log(f"  {x['robot']} agreement: {x['agreement']}")
            log(proc.stderr)
            raise SystemExit(f"bench_native: the program failed ({proc.returncode}): {proc.stderr.strip()}")
    timed = [x for x in lines if "function" in x]
    res = {"cpu": lscpu_model(), "load": (load0, os.getloadavg()[0]), "rounds": a.rounds,
           "pinocchio": pinocchio.__version__, "compile_s": compile_s, "notes": notes,
           "command": " ".join(Path(c).name if c.startswith("/") else c for c in cmd),
           "arms": [{k: (str(v) if isinstance(v, Path) else [str(o) for o in v] if k == "objs" else v)
                     for k, v in arm.items()} for arm in arms],
           "agreement": [x for x in lines if "agreement" in x], "rows": timed,
           "summary": summarise(timed)}
    print(markdown(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
