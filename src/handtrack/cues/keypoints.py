"""The cue of a detector's per-frame keypoints (beyond the paper).

A landmark detector (MediaPipe Hands, say) gives the 21 keypoints of every frame. Each
pulls the model's keypoint toward it, ``f2d = detection - projection``: two rows per
keypoint, like a flow vector. Unlike the local cues it reaches as far as the hand moved,
which a fast motion at a low frame rate needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..camera import Camera
from ..kinematics import points_world
from .forces import KeypointForces

__all__ = ["Detections", "KeypointCue", "detections_in", "keypoint_forces"]


@dataclass(frozen=True)
class Detections:
    """The keypoints a detector found in one frame.

    Attributes
    ----------
    which : ndarray, shape (N,), int
        Their indices among the 21 keypoints (MediaPipe order).
    uv : ndarray, shape (N, 2), px
        Undistorted: the ideal pinhole image the cues work in.
    raw : ndarray, shape (N, 2), px
        As detected, in the recorded image (what a fit to them takes).
    """

    which: np.ndarray
    uv: np.ndarray
    raw: np.ndarray

    def __len__(self) -> int:
        return len(self.which)


def detections_in(keypoints2d, camera: Camera) -> Detections | None:
    """The detections of one frame from its (21, 2) keypoints (NaN rows: not found).

    Returns None when no keypoint was found.

    Raises
    ------
    ValueError
        When ``keypoints2d`` is not of shape (21, 2).
    """
    kp2 = np.asarray(keypoints2d, float)
    if kp2.shape != (21, 2):
        raise ValueError(f"keypoints2d must have shape (21, 2), got {kp2.shape}")
    ok = np.isfinite(kp2).all(1)
    if not ok.any():
        return None
    return Detections(np.flatnonzero(ok), camera.undistort_points(kp2[ok]), kp2[ok])


@dataclass(frozen=True)
class KeypointCue:
    """The keypoint cue's settings.

    Attributes
    ----------
    weight : float, px^-2
        Weight of one detected keypoint (two rows) in the solve.
    huber_px : float, px
        A detected keypoint farther than this from the model's counts linearly. Set in
        pixels, not in sigmas: after a fast motion every keypoint is far off, and they
        are what should move the hand.
    """

    weight: float = 2.0
    huber_px: float = 30.0
    name: ClassVar[str] = "keypoints"
    #: A detector's landmarks sit where it learnt joints to be, not where this model's
    #: joint centres are: they move the pose, and the shape would learn the difference.
    informs_shape: ClassVar[bool] = False

    def __post_init__(self):
        if not (0 < self.weight <= 1e4 and self.huber_px > 0):
            raise ValueError(f"KeypointCue: weight in (0, 10000] and huber_px > 0 are "
                             f"required, got {self}")

    def huber_k(self, huber_k: float) -> float:
        """The Huber threshold in the rows' sigmas (the image cues' ``huber_k`` unused)."""
        return self.huber_px * np.sqrt(self.weight)

    def measure(self, frame) -> Detections | None:
        """The frame's detections."""
        return frame.detections

    def forces(self, frame, view, measured) -> KeypointForces | None:
        """Forces from the model's keypoints at pose ``view`` to the detections."""
        if measured is None:
            return None
        return keypoint_forces(frame.model, view.frames, frame.camera, measured)

    def shape_forces(self, frame, view, measured, *, palm_length: bool = False):
        """The forces of the shape refinement's pose rows: :meth:`forces`."""
        return self.forces(frame, view, measured)


def keypoint_forces(model, frames, camera: Camera, det: Detections) -> KeypointForces:
    """Forces from the model's keypoints (pose ``frames``) to the detections."""
    link, local = model.keypoint_link[det.which], model.keypoint_local[det.which]
    uv_now = camera.project(points_world(frames, link, local))
    return KeypointForces(link=link, local=local, uv=uv_now, f2d=det.uv - uv_now,
                          weight=np.ones(len(det.which)))
