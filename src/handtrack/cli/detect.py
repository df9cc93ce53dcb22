"""``handtrack detect INPUT --out keypoints.json``: the built-in hand detector over a video.

MediaPipe Hands' two networks (:mod:`handtrack.detect`), tracked from frame to frame as
MediaPipe does; the output is a ``keypoints.json`` (``docs/formats.md``) that
``handtrack track --keypoints`` reads. The file is written once, at the end, atomically:
an error or a video without a hand leaves nothing behind.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from .. import __version__
from ..errors import InputError

if TYPE_CHECKING:
    from ..io import KeypointDetections

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack detect``."""
    parser.add_argument("input", metavar="INPUT", help="a video file or a folder of images")
    parser.add_argument("--out", required=True, metavar="OUT.json", help="keypoints.json to write")
    parser.add_argument(
        "--model",
        choices=("full", "lite"),
        default="full",
        help="the networks' size: full (MediaPipe's model_complexity=1, the default) or lite "
        "(model_complexity=0, faster)",
    )
    parser.add_argument(
        "--min-detection-confidence",
        type=float,
        default=0.5,
        metavar="P",
        help="palms scoring less are not detections (0-1, default 0.5)",
    )
    parser.add_argument(
        "--min-tracking-confidence",
        type=float,
        default=0.5,
        metavar="P",
        help="a tracked crop whose hand-presence score is less has no hand, and the next "
        "frame looks for palms again (0-1, default 0.5)",
    )
    parser.add_argument(
        "--mirrored",
        action="store_true",
        help="the images are mirrored (a selfie view): keep MediaPipe's handedness label "
        "instead of swapping it to the hand's own side",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args: argparse.Namespace) -> int:
    """Check the options and the input, detect the hand in every frame, write the file."""
    out = Path(args.out)
    if out.is_dir():
        raise InputError(out, "is a folder, expected a file name for keypoints.json")
    if out.exists() and not args.force:
        raise InputError(out, "exists (use --force to overwrite)")
    for option, value in (
        ("--min-detection-confidence", args.min_detection_confidence),
        ("--min-tracking-confidence", args.min_tracking_confidence),
    ):
        if not 0.0 <= value <= 1.0:
            raise InputError(option, f"must be between 0 and 1, got {value}")
    from ..io import open_frames, write_json

    source = open_frames(args.input)

    from ..detect import Detector, TrackState, step
    from ._progress import stderr_progress

    detector = Detector.load(
        model=args.model,
        min_detection_confidence=args.min_detection_confidence,
        min_tracking_confidence=args.min_tracking_confidence,
        mirrored=args.mirrored,
    )
    update, close = (None, lambda: None) if args.quiet else stderr_progress(len(source))
    hands, state, palm_runs = [], TrackState(), 0
    t0 = time.perf_counter()
    try:
        for i, image in source:
            palm_runs += state.rect is None
            hand, state = step(detector, state, image)
            hands.append(hand)
            if update is not None:
                update(i + 1, (i + 1) / max(time.perf_counter() - t0, 1e-9))
    finally:
        close()
    seconds = time.perf_counter() - t0
    found = [h for h in hands if h is not None]
    if not found:
        raise InputError(
            args.input, f"no hand found in any of its {len(hands)} frames; nothing written"
        )
    detections = _detections(hands, (source.width, source.height))
    data = detections.to_dict()
    data["source"] = (
        f"handtrack {__version__} detect: MediaPipe Hands 0.10.21 networks ({args.model}), "
        f"tracking mode, min_detection_confidence={args.min_detection_confidence}, "
        f"min_tracking_confidence={args.min_tracking_confidence}, "
        f"{'mirrored' if args.mirrored else 'unmirrored'} images"
    )
    write_json(out, data)
    if not args.quiet:
        print(
            f"wrote {out}: a {detections.handedness} hand in {len(found)} of {len(hands)} "
            f"frames (palm detector run on {palm_runs}), "
            f"{1e3 * seconds / len(hands):.1f} ms a frame"
        )
    return 0


def _detections(hands: list, size: tuple[int, int]) -> KeypointDetections:
    """The per-frame hands (None where there is none) as :class:`KeypointDetections`.

    ``score`` is the landmark network's hand-presence score (0 where there is no hand);
    the file's handedness is the most frequent of the frames' labels.
    """
    import numpy as np

    from ..io import KeypointDetections

    n = len(hands)
    kp, world, depth = np.full((n, 21, 2), np.nan), np.full((n, 21, 3), np.nan), np.full(
        (n, 21), np.nan
    )
    score = np.zeros(n)
    sides = []
    for i, h in enumerate(hands):
        if h is None:
            continue
        kp[i], world[i], depth[i], score[i] = h.keypoints2d, h.world3d, h.depth_rel, h.presence
        sides.append(h.handedness)
    side = max(("right", "left"), key=sides.count)
    return KeypointDetections(np.arange(n), kp, score, side, size, world, depth)
