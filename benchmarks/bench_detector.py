"""handtrack's detector against MediaPipe itself on the 12 TI1K clips, and its speed.

Run: ``python benchmarks/bench_detector.py [--model full|lite] [--repeat N]``. Needs
``../shared/data/ti1k`` (or ``$HANDTRACK_TI1K``). Each clip's ``*.mediapipe3d.json`` holds
MediaPipe Hands 0.10.21's output of every frame (legacy solutions API, tracking mode,
model_complexity=1, confidences 0.5); the detector runs the same networks with the same
settings on the same frames (OpenCV decode) and the table gives, where both find a hand,
the 2-D landmark distance (px) and the world-landmark distance (mm), median and 95th
percentile over all landmarks of those frames, and the frames where only one finds a hand.
``--sensitivity`` adds the same detector against itself with every tracked crop moved by
0.1 px: the spread a tracking loop gives to a difference far below a pixel.

"tracked" runs the detector as MediaPipe does, each frame's crop from its own last
landmarks; "one frame" gives each frame the crop of MediaPipe's own last landmarks, so a
difference is that of one frame, not one carried along the clip.

Then the time of one call of each network (LiteRT, XNNPACK, one thread), of each stage
with its pre- and post-processing, and of a whole frame in the tracking loop.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from handtrack.bench.machine import time_ms  # noqa: E402
from handtrack.datasets import find_ti1k  # noqa: E402
from handtrack.datasets.ti1k import KINDS  # noqa: E402
from handtrack.detect import Detector, TrackState, landmarks_rect, run_landmarks, step  # noqa: E402
from handtrack.detect._runtime import run  # noqa: E402
from handtrack.detect.palm import detect_palms, palm_rect  # noqa: E402
from handtrack.io import open_frames, read_keypoints  # noqa: E402


def compare(ours, ref, sides, i, d2, dw, counts):
    """Add frame ``i``'s distances (ours vs MediaPipe's) to ``d2`` and ``dw``."""
    theirs = ref.at(int(ref.index[i])) if i < len(ref) else None
    if ours is None or theirs is None:
        counts["ours only" if ours is not None else "MediaPipe only" if theirs is not None
               else "neither"] += 1
        return
    counts["both"] += 1
    counts["same side"] += ours.handedness == sides[i]
    d2.append(np.linalg.norm(ours.keypoints2d - theirs, axis=1))
    dw.append(np.linalg.norm(ours.world3d - ref.world3d[i], axis=1))


def stats(d2, dw):
    """Median and 95th percentile of the stacked distances (nan when empty)."""
    if not d2:
        return [np.nan] * 4
    a, b = np.concatenate(d2), np.concatenate(dw)
    return [np.median(a), np.percentile(a, 95), np.median(b), np.percentile(b, 95)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", choices=("full", "lite"), default="full")
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--sensitivity", action="store_true",
                    help="also track with every crop moved 0.1 px to the right and compare "
                    "with the unmoved run: how far the loop carries a tiny difference")
    args = ap.parse_args()
    root = find_ti1k()
    if root is None:
        print("../shared/data/ti1k is not present: nothing to compare with", file=sys.stderr)
        return 2
    detector = Detector.load(model=args.model)
    header = (f"{'clip':<14}{'mode':<10}{'frames':>7}{'both':>6}{'ours':>6}{'MP':>5}"
              f"{'side':>6}{'2D med':>8}{'2D p95':>8}{'3D med':>8}{'3D p95':>8}")
    print(f"handtrack.detect ({args.model}) vs MediaPipe 0.10.21 (model_complexity=1), "
          "px and mm; 'ours'/'MP': frames only that one finds a hand, "
          "'side': same handedness")
    print(header)
    print("-" * len(header))
    total = {m: ([], [], dict.fromkeys(("both", "ours only", "MediaPipe only", "neither",
                                        "same side"), 0)) for m in ("tracked", "one frame")}
    frame_ms = {"palm + landmarks": [], "landmarks only": []}
    nudge_d, nudge_only = [], [0]
    for kind in KINDS:
        for n in range(1, 5):
            video = root / kind / f"{n}.mp4"
            ref_path = root / kind / f"{n}.mediapipe3d.json"
            ref = read_keypoints(ref_path)
            # the per-frame labels (KeypointDetections keeps the most frequent one)
            raw = json.loads(ref_path.read_text())["frames"]
            sides = [(f or {}).get("handedness") for f in raw]
            frames = [image for _, image in open_frames(video)]
            state, ours = TrackState(), []
            for mode in ("tracked", "one frame"):
                d2, dw = [], []
                counts = dict.fromkeys(total[mode][2], 0)
                for i, image in enumerate(frames):
                    if mode == "tracked":
                        t0 = time.perf_counter()
                        detecting = state.rect is None
                        hand, state = step(detector, state, image)
                        ours.append(hand)
                        frame_ms["palm + landmarks" if detecting else "landmarks only"].append(
                            1e3 * (time.perf_counter() - t0))
                    else:
                        # MediaPipe tracked into this frame from its last landmarks, or
                        # (none there) ran its palm detector on it
                        prev = ref.at(int(ref.index[i - 1])) if i else None
                        s = TrackState(None if prev is None else landmarks_rect(prev))
                        hand, _ = step(detector, s, image)
                    compare(hand, ref, sides, i, d2, dw, counts)
                for a, b in ((total[mode][0], d2), (total[mode][1], dw)):
                    a.extend(b)
                for k in counts:
                    total[mode][2][k] += counts[k]
                med2, p2, medw, pw = stats(d2, dw)
                print(f"{kind + '/' + str(n):<14}{mode:<10}{len(frames):>7}{counts['both']:>6}"
                      f"{counts['ours only']:>6}{counts['MediaPipe only']:>5}"
                      f"{counts['same side']:>6}{med2:>8.2f}{p2:>8.2f}{medw:>8.2f}{pw:>8.2f}")
            if args.sensitivity:
                nudged, state = [], TrackState()
                for image in frames:
                    if state.rect is not None:
                        (u, v) = state.rect.center
                        state = TrackState(replace(state.rect, center=(u + 0.1, v)))
                    hand, state = step(detector, state, image)
                    nudged.append(hand)
                pairs = [(a, b) for a, b in zip(ours, nudged, strict=True)]
                nudge_d.extend(np.linalg.norm(a.keypoints2d - b.keypoints2d, axis=1)
                               for a, b in pairs if a is not None and b is not None)
                nudge_only[0] += sum((a is None) != (b is None) for a, b in pairs)
    print("-" * len(header))
    for mode, (d2, dw, c) in total.items():
        med2, p2, medw, pw = stats(d2, dw)
        nf = sum(c[k] for k in ("both", "ours only", "MediaPipe only", "neither"))
        print(f"{'all 12':<14}{mode:<10}{nf:>7}{c['both']:>6}{c['ours only']:>6}"
              f"{c['MediaPipe only']:>5}{c['same side']:>6}{med2:>8.2f}{p2:>8.2f}"
              f"{medw:>8.2f}{pw:>8.2f}")
    if args.sensitivity:
        d = np.concatenate(nudge_d)
        print(f"\nours vs ours with every tracked crop moved 0.1 px: 2D median {np.median(d):.2f}"
              f" px, p95 {np.percentile(d, 95):.2f} px; {nudge_only[0]} frames only one finds "
              "a hand")

    # speed, on rotation/1's first frame
    image = next(iter(open_frames(root / "rotation" / "1.mp4")))[1]
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    palm = detect_palms(detector.palm, rgb)[0]
    rect = palm_rect(palm)
    tracked = TrackState(landmarks_rect(run_landmarks(detector.landmark, rgb, rect).keypoints2d))
    rows = []
    for net in (detector.palm, detector.landmark):
        w, h = net.input_size
        x = np.random.default_rng(0).random((1, h, w, 3), dtype=np.float32)
        rows.append((f"{net.name} network alone", *time_ms(lambda n=net, x=x: run(n, x),
                                                           args.repeat)))
    rows.append(("palm detection (letterbox, decode, NMS)",
                 *time_ms(lambda: detect_palms(detector.palm, rgb), args.repeat)))
    rows.append(("landmarks (crop, un-project)",
                 *time_ms(lambda: run_landmarks(detector.landmark, rgb, rect), args.repeat)))
    rows.append(("step, detecting (BGR->RGB, palm, landmarks, next crop)",
                 *time_ms(lambda: step(detector, TrackState(), image), args.repeat)))
    rows.append(("step, tracking (BGR->RGB, landmarks, next crop)",
                 *time_ms(lambda: step(detector, tracked, image), args.repeat)))
    print(f"\nspeed, one thread, 640x480 ({args.model} models)")
    print(f"{'stage':<58}{'median ms':>10}{'min ms':>8}")
    for name, med, lo in rows:
        print(f"{name:<58}{med:>10.2f}{lo:>8.2f}")
    for name, t in frame_ms.items():
        if t:
            print(f"{'per frame over the 12 clips, ' + name:<58}{np.median(t):>10.2f}"
                  f"{np.min(t):>8.2f}  ({len(t)} frames)")
    allt = frame_ms["palm + landmarks"] + frame_ms["landmarks only"]
    print(f"{'per frame over the 12 clips, mean of all':<58}{np.mean(allt):>10.2f}"
          f"{'':>8}  ({1e3 / np.mean(allt):.0f} fps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
