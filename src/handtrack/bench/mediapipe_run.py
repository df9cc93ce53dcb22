"""MediaPipe Hands over a video or a folder of frames, timed: the other side of a speed ratio.

Run by the interpreter that has MediaPipe (``mediapipe==0.10.21`` needs ``numpy<2``, so it
lives in a virtual environment of its own, beside handtrack's), never imported by
handtrack::

    /opt/mpvenv/bin/python mediapipe_run.py VIDEO_OR_FOLDER --hands 1 [--max-frames N]

It decodes every frame with OpenCV and runs the legacy solutions API in tracking mode
(``static_image_mode=False``, ``model_complexity=1``, both confidences 0.5: the settings of
the data set's ``*.mediapipe3d.json``), as a user of MediaPipe would, and prints one JSON
object: the frames, the wall and CPU seconds from the first frame read to the last
processed (the graph's start-up apart, timed on its own), the frames with a hand, and
MediaPipe's own version. This file uses only the standard library, NumPy, OpenCV and
MediaPipe, so that it runs under that interpreter.
"""

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def _frames(source: Path, max_frames):
    import cv2

    if source.is_dir():
        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        for k, path in enumerate(files):
            if max_frames is not None and k >= max_frames:
                return
            yield cv2.imread(str(path))
        return
    cap = cv2.VideoCapture(str(source))
    k = 0
    while max_frames is None or k < max_frames:
        ok, image = cap.read()
        if not ok:
            break
        k += 1
        yield image
    cap.release()


def _cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_SELF)
    return use.ru_utime + use.ru_stime


def main(argv=None) -> int:
    """Time MediaPipe Hands over the frames; print the JSON record on stdout."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source", type=Path)
    ap.add_argument("--hands", type=int, default=1, help="max_num_hands (default 1)")
    ap.add_argument("--max-frames", type=int, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    import cv2
    import mediapipe as mp

    hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=args.hands,
                                     model_complexity=1, min_detection_confidence=0.5,
                                     min_tracking_confidence=0.5)
    startup = time.perf_counter() - t0
    n = found = 0
    wall0, cpu0 = time.perf_counter(), _cpu()
    for image in _frames(args.source, args.max_frames):
        result = hands.process(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
        n += 1
        found += bool(result.multi_hand_landmarks)
    wall, cpu = time.perf_counter() - wall0, _cpu() - cpu0
    hands.close()
    json.dump({"format": "handtrack/mediapipe-run/1", "mediapipe": mp.__version__,
               "source": str(args.source), "hands": args.hands, "frames": n,
               "with_hand": found, "startup_s": startup, "wall_s": wall, "cpu_s": cpu,
               "fps": n / wall if wall > 0 else None, "pid": os.getpid(),
               "python": sys.version.split()[0]}, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
