"""``handtrack track``: track a hand through a video or a folder of images.

Every option that sets the tracker takes its default from :class:`TrackerConfig` itself
(``_DEFAULTS``), and :func:`tracker_config` is the one place that maps the options onto
the configuration; a value the configuration refuses (its ``__post_init__``) becomes the
command's one-line error. What the configuration does not check (files, ``--fps``,
``--smooth``, the detections' weight) is checked here.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import signal
import sys
import threading
from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np

from ..api import DEFAULT_FOV, base_config, track_run
from ..errors import InputError
from ..export import SUFFIXES as EXPORT_SUFFIXES
from ..export import check_installed, write_export
from ..io import open_device, open_frames
from ..kinematics import hand_length
from ..model import HandModel
from ..pipeline import DEFAULT_SMOOTH, MAX_SMOOTH, overlay_sinks, stderr_progress
from ..report import frame_runs, runs_text
from ..sinks import JsonLinesSink, OverlaySink, ThreadedSink, threaded
from ..tracking import CUE_TYPES, PAPER_CUES, TrackerConfig, cues_named
from ..viz.rerun import RerunRecorder, require_rerun

CUE_NAMES = tuple(CUE_TYPES)

__all__ = ["configure", "run", "tracker_config"]

#: The tracker's defaults, which every option below shows and starts from.
_DEFAULTS = base_config(detecting=False)
#: The defaults with a detector's landmarks in every frame.
_DETECTOR = base_config(detecting=True)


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
_BY_MODE = ("--cues", "--keypoint-weight", "--dynamics", "--refine-frames")


def _cues(text: str) -> tuple[str, ...]:
    """``"edges, flow"`` -> ``("edges", "flow")``, ``"none"`` -> ``()``.

    The tracker checks the names.
    """
    if text.strip() == "none":
        return ()
    return tuple(c.strip() for c in text.split(",") if c.strip())


def whole_number(minimum: int):
    """An argparse ``type``: a whole number of at least ``minimum``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}")
        return v

    return parse


def _cue_list(cues: tuple[str, ...]) -> str:
    return "all" if set(cues) == set(CUE_NAMES) else ",".join(cues) or "none"


def _on(flag: bool) -> str:
    return "on" if flag else "off"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack track``."""
    parser.add_argument("input", nargs="?", default=None,
                        help="a video file (what OpenCV reads) or a folder of images")
    parser.add_argument("--device", default=None, metavar="N",
                        help="track a camera live instead: its number (cv2.VideoCapture(N)), "
                             "or a video file or stream address read as a camera would be; one "
                             "JSON line a frame on stdout, the summary on stderr, no smoothing "
                             "by default; Ctrl-C stops (exit status 130, outputs written)")
    parser.add_argument("--jsonl", action="store_true",
                        help="also print one JSON line a frame on stdout (frame, time, "
                             "confidence, lost, joints3d mm, joints2d px, angles rad; "
                             "docs/formats.md), the summary on stderr (always on with --device)")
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
                        help=f"comma-separated subset of {','.join(CUE_NAMES)}, or none (default "
                             f"{_cue_list(_DEFAULTS.cue_names)}, with the detector or "
                             f"--keypoints {_cue_list(_DETECTOR.cue_names)}; "
                             f"{','.join(PAPER_CUES)} is the "
                             "paper's system)")
    parser.add_argument("--refine-frames", type=int, default=None,
                        help="frames of shape refinement, Sec. 6 "
                             f"(default {_DEFAULTS.refine.frames}; with the detector or "
                             f"--keypoints {_DETECTOR.refine.frames}, as its cues do not inform "
                             "the shape; 0 for none)")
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
    parser.add_argument("--smooth", type=float, default=None, metavar="FRAMES",
                        help="smooth the poses over time, a Gaussian window of this standard "
                             "deviation in frames; 0: the tracker's own, frame by frame "
                             f"(default {DEFAULT_SMOOTH:g}; with --device 0, no lag)")
    parser.add_argument("--max-frames", type=whole_number(1), default=None,
                        help="track at most this many frames")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate of the input, for the dynamics' time step and the "
                        "overlay video (default: the video's, else 30)")
    parser.add_argument("--overlay", action=argparse.BooleanOptionalAction, default=True,
                        help="write OUT/overlay.mp4, drawn and encoded in its own thread "
                             "(default on; --no-overlay: poses.json alone)")
    parser.add_argument("--png", action="store_true", help="also write overlay PNGs")
    parser.add_argument("--export", type=_exports, default=(), metavar="FORMATS",
                        help="also write DIR/poses.bvh, poses.csv, poses.table.json for each "
                             "of the comma-separated bvh,csv,json (handtrack export; needs the "
                             "'export' extra)")
    parser.add_argument("--rerun", default=None, metavar="FILE.rrd",
                        help="also record the video, the wire frame, the 3D model and the "
                             "per-frame scalars for the rerun viewer (`rerun FILE.rrd`; needs "
                             "the rerun extra)")
    parser.add_argument("--force", action="store_true", help="overwrite earlier outputs in OUT")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _lost_summary(poses) -> str:
    """How many frames were lost, and where (frame ranges)."""
    lost = poses.index[poses.lost] if poses.lost is not None else np.zeros(0, int)
    if not len(lost):
        return "lost frames: none"
    spans = runs_text(frame_runs(lost), most=8)
    return f"lost frames: {len(lost)} of {len(poses)} ({spans}; flagged in poses.json)"


@contextlib.contextmanager
def _stop_on_signals():
    """SIGINT and SIGTERM ask the run to stop after its frame (``stop()``).

    A second signal interrupts at once (the outputs are still written). Outside the main
    thread (a batch worker's task thread), where Python cannot take signals, the run is
    not stopped by them: the worker's process is its engine's to stop.
    """
    asked = {"stop": False}
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return

    def handler(signum, frame):
        if asked["stop"]:
            raise KeyboardInterrupt
        asked["stop"] = True

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: asked["stop"]
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _exports(text: str) -> tuple[str, ...]:
    """``"bvh,csv"`` -> ``("bvh", "csv")``, each one of ``handtrack export``'s formats."""
    names = tuple(dict.fromkeys(f.strip() for f in text.split(",") if f.strip()))
    if not names or any(f not in EXPORT_SUFFIXES for f in names):
        raise argparse.ArgumentTypeError(f"{text!r}: give formats of {','.join(EXPORT_SUFFIXES)}")
    return names


def _check_out(out: Path, args, outputs: tuple[str, ...]) -> None:
    """Refuse an output folder in the input folder, a file in the way, or an earlier run."""
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    if args.input is not None and Path(args.input).is_dir():
        inside = Path(args.input).resolve()
        if out.resolve() == inside or inside in out.resolve().parents:
            raise InputError("--out", f"{out} is inside the input folder {args.input}; "
                             "give a folder outside it")
    for name in outputs:
        target = out / name
        if target.exists() and not args.force:
            raise InputError(target, "exists; use --force to overwrite")
        if name != "overlay" and target.is_dir():
            raise InputError(target, "is a folder, not a file to overwrite")


def run(args: argparse.Namespace) -> int:
    """Track, write DIR/poses.json and DIR/overlay.mp4, print a summary.

    With ``--device`` (or ``--jsonl``) one JSON line a frame goes to stdout and the
    summary to stderr. SIGINT or SIGTERM stops the run after its frame: the outputs of
    the frames done are written, ``poses.json`` marked incomplete, exit status 130.
    """
    if (args.input is None) == (args.device is None):
        raise InputError("--device", "give either INPUT (a video or a folder) or --device N")
    name = Path(args.input).stem if args.input is not None else \
        f"device{args.device}" if str(args.device).isdigit() else Path(args.device).stem
    out = Path(args.out) if args.out is not None else Path("out") / name
    exports = tuple(f"poses{EXPORT_SUFFIXES[fmt]}" for fmt in args.export)
    outputs = ("poses.json",) + exports + (("overlay.mp4",) if args.overlay else ()) + \
        (("overlay",) if args.png and args.overlay else ())
    _check_out(out, args, outputs)
    if args.export:
        check_installed(args.export)  # before the tracking, not after it
    if args.rerun is not None:
        require_rerun()
        if Path(args.rerun).exists() and not args.force:
            raise InputError(args.rerun, "exists; use --force to overwrite")
    if args.png and not args.overlay:
        raise InputError("--png", "writes the overlay's frames; it cannot go with --no-overlay")
    if args.fps is not None and not (math.isfinite(args.fps) and 1.0 <= args.fps <= 1000.0):
        raise InputError("--fps", f"must be a frame rate in [1, 1000], got {args.fps}")
    if args.smooth is not None and not (math.isfinite(args.smooth)
                                        and 0.0 <= args.smooth <= MAX_SMOOTH):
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
    detecting = args.detector != "off" or args.keypoints is not None
    config = tracker_config(args, base_config(detecting))
    if not config.cues and not detecting:
        raise InputError("--cues", "none needs the detector or --keypoints: with neither, "
                         "no cue sees the hand")
    source = open_frames(args.input) if args.input is not None else open_device(args.device)
    jsonl = args.jsonl or source.kind == "device"
    info = sys.stderr if jsonl else sys.stdout
    pkg_log = logging.getLogger("handtrack")
    level = pkg_log.level
    if args.quiet:  # errors only: Python's last-resort handler would print the warnings
        pkg_log.setLevel(logging.ERROR)
    else:
        logging.basicConfig(level=logging.WARNING, format="%(message)s")
    total = len(source) if source.kind == "folder" else None
    if args.max_frames is not None and total is not None:
        total = min(total, args.max_frames)
    update, close = (None, lambda: None) if args.quiet else stderr_progress(total)
    sinks = overlay_sinks(out / "overlay.mp4" if args.overlay else None,
                          (out / "overlay") if args.png else None)
    if jsonl:
        sinks.append(JsonLinesSink)
    if args.rerun is not None:
        sinks.append(threaded(partial(RerunRecorder, args.rerun), name="handtrack-rerun"))
    try:
        with _stop_on_signals() as stop:
            result = track_run(
                source, args.camera, init=args.init, keypoints=args.keypoints,
                handedness=args.handedness, mirrored=args.mirrored, config=config,
                detector=None if args.detector == "off" else args.detector, fov=args.fov,
                poses=out / "poses.json", sinks=sinks, max_frames=args.max_frames,
                progress=update, stop=stop, smooth=args.smooth, fps=args.fps,
                sources={"camera": args.camera or "--fov", "init": args.init or args.keypoints,
                         "frames": args.input or f"--device {args.device}",
                         "keypoints": args.keypoints},
            )
    finally:
        close()
        pkg_log.setLevel(level)
    for fmt, name in zip(args.export, exports, strict=True):  # beside poses.json, now written
        write_export(fmt, out / name, result.poses, camera_rotation=result.camera.R)
    if not args.quiet:
        _summary(result, args, config, out, info)
    if result.incomplete:
        sys.stderr.write(f"handtrack track: interrupted after {len(result.results)} frames; "
                         f"wrote them to {out / 'poses.json'} (marked incomplete)\n")
        return 130
    return 0


def _summary(result, args, config, out: Path, info) -> None:
    """The run's summary lines on ``info``."""
    def say(line: str) -> None:
        info.write(line + "\n")

    shape = result.poses.shape
    stages = ", ".join(f"{k} {v:.1f}" for k, v in result.stage_ms.items())
    hand = result.poses.handedness
    where_from = args.input if args.input is not None else f"--device {args.device}"
    say(f"tracked {len(result.results)} frames of {where_from} ({hand} hand, from "
        f"frame {result.poses.index[0]})")
    where = "the clicks" if args.init is not None else "the detected landmarks"
    say(f"initial fit: {result.init_rms_px:.2f} px rms over {where}; {result.init_shape}")
    say(_lost_summary(result.poses))
    skipped = result.poses.skipped
    if len(skipped):
        listed = ", ".join(map(str, skipped[:10])) + (" ..." if len(skipped) > 10 else "")
        say(f"skipped frames: {len(skipped)} that could not be decoded ({listed}; listed in "
            "poses.json)")
    if result.ended_early:
        say(result.ended_early)
    say(f"speed: {result.fps:.1f} fps after the initial fit (ms per frame on the tracking "
        f"thread: {stages})")
    for sink in result.sinks:
        if isinstance(sink, OverlaySink) and sink.frames:
            say(f"overlay: drawn and encoded in its own thread, {sink.busy_ms / sink.frames:.1f}"
                " ms of CPU a frame (--no-overlay: none)")
        elif isinstance(sink, ThreadedSink) and isinstance(sink.sink, RerunRecorder) \
                and sink.frames:
            say(f"rerun: recorded in its own thread, {sink.busy_ms / sink.frames:.1f} ms of CPU"
                " a frame")
    refined = min(config.refine.frames, len(result.results) - 1)
    length = hand_length(HandModel.default(hand), shape)
    given = config.refine.hand_length_mm is not None
    size = "given" if given else "from the average hand's size"
    how = f"after {refined} frames of refinement" if refined else "not refined (--refine-frames 0)"
    say(f"shape: scale factors {shape.min():.3f} .. {shape.max():.3f} "
        f"(mean {shape.mean():.3f}) {how}; hand length {length:.1f} mm ({size})")
    smooth = args.smooth if args.smooth is not None else DEFAULT_SMOOTH * (args.input is not None)
    if smooth > 0:
        unit = "frame" if smooth == 1 else "frames"
        say(f"poses smoothed over time: a Gaussian window, sigma {smooth:g} {unit} "
            "(--smooth 0: the tracker's own)")
    wrote = [out / "poses.json"] + [out / f"poses{EXPORT_SUFFIXES[f]}" for f in args.export] + \
        ([out / "overlay.mp4"] if args.overlay else [])
    say(f"wrote {', '.join(map(str, wrote[:-1]))} and {wrote[-1]}" if len(wrote) > 1
        else f"wrote {wrote[0]}")
    if args.rerun is not None:
        say(f"wrote {args.rerun} (open it with: rerun {args.rerun})")
