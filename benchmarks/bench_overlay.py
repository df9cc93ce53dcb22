"""The overlay's cost to the tracking thread: drawn inline against handed to its thread.

Run: ``taskset -c 0 python benchmarks/bench_overlay.py SEQ POSES`` with ``SEQ`` a
``handtrack synth`` folder and ``POSES`` a ``poses.json`` tracked on it (for example
``handtrack synth random SEQ --frames 100 --size 640x480`` and ``handtrack track
SEQ/frames --camera SEQ/camera.json --init SEQ/init.json --detector off --out RUN``).

For every pose it times, on the calling thread, what the tracker's loop spends on the
overlay: *inline* (what ``track_sequence`` did before the sinks: ``draw_wireframe`` and
``OverlayWriter.write`` on the tracking thread) and *sink* (``OverlaySink.write``, the
hand-off to the drawing thread, ``close`` included in the total). Both as wall time and
as the thread's own CPU time (``time.thread_time``, what a busy machine changes least),
ms a frame; and the drawing thread's CPU time. The frames are decoded before timing.

``--rerun``: the same for the rerun recording, ``RerunRecorder.write`` inline against
handed to a ``ThreadedSink`` (what ``handtrack track --rerun`` does).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from handtrack.io import open_frames, read_camera, read_poses  # noqa: E402
from handtrack.model import HandModel  # noqa: E402
from handtrack.overlay import OverlayWriter, draw_wireframe  # noqa: E402
from handtrack.sinks import OverlaySink, ThreadedSink  # noqa: E402
from handtrack.tracking import FrameResult  # noqa: E402


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seq", type=Path)
    parser.add_argument("poses", type=Path)
    parser.add_argument("--rerun", action="store_true",
                        help="time the rerun recorder (RerunRecorder) instead of the overlay")
    args = parser.parse_args()
    camera = read_camera(args.seq / "camera.json")
    poses = read_poses(args.poses)
    model = HandModel.default(poses.handedness)
    images = dict(open_frames(args.seq / "frames"))
    results = [FrameResult(int(i), q, j3, j2, poses.shape) for i, q, j3, j2 in
               zip(poses.index, poses.q, poses.joints3d, poses.joints2d, strict=True)]
    n = len(results)
    rows = []
    if args.rerun:
        from handtrack.viz.rerun import RerunRecorder
    with tempfile.TemporaryDirectory() as tmp:
        # warm up (imports, compiled kinematics) on the first frame, so neither row pays it
        r = results[0]
        if args.rerun:
            with RerunRecorder(Path(tmp) / "warm.rrd", model, camera, fps=30.0) as out:
                out.write(images[r.index], r)
        else:
            draw_wireframe(images[r.index], model, r.q, camera, r.shape)
        wall, cpu = time.perf_counter(), time.thread_time()
        if args.rerun:
            with RerunRecorder(Path(tmp) / "inline.rrd", model, camera, fps=30.0) as out:
                for r in results:
                    out.write(images[r.index], r)
        else:
            with OverlayWriter(Path(tmp) / "inline.mp4", 30.0) as out:
                for r in results:
                    out.write(draw_wireframe(images[r.index], model, r.q, camera, r.shape,
                                             text=f"frame {r.index}"), r.index)
        rows.append(("inline (before)", 1e3 * (time.perf_counter() - wall) / n,
                     1e3 * (time.thread_time() - cpu) / n, float("nan")))
        if args.rerun:
            sink = ThreadedSink(RerunRecorder(Path(tmp) / "sink.rrd", model, camera, fps=30.0),
                                name="handtrack-rerun")
        else:
            sink = OverlaySink(Path(tmp) / "sink.mp4", model, camera, fps=30.0)
        wall, cpu = time.perf_counter(), time.thread_time()
        for r in results:
            sink.write(images[r.index], r)
        hand_wall, hand_cpu = time.perf_counter() - wall, time.thread_time() - cpu
        sink.close(ok=True)
        rows.append(("sink: hand-off (after)", 1e3 * hand_wall / n, 1e3 * hand_cpu / n,
                     sink.busy_ms / n))
        rows.append(("sink: hand-off + close", 1e3 * (time.perf_counter() - wall) / n,
                     1e3 * (time.thread_time() - cpu) / n, sink.busy_ms / n))
    print(f"{n} frames of {args.seq}, {camera.width}x{camera.height}; ms a frame")
    print(f"{'':26s} {'wall':>8s} {'thread CPU':>11s} {'sink thread CPU':>19s}")
    for name, w, c, b in rows:
        print(f"{name:26s} {w:8.2f} {c:11.2f} {b:19.2f}" if np.isfinite(b)
              else f"{name:26s} {w:8.2f} {c:11.2f} {'-':>19s}")


if __name__ == "__main__":
    main()
