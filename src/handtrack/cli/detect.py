"""``handtrack detect INPUT --out keypoints.json``: the built-in hand detector over a video.

MediaPipe Hands' two networks (:mod:`handtrack.detect`), tracked from frame to frame as
MediaPipe does; the output is a ``keypoints.json`` (``docs/formats.md``) that
``handtrack track --keypoints`` reads. The file is written once, at the end, atomically:
an error or a video without a hand leaves nothing behind. ``--record RUN.json`` writes the
run's record beside it (:func:`detect_record`): what a program reads of the run, the
keypoints file itself staying the same bytes for the same input.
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

__all__ = ["configure", "detect_record", "run"]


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
    parser.add_argument(
        "--record",
        metavar="RUN.json",
        default=None,
        help="also write the run's record: frames, hands found, seconds and ms a frame "
        "(docs/formats.md)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite OUT and RUN.json")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args: argparse.Namespace) -> int:
    """Check the options and the input, detect the hand in every frame, write the file."""
    out = _output(args.out, args.force)
    record = None if args.record is None else _output(args.record, args.force)
    if record is not None and record.resolve() == out.resolve():
        raise InputError("--record", f"{record} is the keypoints file --out writes")
    for option, value in (
        ("--min-detection-confidence", args.min_detection_confidence),
        ("--min-tracking-confidence", args.min_tracking_confidence),
    ):
        if not 0.0 <= value <= 1.0:
            raise InputError(option, f"must be between 0 and 1, got {value}")
    from ..io import open_frames, write_json

    source = open_frames(args.input)

    from ..detect import Detector

    detector = Detector.load(
        model=args.model,
        min_detection_confidence=args.min_detection_confidence,
        min_tracking_confidence=args.min_tracking_confidence,
        mirrored=args.mirrored,
    )
    hands, palm_runs, seconds = _detect_frames(detector, source, quiet=args.quiet)
    if all(h is None for h in hands):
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
    rec = detect_record(hands, palm_runs, seconds, detections.handedness, model=args.model)
    if record is not None:
        write_json(record, rec)
    if not args.quiet:
        print(
            f"wrote {out}{f' and {record}' if record is not None else ''}: a "
            f"{rec['handedness']} hand in {rec['found']} of {rec['frames']} frames (palm "
            f"detector run on {rec['palm_runs']}), {rec['ms_per_frame']:.1f} ms a frame"
        )
    return 0


def _output(path: str, force: bool) -> Path:
    """An output file's path, refused where it is a folder or exists without ``--force``."""
    path = Path(path)
    if path.is_dir():
        raise InputError(path, "is a folder, expected a file name")
    if path.exists() and not force:
        raise InputError(path, "exists (use --force to overwrite)")
    return path


def _detect_frames(detector, source, *, quiet: bool) -> tuple[list, int, float]:
    """Every frame's hand (None where there is none), tracked as MediaPipe does.

    Returns
    -------
    hands : list of HandFrame or None
    palm_runs : int
        Frames on which the palm detector ran (no hand tracked from the frame before).
    seconds : float
        Wall time of the loop: decoding and both networks, the networks' loading excluded.
    """
    from ..detect import TrackState, step
    from ._progress import stderr_progress

    update, close = (None, lambda: None) if quiet else stderr_progress(len(source))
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
    return hands, palm_runs, time.perf_counter() - t0


def detect_record(hands: list, palm_runs: int, seconds: float, handedness: str | None, *,
                  model: str) -> dict:
    """The record of a ``handtrack detect`` run (``--record``; ``docs/formats.md``).

    Parameters
    ----------
    hands : list of HandFrame or None
        Every frame's hand, None where there is none.
    palm_runs : int
        Frames on which the palm detector ran.
    seconds : float
        Wall time over the frames (decoding included, the networks' loading excluded).
    handedness : {"right", "left"} or None
        The keypoints file's handedness.
    model : {"full", "lite"}

    Returns
    -------
    dict
        ``format`` ``"handtrack/detect-run/1"``, ``model``, ``handedness``, ``frames``,
        ``found``, ``palm_runs``, ``seconds``, ``ms_per_frame`` (``seconds`` over
        ``frames``, ms; None without frames).
    """
    from ..io import format_tag

    n = len(hands)
    return {
        "format": format_tag("detect-run"), "model": model, "handedness": handedness,
        "frames": n, "found": sum(h is not None for h in hands), "palm_runs": int(palm_runs),
        "seconds": float(seconds), "ms_per_frame": 1e3 * seconds / n if n else None,
    }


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
