"""Benchmark of one cue iteration at 640 x 480 on one core (Sec. 3.2-4).

    OMP_NUM_THREADS=1 python benchmarks/bench_cues.py [--runs 50] [--light top|side]

Prints the median wall time of each stage of :func:`handtrack.cues.iteration.cue_iteration`
(Canny, edge search, flow point selection, LK flow, Eq. (9) rows, force transform to
``f_q``) over ``--runs`` runs on rendered frames of the tracking model. The rendering of
the model and its contours is not included (the renderer's own benchmark measures it).
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from handtrack.cues import CueConfig, CueStage  # noqa: E402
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
    args = ap.parse_args()
    cv2.setNumThreads(1)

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
    print(f"cue iteration, {camera.width}x{camera.height}, one core (cv2 threads "
          f"{cv2.getNumThreads()}, OMP {os.environ['OMP_NUM_THREADS']}), light {args.light}, "
          f"median of {args.runs}")
    print(f"  contour points {len(contours)}, edge forces {len(res.edge)}, "
          f"flow forces {len(res.flow)}, Eq. (9) rows {0 if res.rows is None else len(res.rows)}")
    print(f"  {'stage':<14}{'median ms':>10}{'p90 ms':>9}")
    for name in [*CueStage().as_dict().keys(), "wall"]:
        v = np.array([s[name] for s in stages])
        print(f"  {name:<14}{np.median(v):>10.3f}{np.percentile(v, 90):>9.3f}")


if __name__ == "__main__":
    main()
