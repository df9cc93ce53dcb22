"""Benchmark the whole tracker, frame by frame, on one core.

Run: ``python benchmarks/bench_tracker.py [--repeat N] [--frames N] [--size WxH]``.
Draws ``rotate-flex`` (side light, 12 % shape error) once, holds its frames in memory,
then tracks them ``--repeat`` times with each cue set of the tracker (the default, the
paper's three) and prints, per cue set, the median over the repeats of the milliseconds
per frame of each stage the tracker times and of the whole step, and the frames per second
that gives. Decoding a PNG is timed apart (it is the reader's cost, not the tracker's).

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

DEFAULT_CUES = tuple(CUE_TYPES)

STAGES = ("render", "cues", "solve", "refine")


def track_once(frames, camera, clicks, cues):
    """Per-frame wall time of ``Tracker.step`` and its stage timers, ms (mean over frames)."""
    tracker = Tracker(HandModel.default("right"), camera, TrackerConfig(cues=cues_named(cues)))
    tracker.initialise(frames[0], clicks)
    wall, stages = [], {k: 0.0 for k in STAGES}
    for i, image in enumerate(frames[1:], 1):
        t0 = time.perf_counter()
        r = tracker.step(image, i)
        wall.append(time.perf_counter() - t0)
        for k in STAGES:
            stages[k] += r.timings.get(k, 0.0)
    n = len(frames) - 1
    out = {k: v / n for k, v in stages.items()}
    out["step"] = 1e3 * float(np.mean(wall))
    out["other"] = out["step"] - sum(out[k] for k in STAGES)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", default="640x480")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    w, h = (int(x) for x in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        cfg = SynthConfig(scenario="rotate-flex", frames=args.frames, width=w, height=h,
                          light="side", shape_error=0.12)
        write_sequence(synthesize(cfg), tmp)
        camera, init = read_camera(f"{tmp}/camera.json"), read_init(f"{tmp}/init.json")
        t0 = time.perf_counter()
        frames = [img for _, img in open_frames(f"{tmp}/frames")]
        read_ms = 1e3 * (time.perf_counter() - t0) / len(frames)
    track_once(frames[:4], camera, init.keypoints2d, DEFAULT_CUES)  # compiled kernels load
    rows = []
    for name, cues in (("default (+ silhouette)", DEFAULT_CUES), ("the paper's three", PAPER_CUES)):
        runs = [track_once(frames, camera, init.keypoints2d, cues) for _ in range(args.repeat)]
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
