"""``handtrack track VIDEO`` with the built-in detector, on real and on synthetic video.

    OMP_NUM_THREADS=1 python benchmarks/bench_live.py ti1k [--root DIR]
    OMP_NUM_THREADS=1 python benchmarks/bench_live.py suite CACHE [--off]

The settings are ``handtrack track``'s: :meth:`TrackerConfig.with_detector` with the
detector, the tracker's defaults without.

``ti1k``: the 12 TI1K clips as a user runs them, no clicks and no camera file (the start
is the detector's first hand, the camera the data set's 60 degree pinhole): the thumb and
index fingertips against the data set's labels over every frame after the first, pooled,
and the frames lost (no pose, or a tip over 50 px), beside MediaPipe 0.10.21's own
(``*.mediapipe3d.json``); the fused hand's root-relative and Procrustes-aligned 3D distance
from MediaPipe's world landmarks; the whole command's frame rate.

``suite``: the synthetic sequences of a ``handtrack bench`` cache (``--cache``), from their
clicks, with the detector in the loop (``--off``: without), against their ground truth.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from handtrack.bench.report import markdown_table  # noqa: E402
from handtrack.cues import similarity  # noqa: E402
from handtrack.datasets import find_ti1k, ti1k_clips  # noqa: E402
from handtrack.detect import Detector  # noqa: E402
from handtrack.io import read_camera, read_init, read_poses  # noqa: E402
from handtrack.metrics import evaluate  # noqa: E402
from handtrack.pipeline import track_sequence  # noqa: E402
from handtrack.tracking import TrackerConfig  # noqa: E402


def _mediapipe(clip, n):
    mp = json.loads(Path(str(clip.video).replace(".mp4", ".mediapipe3d.json")).read_text())
    kp, world = np.full((n, 21, 2), np.nan), np.full((n, 21, 3), np.nan)
    for f in mp["frames"]:
        if f.get("keypoints2d") is not None:
            kp[f["index"]], world[f["index"]] = f["keypoints2d"], f["world3d"]
    return kp, world


def ti1k(root) -> None:
    detector = Detector.load()
    rows, pooled = [], {"err": [], "mp": [], "rr": [], "pa": [], "lost": 0, "mp_lost": 0,
                        "n": 0, "fps": []}
    for clip in ti1k_clips(root):
        n = len(clip.labels_px)
        mp_kp, mp_world = _mediapipe(clip, n)
        run = track_sequence(clip.video, clip.camera, None, TrackerConfig.with_detector(),
                             detector=detector)
        uv, xc = np.full((n, 21, 2), np.nan), np.full((n, 21, 3), np.nan)
        uv[run.poses.index], xc[run.poses.index] = run.poses.joints2d, run.poses.joints3d
        f = np.arange(1, n)
        err = np.linalg.norm(uv[f][:, [4, 8]] - clip.labels_px[f], axis=-1)
        mp = np.linalg.norm(mp_kp[f][:, [4, 8]] - clip.labels_px[f], axis=-1)
        lost, mp_lost = int(np.sum(~(err <= 50).all(1))), int(np.sum(~(mp <= 50).all(1)))
        both = np.isfinite(xc[f]).all(axis=(1, 2)) & np.isfinite(mp_world[f]).all(axis=(1, 2))
        a, b = xc[f][both], mp_world[f][both]
        rr = np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1).mean(axis=1)
        pa = np.array([np.linalg.norm(x @ (s * R).T + t - y, axis=1).mean()
                       for x, y in zip(a, b, strict=True) for s, R, t in [similarity(x, y)]])
        for key, v in (("err", err), ("mp", mp), ("rr", rr), ("pa", pa)):
            pooled[key].append(v)
        pooled["lost"] += lost
        pooled["mp_lost"] += mp_lost
        pooled["n"] += len(f)
        pooled["fps"].append(run.fps)
        rows.append([clip.name, f"{np.nanmedian(err[:, 0]):.1f} / {np.nanmedian(err[:, 1]):.1f}",
                     f"{np.nanmedian(mp[:, 0]):.1f} / {np.nanmedian(mp[:, 1]):.1f}",
                     f"{lost} ({mp_lost})", f"{int(run.poses.lost.sum())}",
                     f"{np.median(rr):.1f}", f"{np.median(pa):.1f}", f"{run.fps:.1f}"])
    err, mp = np.vstack(pooled["err"]), np.vstack(pooled["mp"])
    rows.append(["**all**", f"{np.nanmedian(err[:, 0]):.2f} / {np.nanmedian(err[:, 1]):.2f}",
                 f"{np.nanmedian(mp[:, 0]):.2f} / {np.nanmedian(mp[:, 1]):.2f}",
                 f"{pooled['lost']} ({pooled['mp_lost']}) of {pooled['n']}", "",
                 f"{np.median(np.concatenate(pooled['rr'])):.1f}",
                 f"{np.median(np.concatenate(pooled['pa'])):.1f}",
                 f"{np.mean(pooled['fps']):.1f}"])
    print(markdown_table(["clip", "tips thumb / index px", "MediaPipe px", "lost (MediaPipe)",
                          "flagged", "root-rel 3D vs MP mm", "PA mm", "fps"], rows))


def suite(cache: Path, off: bool) -> None:
    detector = None if off else Detector.load()
    rows, totals = [], []
    for d in sorted(p for p in cache.iterdir() if (p / "groundtruth.json").exists()):
        cam, init, gt = read_camera(d / "camera.json"), read_init(d / "init.json"), read_poses(
            d / "groundtruth.json")
        config = TrackerConfig() if off else TrackerConfig.with_detector()
        p = track_sequence(d / "frames", cam, init, config, detector=detector).poses
        ev = evaluate(p.joints3d, gt.joints3d[p.index], p.joints2d, gt.joints2d[p.index])
        totals.append((ev.mpjpe_mm, ev.mpjpe_rr_mm, ev.err2d_px, int(p.lost.sum())))
        rows.append([d.name, f"{ev.mpjpe_mm:.1f}", f"{ev.mpjpe_rr_mm:.1f}", f"{ev.err2d_px:.1f}",
                     str(int(p.lost.sum()))])
    t = np.array(totals, float)
    rows.append(["**mean**", f"{t[:, 0].mean():.1f}", f"{t[:, 1].mean():.1f}",
                 f"{t[:, 2].mean():.2f}", str(int(t[:, 3].sum()))])
    print(markdown_table(["sequence", "MPJPE mm", "root-rel mm", "2D px", "flagged lost"], rows))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    t = sub.add_parser("ti1k")
    t.add_argument("--root", default=None)
    s = sub.add_parser("suite")
    s.add_argument("cache", type=Path)
    s.add_argument("--off", action="store_true", help="without the detector")
    args = ap.parse_args()
    if args.what == "ti1k":
        root = find_ti1k(args.root)
        if root is None:
            raise SystemExit("skipped: the TI1K videos are absent (../shared/data/ti1k)")
        ti1k(root)
    else:
        suite(args.cache, args.off)


if __name__ == "__main__":
    main()
