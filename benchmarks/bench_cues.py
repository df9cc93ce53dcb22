"""Benchmark of the cues' per-frame measurement at 640 x 480 on one core (Sec. 3.2-4).

    OMP_NUM_THREADS=1 python benchmarks/bench_cues.py [--runs 50] [--light top|side]

Prints the median wall time of each cue's ``measure`` (edges at pose k, LK flow, the rows
of Eq. 9) and of turning the forces into rows (``force_rows``), over ``--runs`` runs on
rendered frames of the tracking model, the region of interest cut once as the tracker
does. The rendering of the model and its contours is the renderer's own benchmark.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from handtrack.cues import EdgeCue, FlowCue, ShadingCue, force_rows  # noqa: E402
from handtrack.kinematics import forward_kinematics  # noqa: E402
from handtrack.model import HandModel  # noqa: E402
from handtrack.render import occluding_contours  # noqa: E402
from handtrack.tracking.frame import Appearance, FrameContext  # noqa: E402
from handtrack.tracking.hand import Hand  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the cue tests' scenes
from scenes import LIGHTS, SCENE_CAMERA, base_pose, textured_frame  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--light", choices=sorted(LIGHTS), default="side")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    model, camera, light = HandModel.default(), SCENE_CAMERA(), LIGHTS[args.light]
    rng = np.random.default_rng(0)
    q_true = base_pose(model)
    dq = np.zeros(26)
    dq[:3], dq[3:6], dq[11] = [2.0, -1.5, 3.0], [0.02, -0.03, 0.01], 0.1
    q = q_true - dq
    prev, render = textured_frame(model, q, camera, light, noise=0.01, rng=rng)
    gray, _ = textured_frame(model, q_true, camera, light, noise=0.01, rng=rng)
    prev, gray = (prev * 255).astype(np.uint8), (gray * 255).astype(np.uint8)
    frames = forward_kinematics(model, q)
    contours = occluding_contours(model, frames, camera, render, spacing_px=3.0)
    edge, flow, shading = EdgeCue(), FlowCue(), ShadingCue()

    def context():
        return FrameContext(index=1, hand=Hand(model, None), camera=camera, gray=gray,
                            color=None, prev_gray=prev, q_k=q, frames_k=frames,
                            render_k=render, contours_k=contours, detections=None,
                            flow_guess=None, use_shading=True,
                            appearance=Appearance(light=light, albedo=0.75),
                            roi_pad=max(edge.reach_px, flow.reach_px) + 2)

    times = {"crop": [], "edges": [], "flow": [], "shading": [], "force_rows": []}
    for run in range(args.runs + 3):
        ctx = context()
        t = [time.perf_counter()]
        _ = ctx.crop  # cut once, shared by the cues
        t.append(time.perf_counter())
        fe = edge.measure(ctx)
        t.append(time.perf_counter())
        ff = flow.measure(ctx)
        t.append(time.perf_counter())
        rows = shading.measure(ctx)
        t.append(time.perf_counter())
        force_rows(model, frames, camera, fe, edge.weight)
        force_rows(model, frames, camera, ff, flow.weight)
        t.append(time.perf_counter())
        if run >= 3:  # warm-up
            for name, a, b in zip(times, t[:-1], t[1:], strict=True):
                times[name].append(1e3 * (b - a))
    print(f"cue measurement, {camera.width}x{camera.height}, one core (cv2 threads "
          f"{cv2.getNumThreads()}), light {args.light}, median of {args.runs}")
    print(f"  contour points {len(contours)}, edge forces {len(fe)}, flow forces {len(ff)}, "
          f"Eq. (9) rows {len(rows)}")
    print(f"  {'stage':<12}{'median ms':>10}{'p90 ms':>9}")
    total = np.sum([times[k] for k in times], axis=0)
    for name, v in [*times.items(), ("total", total)]:
        print(f"  {name:<12}{np.median(v):>10.3f}{np.percentile(v, 90):>9.3f}")


if __name__ == "__main__":
    main()
