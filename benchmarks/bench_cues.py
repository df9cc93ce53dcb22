"""Benchmark of one cue iteration at 640 x 480 on one core (Sec. 3.2-4).

    OMP_NUM_THREADS=1 python benchmarks/bench_cues.py [--runs 50] [--light top|side]
    python benchmarks/bench_cues.py --weights [--pairs 8]

Prints the median wall time of each stage of :func:`handtrack.cues.iteration.cue_iteration`
(Canny, edge search, flow point selection, LK flow, Eq. (9) rows) over ``--runs`` runs on
rendered frames of the tracking model. The rendering of the model and its contours is not
included (the renderer's own benchmark measures it); turning the forces into the rows the
tracker solves with (:func:`handtrack.cues.forces.cue_rows`) is timed on its own line,
outside the total.

``--weights`` instead measures each cue's residual at the true velocity on rendered frame
pairs of random motion (both lights): the robust sigma (1.4826 MAD) and the inverse-variance
weight it implies, the source of the defaults of ``CueConfig.w_*``.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from handtrack.cues import CueConfig, CueStage, cue_rows  # noqa: E402
from handtrack.cues._scene import LIGHTS, SCENE_CAMERA, base_pose, textured_frame  # noqa: E402
from handtrack.cues.iteration import cue_iteration  # noqa: E402
from handtrack.kinematics import forward_kinematics  # noqa: E402
from handtrack.model import HandModel  # noqa: E402
from handtrack.render import occluding_contours  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--light", choices=sorted(LIGHTS), default="side")
    ap.add_argument("--no-shading", action="store_true", help="Eq. (7) rows instead of Eq. (9)")
    ap.add_argument("--weights", action="store_true", help="measure the cue residual spreads")
    ap.add_argument("--pairs", type=int, default=8, help="frame pairs per light (--weights)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.weights:
        measure_weights(args.pairs)
        return

    model = HandModel.default()
    camera = SCENE_CAMERA()
    light = LIGHTS[args.light]
    rng = np.random.default_rng(0)
    q_true = base_pose(model)
    dq = np.zeros(26)
    dq[:3] = [2.0, -1.5, 3.0]
    dq[3:6] = [0.02, -0.03, 0.01]
    dq[6 + 5] = 0.1
    q = q_true - dq
    prev, render = textured_frame(model, q, camera, light, noise=0.01, rng=rng)
    gray, _ = textured_frame(model, q_true, camera, light, noise=0.01, rng=rng)
    prev = (prev * 255).astype(np.uint8)
    gray = (gray * 255).astype(np.uint8)
    frames = forward_kinematics(model, q)
    contours = occluding_contours(model, frames, camera, render, spacing_px=3.0)
    cfg = CueConfig()

    stages = []
    for _ in range(args.runs + 3):
        t0 = time.perf_counter()
        res = cue_iteration(model, frames, camera, render, contours, prev, gray, config=cfg,
                            light=light, albedo=0.75, use_shading=not args.no_shading)
        wall = (time.perf_counter() - t0) * 1e3
        d = res.stage.as_dict()
        d["wall"] = wall
        stages.append(d)
    stages = stages[3:]  # warm-up
    to_rows = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        cue_rows(model, frames, camera, [res.edge, res.flow], res.rows, cfg)
        to_rows.append((time.perf_counter() - t0) * 1e3)
    print(f"cue iteration, {camera.width}x{camera.height}, one core (cv2 threads "
          f"{cv2.getNumThreads()}, OMP {os.environ['OMP_NUM_THREADS']}), light {args.light}, "
          f"median of {args.runs}")
    print(f"  contour points {len(contours)}, edge forces {len(res.edge)}, "
          f"flow forces {len(res.flow)}, Eq. (9) rows {0 if res.rows is None else len(res.rows)}")
    print(f"  {'stage':<14}{'median ms':>10}{'p90 ms':>9}")
    for name in [*CueStage().as_dict().keys(), "wall"]:
        v = np.array([s[name] for s in stages])
        print(f"  {name:<14}{np.median(v):>10.3f}{np.percentile(v, 90):>9.3f}")
    print(f"  {'(cue_rows)':<14}{np.median(to_rows):>10.3f}{np.percentile(to_rows, 90):>9.3f}")


def measure_weights(pairs: int) -> None:
    """Residual spread of each cue at the true velocity (the CueConfig.w_* defaults)."""
    from handtrack.cues.forces import _force_rows

    model = HandModel.default()
    camera = SCENE_CAMERA()
    unit = CueConfig(w_edge=1.0, w_flow=1.0)
    res = {"edge": [], "flow": [], "eq9": []}
    for light in ("top", "side"):
        for seed in range(pairs):
            rng = np.random.default_rng(seed)
            q0 = base_pose(model)
            q0[3:6] += rng.normal(0, 0.1, 3)
            dq = np.r_[rng.normal(0, 2, 3), rng.normal(0, 0.02, 3), rng.normal(0, 0.04, 20)]
            q1 = model.clip(q0 + dq)
            dq = q1 - q0
            I0, rr = textured_frame(model, q0, camera, LIGHTS[light], noise=0.01, rng=rng)
            I1, _ = textured_frame(model, q1, camera, LIGHTS[light], noise=0.01, rng=rng)
            I0, I1 = (I0 * 255).astype(np.uint8), (I1 * 255).astype(np.uint8)
            fr = forward_kinematics(model, q0)
            cont = occluding_contours(model, fr, camera, rr, spacing_px=3.0)
            r = cue_iteration(model, fr, camera, rr, cont, I0, I1, config=unit,
                              light=LIGHTS[light], albedo=0.75)
            for name, fs in (("edge", r.edge), ("flow", r.flow)):
                A, b, _ = _force_rows(model, fr, camera, fs, unit)
                res[name].append(A @ dq - b)
            res["eq9"].append(r.rows.A @ dq - r.rows.b)
    print(f"cue residuals at the true velocity, {2 * pairs} frame pairs (top and side light)")
    print(f"  {'cue':<6}{'rows':>7}{'sigma (MAD)':>13}{'rms':>9}{'1/sigma^2':>11}  unit")
    for name, unit_name in (("edge", "px"), ("flow", "px"), ("eq9", "intensity")):
        v = np.concatenate(res[name])
        sig = 1.4826 * np.median(np.abs(v - np.median(v)))
        rms = np.sqrt(np.mean(v**2))
        print(f"  {name:<6}{len(v):>7}{sig:>13.4f}{rms:>9.4f}{1 / sig**2:>11.1f}  {unit_name}")


if __name__ == "__main__":
    main()
