"""Zero-phase smoothing of a tracked pose sequence (beyond the paper).

The tracker is causal: each frame's pose is fitted to that frame, and what the cues
cannot settle within a frame (a pixel of edge noise, a flow vector) shows as jitter, the
frame-to-frame acceleration of the joints. On the synthetic suite the tracked joints
accelerate 4 times as much as the true ones (1.09 against 0.25 mm/frame^2). A tracker
that writes a file can look ahead: a Gaussian window over the frames before and after
each one halves the jitter for no loss of accuracy (``--smooth 1``, the default: 0.52
mm/frame^2, MPJPE 11.22 mm either way; :data:`handtrack.pipeline.DEFAULT_SMOOTH`).

What is smoothed is the pose ``q``, not the joints, so every smoothed frame is still a
pose of the model: within its joint limits (a weighted mean of poses within them) and
with its bone lengths. The global rotation is averaged as unit quaternions turned to
the window's centre frame and normalised, the usual approximation of the rotation mean
for rotations a few degrees apart [Markley et al., "Averaging quaternions", J. Guidance,
Control, and Dynamics 30(4), 2007]; translation and joint angles are averaged as they
are. A window does not reach across a restart (a re-fit to detections, a coarse jump, a
rejected step): the sequence is smoothed in segments. At a segment's ends the missing
frames are the point reflection of those inside (``2 q_0 - q_k``, for rotations
``R_0 R_k^T R_0``), which keeps a steady motion steady up to the last frame, where
repeating the end frame would pull it back.

Written here rather than taken from ``scipy.ndimage.gaussian_filter1d``: that filter
knows neither rotations, nor segments, nor a stream that must give each frame out a few
frames after it came in (:class:`LagSmoother`, which the pipeline uses so that the overlay
is drawn with the poses it writes).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from .kinematics import N_DOF

__all__ = ["LagSmoother", "smooth_poses", "window_radius"]

#: The window reaches this many standard deviations (the weights beyond are below 1 %).
TRUNCATE = 3.0


def window_radius(sigma: float) -> int:
    """Frames on either side of a frame that its smoothed pose depends on."""
    return int(math.ceil(TRUNCATE * sigma)) if sigma > 0 else 0


def _smooth_at(seg: np.ndarray, t: int, sigma: float) -> np.ndarray:
    """The smoothed pose of frame ``t`` of a segment ``seg`` (n, 26) of raw poses.

    Frames beyond the segment are the point reflection of those inside it; the caller
    guarantees that the segment holds every frame up to ``t + radius`` or ends where it
    ends.
    """
    n = len(seg)
    r = window_radius(sigma)
    k = np.arange(-r, r + 1)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    idx = t + k
    low, high = idx < 0, idx > n - 1
    mirror = np.where(low, -idx, np.where(high, 2 * (n - 1) - idx, idx))
    mirror = np.clip(mirror, 0, n - 1)  # a window longer than the segment: the far end
    edge = np.where(low, 0, n - 1)
    refl = low | high
    q = seg[mirror].astype(float)  # (2r + 1, 26)
    # translation and joint angles: 2 q_edge - q_k outside the segment
    lin = np.r_[0:3, 6:N_DOF]
    q[np.ix_(refl, lin)] = 2.0 * seg[edge[refl]][:, lin] - q[np.ix_(refl, lin)]
    out = w @ q
    # rotation: R_edge R_k^T R_edge outside, then the quaternion mean about frame t
    rot = Rotation.from_rotvec(q[:, 3:6])
    if refl.any():
        re = Rotation.from_rotvec(seg[edge[refl], 3:6])
        rot_refl = re * rot[np.flatnonzero(refl)].inv() * re
        quats = rot.as_quat()
        quats[refl] = rot_refl.as_quat()
    else:
        quats = rot.as_quat()
    centre = Rotation.from_rotvec(seg[t, 3:6]).as_quat()
    quats *= np.where(quats @ centre < 0, -1.0, 1.0)[:, None]
    mean = w @ quats
    rv = Rotation.from_quat(mean / np.linalg.norm(mean)).as_rotvec()
    out[3:6] = _nearest_rotvec(rv, seg[t, 3:6])
    return out


def _nearest_rotvec(rv: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The rotation vector of ``rv``'s rotation nearest ``ref`` (|r| may pass pi)."""
    angle = np.linalg.norm(rv)
    if angle < 1e-12:
        return rv
    axis = rv / angle
    cands = [axis * (angle + 2 * np.pi * m) for m in (-1, 0, 1)]
    return min(cands, key=lambda c: float(np.linalg.norm(c - ref)))


def smooth_poses(q: np.ndarray, sigma: float, restarts: np.ndarray | None = None) -> np.ndarray:
    """Smooth a pose sequence over time.

    Parameters
    ----------
    q : ndarray, shape (T, 26)
        Poses of consecutive frames (docs/conventions.md).
    sigma : float
        Standard deviation of the Gaussian window, frames; 0 returns ``q`` unchanged.
    restarts : ndarray, shape (T,), bool, optional
        Frames that start a new segment (the pose jumped there on purpose); no window
        reaches across one.

    Returns
    -------
    ndarray, shape (T, 26)
    """
    smoother = LagSmoother(sigma)
    out = []
    restarts = np.zeros(len(q), bool) if restarts is None else np.asarray(restarts, bool)
    for i, (qi, ri) in enumerate(zip(np.asarray(q, float), restarts, strict=True)):
        out += [qs for _, qs in smoother.push(i, qi, bool(ri))]
    out += [qs for _, qs in smoother.flush()]
    return np.array(out).reshape(np.shape(q))


class LagSmoother:
    """:func:`smooth_poses` as a stream: each frame comes out ``window_radius`` frames late.

    ``push(item, q, restart)`` takes a frame's raw pose and anything to carry with it (a
    frame's result, its image) and returns the ``(item, smoothed q)`` pairs that are
    ready, in order; ``flush()`` returns the rest at the end of the stream. The output is
    the same as :func:`smooth_poses` of the whole sequence.
    """

    def __init__(self, sigma: float):
        if not sigma >= 0:
            raise ValueError(f"sigma must be >= 0 frames, got {sigma}")
        self.sigma = float(sigma)
        self.radius = window_radius(self.sigma)
        self._seg: list[np.ndarray] = []  # raw poses of the current segment
        self._items: list = []  # items of its frames not given out yet
        self._done = 0  # frames of the segment given out

    def push(self, item, q: np.ndarray, restart: bool = False) -> list:
        """Take one frame; a ``restart`` ends the segment before it (given out first)."""
        ready = self.flush() if restart else []
        self._seg.append(np.array(q, float))
        self._items.append(item)
        ready += self._emit(final=False)
        return ready

    def flush(self) -> list:
        """Give out every frame held; the next push starts a new segment."""
        ready = self._emit(final=True)
        self._seg, self._items, self._done = [], [], 0
        return ready

    def _emit(self, final: bool) -> list:
        n = len(self._seg)
        last = n - 1 if final else n - 1 - self.radius
        ready = []
        if last < self._done:
            return ready
        seg = np.array(self._seg)
        for t in range(self._done, last + 1):
            qs = seg[t].copy() if self.sigma == 0 else _smooth_at(seg, t, self.sigma)
            ready.append((self._items[t - self._done], qs))
        del self._items[: last + 1 - self._done]
        self._done = last + 1
        # only the last 2 * radius raw poses are still needed (the window and its mirror)
        keep = 2 * self.radius + 1
        if len(self._seg) > keep and not final:
            drop = min(len(self._seg) - keep, self._done)
            # dropping frames from the front shifts the indices: only when no reflection
            # about the segment's first frame can still be needed
            if self._done - drop >= self.radius:
                del self._seg[:drop]
                self._done -= drop
        return ready
