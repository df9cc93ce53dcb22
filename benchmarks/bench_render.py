"""Benchmark the renderer on one core: the default hand ~400 mm in front of a 640x480 camera.

Run: ``python benchmarks/bench_render.py [--repeat N]``. Prints the median (and the
minimum, less sensitive to a busy machine) time of each stage for the tracking model
(palm box + 15 cylinders) at two poses, and for the synthetic "true" hand of capsules
and ellipsoids when ``handtrack.synth`` is present.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402

import numpy as np  # noqa: E402

from handtrack import Camera, HandModel  # noqa: E402
from handtrack.bench.machine import time_ms  # noqa: E402
from handtrack.kinematics import forward_kinematics  # noqa: E402
from handtrack.render import (  # noqa: E402
    Light,
    contour_points,
    lambertian,
    model_primitives,
    render,
    visible,
)


def poses(model: HandModel) -> dict[str, np.ndarray]:
    """Palm toward the camera, fingers up, wrist 95 mm below the optical axis at 400 mm."""
    open_hand = model.rest_pose(translation=(0.0, 95.0, 400.0), rotvec=(np.pi, 0.0, 0.0))
    open_hand[6:] = np.deg2rad(10.0)
    rng = np.random.default_rng(0)
    flexed = open_hand.copy()
    flexed[3:6] += rng.normal(0, 0.3, 3)
    flexed[6:] = rng.uniform(model.dof_limits[:, 0], model.dof_limits[:, 1]) * 0.6
    return {"open hand": open_hand, "random flexed": model.clip(flexed)}


def bench_scene(name, prims, camera, repeat, rows):
    full = render(prims, camera)
    n_fg = int(full.silhouette.sum())
    bb = full.bboxes
    n_cast = int(np.sum(np.maximum(bb[:, 1] - bb[:, 0], 0) * np.maximum(bb[:, 3] - bb[:, 2], 0)))
    light = Light(np.array([0.3, -0.5, -1.0]))
    pts = full.points(camera)[1][:: max(1, n_fg // 1000)]
    stages = [
        ("part id + depth", lambda: render(prims, camera, need_normals=False, need_local=False)),
        ("+ normals", lambda: render(prims, camera, need_normals=True, need_local=False)),
        ("+ local", lambda: render(prims, camera, need_normals=False, need_local=True)),
        ("+ normals + local", lambda: render(prims, camera)),
        ("contours (2 px), given the render", lambda: contour_points(prims, camera, full, 2.0)),
        ("lambertian image, given the render", lambda: lambertian(full, 0.8, light)),
        (f"visible() of {len(pts)} points", lambda: visible(pts, camera, full)),
    ]
    n_cp = len(contour_points(prims, camera, full, 2.0))
    for stage, fn in stages:
        rows.append((name, stage, *time_ms(fn, repeat)))
    return f"{name}: {len(prims)} primitives, {n_fg} foreground px, {n_cast} px cast, " \
           f"{n_cp} contour samples"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()

    camera = Camera.from_fov(640, 480, 60.0)
    model = HandModel.default()
    rows, notes = [], []
    for pname, q in poses(model).items():
        frames = forward_kinematics(model, q)
        notes.append(bench_scene(f"model, {pname}", model_primitives(model, frames), camera,
                                 args.repeat, rows))
    try:
        from handtrack.synth.truehand import true_hand_primitives
    except ImportError:  # the synthetic generator is optional here
        true_hand_primitives = None
    if true_hand_primitives is not None:
        q = poses(model)["open hand"]
        frames = forward_kinematics(model, q)
        notes.append(bench_scene("true hand, open hand", true_hand_primitives(model, frames),
                                 camera, args.repeat, rows))

    print(f"Renderer, 640x480, fx = {camera.fx:.0f} px, one thread, median of {args.repeat} runs")
    for n in notes:
        print("  " + n)
    w = max(len(r[0]) for r in rows)
    s = max(len(r[1]) for r in rows)
    print(f"| {'scene':<{w}} | {'stage':<{s}} | median ms |  min ms |")
    print(f"|{'-' * (w + 2)}|{'-' * (s + 2)}|{'-' * 11}|{'-' * 9}|")
    for scene, stage, med, best in rows:
        print(f"| {scene:<{w}} | {stage:<{s}} | {med:9.2f} | {best:7.2f} |")


if __name__ == "__main__":
    main()
