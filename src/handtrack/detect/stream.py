"""The detector over a video: palm detection, then tracking through the landmarks.

MediaPipe Hands' ``hand_landmark_tracking_cpu.pbtxt`` for one hand: with no hand from the
last frame the palm detector runs and the best palm gives the crop; otherwise the crop is
the one the last frame's landmarks gave. A crop whose hand-presence score falls below the
tracking confidence yields no hand, and the next frame runs the palm detector again.

The loop is the caller's: :func:`step` takes the model (:class:`Detector`), a small frozen
:class:`TrackState` and a frame, and returns the frame's hand and the next state.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._runtime import MODEL_VARIANTS, Network, load_network, model_path
from .landmarks import landmarks_rect, run_landmarks
from .palm import PalmDetection, detect_palms, palm_rect
from .rect import Rect

__all__ = ["Detector", "HandFrame", "TrackState", "step"]


@dataclass(frozen=True)
class Detector:
    """The two networks and the settings: what does not change from frame to frame.

    Use :meth:`load`. Attributes as its parameters; ``palm`` and ``landmark`` are the
    loaded networks.
    """

    palm: Network
    landmark: Network
    model: str = "full"
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    mirrored: bool = False

    @classmethod
    def load(
        cls,
        *,
        model: str = "full",
        min_detection_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
        mirrored: bool = False,
        num_threads: int = 1,
    ) -> Detector:
        """Load the shipped networks.

        Parameters
        ----------
        model : {"full", "lite"}
            Both networks' size: MediaPipe's ``model_complexity`` 1 (``full``, its default)
            or 0 (``lite``: the landmark network twice as fast).
        min_detection_confidence : float
            Palms scoring less are not detections (MediaPipe's option of that name).
        min_tracking_confidence : float
            A crop whose hand-presence score is below this has no hand; the next frame
            runs the palm detector (MediaPipe's option of that name).
        mirrored : bool
            The images are mirrored (a selfie view). MediaPipe's handedness label assumes
            so; for an ordinary camera (False) it is swapped to the hand's own side.
        num_threads : int
            Threads each network may use.
        """
        if model not in MODEL_VARIANTS:
            raise ValueError(f"model must be one of {MODEL_VARIANTS}, got {model!r}")
        for name, value in (
            ("min_detection_confidence", min_detection_confidence),
            ("min_tracking_confidence", min_tracking_confidence),
        ):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        palm = load_network(model_path("palm_detection", model), num_threads=num_threads)
        landmark = load_network(model_path("hand_landmark", model), num_threads=num_threads)
        return cls(
            palm, landmark, model, min_detection_confidence, min_tracking_confidence, mirrored
        )


@dataclass(frozen=True)
class TrackState:
    """What one frame passes to the next.

    Attributes
    ----------
    rect : Rect or None
        The crop the last frame's landmarks gave; None: run the palm detector.
    """

    rect: Rect | None = None


@dataclass(frozen=True)
class HandFrame:
    """The hand found in one frame.

    Attributes
    ----------
    keypoints2d : ndarray, shape (21, 2), pixels
        The 21 landmarks in the image as recorded (MediaPipe order, ``docs/conventions.md``).
    depth_rel : ndarray, shape (21,), pixels
        MediaPipe's relative landmark depth, scaled like the image axes, smaller is nearer
        the camera, about zero at the wrist.
    world3d : ndarray, shape (21, 3), mm
        MediaPipe's world landmarks: metric at an average hand's size, origin near the
        hand's centre, the camera's axes (x right, y down, z away from the camera).
    presence : float
        The landmark network's confidence in [0, 1] that the crop holds a hand.
    handedness : {"right", "left"}
        The hand's own (anatomical) side.
    handedness_score : float
        The confidence of that label, in [0.5, 1] (MediaPipe's handedness score).
    rect : Rect
        The crop the landmarks were found in.
    palm : PalmDetection or None
        The palm the crop came from, where the palm detector ran on this frame; None where
        the crop was tracked from the last frame.
    """

    keypoints2d: np.ndarray
    depth_rel: np.ndarray
    world3d: np.ndarray
    presence: float
    handedness: str
    handedness_score: float
    rect: Rect
    palm: PalmDetection | None = None


def step(
    detector: Detector, state: TrackState, image: np.ndarray
) -> tuple[HandFrame | None, TrackState]:
    """Find the hand in one frame.

    Parameters
    ----------
    detector : Detector
    state : TrackState
        The last frame's; ``TrackState()`` for the first frame.
    image : ndarray, shape (H, W, 3), uint8, BGR
        The frame as OpenCV reads it.

    Returns
    -------
    hand : HandFrame or None
        None where no hand was found.
    state : TrackState
        For the next frame.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8 BGR, got {image.shape} {image.dtype}")
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    palm = None
    rect = state.rect
    if rect is None:
        palms = detect_palms(detector.palm, rgb, min_score=detector.min_detection_confidence)
        if not palms:
            return None, TrackState()
        palm = palms[0]
        rect = palm_rect(palm)
    out = run_landmarks(detector.landmark, rgb, rect)
    if out.presence < detector.min_tracking_confidence:
        return None, TrackState()
    left = out.left_score
    label_left = left >= 0.5  # MediaPipe's "Left", right for an unmirrored camera
    own_left = label_left if detector.mirrored else not label_left
    hand = HandFrame(
        out.keypoints2d,
        out.depth,
        out.world3d,
        out.presence,
        "left" if own_left else "right",
        max(left, 1.0 - left),
        rect,
        palm,
    )
    return hand, TrackState(landmarks_rect(out.keypoints2d))

