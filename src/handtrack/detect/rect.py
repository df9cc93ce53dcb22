"""The rotated rectangles the two networks look through, and the crops they make.

A :class:`Rect` is MediaPipe's ``NormalizedRect`` in pixels of the recorded image: centre,
width and height, and a rotation. Pixels are ``(u, v)`` as in ``docs/conventions.md``
(MediaPipe's normalised coordinates times the image size). The crop of a rect is the
affine warp that takes the rect's corners to the corners of the network's input tensor,
as MediaPipe's ``ImageToTensorCalculator`` (OpenCV path) does; :func:`crop_to_image` is its
exact inverse, MediaPipe's ``LandmarkProjectionCalculator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "Rect",
    "crop",
    "crop_affine",
    "crop_to_image",
    "normalize_radians",
    "pad_to_aspect",
    "transform_rect",
]


def normalize_radians(angle: float) -> float:
    """``angle`` wrapped into [-pi, pi), radians (MediaPipe's ``NormalizeRadians``)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


@dataclass(frozen=True)
class Rect:
    """A rotated rectangle in the image.

    Attributes
    ----------
    center : tuple (u, v), pixels
    size : tuple (width, height), pixels
        Along the rect's own axes (width along its rotated x axis).
    rotation : float, radians
        The rect's x axis is the image's ``u`` axis turned by ``rotation`` toward ``v``
        (clockwise on screen). Zero is upright; a hand crop is turned so that the hand
        points up in it.
    """

    center: tuple[float, float]
    size: tuple[float, float]
    rotation: float = 0.0

    def rotation_matrix(self) -> np.ndarray:
        """The 2x2 matrix from the rect's axes to the image's, shape (2, 2)."""
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        return np.array([[c, -s], [s, c]])

    def corners(self) -> np.ndarray:
        """The four corners, shape (4, 2), pixels.

        In the order top-left, top-right, bottom-right, bottom-left of the rect's own frame.
        """
        w, h = self.size
        local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
        return np.asarray(self.center) + local @ self.rotation_matrix().T


def transform_rect(
    rect: Rect, *, scale: float, shift_y: float, square_long: bool = True
) -> Rect:
    """Shift, square and scale a rect (MediaPipe's ``RectTransformationCalculator``).

    Parameters
    ----------
    rect : Rect
    scale : float
        Factor on both sides, applied last.
    shift_y : float
        Shift of the centre along the rect's own y axis, in units of its height
        (negative: toward the rect's top, where the fingers are).
    square_long : bool
        Make the rect square with its longer side before scaling.
    """
    w, h = rect.size
    c, s = math.cos(rect.rotation), math.sin(rect.rotation)
    center = (rect.center[0] - h * shift_y * s, rect.center[1] + h * shift_y * c)
    if square_long:
        w = h = max(w, h)
    return Rect(center, (w * scale, h * scale), rect.rotation)


def pad_to_aspect(rect: Rect, width: int, height: int) -> Rect:
    """The rect grown along one side to the aspect ratio ``width:height`` of a tensor.

    MediaPipe's ``keep_aspect_ratio`` letterboxing: the network sees the grown rect, the
    rest of which is border; un-projecting through the grown rect undoes the letterbox.
    """
    w, h = rect.size
    if h / w < height / width:
        return Rect(rect.center, (w, w * height / width), rect.rotation)
    return Rect(rect.center, (h * width / height, h), rect.rotation)


def crop_affine(rect: Rect, width: int, height: int) -> np.ndarray:
    """The affine map from image pixels to the crop's, shape (2, 3).

    It takes the rect's top-left, top-right and bottom-left corners to ``(0, 0)``,
    ``(width, 0)`` and ``(0, height)``, as MediaPipe maps ``cv::boxPoints`` to the tensor's
    corners before ``cv::warpPerspective``.
    """
    scale = np.diag([width / rect.size[0], height / rect.size[1]])
    linear = scale @ rect.rotation_matrix().T
    offset = np.array([width, height]) / 2.0 - linear @ np.asarray(rect.center)
    return np.hstack([linear, offset[:, None]])


def crop(
    image: np.ndarray, rect: Rect, width: int, height: int, *, border: str = "replicate"
) -> np.ndarray:
    """The rect's pixels as a network input, float32 in [0, 1].

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
        In the channel order the network expects (RGB for MediaPipe's).
    rect : Rect
        Already of the tensor's aspect ratio (:func:`pad_to_aspect`).
    width, height : int
        The tensor's size, pixels.
    border : {"replicate", "zero"}
        What lies outside the image: its edge pixels repeated (the landmark model) or black
        (the palm detector's letterbox).

    Returns
    -------
    tensor : ndarray, shape (1, height, width, 3), float32
        Bilinear samples of the 8-bit image, divided by 255.
    """
    mode = cv2.BORDER_REPLICATE if border == "replicate" else cv2.BORDER_CONSTANT
    out = cv2.warpAffine(
        image,
        crop_affine(rect, width, height),
        (width, height),
        flags=cv2.INTER_LINEAR,
        borderMode=mode,
        borderValue=(0, 0, 0),
    )
    return (out.astype(np.float32) * np.float32(1.0 / 255.0))[None]


def crop_to_image(points: np.ndarray, rect: Rect, width: int, height: int) -> np.ndarray:
    """Points of a crop back in the image: the inverse of :func:`crop_affine`.

    Parameters
    ----------
    points : ndarray, shape (N, 2), pixels of the crop
    rect : Rect
        The rect the crop was made from.
    width, height : int
        The crop's size, pixels.

    Returns
    -------
    ndarray, shape (N, 2), pixels of the image
    """
    rel = np.asarray(points, float) / np.array([width, height]) - 0.5
    return np.asarray(rect.center) + (rel * np.asarray(rect.size)) @ rect.rotation_matrix().T
