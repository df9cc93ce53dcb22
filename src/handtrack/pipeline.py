"""Track a whole sequence from files: what ``handtrack track``, the demo and the benchmark run.

Reads the frames (a video or a folder of images), the camera and the user's clicks, runs
:class:`handtrack.Tracker` over them, smooths the poses over time
(:mod:`handtrack.smoothing`, a few frames behind the tracker), draws the projected
wireframe over every frame as it goes (Fig. 3-4) and returns the poses in the
``poses.json`` format.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .camera import Camera
from .errors import InputError
from .fit import FitError
from .io import (
    FrameSource,
    InitKeypoints,
    KeypointDetections,
    PoseSequence,
    open_frames,
    write_poses,
)
from .live import LiveDetections, first_hand
from .model import HandModel
from .overlay import OverlayWriter, draw_wireframe
from .smoothing import LagSmoother
from .tracking import FrameResult, Tracker, TrackerConfig

log = logging.getLogger("handtrack.pipeline")

#: Standard deviation of the temporal smoothing window, frames (``--smooth``). On the
#: synthetic suite (20 sequences, the true motion's jitter 0.25 mm/frame^2) 0 / 0.7 / 1 /
#: 1.5 / 2 frames give a jitter of 1.09 / 0.65 / 0.52 / 0.42 / 0.36 mm/frame^2, MPJPE
#: 11.22 / 11.22 / 11.22 / 11.23 / 11.24 mm and 2D error 2.62 / 2.62 / 2.62 / 2.66 / 2.71
#: px: past one frame the window starts to round off the motion itself. On the 12 TI1K
#: clips (10 fps) one frame moved the fingertip medians 57.8 / 74.3 -> 56.9 / 73.6 px, and
#: with ``--keypoints`` 12.2 / 8.5 px both ways.
DEFAULT_SMOOTH = 1.0
#: The largest ``--smooth`` taken, frames.
MAX_SMOOTH = 10.0

__all__ = ["TrackRun", "check_inputs", "stderr_progress", "track_sequence"]


@dataclass
class TrackRun:
    """The outcome of :func:`track_sequence`.

    Attributes
    ----------
    results : list of FrameResult
        One per tracked frame, the initial one first; their ``q``, ``joints3d`` and
        ``joints2d`` are the smoothed ones (``smooth``), the rest the tracker's.
    poses : PoseSequence
        The ``poses.json`` content: per-frame ``q``, ``joints3d`` (camera frame, with the
        shape in use at that frame) and ``joints2d``; ``shape`` is the final (refined) one.
    init_rms_px : float
        Reprojection error of the initial fit.
    init_shape : str
        Where the starting proportions came from (:attr:`Tracker.init_shape_source`).
    seconds : float
        Wall time of tracking (reading and overlay drawing included), the initial fit
        excluded.
    stage_ms : dict
        Mean milliseconds per frame of each stage after the first: ``render``, ``cues``,
        ``solve``, ``refine`` (the tracker's) and ``io+overlay`` (reading, drawing and
        writing, the rest of the frame's wall time).
    """

    results: list
    poses: PoseSequence
    init_rms_px: float
    seconds: float
    stage_ms: dict = field(default_factory=dict)
    init_shape: str = ""

    @property
    def fps(self) -> float:
        """Frames tracked per second after the initial fit."""
        n = len(self.results) - 1
        return n / self.seconds if self.seconds > 0 and n > 0 else float("nan")


def check_inputs(frames: FrameSource, camera: Camera, init: InitKeypoints, sources: dict,
                 detections: KeypointDetections | None = None) -> None:
    """Refuse inputs that disagree with each other, naming the file at fault."""
    if detections is not None and detections.image_size not in (None, (camera.width,
                                                                       camera.height)):
        w, h = detections.image_size
        raise InputError(sources.get("keypoints", "keypoints.json"),
                         f"image_size is {w}x{h}, the camera's {camera.width}x{camera.height}")
    if (frames.width, frames.height) != (camera.width, camera.height):
        raise InputError(
            sources.get("camera"),
            f"is for {camera.width}x{camera.height} images, the frames are "
            f"{frames.width}x{frames.height}",
        )
    if frames.kind == "folder" and init.frame >= len(frames):
        problem = f"frame {init.frame} is past the last of {len(frames)} frames"
        raise InputError(sources.get("init"), problem)
    if detections is not None and detections.handedness not in (None, init.handedness):
        # not refused: the detector's label may be the wrong one (a mirrored-selfie label)
        log.warning("%s: the detections are labelled a %s hand, %s says %s; tracking a %s "
                    "hand", sources.get("keypoints", "keypoints.json"), detections.handedness,
                    sources.get("init", "init.json"), init.handedness, init.handedness)


def _with_pose(tracker: Tracker, r: FrameResult, q: np.ndarray) -> FrameResult:
    """``r`` with the pose ``q`` and its joints (the shape that frame was tracked with)."""
    xc, uv = tracker.keypoints(q, r.shape)
    return replace(r, q=np.array(q, float), joints3d=xc, joints2d=uv)


def _poses(model: HandModel, results: list[FrameResult], shape: np.ndarray) -> PoseSequence:
    return PoseSequence(
        index=np.array([r.index for r in results], int),
        q=np.stack([r.q for r in results]),
        joints3d=np.stack([r.joints3d for r in results]),
        joints2d=np.stack([r.joints2d for r in results]),
        handedness=model.handedness,
        shape=np.asarray(shape, float),
        dof_limits=model.limits_full,
        confidence=np.array([r.confidence for r in results], float),
        lost=np.array([r.lost for r in results], bool),
    )


def track_sequence(
    frames: str | Path | FrameSource,
    camera: Camera,
    init: InitKeypoints | None,
    config: TrackerConfig | None = None,
    *,
    poses: str | Path | None = None,
    overlay: str | Path | None = None,
    overlay_png: str | Path | None = None,
    max_frames: int | None = None,
    progress: Callable[[int, float], None] | None = None,
    sources: dict | None = None,
    detections: KeypointDetections | None = None,
    smooth: float = DEFAULT_SMOOTH,
    fps: float | None = None,
    detector=None,
) -> TrackRun:
    """Track the hand through a sequence.

    Parameters
    ----------
    frames : path or FrameSource
        A video file or a folder of images.
    camera : Camera
    init : InitKeypoints or None
        The user's 21 joint locations, handedness and the frame they were given on; None
        with a ``detector``: the start is the first frame it finds a hand in.
    config : TrackerConfig, optional
    poses : path, optional
        Write the ``poses.json`` here (before the overlay is committed, so that a run
        leaves either both outputs or neither).
    overlay : path, optional
        Write the wireframe over each frame to this mp4 (as it tracks).
    overlay_png : path, optional
        Also write the overlay frames as PNGs into this folder.
    max_frames : int, optional
        Track at most this many frames (the initial one included).
    progress : callable, optional
        ``progress(frames_done, fps)`` after each frame.
    sources : dict, optional
        File names for error messages: ``{"camera": ..., "init": ..., "frames": ...,
        "keypoints": ...}``.
    detections : KeypointDetections, optional
        Per-frame keypoints of a detector (``keypoints.json``), an extra cue in the frames
        they cover.
    smooth : float
        Smooth the poses over time with a Gaussian window of this standard deviation,
        frames (:mod:`handtrack.smoothing`); 0 keeps the tracker's causal poses. The
        poses written, returned and drawn are the smoothed ones, each frame drawn
        ``window_radius(smooth)`` frames after it was tracked.
    fps : float, optional
        The frame rate, for the dynamics' time step and the overlay video; default the
        video's, else 30.
    detector : handtrack.detect.Detector, optional
        Run this detector on every frame as the frames are read, its landmarks the
        detections (:class:`handtrack.live.LiveDetections`; ignored with ``detections``).
        After the start the landmark network reads each frame where the tracked model
        was in the last (the palm detector runs to start and after a loss).

    Returns
    -------
    TrackRun

    Raises
    ------
    InputError
        Unreadable frames, inputs that disagree, or clicks no hand fits.
    ValueError
        ``smooth`` outside 0 to :data:`MAX_SMOOTH`.
    """
    sources = sources or {}
    if not 0 <= smooth <= MAX_SMOOTH:
        raise ValueError(f"smooth must be 0 to {MAX_SMOOTH:g} frames, got {smooth}")
    src = frames if isinstance(frames, FrameSource) else open_frames(frames)
    live = None
    if detector is not None and detections is None:
        live = detections = LiveDetections(detector)
        if init is None:
            init = first_hand(detector, src, max_frames)
            if init is None:
                raise InputError(sources.get("frames", src.path),
                                 "the detector found no hand in any frame")
    if init is None:
        raise ValueError("init is required without a detector")
    check_inputs(src, camera, init, sources, detections)
    model = HandModel.default(init.handedness)
    fps = fps or src.fps or 30.0
    tracker = Tracker(model, camera, config, fps=fps)
    results: list[FrameResult] = []
    totals: dict[str, float] = {}
    t_start = None
    writer = OverlayWriter(overlay, fps, overlay_png) if overlay else None
    try:
        last: dict = {}

        def keep_last():
            for index, image in (src if live is None else live.read(src)):
                last["image"] = image
                yield index, image

        stream = tracker.track(keep_last(), init.keypoints2d, start=init.frame,
                               max_frames=max_frames, detections=detections)
        smoother = LagSmoother(smooth, tracker.model.dof_limits)

        def give_out(ready):
            for (r, image), q in ready:
                r = _with_pose(tracker, r, q) if smooth > 0 else r
                results.append(r)
                if writer is not None:
                    writer.write(draw_wireframe(image, tracker.model, r.q, camera, r.shape,
                                                text=f"frame {r.index}"), r.index)

        t_io = time.perf_counter()
        n_tracked = 0
        while True:
            try:
                r = next(stream)
            except StopIteration:
                break
            except FitError as err:
                raise InputError(sources.get("init", "init.json"), str(err)) from None
            n_tracked += 1
            if live is not None:  # the next crop where the model is, unless it is lost
                live.guide(None if r.lost else r.joints2d)
            first = t_start is None
            if not first:
                for k, v in r.timings.items():
                    totals[k] = totals.get(k, 0.0) + v
            give_out(smoother.push((r, last["image"] if writer is not None else None), r.q,
                                   r.restarted))
            t_now = time.perf_counter()
            if first:
                t_start = t_now  # the clock starts after the initial fit and its frame
            else:
                rest = 1e3 * (t_now - t_io) - sum(r.timings.values())
                totals["io+overlay"] = totals.get("io+overlay", 0.0) + rest
            t_io = t_now
            if progress is not None and t_start is not None:
                n = n_tracked - 1
                dt = t_now - t_start
                progress(n_tracked, n / dt if dt > 0 and n else 0.0)
        give_out(smoother.flush())
        if not results:
            raise InputError(sources.get("frames", src.path), f"no frame at or after {init.frame}")
        seconds = time.perf_counter() - t_start
        sequence = replace(_poses(model, results, tracker.shape), fps=fps)
        if poses is not None:
            write_poses(poses, sequence)
    except BaseException:
        if writer is not None:
            writer.close(ok=False)
        raise
    if writer is not None:
        writer.close(ok=True)
    n = max(len(results) - 1, 1)
    stage_ms = {k: v / n for k, v in totals.items()}
    init_rms = results[0].residual_px.get("init", float("nan"))
    return TrackRun(results, sequence, init_rms, seconds, stage_ms, tracker.init_shape_source)


def stderr_progress(total: int | None):
    """A tqdm progress bar with the running fps on stderr (only on an interactive terminal)."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="frame", file=sys.stderr, dynamic_ncols=True, leave=False)

    def update(done: int, fps: float) -> None:
        bar.n = done
        bar.set_postfix_str(f"{fps:5.1f} fps", refresh=False)
        bar.refresh()

    return update, bar.close
