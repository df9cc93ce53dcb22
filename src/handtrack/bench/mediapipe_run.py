"""MediaPipe Hands over a video or a folder of frames, timed: the other side of a speed ratio.

Run by the interpreter that has MediaPipe (``mediapipe==0.10.21`` needs ``numpy<2``, so it
lives in a virtual environment of its own, beside handtrack's), never imported by
handtrack::

    /opt/mpvenv/bin/python mediapipe_run.py VIDEO_OR_FOLDER --hands 1 [--max-frames N]
                                            [--record PATH]
    /opt/mpvenv/bin/python mediapipe_run.py --check [--record PATH]

It decodes every frame with OpenCV and runs the legacy solutions API in tracking mode
(``static_image_mode=False``, ``model_complexity=1``, both confidences 0.5: the settings of
the data set's ``*.mediapipe3d.json``), as a user of MediaPipe would, and prints one JSON
object (also written to ``--record``):

* ``startup_s``: the imports, the graph's construction and the **first frame** (its decode
  and ``process``, where MediaPipe loads its two models: about 0.2 s);
* ``wall_s``, ``cpu_s``: wall and CPU (user + system, every thread) seconds of the frames
  after the first, each one read and decoded, converted to RGB and given to ``process``;
* ``fps``: ``(frames - 1) / wall_s``, the frames after the first as handtrack's whole
  command counts them (``handtrack.bench.speed``);
* ``frames``, ``with_hand`` (frames with at least one hand), ``hands`` (``max_num_hands``),
  ``mediapipe``, ``python``: what ran.

``--check`` imports what a run needs and prints the versions (also written to ``--record``),
or one line on stderr and exit status 3 where something is missing. A source that cannot be
read is exit status 2. This file uses only the standard library, NumPy, OpenCV and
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
    """The BGR frames of a video or of a folder's images in name order."""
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


def check(record=None) -> int:
    """Print the versions of what a run imports, or say on one line what is missing."""
    try:
        import cv2
        import mediapipe as mp
        import numpy as np
    except ImportError as err:
        print(f"no {err.name or 'module'} ({err.__class__.__name__}: {err})", file=sys.stderr)
        return 3
    if not hasattr(getattr(mp, "solutions", None), "hands"):
        print(f"mediapipe {mp.__version__} has no legacy solutions API (mp.solutions.hands)",
              file=sys.stderr)
        return 3
    _say({"format": "handtrack/mediapipe-check/1", "mediapipe": mp.__version__,
          "numpy": np.__version__, "opencv": cv2.__version__,
          "python": sys.version.split()[0]}, record)
    return 0


def _say(record: dict, path) -> None:
    """Print ``record`` as one line of JSON, and write it to ``path`` where one is given."""
    text = json.dumps(record)
    if path is not None:
        path.write_text(text + "\n")
    print(text)


def run(source: Path, hands_max: int, max_frames) -> dict:
    """Time MediaPipe Hands over the frames of ``source``; the record (module docstring)."""
    t0 = time.perf_counter()
    import cv2
    import mediapipe as mp

    hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=hands_max,
                                     model_complexity=1, min_detection_confidence=0.5,
                                     min_tracking_confidence=0.5)
    n = found = 0
    startup, wall0, cpu0 = None, None, None
    for image in _frames(source, max_frames):
        if image is None:
            raise OSError(f"frame {n} cannot be decoded")
        result = hands.process(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
        n += 1
        found += bool(result.multi_hand_landmarks)
        if n == 1:  # the models are loaded: the frames after this one are the rate
            startup, wall0, cpu0 = time.perf_counter() - t0, time.perf_counter(), _cpu()
    wall, cpu = (time.perf_counter() - wall0, _cpu() - cpu0) if n else (None, None)
    hands.close()
    return {"format": "handtrack/mediapipe-run/1", "mediapipe": mp.__version__,
            "source": str(source), "hands": hands_max, "frames": n, "with_hand": found,
            "startup_s": startup, "wall_s": wall, "cpu_s": cpu,
            "fps": (n - 1) / wall if n > 1 and wall > 0 else None, "pid": os.getpid(),
            "python": sys.version.split()[0]}


def main(argv=None) -> int:
    """Time MediaPipe Hands over the frames; print the JSON record on stdout."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source", type=Path, nargs="?")
    ap.add_argument("--hands", type=int, default=1, help="max_num_hands (default 1)")
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--record", type=Path, default=None, help="write the record here too")
    ap.add_argument("--check", action="store_true", help="print the versions and exit")
    args = ap.parse_args(argv)
    if args.check:
        return check(args.record)
    if args.source is None or not args.source.exists():
        print(f"{args.source}: no such file or folder", file=sys.stderr)
        return 2
    try:
        record = run(args.source, args.hands, args.max_frames)
    except OSError as err:
        print(f"{args.source}: {err}", file=sys.stderr)
        return 2
    if record["frames"] == 0:
        print(f"{args.source}: no frames read", file=sys.stderr)
        return 2
    _say(record, args.record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
