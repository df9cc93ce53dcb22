"""Benchmark the whole tracker, frame by frame, on one core.

Run: ``python benchmarks/bench_tracker.py [--repeat N] [--frames N] [--size WxH]``
or ``python benchmarks/bench_tracker.py --sizes 320x240,640x480,1280x720,1920x1080
[--keep-fov]``.
Draws ``rotate-flex`` (side light, 12 % shape error) once, holds its frames in memory,
then tracks them ``--repeat`` times with each cue set of the tracker (the default, the
paper's three) and prints, per cue set, the median over the repeats of the milliseconds
per frame of each stage the tracker times and of the whole step, and the frames per second
that gives. Decoding a PNG is timed apart (it is the reader's cost, not the tracker's).

``--sizes`` draws the sequence at each size with the focal length of 640x480 (the hand
the same size in pixels, ``handtrack synth --focal``) and prints, for the default cues,
the CPU ms (``time.thread_time``) of the whole step and of each stage, each frame's least
over the repeats, with the ratio of each size's step to 640x480's: the cost should follow
the hand, not the image.

``handtrack bench`` times the same stages inside its accuracy matrix, one run per setting;
on a shared machine a single run varies by 15-20 %, which is why this one repeats.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from handtrack.bench.report import markdown_table  # noqa: E402
from handtrack.io import open_frames, read_camera, read_init  # noqa: E402
from handtrack.model import HandModel  # noqa: E402
from handtrack.synth import SynthConfig, synthesize, write_sequence  # noqa: E402
from handtrack.tracking import CUE_TYPES, PAPER_CUES, Tracker, TrackerConfig, cues_named  # noqa: E402, E501
from handtrack.tracking import frame as tracking_frame  # noqa: E402

DEFAULT_CUES = tuple(CUE_TYPES)

STAGES = ("render", "cues", "solve", "refine")


#: The focal length of ``Camera.from_fov(640, 480, 60)``, px: ``--sizes`` keeps it.
FOCAL_640 = 320.0 / np.tan(np.deg2rad(30.0))


def track_once(frames, camera, clicks, cues, poses=None, *, per_frame=False):
    """Per-frame time of ``Tracker.step`` and its stage timers, ms (mean over frames).

    ``step`` is wall time, ``cpu`` the thread's CPU time; ``poses`` (a list), when given,
    receives each frame's pose. ``per_frame``: ``cpu`` and the stages of every frame,
    arrays of shape (F - 1,).
    """
    tracker = Tracker(HandModel.default("right"), camera, TrackerConfig(cues=cues_named(cues)))
    tracker.initialise(frames[0], clicks)
    wall, cpu, stages = [], [], {k: [] for k in STAGES}
    for i, image in enumerate(frames[1:], 1):
        t0, c0 = time.perf_counter(), time.thread_time()
        r = tracker.step(image, i)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        if poses is not None:
            poses.append(r.q)
        for k in STAGES:
            stages[k].append(r.timings.get(k, 0.0))
    if per_frame:
        return {"cpu": 1e3 * np.array(cpu)} | {k: np.array(v) for k, v in stages.items()}
    out = {k: float(np.mean(v)) for k, v in stages.items()}
    out["step"] = 1e3 * float(np.mean(wall))
    out["cpu"] = 1e3 * float(np.mean(cpu))
    out["other"] = out["step"] - sum(out[k] for k in STAGES)
    return out


def draw(frames: int, w: int, h: int, focal_px: float | None = None):
    """rotate-flex (side light, 12 % shape error) at ``w x h``: frames, camera, clicks."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = SynthConfig(scenario="rotate-flex", frames=frames, width=w, height=h,
                          focal=focal_px, light="side", shape_error=0.12)
        write_sequence(synthesize(cfg), tmp)
        camera, init = read_camera(f"{tmp}/camera.json"), read_init(f"{tmp}/init.json")
        t0 = time.perf_counter()
        images = [img for _, img in open_frames(f"{tmp}/frames")]
        read_ms = 1e3 * (time.perf_counter() - t0) / len(images)
    return images, camera, init.keypoints2d, read_ms


class _ThreadClock:
    """What ``handtrack.tracking.frame`` reads as ``time``: the stage timers on CPU time."""

    perf_counter = staticmethod(time.thread_time)


def size_curve(sizes, frames: int, repeat: int, *, keep_fov: bool = False) -> None:
    """Print the cost per frame of the default cues at each size, the hand's size fixed.

    The stage timers read the thread's CPU time here (on a shared machine the wall time
    counts the other processes' turns). ``keep_fov``: the 60 degree field of view at
    every size instead (the hand grows with the image, as in ``handtrack bench``).
    """
    tracking_frame.time = _ThreadClock
    seqs = {(w, h): draw(frames, w, h, None if keep_fov else FOCAL_640)[:3] for w, h in sizes}
    images, camera, clicks = seqs[tuple(sizes[0])]
    track_once(images[:4], camera, clicks, DEFAULT_CUES)  # compiled kernels load
    runs = {size: [] for size in seqs}
    for _ in range(repeat):  # the sizes in turn, so a change of load falls on every one
        for size, (images, camera, clicks) in seqs.items():
            runs[size].append(track_once(images, camera, clicks, DEFAULT_CUES, per_frame=True))
    rows, base = [], None
    for (w, h), rs in runs.items():
        # each frame's least time over the repeats: the run other processes disturbed least
        med = {k: float(np.min([r[k] for r in rs], axis=0).mean()) for k in rs[0]}
        rows.append(((w, h), med))
        if (w, h) == (640, 480):
            base = med["cpu"]
    table = []
    for (w, h), med in rows:
        ratio = f"{med['cpu'] / base:.2f}" if base else "-"
        other = med["cpu"] - sum(med[k] for k in STAGES)  # the untimed rest of the step
        table.append([f"{w}x{h}", *(f"{med[k]:.1f}" for k in STAGES), f"{other:.1f}",
                      f"{med['cpu']:.1f}", f"{1e3 / med['cpu']:.1f}", ratio])
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    view = ("a 60 degree field of view at every size (the hand grows with the image)"
            if keep_fov else f"focal {FOCAL_640:.1f} px at every size (the hand's size in "
            "pixels fixed)")
    print(f"rotate-flex, side light, {view}, default cues, {frames} frames, each frame's "
          f"least over {repeat} runs, one thread, CPU ms (thread_time); load average {load}\n")
    print(markdown_table(["size", "rendering ms", "image cues ms", "forces+dynamics ms",
                          "refinement ms", "other ms", "step ms", "fps", "step / 640x480"],
                         table))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--sizes", default=None, metavar="WxH,...",
                    help="the cost at several sizes, the hand's size in pixels fixed")
    ap.add_argument("--keep-fov", action="store_true",
                    help="with --sizes: the 60 degree field of view, the hand growing")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.sizes:
        sizes = [tuple(int(x) for x in s.lower().split("x")) for s in args.sizes.split(",")]
        size_curve(sizes, args.frames, args.repeat, keep_fov=args.keep_fov)
        return
    w, h = (int(x) for x in args.size.lower().split("x"))
    frames, camera, clicks, read_ms = draw(args.frames, w, h)
    track_once(frames[:4], camera, clicks, DEFAULT_CUES)  # compiled kernels load
    rows = []
    for name, cues in (("default (+ silhouette)", DEFAULT_CUES), ("the paper's three", PAPER_CUES)):
        runs = [track_once(frames, camera, clicks, cues) for _ in range(args.repeat)]
        med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
        fps, fps_io = 1e3 / med["step"], 1e3 / (med["step"] + read_ms)
        rows.append([name, *(f"{med[k]:.1f}" for k in (*STAGES, "other", "step")),
                     f"{fps:.1f}", f"{fps_io:.1f}"])
    print(f"rotate-flex, side light, {w}x{h}, {args.frames} frames, median of {args.repeat} "
          f"runs, one thread; PNG decode {read_ms:.1f} ms a frame\n")
    print(markdown_table(["cues", "rendering ms", "image cues ms", "forces+dynamics ms",
                          "refinement ms", "other ms", "step ms", "fps (step)",
                          "fps (with PNG decode)"], rows))


if __name__ == "__main__":
    main()
