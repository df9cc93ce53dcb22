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
The hand in each frame of a short synthetic sequence (:mod:`handtrack.synth`), the loop
the caller's:

>>> from handtrack.detect import Detector, TrackState, step
>>> from handtrack.synth import SynthConfig, synthesize
>>> detector = Detector.load()
>>> state = TrackState()  # no hand yet: the first frame runs the palm detector
>>> for image in synthesize(SynthConfig("rotate-flex", frames=3)).frames():
...     hand, state = step(detector, state, image)
>>> hand.keypoints2d.shape, hand.world3d.shape  # px in the image; mm, about the hand
((21, 2), (21, 3))
>>> hand.palm is None  # tracked from the last frame's landmarks, no palm detection
True
"""

from .landmarks import LandmarkOutput, landmarks_rect, run_landmarks
from .palm import PalmDetection, detect_palms, palm_rect, ssd_anchors, weighted_nms
from .rect import Rect
from .stream import Detector, HandFrame, TrackState, step

__all__ = [
    "Detector",
    "HandFrame",
    "LandmarkOutput",
    "PalmDetection",
    "Rect",
    "TrackState",
    "detect_palms",
    "landmarks_rect",
    "palm_rect",
    "run_landmarks",
    "ssd_anchors",
    "step",
    "weighted_nms",
]
