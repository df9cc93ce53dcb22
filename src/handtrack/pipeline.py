"""Track a whole sequence from files: what ``handtrack track``, the demo and the benchmark run.

Reads the frames (a video, a folder of images, a live stream), the camera and the user's
clicks, runs :class:`handtrack.Tracker` over them, smooths the poses over time
(:mod:`handtrack.smoothing`, a few frames behind the tracker), hands every smoothed frame
to the run's sinks as it goes (:mod:`handtrack.sinks`: the projected wireframe over the
frame, Fig. 3-4, drawn in its own thread; JSON lines) and returns the poses in the
``poses.json`` format. A run stopped by ``stop()`` or Ctrl-C writes the frames done,
marked incomplete.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from itertools import chain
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
    prefetched,
    write_poses,
)
from .live import LiveDetections, first_hand
from .model import HandModel
from .sinks import OverlaySink, SinkFactory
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

__all__ = ["Setup", "StreamEnd", "TrackRun", "check_inputs", "given_out", "overlay_sinks",
           "prepare", "stderr_progress", "track_sequence"]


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
        Mean milliseconds per frame of the tracking thread's stages after the first:
        ``render``, ``cues``, ``solve``, ``refine`` (the tracker's), ``output`` (handing
        the frame to the sinks; the overlay's drawing and encoding run in its own thread,
        :attr:`OverlaySink.busy_ms`) and ``io`` (reading and decoding, the detector's
        reading, smoothing: the rest of the frame's wall time).
    sinks : list
        The run's sinks, closed.
    ended_early : str or None
        Why a video stopped before its header's frame count (``FrameSource.ended_early``).
    camera : Camera or None
        The camera the run tracked with (``camera.json``'s or the ``--fov`` pinhole).
    """

    results: list
    poses: PoseSequence
    init_rms_px: float
    seconds: float
    stage_ms: dict = field(default_factory=dict)
    init_shape: str = ""
    sinks: list = field(default_factory=list)
    ended_early: str | None = None
    camera: Camera | None = None

    @property
    def incomplete(self) -> bool:
        """The run was stopped before the end of its input."""
        return self.poses.incomplete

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


def overlay_sinks(overlay: str | Path | None, png: str | Path | None = None) -> list:
    """The sink factories of an overlay video (and PNG folder): none without ``overlay``."""
    return [] if overlay is None else [partial(OverlaySink, overlay, png_dir=png)]


def track_sequence(
    frames: str | Path | FrameSource,
    camera: Camera,
    init: InitKeypoints | None,
    config: TrackerConfig | None = None,
    *,
    poses: str | Path | None = None,
    overlay: str | Path | None = None,
    overlay_png: str | Path | None = None,
    sinks: Sequence[SinkFactory] = (),
    max_frames: int | None = None,
    progress: Callable[[int, float], None] | None = None,
    sources: dict | None = None,
    detections: KeypointDetections | None = None,
    smooth: float = DEFAULT_SMOOTH,
    fps: float | None = None,
    detector=None,
    stop: Callable[[], bool] | None = None,
) -> TrackRun:
    """Track the hand through a sequence.

    Parameters
    ----------
    frames : path or FrameSource
        A video file or a folder of images (or any :class:`~handtrack.io.FrameSource`:
        a live stream, images). Frames it cannot decode are skipped and listed.
    camera : Camera
    init : InitKeypoints or None
        The user's 21 joint locations, handedness and the frame they were given on; None
        with a ``detector``: the start is the first frame it finds a hand in.
    config : TrackerConfig, optional
    poses : path, optional
        Write the ``poses.json`` here, atomically, before the sinks are closed (so that a
        run leaves either every output or none).
    overlay : path, optional
        Write the wireframe over each frame to this mp4: shorthand for the sink
        ``partial(OverlaySink, overlay, png_dir=overlay_png)`` (:mod:`handtrack.sinks`).
    overlay_png : path, optional
        Also write the overlay frames as PNGs into this folder.
    sinks : sequence of callables
        More per-frame outputs: factories ``factory(model, camera, *, fps) -> sink``
        called once the hand is known; each sink gets ``write(image, result)`` for every
        written frame (the smoothed :class:`FrameResult`, in order) and ``close(ok)`` at
        the end (:mod:`handtrack.sinks`).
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
        poses written, returned and given to the sinks are the smoothed ones, each frame
        given out ``window_radius(smooth)`` frames after it was tracked.
    fps : float, optional
        The frame rate, for the dynamics' time step and the overlay video; default the
        video's, else 30.
    detector : handtrack.detect.Detector, optional
        Run this detector on every frame as the frames are read, its landmarks the
        detections (:class:`handtrack.live.LiveDetections`; ignored with ``detections``).
        After the start the landmark network reads each frame where the tracked model
        was in the last (the palm detector runs to start and after a loss). The frames
        are read once, so a live stream works.
    stop : callable, optional
        ``stop()`` is asked before each frame; True ends the run there, as at the end of
        the input, with the result marked ``incomplete`` (what ``handtrack track`` does
        on SIGINT and SIGTERM). A ``KeyboardInterrupt`` during the run is handled the
        same way, the outputs written, and then raised again.

    Returns
    -------
    TrackRun

    Raises
    ------
    InputError
        Unreadable frames, inputs that disagree, or clicks no hand fits.
    ValueError
        ``smooth`` outside 0 to :data:`MAX_SMOOTH`.
    KeyboardInterrupt
        After the outputs of the frames done were written (none before the first).
    """
    sources = sources or {}
    if not 0 <= smooth <= MAX_SMOOTH:
        raise ValueError(f"smooth must be 0 to {MAX_SMOOTH:g} frames, got {smooth}")
    setup = prepare(frames, camera, init, config, sources=sources, detections=detections,
                    detector=detector, max_frames=max_frames, fps=fps, stop=stop)
    tracker = setup.tracker
    outs = []
    try:
        for make in [*overlay_sinks(overlay, overlay_png), *sinks]:
            outs.append(make(tracker.model, camera, fps=tracker.fps))
    except BaseException:
        for sink in outs:  # the ones made already: their threads and temporary files
            sink.close(ok=False)
        raise
    results: list[FrameResult] = []
    out_ms = 0.0
    halt = {"now": False}  # a KeyboardInterrupt in a sink: the stream ends at its next frame
    interrupted: BaseException | None = None
    try:
        stream = given_out(setup, smooth=smooth, progress=progress, keep_images=bool(outs),
                           stop=lambda: halt["now"] or setup.stop())
        while True:
            try:
                image, r = next(stream)
            except StopIteration as done:
                end = done.value
                break
            except KeyboardInterrupt as err:  # in a sink: the stream still holds frames
                interrupted, halt["now"] = err, True
                continue
            results.append(r)
            t0 = time.perf_counter()
            try:
                for sink in outs:
                    sink.write(image, r)
            except KeyboardInterrupt as err:
                interrupted, halt["now"] = err, True
            out_ms += 1e3 * (time.perf_counter() - t0)
        interrupted = interrupted or end.interrupted
        incomplete = interrupted is not None or end.stopped
        if not results:
            if incomplete:
                raise KeyboardInterrupt
            raise InputError(sources.get("frames", setup.source.path),
                             f"no frame at or after {setup.init.frame}")
        first, last = results[0].index, results[-1].index
        skipped = np.array([i for i in setup.source.skipped if first < i < last], int)
        sequence = replace(_poses(tracker.model, results, tracker.shape),
                           incomplete=incomplete, skipped=skipped, fps=tracker.fps)
        if poses is not None:
            write_poses(poses, sequence)
    except BaseException:
        for sink in outs:
            sink.close(ok=False)
        raise
    for sink in outs:
        sink.close(ok=True)
    n = max(end.tracked - 1, 1)
    stage_ms = {k: v / n for k, v in end.totals.items()}
    if results[1:]:  # this thread's wall time beside the tracker's stages
        stage_ms["output"] = out_ms / n
        stage_ms["io"] = stage_ms.pop("rest") - stage_ms["output"]
    else:
        stage_ms.pop("rest", None)
    init_rms = results[0].residual_px.get("init", float("nan"))
    run = TrackRun(results, sequence, init_rms, end.seconds, stage_ms, tracker.init_shape_source,
                   sinks=outs, ended_early=setup.source.ended_early, camera=camera)
    if interrupted is not None:
        raise interrupted
    return run


@dataclass(frozen=True)
class Setup:
    """A run ready to track (:func:`prepare`): its frames, start, tracker and detections.

    Attributes
    ----------
    source : FrameSource
    reader : iterator of (index, image)
        The frames from the start on (the detector's start frame read once).
    init : InitKeypoints
        The start: the user's clicks or the detector's landmarks.
    tracker : Tracker
    detections : KeypointDetections or LiveDetections or None
    live : LiveDetections or None
        The detector run on each frame as it is read.
    max_frames : int or None
    sources : dict
    stop : callable
    """

    source: FrameSource
    reader: Iterator
    init: InitKeypoints
    tracker: Tracker
    detections: object
    live: LiveDetections | None
    max_frames: int | None
    sources: dict
    stop: Callable[[], bool]


def prepare(frames: str | Path | FrameSource, camera: Camera, init: InitKeypoints | None,
            config: TrackerConfig | None = None, *, sources: dict | None = None,
            detections: KeypointDetections | None = None, detector=None,
            max_frames: int | None = None, fps: float | None = None,
            stop: Callable[[], bool] | None = None) -> Setup:
    """Open the frames, find the start and make the tracker.

    The start is the clicks, or the detector's first hand; the arguments are
    :func:`track_sequence`'s.

    Raises
    ------
    InputError
        Unreadable frames, inputs that disagree, or no hand found by the detector.
    KeyboardInterrupt
        ``stop()`` turned true before the start was found.
    """
    sources = sources or {}
    stop = stop or (lambda: False)
    src = frames if isinstance(frames, FrameSource) else open_frames(frames)
    reader = prefetched(iter(src))
    live = None
    if detector is not None and detections is None:
        live = detections = LiveDetections(detector)
        if init is None:  # the start frame is read once, so that a live stream works
            init, reader = _detector_start(detector, reader, max_frames, stop)
            if init is None:
                if stop():
                    raise KeyboardInterrupt
                raise InputError(sources.get("frames", src.path),
                                 "the detector found no hand in any frame")
    if init is None:
        raise ValueError("init is required without a detector")
    if config is not None and not config.cues and detections is None:
        raise ValueError("with no image cue the tracker needs a detector's landmarks "
                         "(a detector or per-frame keypoints)")
    check_inputs(src, camera, init, sources, detections)
    tracker = Tracker(HandModel.default(init.handedness), camera, config,
                      fps=fps or src.fps or 30.0)
    return Setup(src, reader, init, tracker, detections, live, max_frames, sources, stop)


@dataclass(frozen=True)
class StreamEnd:
    """What :func:`given_out` returns when its stream ends.

    Attributes
    ----------
    tracked : int
        Frames tracked (the initial one included).
    seconds : float
        Wall time after the initial fit's frame.
    totals : dict
        Summed ms of the tracker's stages after the first frame, and ``rest``: the rest of
        those frames' wall time on this thread (reading, smoothing, the consumer's work).
    stopped : bool
        ``stop()`` ended the stream before its input did.
    interrupted : KeyboardInterrupt or None
        A Ctrl-C caught while tracking (the frames held were given out after it).
    """

    tracked: int
    seconds: float
    totals: dict
    stopped: bool
    interrupted: BaseException | None


def given_out(setup: Setup, *, smooth: float = DEFAULT_SMOOTH,
              progress: Callable[[int, float], None] | None = None, keep_images: bool = True,
              stop: Callable[[], bool] | None = None,
              ) -> Generator[tuple[np.ndarray | None, FrameResult], None, StreamEnd]:
    """Track the frames of ``setup`` and yield each written frame as it is ready.

    Yields ``(image, result)``: the frame (None without ``keep_images``) and its
    :class:`FrameResult` with the smoothed pose, ``window_radius(smooth)`` frames after
    it was tracked, in order. ``stop()`` (default ``setup.stop``) is asked before each
    frame; a ``KeyboardInterrupt`` while tracking ends the stream too; either way the
    frames the smoother holds are given out before it returns its :class:`StreamEnd`.
    """
    if not 0 <= smooth <= MAX_SMOOTH:
        raise ValueError(f"smooth must be 0 to {MAX_SMOOTH:g} frames, got {smooth}")
    stop = stop or setup.stop
    tracker, live, last = setup.tracker, setup.live, {}

    def keep_last():
        for index, image in (setup.reader if live is None else live.read(setup.reader)):
            last["image"] = image
            yield index, image

    stream = tracker.track(keep_last(), setup.init.keypoints2d, start=setup.init.frame,
                           max_frames=setup.max_frames, detections=setup.detections)
    smoother = LagSmoother(smooth, tracker.model.dof_limits)

    def ready(pairs):
        for (r, image), q in pairs:
            yield image, (_with_pose(tracker, r, q) if smooth > 0 else r)

    totals: dict[str, float] = {}
    t_start, n_tracked, interrupted, stopped = None, 0, None, False
    t_io = time.perf_counter()
    try:
        while not (stopped := stop()):
            try:
                r = next(stream)
            except StopIteration:
                break
            except FitError as err:
                raise InputError(setup.sources.get("init", "init.json"), str(err)) from None
            n_tracked += 1
            if live is not None:  # the next crop where the model is, unless it is lost
                live.guide(None if r.lost else r.joints2d)
            first = t_start is None
            if not first:
                for k, v in r.timings.items():
                    totals[k] = totals.get(k, 0.0) + v
            yield from ready(smoother.push((r, last["image"] if keep_images else None), r.q,
                                           r.restarted))
            t_now = time.perf_counter()
            if first:
                t_start = t_now  # the clock starts after the initial fit and its frame
            else:
                rest = 1e3 * (t_now - t_io) - sum(r.timings.values())
                totals["rest"] = totals.get("rest", 0.0) + rest
            t_io = t_now
            if progress is not None:
                n = n_tracked - 1
                dt = t_now - t_start
                progress(n_tracked, n / dt if dt > 0 and n else 0.0)
    except KeyboardInterrupt as err:
        interrupted = err
    stream.close()
    yield from ready(smoother.flush())
    seconds = time.perf_counter() - t_start if t_start is not None else 0.0
    return StreamEnd(n_tracked, seconds, totals, stopped, interrupted)


def _detector_start(detector, reader: Iterator, max_frames: int | None,
                    stop: Callable[[], bool]) -> tuple[InitKeypoints | None, Iterator]:
    """The detector's start (:func:`first_hand`) and the frames from the start frame on."""
    seen: dict = {}

    def remember():
        for item in reader:
            if stop():
                return
            seen["item"] = item
            yield item

    init = first_hand(detector, remember(), max_frames)
    return init, (chain([seen["item"]], reader) if init is not None else reader)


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
