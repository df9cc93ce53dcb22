"""What a user gives the tracker besides the frames: ``camera.json`` and ``init.json``.

Formats in ``docs/formats.md``; pixels ``[u, v]`` and the MediaPipe keypoint order as in
``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..errors import InputError
from ._checks import array, handedness, integer, require
from ._json import format_tag, load, write_json

__all__ = [
    "InitKeypoints",
    "camera_from_dict",
    "read_camera",
    "read_init",
    "write_camera",
    "write_init",
]

_DIST_LENGTHS = (4, 5, 8, 12, 14)  # the lengths OpenCV accepts


# ---------------------------------------------------------------------- camera.json
def camera_from_dict(data: dict, source: str | Path | None = None) -> Camera:
    """Validate the content of a ``camera.json`` and build the camera.

    Parameters
    ----------
    data : dict
        ``width``, ``height`` (pixels), ``K`` (3x3, pixels), optional ``dist``
        (k1 k2 p1 p2 k3 ...; 4, 5, 8, 12 or 14 numbers), optional ``R`` (3x3 rotation)
        and ``t`` (3,) mm, world to camera.
    source : str or Path, optional
        Named in errors.

    Returns
    -------
    camera : Camera
        Missing ``dist``, ``R``, ``t`` default to none, identity, zero.
    """
    width = integer(require(data, "width", source), "width", source, minimum=1)
    height = integer(require(data, "height", source), "height", source, minimum=1)
    K = array(require(data, "K", source), (3, 3), "K", source, "a 3x3 matrix")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(source, "K must have positive focal lengths K[0][0], K[1][1]")
    if not np.allclose(K[1:, 0], 0) or not np.allclose(K[2], [0, 0, 1]):
        raise InputError(source, "K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    dist = np.zeros(5)
    if data.get("dist") is not None:
        dist = array(data["dist"], (None,), "dist", source, "a list of k1 k2 p1 p2 [k3]")
        if len(dist) not in _DIST_LENGTHS:
            raise InputError(source, f"dist must have 4, 5, 8, 12 or 14 numbers, got {len(dist)}")
    R = np.eye(3)
    if data.get("R") is not None:
        R = array(data["R"], (3, 3), "R", source, "a 3x3 rotation matrix")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise InputError(source, "R is not a rotation matrix (R R^T = I, det R = +1)")
    t = np.zeros(3)
    if data.get("t") is not None:
        t = array(data["t"], (3,), "t", source, "3 numbers (mm)")
    return Camera(width, height, K, dist, R, t)


def read_camera(path: str | Path) -> Camera:
    """Read and validate a ``camera.json``."""
    return load(path, "camera", camera_from_dict)


def write_camera(path: str | Path, camera: Camera) -> Path:
    """Write a ``camera.json`` (``Camera.to_dict``)."""
    return write_json(path, camera.to_dict())


# ---------------------------------------------------------------------- init.json
@dataclass(frozen=True)
class InitKeypoints:
    """The content of an ``init.json``: the user's clicks on one frame (Sec. 3.1).

    Attributes
    ----------
    keypoints2d : ndarray, shape (21, 2), pixels
        The 21 keypoints (MediaPipe order) as ``[u, v]``.
    handedness : {"right", "left"}
    frame : int
        Index of the frame the clicks were made on.
    """

    keypoints2d: np.ndarray
    handedness: str = "right"
    frame: int = 0

    def to_dict(self) -> dict:
        """The ``init.json`` content."""
        return {
            "format": format_tag("init"),
            "handedness": self.handedness,
            "frame": int(self.frame),
            "keypoints2d": np.asarray(self.keypoints2d, float).tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str | Path | None = None) -> InitKeypoints:
        """Validate an ``init.json`` content; ``source`` is named in errors."""
        hand = handedness(require(data, "handedness", source), source)
        kp = array(
            require(data, "keypoints2d", source), (21, 2), "keypoints2d", source, "21 x [u, v]"
        )
        frame = integer(data.get("frame", 0), "frame", source, minimum=0)
        return cls(kp, hand, frame)


def read_init(path: str | Path) -> InitKeypoints:
    """Read and validate an ``init.json``."""
    return load(path, "init", InitKeypoints.from_dict)


def write_init(path: str | Path, init: InitKeypoints) -> Path:
    """Write an ``init.json``."""
    return write_json(path, init.to_dict())
