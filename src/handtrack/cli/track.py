"""``handtrack track``: track a hand through a video or a folder of images.

Every option that sets the tracker takes its default from :class:`TrackerConfig` itself
(``_DEFAULTS``), and :func:`tracker_config` is the one place that maps the options onto
the configuration; a value the configuration refuses (its ``__post_init__``) becomes the
command's one-line error. What the configuration does not check (files, ``--fps``,
``--smooth``, the detections' weight) is checked here.
"""

from __future__ import annotations

import argparse
import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..detect import Detector
from ..errors import InputError
from ..export import SUFFIXES as EXPORT_SUFFIXES
from ..export import check_installed, write_export
from ..io import InitKeypoints, open_frames, read_camera, read_init, read_keypoints
from ..kinematics import hand_length
from ..model import HandModel
from ..pipeline import DEFAULT_SMOOTH, MAX_SMOOTH, stderr_progress, track_sequence
from ..tracking import CUE_TYPES, PAPER_CUES, TrackerConfig, cues_named
from ..viz.rerun import record_track, require_rerun

CUE_NAMES = tuple(CUE_TYPES)

__all__ = ["configure", "run", "tracker_config"]

OUTPUTS = ("poses.json", "overlay.mp4")
#: The horizontal field of view taken without a camera.json, degrees.
DEFAULT_FOV = 60.0
#: The tracker's defaults, which every option below shows and starts from.
_DEFAULTS = TrackerConfig()
#: The defaults with a detector's landmarks in every frame.
_DETECTOR = TrackerConfig.with_detector()


def tracker_config(args: argparse.Namespace, base: TrackerConfig = _DEFAULTS) -> TrackerConfig:
    """The tracker configuration of the command's options.

    Each option changes one setting of ``base`` (:class:`handtrack.tracking.TrackerConfig`
    or its :meth:`~handtrack.tracking.TrackerConfig.with_detector`), whose sections check
    the values; ``--cues``, ``--keypoint-weight`` and ``--dynamics`` left out keep the
    base's.

    Raises
    ------
    InputError
        When the configuration refuses a value; the message names the option.
    """
    changes = {
        "--cues": lambda c: replace(c, cues=cues_named(args.cues)),
        "--refine-frames": lambda c: replace(c, refine=replace(c.refine,
                                                               frames=args.refine_frames)),
        "--refine-palm-length": lambda c: replace(
            c, refine=replace(c.refine, palm_length=args.refine_palm_length)),
        "--hand-length": lambda c: replace(c, refine=replace(c.refine,
                                                             hand_length_mm=args.hand_length)),
        "--init-shape": lambda c: replace(c, start=replace(c.start, shape=args.init_shape)),
        "--rounded-tips": lambda c: replace(c, rounded_tips=args.rounded_tips),
        "--dynamics": lambda c: replace(c, dynamics=replace(c.dynamics, mode=args.dynamics)),
        "--keypoint-weight": lambda c: replace(c, keypoints=replace(c.keypoints,
                                                                    weight=args.keypoint_weight)),
    }
    config = base
    for option, change in changes.items():
        if getattr(args, option[2:].replace("-", "_")) is None and option in _BY_MODE:
            continue
        try:
            config = change(config)
        except ValueError as err:
            raise InputError(option, str(err)) from None
    return config


#: The options whose default is the mode's: the detector's settings or the image cues'.
_BY_MODE = ("--cues", "--keypoint-weight", "--dynamics")


def _cues(text: str) -> tuple[str, ...]:
    """``"edges, flow"`` -> ``("edges", "flow")`` (the tracker checks the names)."""
    return tuple(c.strip() for c in text.split(",") if c.strip())


def _exports(text: str) -> tuple[str, ...]:
    """``"bvh,csv"`` -> ``("bvh", "csv")``, each one of ``handtrack export``'s formats."""
    names = tuple(dict.fromkeys(f.strip() for f in text.split(",") if f.strip()))
    if not names or any(f not in EXPORT_SUFFIXES for f in names):
        raise argparse.ArgumentTypeError(f"{text!r}: give formats of {','.join(EXPORT_SUFFIXES)}")
    return names


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return v


def _cue_list(cues: tuple[str, ...]) -> str:
    return "all" if set(cues) == set(CUE_NAMES) else ",".join(cues)


def _on(flag: bool) -> str:
    return "on" if flag else "off"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack track``."""
    parser.add_argument("input", help="a video file (what OpenCV reads) or a folder of images")
    parser.add_argument("--camera", default=None,
                        help="camera.json (docs/formats.md); default: a pinhole camera of "
                             "--fov, principal point at the image centre")
    parser.add_argument("--fov", type=float, default=DEFAULT_FOV, metavar="DEG",
                        help="horizontal field of view without --camera, degrees "
                             f"(default {DEFAULT_FOV:g}, a phone's or a webcam's)")
    parser.add_argument("--init", default=None,
                        help="init.json: the 21 clicked joints (default: the first frame "
                             "the detector, or --keypoints, finds a hand in)")
    parser.add_argument("--out", default=None,
                        help="output folder (default out/NAME, NAME the input's)")
    parser.add_argument("--detector", choices=("full", "lite", "off"), default="full",
                        help="the built-in hand detector (MediaPipe Hands' networks), run on "
                             "every frame: its landmarks are a cue and start the track; "
                             "off: the image cues alone, from --init (default full)")
    parser.add_argument("--mirrored", action="store_true",
                        help="the video is mirrored (a selfie camera): the detector's "
                             "handedness is swapped")
    parser.add_argument("--cues", type=_cues, default=None,
                        help=f"comma-separated subset of {','.join(CUE_NAMES)} (default "
                             f"{_cue_list(_DEFAULTS.cue_names)}, with the detector or "
                             f"--keypoints {_cue_list(_DETECTOR.cue_names)}; "
                             f"{','.join(PAPER_CUES)} is the "
                             "paper's system)")
    parser.add_argument("--refine-frames", type=int, default=_DEFAULTS.refine.frames,
                        help="frames of shape refinement, Sec. 6 "
                             f"(default {_DEFAULTS.refine.frames}; 0 for none)")
    parser.add_argument("--init-shape", choices=("auto", "open", "average"),
                        default=_DEFAULTS.start.shape,
                        help="the hand's proportions at the start: measured from the clicks "
                             "when the first frame shows an open hand facing the camera "
                             "(auto; open: require it), or the average hand (the paper's "
                             f"start) (default {_DEFAULTS.start.shape})")
    parser.add_argument("--refine-palm-length", action=argparse.BooleanOptionalAction,
                        default=_DEFAULTS.refine.palm_length,
                        help="also refine the palm's length, which sets the hand's depth "
                             f"(default {_on(_DEFAULTS.refine.palm_length)}; "
                             "--no-refine-palm-length: widths only, Sec. 6)")
    parser.add_argument("--keypoints", default=None, metavar="JSON",
                        help="keypoints.json: a detector's 21 keypoints in every frame (e.g. "
                             "MediaPipe Hands', docs/formats.md), an extra cue that also "
                             "re-finds a hand the local cues lost (default: none)")
    parser.add_argument("--handedness", choices=("right", "left"), default=None,
                        help="the hand's own side, for a start from --keypoints without "
                             "--init (default: the keypoints file's label)")
    parser.add_argument("--keypoint-weight", type=float, default=None,
                        metavar="W",
                        help="weight of the detections, 1 / sigma^2 in px^-2 "
                             f"(default {_DETECTOR.keypoints.weight:g})")
    parser.add_argument("--hand-length", type=float, default=_DEFAULTS.refine.hand_length_mm,
                        metavar="MM",
                        help="the hand's length in mm, wrist crease to the tip of the middle "
                             "finger, hand flat: sets the size (and so the distance) one "
                             "camera cannot see (default: the average hand's size)")
    parser.add_argument("--rounded-tips", action=argparse.BooleanOptionalAction,
                        default=_DEFAULTS.rounded_tips,
                        help=f"model the fingertips rounded (default {_on(_DEFAULTS.rounded_tips)}"
                             "; --no-rounded-tips: the paper's flat-ended cylinders)")
    parser.add_argument("--dynamics", choices=("first", "second"),
                        default=None,
                        help="second-order model (predicts) or the first-order law of Eq. 10 "
                             f"(default {_DEFAULTS.dynamics.mode}, with the detector or "
                             f"--keypoints {_DETECTOR.dynamics.mode})")
    parser.add_argument("--smooth", type=float, default=DEFAULT_SMOOTH, metavar="FRAMES",
                        help="smooth the poses over time, a Gaussian window of this standard "
                             "deviation in frames; 0: the tracker's own, frame by frame "
                             f"(default {DEFAULT_SMOOTH:g})")
    parser.add_argument("--max-frames", type=_positive, default=None,
                        help="track at most this many frames")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate of the input, for the dynamics' time step and the "
                        "overlay video (default: the video's, else 30)")
    parser.add_argument("--export", type=_exports, default=(), metavar="FORMATS",
                        help="also write DIR/poses.bvh, poses.csv, poses.table.json for each "
                             "of the comma-separated bvh,csv,json (handtrack export; needs the "
                             "'export' extra)")
    parser.add_argument("--png", action="store_true", help="also write overlay PNGs")
    parser.add_argument("--rerun", default=None, metavar="FILE.rrd",
                        help="also record the video, the wire frame, the 3D model and the "
                             "per-frame scalars for the rerun viewer (`rerun FILE.rrd`; needs "
                             "the rerun extra)")
    parser.add_argument("--force", action="store_true", help="overwrite earlier outputs in OUT")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _init_from(detections, args) -> InitKeypoints:
    """The start from the first detected frame of ``--keypoints`` (no ``--init`` given)."""
    first = detections.first()
    if first is None:
        raise InputError(args.keypoints, "no frame has keypoints to start from")
    hand = args.handedness or detections.handedness
    if hand is None:
        raise InputError(args.keypoints, "gives no handedness: add --handedness right|left")
    return InitKeypoints(detections.at(first), hand, first)


def _lost_summary(poses) -> str:
    """How many frames were lost, and where (frame ranges)."""
    lost = poses.index[poses.lost] if poses.lost is not None else np.zeros(0, int)
    if not len(lost):
        return "lost frames: none"
    runs, start = [], lost[0]
    for a, b in zip(lost[:-1], lost[1:], strict=True):
        if b != a + 1:
            runs.append((start, a))
            start = b
    runs.append((start, lost[-1]))
    spans = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:8])
    more = f" and {len(runs) - 8} more runs" if len(runs) > 8 else ""
    return f"lost frames: {len(lost)} of {len(poses)} ({spans}{more}; flagged in poses.json)"


def run(args: argparse.Namespace) -> int:
    """Track, write DIR/poses.json and DIR/overlay.mp4, print a summary."""
    out = Path(args.out) if args.out is not None else Path("out") / Path(args.input).stem
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    exports = tuple(f"poses{EXPORT_SUFFIXES[fmt]}" for fmt in args.export)
    outputs = OUTPUTS + exports + (("overlay",) if args.png else ())
    for name in outputs:
        target = out / name
        if target.exists() and not args.force:
            raise InputError(target, "exists; use --force to overwrite")
        if name != "overlay" and target.is_dir():
            raise InputError(target, "is a folder, not a file to overwrite")
    if args.rerun is not None:
        require_rerun()
        if Path(args.rerun).exists() and not args.force:
            raise InputError(args.rerun, "exists; use --force to overwrite")
    if args.fps is not None and not (math.isfinite(args.fps) and 1.0 <= args.fps <= 1000.0):
        raise InputError("--fps", f"must be a frame rate in [1, 1000], got {args.fps}")
    if not (math.isfinite(args.smooth) and 0.0 <= args.smooth <= MAX_SMOOTH):
        raise InputError("--smooth", f"must be 0 to {MAX_SMOOTH:g} frames, got {args.smooth}")
    if args.keypoint_weight is not None and not (math.isfinite(args.keypoint_weight)
                                                 and 0.0 < args.keypoint_weight <= 1e4):
        raise InputError("--keypoint-weight", f"must be in (0, 10000], got {args.keypoint_weight}")
    if args.init is not None and args.handedness is not None:
        raise InputError("--handedness", "is for a start from --keypoints; with --init, "
                         "init.json gives the handedness")
    if args.init is None and args.keypoints is None and args.detector == "off":
        raise InputError("--init", "is required with --detector off (or give --keypoints)")
    if not (math.isfinite(args.fov) and 20.0 <= args.fov <= 160.0):
        raise InputError("--fov", f"must be a field of view in [20, 160] degrees, got {args.fov}")
    if args.export:
        check_installed(args.export)  # before the tracking, not after it
    detections = None if args.keypoints is None else read_keypoints(args.keypoints)
    init = None
    if args.init is not None:
        init = read_init(args.init)
    elif detections is not None:
        init = _init_from(detections, args)
    frames = open_frames(args.input)
    camera = (read_camera(args.camera) if args.camera is not None
              else Camera.from_fov(frames.width, frames.height, args.fov))
    detector = None
    if args.detector != "off" and detections is None:
        detector = Detector.load(model=args.detector, mirrored=args.mirrored)
    config = tracker_config(args, _DETECTOR if detector is not None or detections is not None
                            else _DEFAULTS)
    pkg_log = logging.getLogger("handtrack")
    level = pkg_log.level
    if args.quiet:  # errors only: Python's last-resort handler would print the warnings
        pkg_log.setLevel(logging.ERROR)
    else:
        logging.basicConfig(level=logging.WARNING, format="%(message)s")
    total = len(frames) - (init.frame if init else 0) if frames.kind == "folder" else None
    if args.max_frames is not None and total is not None:
        total = min(total, args.max_frames)
    update, close = (None, lambda: None) if args.quiet else stderr_progress(total)
    try:
        result = track_sequence(
            frames, camera, init, config, poses=out / "poses.json",
            overlay=out / "overlay.mp4", overlay_png=(out / "overlay") if args.png else None,
            max_frames=args.max_frames, progress=update,
            sources={"camera": args.camera or "--fov", "init": args.init or args.keypoints,
                     "frames": args.input, "keypoints": args.keypoints},
            detections=detections, smooth=args.smooth, fps=args.fps, detector=detector,
        )
    finally:
        close()
        pkg_log.setLevel(level)
    if args.export:  # beside poses.json, once it is written
        for fmt, name in zip(args.export, exports, strict=True):
            write_export(fmt, out / name, result.poses, camera_rotation=camera.R)
    if args.rerun is not None:
        model = replace(HandModel.default(result.poses.handedness),
                        rounded_tips=config.rounded_tips)
        record_track(args.rerun, result.results, open_frames(args.input), model, camera,
                     fps=args.fps or frames.fps or 30.0)
    if not args.quiet:
        shape = result.poses.shape
        stages = ", ".join(f"{k} {v:.1f}" for k, v in result.stage_ms.items())
        hand = result.poses.handedness
        print(f"tracked {len(result.results)} frames of {args.input} ({hand} hand, from "
              f"frame {result.poses.index[0]})")
        where = "the clicks" if args.init is not None else "the detected landmarks"
        print(f"initial fit: {result.init_rms_px:.2f} px rms over {where}; "
              f"{result.init_shape}")
        print(_lost_summary(result.poses))
        print(f"speed: {result.fps:.1f} fps after the initial fit (ms per frame: {stages})")
        refined = min(config.refine.frames, len(result.results) - 1)
        length = hand_length(HandModel.default(hand), shape)
        given = config.refine.hand_length_mm is not None
        size = "given" if given else "from the average hand's size"
        print(f"shape: scale factors {shape.min():.3f} .. {shape.max():.3f} "
              f"(mean {shape.mean():.3f}) after {refined} frames of refinement; "
              f"hand length {length:.1f} mm ({size})")
        if args.smooth > 0:
            unit = "frame" if args.smooth == 1 else "frames"
            print(f"poses smoothed over time: a Gaussian window, sigma {args.smooth:g} {unit} "
                  "(--smooth 0: the tracker's own)")
        also = "".join(f", {out / name}" for name in exports)
        print(f"wrote {out / 'poses.json'}{also} and {out / 'overlay.mp4'}")
        if args.rerun is not None:
            print(f"wrote {args.rerun} (open it with: rerun {args.rerun})")
    return 0
