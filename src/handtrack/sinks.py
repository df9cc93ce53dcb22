"""Where a tracked frame goes: the per-frame outputs of :func:`handtrack.pipeline.track_sequence`.

A sink takes each written frame as it is given out (smoothed, in order) and is closed
once at the end::

    sink.write(image, result)   # image (H, W, 3) uint8 BGR, result the written FrameResult
    sink.close(ok)              # ok False: the run failed, drop what was written

``track_sequence`` makes its sinks once the hand's model is known (after the start,
which may be the detector's), from *factories* ``factory(model, camera, *, fps) ->
sink``: a sink class whose first arguments are bound with :func:`functools.partial`,
for example ``partial(OverlaySink, "out/overlay.mp4")``. A run that is interrupted
(Ctrl-C, SIGTERM) closes its sinks with ``ok=True``: what they hold is the frames done.

- :class:`OverlaySink`: the projected wire frame over each frame as an mp4 (and PNGs),
  drawn and encoded in a background thread, off the tracking thread.
- :class:`JsonLinesSink`: one JSON line a frame (joints and angles), for a live stream.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
import time
from pathlib import Path
from typing import IO, Protocol

import numpy as np

from .camera import Camera
from .model import DOF_NAMES, N_GLOBAL, HandModel
from .overlay import OverlayWriter, draw_wireframe

__all__ = ["FrameSink", "JsonLinesSink", "OverlaySink", "SinkFactory"]

#: Frames an :class:`OverlaySink` holds waiting for its thread: memory stays flat (about
#: 1 MB a 640x480 frame) and the tracking thread waits only when drawing falls behind.
OVERLAY_QUEUE = 8


class FrameSink(Protocol):
    """One per-frame output of a tracked run."""

    def write(self, image: np.ndarray, result) -> None:
        """Take one written frame: its image (H, W, 3) uint8 BGR and its FrameResult."""

    def close(self, ok: bool) -> None:
        """Finish (``ok``) or drop (not ``ok``: the run failed) the output."""


class SinkFactory(Protocol):
    """Makes a sink once the model is known: ``factory(model, camera, *, fps)``."""

    def __call__(self, model: HandModel, camera: Camera, *, fps: float) -> FrameSink:
        """The sink for a run of ``model`` seen by ``camera`` at ``fps`` frames a second."""


class OverlaySink:
    """The wire frame of each written pose over its frame, an mp4 written in a thread.

    The tracking thread only hands the frame and the pose over (a bounded queue of
    :data:`OVERLAY_QUEUE` frames); a background thread draws
    (:func:`handtrack.overlay.draw_wireframe`, caption ``frame N``) and encodes
    (:class:`handtrack.overlay.OverlayWriter`: a temporary file renamed on a good close,
    so no half-written video is ever at ``path``). OpenCV releases the GIL while it draws
    and encodes, so with a second core the overlay costs the tracker nearly nothing.

    Parameters
    ----------
    path : str or Path
        The ``.mp4`` to write.
    model : HandModel
    camera : Camera
    fps : float
        The video's frame rate.
    png_dir : str or Path, optional
        Also write each frame as ``png_dir/000000.png ...`` (by frame index).

    Attributes
    ----------
    busy_ms : float
        The drawing thread's own CPU time so far, ms (``time.thread_time``).
    frames : int
        Frames handed over.
    """

    def __init__(self, path: str | Path, model: HandModel, camera: Camera, *, fps: float,
                 png_dir: str | Path | None = None):
        self.model, self.camera = model, camera
        self._writer = OverlayWriter(path, fps, png_dir)
        self._queue: queue.Queue = queue.Queue(maxsize=OVERLAY_QUEUE)
        self._error: BaseException | None = None
        self.busy_ms = 0.0
        self.frames = 0
        self._thread = threading.Thread(target=self._run, name="handtrack-overlay", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._error is not None:
                continue  # drain: the tracking thread must never block on a dead worker
            t0 = time.thread_time()
            image, q, shape, index = item
            try:
                out = draw_wireframe(image, self.model, q, self.camera, shape,
                                     text=f"frame {index}")
                self._writer.write(out, index)
            except BaseException as err:  # noqa: BLE001 - handed to the tracking thread
                self._error = err
            self.busy_ms += 1e3 * (time.thread_time() - t0)

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def write(self, image: np.ndarray, result) -> None:
        """Hand one frame and its pose to the drawing thread (waits if 8 are queued)."""
        self._raise()
        self._queue.put((image, np.array(result.q), np.array(result.shape), int(result.index)))
        self.frames += 1

    def close(self, ok: bool) -> None:
        """Draw what is queued, then finish the video (``ok``) or drop it."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self._error is not None:
            self._writer.close(ok=False)
            if ok:
                self._raise()
            return
        self._writer.close(ok=ok)


def frame_record(result, names: tuple[str, ...] = DOF_NAMES[N_GLOBAL:], *,
                 fps: float) -> dict:
    """One frame as JSON: index, time, confidence, lost, joints, the joint angles by name.

    Parameters
    ----------
    result : FrameResult
    names : tuple of str
        The 20 joint-angle names (``DOF_NAMES[6:]``).
    fps : float
        The stream's frame rate: ``time`` is ``index / fps``, seconds.

    Returns
    -------
    dict
        ``frame``, ``time`` (s), ``confidence`` (null without a detector), ``lost``,
        ``joints3d`` (21 x [x, y, z] mm, camera frame), ``joints2d`` (21 x [u, v] px),
        ``angles`` (name -> radians).
    """
    conf = float(result.confidence)
    return {
        "frame": int(result.index),
        "time": round(int(result.index) / fps, 6),
        "confidence": round(conf, 4) if np.isfinite(conf) else None,
        "lost": bool(result.lost),
        "joints3d": np.round(result.joints3d, 3).tolist(),
        "joints2d": np.round(result.joints2d, 3).tolist(),
        "angles": {n: round(float(a), 6) for n, a in
                   zip(names, np.asarray(result.q)[N_GLOBAL:], strict=True)},
    }


class JsonLinesSink:
    """One JSON line a frame (:func:`frame_record`) on a text stream, flushed each line.

    What ``handtrack track --device N`` prints on stdout: a program reading the pipe gets
    each frame as soon as it is written.

    Parameters
    ----------
    model : HandModel
    camera : Camera
    fps : float
    stream : text file, optional
        Default ``sys.stdout``.
    """

    def __init__(self, model: HandModel, camera: Camera, *, fps: float,
                 stream: IO[str] | None = None):
        self.fps = float(fps)
        self.stream = stream

    def write(self, image: np.ndarray, result) -> None:
        """Print the frame's line."""
        out = self.stream if self.stream is not None else sys.stdout
        out.write(json.dumps(frame_record(result, fps=self.fps)) + "\n")
        out.flush()

    def close(self, ok: bool) -> None:
        """Nothing to finish: every line is out."""
