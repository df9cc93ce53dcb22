"""Tracking from Python: :func:`track` a whole video, :func:`follow` a live stream.

The options are those of ``handtrack track``, as keywords, and this module holds their
shared defaults (:data:`DEFAULT_FOV`, :func:`base_config`, :func:`default_smooth`);
the command line maps its options onto the same call (:func:`track_run`).

Examples
--------
>>> poses = handtrack.track("video.mp4")                        # doctest: +SKIP
>>> poses.joints3d.shape                                         # doctest: +SKIP
(120, 21, 3)
>>> for r in handtrack.follow(0):        # camera 0, Ctrl-C ends  # doctest: +SKIP
...     print(r.index, r.joints3d[8])    # index fingertip, mm, camera frame
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from .camera import Camera
from .detect import Detector
from .errors import InputError
from .io import (
    FrameSource,
    InitKeypoints,
    KeypointDetections,
    PoseSequence,
    open_device,
    open_frames,
    read_camera,
    read_init,
    read_keypoints,
)
from .pipeline import DEFAULT_SMOOTH, TrackRun, given_out, prepare, track_sequence
from .sinks import SinkFactory
from .tracking import FrameResult, TrackerConfig

__all__ = ["DEFAULT_FOV", "base_config", "default_smooth", "follow", "open_source", "track",
           "track_run"]

#: The horizontal field of view taken without a camera, degrees (a phone's or a webcam's).
DEFAULT_FOV = 60.0
#: The detectors ``detector=`` names: MediaPipe Hands' ``model_complexity`` 1 and 0.
DETECTORS = ("full", "lite")


def base_config(detecting: bool) -> TrackerConfig:
    """The tracker's defaults: with a detector's landmarks in every frame, or the image cues'."""
    return TrackerConfig() if detecting else TrackerConfig.for_strategy("image")


def default_smooth(source: FrameSource) -> float:
    """The temporal smoothing of a source: none for a live stream (no lag), else the default."""
    return 0.0 if source.kind == "device" else DEFAULT_SMOOTH


def open_source(source) -> FrameSource:
    """A :class:`FrameSource` of a path (video or folder), a camera number or images.

    Parameters
    ----------
    source : str, Path, int, FrameSource or iterable of ndarray
        A video file or a folder of images; an ``int``: the camera of that number, read
        live; images (H, W, 3) uint8 BGR, read once.
    """
    if isinstance(source, FrameSource):
        return source
    if isinstance(source, (str, Path)):
        return open_frames(source)
    if isinstance(source, (int, np.integer)) and not isinstance(source, bool):
        return open_device(int(source))
    if isinstance(source, Iterable) and not isinstance(source, np.ndarray):
        return FrameSource.from_images(source)
    raise TypeError(f"source must be a path, a camera number or images, got {type(source)}")


def _start_from(keypoints: KeypointDetections, handedness: str | None,
                source) -> InitKeypoints:
    """The start from the first detected frame of a keypoints file (no clicks given)."""
    first = keypoints.first()
    if first is None:
        raise InputError(source, "no frame has keypoints to start from")
    hand = handedness or keypoints.handedness
    if hand is None:
        raise InputError(source, "gives no handedness: add --handedness right|left")
    return InitKeypoints(keypoints.at(first), hand, first)


def track_run(
    source,
    camera: Camera | str | Path | None = None,
    *,
    init: InitKeypoints | str | Path | None = None,
    detector: str | Detector | None = "full",
    mirrored: bool = False,
    keypoints: KeypointDetections | str | Path | None = None,
    handedness: str | None = None,
    config: TrackerConfig | None = None,
    hand_length: float | None = None,
    smooth: float | None = None,
    fov: float = DEFAULT_FOV,
    fps: float | None = None,
    max_frames: int | None = None,
    poses: str | Path | None = None,
    sinks: Sequence[SinkFactory] = (),
    progress: Callable[[int, float], None] | None = None,
    stop: Callable[[], bool] | None = None,
    sources: dict | None = None,
) -> TrackRun:
    """Track a hand through a source: :func:`track` with the whole run's record.

    Parameters
    ----------
    source : str, Path, int, FrameSource or iterable of ndarray
        As :func:`open_source`.
    camera : Camera or path, optional
        A ``camera.json`` or a Camera; default a pinhole of ``fov`` degrees, principal
        point at the image centre.
    init : InitKeypoints or path, optional
        The user's 21 clicks (``init.json``); default the detector's first hand (or the
        first frame of ``keypoints``).
    detector : {"full", "lite", None} or Detector
        The built-in detector (its landmarks a cue of every frame and the start); None
        (or ``"off"``): the image cues alone, which need ``init`` or ``keypoints``.
    mirrored : bool
        The video is mirrored (a selfie camera): the detector's handedness is swapped.
    keypoints : KeypointDetections or path, optional
        A ``keypoints.json`` of every frame instead of the built-in detector.
    handedness : {"right", "left"}, optional
        For a start from ``keypoints`` without ``init`` (default the file's label).
    config : TrackerConfig, optional
        Default :func:`base_config` (the detector's settings when it or ``keypoints``
        runs).
    hand_length : float, optional
        The hand's length, mm (``config.refine.hand_length_mm``).
    smooth : float, optional
        Temporal smoothing, frames (:func:`handtrack.pipeline.track_sequence`); default
        :func:`default_smooth`.
    fov : float
        Horizontal field of view without ``camera``, degrees.
    fps : float, optional
        Frame rate; default the video's, else 30.
    max_frames : int, optional
        Track at most this many frames.
    poses : path, optional
        Also write ``poses.json`` here.
    sinks, progress, stop, sources
        As :func:`handtrack.pipeline.track_sequence`.

    Returns
    -------
    TrackRun
    """
    src = open_source(source)
    camera = _camera(camera, src, fov)
    detecting, start, model = _resolve(detector, keypoints, init, handedness, mirrored, sources)
    config = config or base_config(detecting is not None or start["detections"] is not None)
    if hand_length is not None:
        config = replace(config, refine=replace(config.refine, hand_length_mm=hand_length))
    smooth = default_smooth(src) if smooth is None else smooth
    return track_sequence(src, camera, start["init"], config, poses=poses, sinks=sinks,
                          max_frames=max_frames, progress=progress, sources=sources,
                          detections=start["detections"], smooth=smooth, fps=fps,
                          detector=model, stop=stop)


def _resolve(detector, keypoints, init, handedness, mirrored, sources):
    """The detector (or None), the start and detections, the Detector to run (or None)."""
    detections = read_keypoints(keypoints) if isinstance(keypoints, (str, Path)) else keypoints
    if isinstance(init, (str, Path)):
        init = read_init(init)
    if init is None and detections is not None:
        init = _start_from(detections, handedness, (sources or {}).get("keypoints", keypoints))
    detecting = None if detector in (None, "off") else detector
    if detecting is not None and not isinstance(detecting, Detector) and \
            detecting not in DETECTORS:
        raise ValueError(f"detector must be one of {DETECTORS}, None or a Detector, "
                         f"got {detector!r}")
    if detecting is None and init is None:
        raise InputError("--init", "is required with --detector off (or give --keypoints)")
    model = None
    if detecting is not None and detections is None:
        model = detecting if isinstance(detecting, Detector) else \
            Detector.load(model=detecting, mirrored=mirrored)
    return detecting, {"init": init, "detections": detections}, model


def _camera(camera, src: FrameSource, fov: float) -> Camera:
    if isinstance(camera, Camera):
        return camera
    if camera is not None:
        return read_camera(camera)
    if not (math.isfinite(fov) and 20.0 <= fov <= 160.0):
        raise InputError("--fov", f"must be a field of view in [20, 160] degrees, got {fov}")
    return Camera.from_fov(src.width, src.height, fov)


def track(source, camera: Camera | str | Path | None = None, **options) -> PoseSequence:
    """Track a hand through a video, a folder of frames or images: the poses.

    Parameters
    ----------
    source : str, Path, int, FrameSource or iterable of ndarray
        A video file, a folder of images, a camera number or images (H, W, 3) uint8 BGR.
    camera : Camera or path, optional
        Default a pinhole of ``fov=60`` degrees.
    **options
        Keyword-only, those of :func:`track_run` (``detector="full"``, ``init=None``,
        ``smooth=1.0``, ``fov=60``, ``hand_length=None``, ``max_frames=None``,
        ``config=None``, ...), each ``handtrack track``'s option of that name.

    Returns
    -------
    PoseSequence
        What ``poses.json`` holds: ``q`` (F, 26), ``joints3d`` (F, 21, 3) mm camera
        frame, ``joints2d`` (F, 21, 2) px, ``confidence``, ``lost``, the refined shape.
    """
    return track_run(source, camera, **options).poses


def follow(source, camera: Camera | str | Path | None = None, *,
           init: InitKeypoints | str | Path | None = None,
           detector: str | Detector | None = "full", mirrored: bool = False,
           config: TrackerConfig | None = None, hand_length: float | None = None,
           smooth: float | None = None, fov: float = DEFAULT_FOV, fps: float | None = None,
           max_frames: int | None = None) -> Iterator[FrameResult]:
    """Track a live stream (or any source) and yield each frame's result as it is tracked.

    A generator: the loop is the caller's, and breaking out of it ends the stream; a
    Ctrl-C while tracking gives out the frames the smoother holds, then is raised.
    Options as :func:`track_run`; ``smooth`` defaults to 0 for a camera (each
    frame out as soon as it is tracked), else to :data:`~handtrack.pipeline.DEFAULT_SMOOTH`
    (each frame out that many frames late).

    Yields
    ------
    FrameResult
        ``index``, ``q`` (26,), ``joints3d`` (21, 3) mm camera frame, ``joints2d``
        (21, 2) px, ``confidence``, ``lost``, ...
    """
    src = open_source(source)
    cam = _camera(camera, src, fov)
    detecting, start, model = _resolve(detector, None, init, None, mirrored, None)
    config = config or base_config(detecting is not None)
    if hand_length is not None:
        config = replace(config, refine=replace(config.refine, hand_length_mm=hand_length))
    setup = prepare(src, cam, start["init"], config, detector=model, max_frames=max_frames,
                    fps=fps)
    stream = given_out(setup, smooth=default_smooth(src) if smooth is None else smooth,
                       keep_images=False)
    try:
        while True:
            try:
                _, result = next(stream)
            except StopIteration as done:
                if done.value.interrupted is not None:  # the frames held are given out
                    raise done.value.interrupted from None
                return
            yield result
    finally:
        stream.close()
