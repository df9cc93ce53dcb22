"""Pinhole camera with optional OpenCV distortion (Lu et al. 2003, Sec. 3.3).

Extrinsics map world to camera, ``x_c = R x + t``. The paper writes the inverse,
``x = R_c x_c + T_c`` (Eq. 3), so ``R_c = R^T`` and ``T_c = -R^T t``. Pixels are
OpenCV ``(u, v)``: u to the right, v down, the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = ["Camera"]


@dataclass(frozen=True)
class Camera:
    """A calibrated camera.

    Attributes
    ----------
    width, height : int
        Image size, pixels.
    K : ndarray, shape (3, 3)
        Intrinsics ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixels.
    dist : ndarray, shape (5,)
        OpenCV distortion ``(k1, k2, p1, p2, k3)``; zeros for none.
    R : ndarray, shape (3, 3)
        World-to-camera rotation.
    t : ndarray, shape (3,), mm
        World-to-camera translation.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        # lists are taken too: OpenCV's projection refuses anything but float arrays
        for name, shape in (("K", (3, 3)), ("R", (3, 3)), ("t", (3,))):
            value = np.asarray(getattr(self, name), float)
            if value.shape != shape:
                raise ValueError(f"Camera.{name} must have shape {shape}, got {value.shape}")
            object.__setattr__(self, name, value)
        dist = np.asarray(self.dist, float).reshape(-1)
        if len(dist) not in (4, 5, 8, 12, 14):  # the lengths OpenCV takes
            raise ValueError(f"Camera.dist must hold 4, 5, 8, 12 or 14 values, got {len(dist)}")
        object.__setattr__(self, "dist", dist)

    # -------------------------------------------------------------- constructors
    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float = 60.0) -> Camera:
        """Square pixels, principal point at the image centre, a horizontal field of view."""
        f = 0.5 * width / np.tan(np.deg2rad(hfov_deg) / 2)
        K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
        return cls(int(width), int(height), K)

    @property
    def fx(self) -> float:
        """Focal length along u, pixels."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along v, pixels."""
        return float(self.K[1, 1])

    @property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return bool(np.any(self.dist != 0))

    @property
    def R_c(self) -> np.ndarray:
        """Camera-to-world rotation of Eq. (3)."""
        return self.R.T

    @property
    def T_c(self) -> np.ndarray:
        """Camera-to-world translation of Eq. (3), mm."""
        return -self.R.T @ self.t

    def scaled(self, width: int, height: int) -> Camera:
        """The same camera for an image resized to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0] *= sx
        K[1] *= sy
        return Camera(int(width), int(height), K, self.dist.copy(), self.R.copy(), self.t.copy())

    # -------------------------------------------------------------- geometry
    def world_to_camera(self, x: np.ndarray) -> np.ndarray:
        """Points (N, 3) world -> camera frame, mm."""
        return np.asarray(x, float) @ self.R.T + self.t

    def camera_to_world(self, xc: np.ndarray) -> np.ndarray:
        """Points (N, 3) camera -> world frame, Eq. (3)."""
        return np.asarray(xc, float) @ self.R_c.T + self.T_c

    def project_camera(self, xc: np.ndarray, distort: bool = False) -> np.ndarray:
        """Project camera-frame points (N, 3) to pixels (N, 2).

        With ``distort`` the OpenCV distortion model is applied (``cv2.projectPoints``);
        otherwise the ideal pinhole projection that the Jacobian of Eq. (4) describes.
        """
        xc = np.asarray(xc, float).reshape(-1, 3)
        if distort and self.has_distortion:
            uv, _ = cv2.projectPoints(xc, np.zeros(3), np.zeros(3), self.K, self.dist)
            return uv.reshape(-1, 2)
        z = xc[:, 2]
        u = self.K[0, 0] * xc[:, 0] / z + self.K[0, 1] * xc[:, 1] / z + self.K[0, 2]
        v = self.K[1, 1] * xc[:, 1] / z + self.K[1, 2]
        return np.stack([u, v], -1)

    def project(self, x: np.ndarray, distort: bool = False) -> np.ndarray:
        """Project world points (N, 3) to pixels (N, 2)."""
        return self.project_camera(self.world_to_camera(x), distort)

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3) from undistorted pixels (N, 2) and depths z (N,)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        depth = np.asarray(depth, float).reshape(-1)
        y = (uv[:, 1] - self.K[1, 2]) / self.K[1, 1]
        x = (uv[:, 0] - self.K[0, 2] - self.K[0, 1] * y) / self.K[0, 0]
        return np.stack([x * depth, y * depth, depth], -1)

    def H(self, xc: np.ndarray) -> np.ndarray:
        """Projection Jacobian of Eq. (4), ``d(u, v)/d x_c``, shape (N, 2, 3).

        ``H = [[fx/z, s/z, -(fx x + s y)/z^2], [0, fy/z, -fy y/z^2]]`` with the skew
        ``s = K[0, 1]`` (zero for most cameras, as in the paper).
        """
        xc = np.asarray(xc, float).reshape(-1, 3)
        x, y, z = xc.T
        fx, s, fy = self.K[0, 0], self.K[0, 1], self.K[1, 1]
        H = np.zeros((len(xc), 2, 3))
        H[:, 0, 0] = fx / z
        H[:, 0, 1] = s / z
        H[:, 0, 2] = -(fx * x + s * y) / z**2
        H[:, 1, 1] = fy / z
        H[:, 1, 2] = -fy * y / z**2
        return H

    def J_p(self, x: np.ndarray) -> np.ndarray:
        """Jacobian of world points under projection, ``J_p = H R_c^-1`` (Sec. 3.3), (N, 2, 3)."""
        return self.H(self.world_to_camera(x)) @ self.R

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The image as the ideal pinhole camera ``K`` would see it."""
        if not self.has_distortion:
            return image
        return cv2.undistort(image, self.K, self.dist)

    def undistort_points(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) -> ideal pinhole pixels (N, 2)."""
        uv = np.asarray(uv, float).reshape(-1, 1, 2)
        if not self.has_distortion:
            return uv.reshape(-1, 2)
        return cv2.undistortPoints(uv, self.K, self.dist, P=self.K).reshape(-1, 2)

    # -------------------------------------------------------------- I/O helpers
    def to_dict(self) -> dict:
        """The ``camera.json`` content (docs/formats.md)."""
        out = {
            "format": "handtrack/camera/1",
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
        }
        if self.has_distortion:
            out["dist"] = self.dist.tolist()
        if not np.allclose(self.R, np.eye(3)) or np.any(self.t != 0):
            out["R"] = self.R.tolist()
            out["t"] = self.t.tolist()
        return out
