"""The hand landmark network: 21 landmarks of the hand in a rotated crop.

After MediaPipe's ``hand_landmark_cpu.pbtxt``: the rect's pixels warped into the 224 x 224
input (edge pixels repeated beyond the image), four outputs: 21 x 3 image landmarks (crop
pixels, and a relative depth), the hand-presence score, the handedness score and 21 x 3
world landmarks (metres, hand-centred, in the crop's axes); the image landmarks are
un-projected through the rect, the world landmarks turned by the rect's rotation. And
``hand_landmark_landmarks_to_roi.pbtxt``: the next frame's crop from these landmarks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._runtime import Network, run
from .rect import Rect, crop, crop_to_image, normalize_radians, pad_to_aspect, transform_rect

__all__ = ["HAND_LANDMARK_Z_SCALE", "LandmarkOutput", "landmarks_rect", "run_landmarks"]

#: MediaPipe divides the network's z by this on top of the crop size (``normalize_z``).
HAND_LANDMARK_Z_SCALE = 0.4

#: The landmarks MediaPipe bounds the next crop with: wrist, thumb CMC/MCP/IP, and the
#: MCP and PIP of the four fingers (not the tips, which move most).
_STABLE = (0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18)


@dataclass(frozen=True)
class LandmarkOutput:
    """The landmark network's answer for one crop, in the recorded image.

    Attributes
    ----------
    keypoints2d : ndarray, shape (21, 2), pixels
        The 21 landmarks (MediaPipe order, ``docs/conventions.md``).
    depth : ndarray, shape (21,), pixels
        MediaPipe's landmark z: depth scaled like the image axes, smaller is nearer the
        camera, about zero at the wrist.
    world3d : ndarray, shape (21, 3), mm
        MediaPipe's world landmarks: metric at an average hand's size, origin near the
        hand's centre, axes those of the camera (x right, y down, z away).
    presence : float
        Confidence in [0, 1] that the crop holds a hand.
    left_score : float
        MediaPipe's raw handedness: the probability of its label "Left", which assumes a
        mirrored (selfie) image.
    rect : Rect
        The crop the network looked through.
    """

    keypoints2d: np.ndarray
    depth: np.ndarray
    world3d: np.ndarray
    presence: float
    left_score: float
    rect: Rect


def run_landmarks(network: Network, image_rgb: np.ndarray, rect: Rect) -> LandmarkOutput:
    """Run the landmark network on the crop of ``rect``.

    Parameters
    ----------
    network : Network
        A hand landmark network (``hand_landmark_full`` or ``_lite``).
    image_rgb : ndarray, shape (H, W, 3), uint8, RGB
    rect : Rect
        Where the hand is (from :func:`~handtrack.detect.palm.palm_rect` or
        :func:`landmarks_rect`).
    """
    size = network.input_size
    view = pad_to_aspect(rect, *size)  # a no-op for MediaPipe's square crops
    raw, presence, handed, world = run(network, crop(image_rgb, view, *size))
    raw = raw.reshape(21, 3).astype(float)
    keypoints = crop_to_image(raw[:, :2], view, *size)
    depth = raw[:, 2] / size[0] / HAND_LANDMARK_Z_SCALE * view.size[0]
    world = world.reshape(21, 3).astype(float)
    world[:, :2] = world[:, :2] @ rect.rotation_matrix().T
    return LandmarkOutput(
        keypoints, depth, world * 1000.0, float(presence.ravel()[0]), float(handed.ravel()[0]), rect
    )


def landmarks_rect(keypoints2d: np.ndarray, *, scale: float = 2.0, shift_y: float = -0.1) -> Rect:
    """The next frame's crop from this frame's landmarks (``HandLandmarkLandmarksToRoi``).

    The rect bounding the stable landmarks (wrist, thumb base, the fingers' MCP and PIP),
    turned so that the wrist -> knuckles line (to the mean of the index and ring MCPs
    averaged with the middle MCP) points up, moved toward the fingers by a tenth of its
    height, squared with its longer side and doubled.

    Parameters
    ----------
    keypoints2d : ndarray, shape (21, 2), pixels
    scale : float
        Growth of the squared box.
    shift_y : float
        Shift along the rect's y axis, in box heights (negative: toward the fingers).
    """
    pts = np.asarray(keypoints2d, float)[list(_STABLE)]
    x0, y0 = pts[0]
    x1, y1 = ((pts[4] + pts[8]) / 2.0 + pts[6]) / 2.0
    rotation = normalize_radians(math.pi / 2.0 - math.atan2(-(y1 - y0), x1 - x0))
    centre = (pts.min(0) + pts.max(0)) / 2.0
    c, s = math.cos(rotation), math.sin(rotation)
    back = np.array([[c, s], [-s, c]])  # image axes -> the rect's
    local = (pts - centre) @ back.T
    # MediaPipe starts its maxima at FLT_MIN, a tiny positive number, not at -inf
    hi = np.maximum(local.max(0), np.finfo(np.float32).tiny)
    lo = local.min(0)
    mid = centre + back.T @ ((hi + lo) / 2.0)
    box = Rect((float(mid[0]), float(mid[1])), tuple(map(float, hi - lo)), rotation)
    return transform_rect(box, scale=scale, shift_y=shift_y, square_long=True)
