"""The MuJoCo plant and the rendered camera against servogen's plant and camera model.

    python benchmarks/measure_mujoco.py [--json out.json] [--skip-rendered]

Measures (printed as a Markdown table, and as JSON with ``--json``):

- open loop, 2 s, one torque sequence: the largest joint-angle difference between
  servogen's plant and the MuJoCo plant for each friction model and integrator, and its
  makeup (integrator alone with no Coulomb friction; friction evaluated per stage or held);
- closed loop ``paper-circle`` (40 s) with the model camera: servogen's plant vs the
  MuJoCo plant (``frictionloss`` and ``tanh``), max tracking and observation errors after
  15 s, wall time;
- closed loop with the MuJoCo plant and the rendered camera at 60 Hz: the rendered
  centroid vs the projected target at every frame (mean, max), the tracking error after
  15 s, wall time;
- render and extraction time per 640x480 frame.

Timings depend on the machine and its load (software OpenGL without a GPU); the load
average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def open_loop():
    import servogen
    from servogen.sim.camera import Camera
    from servogen.sim.mujoco_plant import MujocoPlant, run_open_loop
    from servogen.sim.rk4_plant import Plant

    M = servogen.load("a465_planar", backend="casadi")
    cam, T, N = Camera(), 1e-3, 2000
    t = np.arange(N) * T
    taus = np.c_[4.0 + 2.0 * np.sin(2 * np.pi * 0.7 * t),
                 1.0 + 0.8 * np.sin(2 * np.pi * 1.3 * t + 0.5)]
    q0 = np.array([0.14, 1.436])
    ref = run_open_loop(Plant(M, cam, T=T, substeps=10), q0, taus)
    fine = run_open_loop(Plant(M, cam, T=T, substeps=100), q0, taus)
    pi0 = np.array(M.pi_nominal)
    pi0[[5, 11]] = 0.0
    ref0 = run_open_loop(Plant(M, cam, pi_true=pi0, T=T, substeps=10), q0, taus)

    def img(X):
        return np.array([cam.to_image(np.asarray(M.fk(x[:2])).ravel()) for x in X[::10]])

    rows = [{"case": "servogen RK4 0.1 ms vs 0.01 ms", "dq": float(np.abs(fine - ref)[:, :2].max())}]
    for fr in ("tanh", "tanh-held", "frictionloss", "none"):
        for integ in ("RK4", "Euler", "implicitfast"):
            X = run_open_loop(MujocoPlant(M, cam, T=T, friction=fr, integrator=integ), q0, taus)
            rows.append({"case": f"MuJoCo {fr}, {integ}",
                         "dq": float(np.abs(X - ref)[:, :2].max()),
                         "dqd": float(np.abs(X - ref)[:, 2:].max()),
                         "image_px": float(np.linalg.norm(img(X) - img(ref), axis=1).max())})
    for integ in ("RK4", "Euler"):
        X = run_open_loop(MujocoPlant(M, cam, pi_true=pi0, T=T, friction="none",
                                      integrator=integ), q0, taus)
        rows.append({"case": f"no Coulomb friction in either, MuJoCo {integ}",
                     "dq": float(np.abs(X - ref0)[:, :2].max())})
    return rows


def _scenario(engine, camera="model", base="paper-circle", **plant):
    from servogen.sim.scenarios import load_scenario

    data = load_scenario(base).data
    data.setdefault("plant", {}).update({"engine": engine, **plant})
    data.setdefault("measurement", {})["camera"] = camera
    return data


def closed_loop(rendered=True):
    from servogen.sim import simulate

    out = {}
    cases = [("servogen plant", _scenario("servogen")),
             ("MuJoCo plant, frictionloss", _scenario("mujoco")),
             ("MuJoCo plant, tanh", _scenario("mujoco", friction="tanh"))]
    if rendered:
        # at 60 Hz the default Gamma = 100 I diverges; paper-circle-rendered uses 1000 I
        cases.append(("MuJoCo plant + rendered camera 60 Hz",
                      _scenario("mujoco", "rendered", base="paper-circle-rendered")))
    for name, sc in cases:
        t0 = time.perf_counter()
        r = simulate(sc, path="per-sample", progress=False)
        wall = time.perf_counter() - t0
        m = r.metrics(settle=15.0)
        row = {"status": r.status, "tracking_max_px": m["tracking_max_px"],
               "observation_max_px": m["observation_max_px"],
               "theta_hat_in_bounds": m.get("theta_hat_in_bounds"), "wall_s": wall}
        if "rendered" in name:
            every = round(1 / (60.0 * 1e-3))
            k = np.arange(0, len(r.signals["t"]), every)
            e = np.linalg.norm(r.signals["y_meas"][k] - r.signals["y"][k], axis=1)
            row.update(frames=len(k), centroid_mean_px=float(e.mean()),
                       centroid_max_px=float(e.max()))
        out[name] = row
    return out


def frame_time(n=100):
    import servogen
    from servogen.sim.camera import Camera
    from servogen.sim.mujoco_plant import MujocoPlant
    from servogen.sim.rendered_camera import Renderer, marker_centroid

    mp = MujocoPlant(servogen.load("a465_planar", backend="casadi"), Camera())
    mp.reset([0.14, 1.436])
    r = Renderer(mp.mj_model, 640, 480)
    for _ in range(5):
        img = r.render(mp.mj_data)
    t0 = time.perf_counter()
    for _ in range(n):
        img = r.render(mp.mj_data)
    t1 = time.perf_counter()
    for _ in range(n):
        marker_centroid(img)
    t2 = time.perf_counter()
    r.close()
    return {"backend": r.backend, "render_ms": 1e3 * (t1 - t0) / n,
            "extract_ms": 1e3 * (t2 - t1) / n}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-rendered", action="store_true")
    a = ap.parse_args(argv)
    res = {"load_average": os.getloadavg(), "open_loop": open_loop(),
           "closed_loop": closed_loop(not a.skip_rendered)}
    if not a.skip_rendered:
        res["frame"] = frame_time()
    print(f"load average {res['load_average']}")
    print("\n| open loop 2 s vs servogen plant | max |dq| (rad) | max |dqd| | image (px) |")
    print("|---|---|---|---|")
    for r in res["open_loop"]:
        print(f"| {r['case']} | {r['dq']:.2e} | {r.get('dqd', float('nan')):.2e} | "
              f"{r.get('image_px', float('nan')):.3g} |")
    print("\n| paper-circle 40 s | status | tracking max (px) | observation max (px) | wall (s) |")
    print("|---|---|---|---|---|")
    for k, r in res["closed_loop"].items():
        extra = (f" centroid mean {r['centroid_mean_px']:.3f}, max {r['centroid_max_px']:.3f} px"
                 f" over {r['frames']} frames" if "frames" in r else "")
        pair = (lambda v: "n/a" if v is None else f"{v[0]:.4f}, {v[1]:.4f}")
        print(f"| {k} | {r['status']} | {pair(r['tracking_max_px'])} | "
              f"{pair(r['observation_max_px'])} | {r['wall_s']:.1f} |{extra}")
    if "frame" in res:
        f = res["frame"]
        print(f"\nper 640x480 frame ({f['backend']}): render {f['render_ms']:.1f} ms, "
              f"extraction {f['extract_ms']:.2f} ms")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=2, default=float)
    return res


if __name__ == "__main__":
    main()
