"""A hand detector inside handtrack: MediaPipe Hands' two networks, without ``mediapipe``.

The palm detector and the hand landmark network of MediaPipe Hands 0.10.21 (shipped in
``models/``, Apache-2.0, ``models/SOURCE.md``) run on LiteRT (``ai-edge-litert``), one
thread; the pre- and post-processing around them is written here after MediaPipe's graph
configurations, so that the same frames give the same landmarks.

- :mod:`~handtrack.detect.palm`: anchors, box decoding, weighted non-maximum suppression,
  the hand's crop from a palm.
- :mod:`~handtrack.detect.landmarks`: the 21 landmarks in a rotated crop, and the next
  frame's crop from them.
- :mod:`~handtrack.detect.rect`: the rotated rectangles and their crops.
- :mod:`~handtrack.detect.stream`: the video loop (palm detection, then tracking),
  :class:`Detector`, :class:`TrackState`, :func:`step` and the per-frame :class:`HandFrame`.

Example
-------
>>> from handtrack.detect import Detector, detect_frames
>>> from handtrack.io import open_frames
>>> detector = Detector.load()  # doctest: +SKIP
>>> frames = (image for _, image in open_frames("video.mp4"))  # doctest: +SKIP
>>> hands = list(detect_frames(detector, frames))  # doctest: +SKIP
"""

from .landmarks import LandmarkOutput, landmarks_rect, run_landmarks
from .palm import PalmDetection, detect_palms, palm_rect, ssd_anchors, weighted_nms
from .rect import Rect
from .stream import Detector, HandFrame, TrackState, detect_frames, step

__all__ = [
    "Detector",
    "HandFrame",
    "LandmarkOutput",
    "PalmDetection",
    "Rect",
    "TrackState",
    "detect_frames",
    "detect_palms",
    "landmarks_rect",
    "palm_rect",
    "run_landmarks",
    "ssd_anchors",
    "step",
    "weighted_nms",
]
