"""The intensity monitor of Lu et al. (2003), Sec. 1 and Fig. 2(c, d).

"To avoid unnecessary calculations of the shading constraint we monitor the
intensity changes in several hand areas during tracking and use it only if these
changes are significant." A few small smooth areas of the hand are chosen once
(model points, so they move with the hand); each frame their mean intensities are
read at the projected positions, and the shading term of Eq. (9) is switched on
while the median absolute per-frame change exceeds ``MONITOR_THRESHOLD``.
Every switch is logged on the ``handtrack.cues`` logger (INFO).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import Camera
from ..kinematics import LinkFrames, points_world
from ..model import HandModel
from ._image import DEPTH_JUMP_MM, as_float
from .flow import interior_points

__all__ = ["IntensityMonitor", "MonitorReading", "choose_patches", "patch_means"]

log = logging.getLogger("handtrack.cues")

#: Number of small smooth hand areas watched, and the half side of each, px.
PATCHES, RADIUS_PX = 6, 2
#: Median change of the patch means, intensity per frame, above which Eq. (9)'s shading is used.
MONITOR_THRESHOLD = 0.006


def patch_means(gray: np.ndarray, uv: np.ndarray, radius: int) -> np.ndarray:
    """Mean intensity of square patches of side ``2 radius + 1`` centred at ``uv``.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8 or float in [0, 1]
    uv : ndarray, shape (n, 2), px
    radius : int, px

    Returns
    -------
    means : ndarray, shape (n,), intensity in [0, 1]; NaN for a patch off the frame.
    """
    g = np.asarray(gray)
    h, w = g.shape
    out = np.full(len(uv), np.nan)
    c = np.rint(np.asarray(uv, float)).astype(int)
    for i, (x, y) in enumerate(c):
        if radius <= x < w - radius and radius <= y < h - radius:  # only the patch to float
            patch = as_float(g[y - radius : y + radius + 1, x - radius : x + radius + 1])
            out[i] = float(patch.mean())
    return out


def choose_patches(render, model: HandModel, gray: np.ndarray, *, min_separation: float = 15.0):
    """Choose the monitored areas: small, smooth and flat spots of the hand.

    Candidates are interior model points; each is scored by the local variance of
    the frame's intensity (texture) plus that of the model's normals (curvature) in
    the patch window, and the lowest-scoring spots at least ``min_separation`` px
    apart are taken. Flatness matters: on a curved segment the smoothest spot is the
    intensity extremum, where a rotation changes the shading least.

    Parameters
    ----------
    render
        The model's projection fitted to ``gray`` (see
        :func:`~handtrack.cues.flow.interior_points`).
    model : HandModel
    gray : ndarray, shape (H, W)
        The frame the model is fitted to.
    min_separation : float, px

    Returns
    -------
    link : ndarray, shape (n,), int
    local : ndarray, shape (n, 3)
        Model points at the patch centres (``n <= PATCHES``).
    """
    r = RADIUS_PX
    pts = interior_points(render, model, step=2, margin=r + 3.0, depth_jump_mm=DEPTH_JUMP_MM)
    if len(pts) == 0:
        return np.zeros(0, int), np.zeros((0, 3))
    k = 2 * r + 1

    def local_var(img):
        mean = cv2.blur(img, (k, k))
        return cv2.blur(img * img, (k, k)) - mean * mean

    xs, ys = pts.uv[:, 0].astype(int), pts.uv[:, 1].astype(int)
    score = local_var(as_float(gray))[ys, xs].astype(float)
    nrm = np.asarray(render.normal, np.float32)
    for c in range(3):
        score += local_var(np.ascontiguousarray(nrm[..., c]))[ys, xs]
    chosen: list[int] = []
    for i in np.argsort(score, kind="stable"):
        if len(chosen) == PATCHES:
            break
        if all(np.hypot(*(pts.uv[i] - pts.uv[j])) >= min_separation for j in chosen):
            chosen.append(int(i))
    sel = np.asarray(chosen, int)
    return pts.link[sel], pts.local[sel]


@dataclass(frozen=True)
class MonitorReading:
    """One frame of the intensity monitor.

    Attributes
    ----------
    means : ndarray, shape (n,)
        Patch means, intensity in [0, 1].
    change : float
        Median absolute change of the means since the previous frame (0 on the first).
    use_shading : bool
        Whether the shading term of Eq. (9) should be used for this frame.
    """

    means: np.ndarray
    change: float
    use_shading: bool


class IntensityMonitor:
    """Watch the mean intensity of a few small smooth hand areas (Sec. 1, Fig. 2d).

    Parameters
    ----------
    link, local : ndarray
        The patch centres as model points (:func:`choose_patches`).
    threshold : float, intensity per frame
        The median change above which the shading term is used; below it the rows are
        those of Eq. (7).
    """

    def __init__(self, link: np.ndarray, local: np.ndarray, threshold: float = MONITOR_THRESHOLD):
        self.link = np.asarray(link, int)
        self.local = np.asarray(local, float).reshape(-1, 3)
        self.threshold = float(threshold)
        self.prev: np.ndarray | None = None
        self.active = False
        self.frame = -1
        self.history: list[MonitorReading] = []

    def update(self, gray: np.ndarray, frames: LinkFrames, camera: Camera) -> MonitorReading:
        """Read the patches in a new frame at the model's current pose.

        Parameters
        ----------
        gray : ndarray, shape (H, W)
        frames : LinkFrames
            The model's pose for this frame (the patch centres are projected with it).
        camera : Camera

        Returns
        -------
        MonitorReading
        """
        self.frame += 1
        uv = camera.project(points_world(frames, self.link, self.local))
        means = patch_means(gray, uv, RADIUS_PX)
        if self.prev is None:
            change = 0.0
        else:
            d = np.abs(means - self.prev)
            d = d[np.isfinite(d)]
            change = float(np.median(d)) if d.size else 0.0
        self.prev = means
        use = change > self.threshold
        if use != self.active:
            log.info(
                "frame %d: intensity change %.4f/frame %s threshold %.4f: shading term %s",
                self.frame, change, ">" if use else "<=", self.threshold,
                "on" if use else "off",
            )
            self.active = use
        reading = MonitorReading(means=means, change=change, use_shading=use)
        self.history.append(reading)
        return reading
