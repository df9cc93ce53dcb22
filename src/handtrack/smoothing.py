"""Zero-phase smoothing of a tracked pose sequence (beyond the paper).

The tracker is causal: each frame's pose is fitted to that frame, and what the cues
cannot settle within a frame (a pixel of edge noise, a flow vector) shows as jitter, the
frame-to-frame acceleration of the joints (:func:`handtrack.metrics.jitter`). A tracker
that writes a file can look ahead: a Gaussian window over the frames before and after
each one removes much of the jitter without losing accuracy
(:data:`handtrack.run.DEFAULT_SMOOTH`; figures in docs/benchmarks.md).

What is smoothed is the pose ``q``, not the joints, so every smoothed frame is still a
pose of the model: with its bone lengths, and within its joint limits (a weighted mean of
poses within them is; the reflection past the end of a segment shorter than the window
can overshoot, and is clipped). The global rotation is averaged as unit quaternions turned to
the window's centre frame and normalised, the usual approximation of the rotation mean
for rotations a few degrees apart [Markley et al., "Averaging quaternions", J. Guidance,
Control, and Dynamics 30(4), 2007]; translation and joint angles are averaged as they
are. A window does not reach across a restart (a re-fit to detections, a coarse jump, a
rejected step): the sequence is smoothed in segments. At a segment's ends the missing
frames are the point reflection of those inside (``2 q_0 - q_k``, for rotations
``R_0 R_k^T R_0``; ``numpy.pad``'s odd reflection, extended to rotations), which keeps a
steady motion steady up to the last frame, where repeating the end frame would pull it
back.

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


def _extended(lin: np.ndarray, quat: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``i`` of a segment, extended beyond its ends by point reflection.

    ``lin`` (n, 23) are the translation and joint angles, ``quat`` (n, 4) the rotations.
    Frame ``-d`` is the reflection of frame ``d`` about frame 0 (``2 q_0 - q_d``; for
    rotations ``R_0 R_d^T R_0``) and likewise about frame ``n - 1``; a window longer than
    the segment reflects about one end and then the other, so that a steady motion
    stays steady whatever the segment's length.
    """
    n = len(lin)
    if 0 <= i < n:
        return lin[i], quat[i]
    if n == 1:
        return lin[0], quat[0]
    e, j = (0, -i) if i < 0 else (n - 1, 2 * (n - 1) - i)
    lj, qj = _extended(lin, quat, j)
    re = Rotation.from_quat(quat[e])
    return 2.0 * lin[e] - lj, (re * Rotation.from_quat(qj).inv() * re).as_quat()


_LIN = np.r_[0:3, 6:N_DOF]  # translation and joint angles


def _smooth_at(seg: np.ndarray, t: int, sigma: float, limits: np.ndarray | None) -> np.ndarray:
    """The smoothed pose of frame ``t`` of a segment ``seg`` (n, 26) of raw poses.

    The caller guarantees that ``seg`` holds every frame up to ``t + radius`` or ends
    where the segment ends, and that no window reaches below its first frame unless it
    is the segment's first.
    """
    r = window_radius(sigma)
    k = np.arange(-r, r + 1)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    lin_seg, quat_seg = seg[:, _LIN], Rotation.from_rotvec(seg[:, 3:6]).as_quat()
    lin, quat = zip(*(_extended(lin_seg, quat_seg, t + d) for d in k), strict=True)
    out = np.empty(N_DOF)
    out[_LIN] = w @ np.array(lin)
    # the rotations: unit quaternions turned to frame t's hemisphere, their mean normalised
    quats = np.array(quat)
    quats *= np.where(quats @ quat_seg[t] < 0, -1.0, 1.0)[:, None]
    mean = w @ quats
    rv = Rotation.from_quat(mean / np.linalg.norm(mean)).as_rotvec()
    out[3:6] = _nearest_rotvec(rv, seg[t, 3:6])
    if limits is not None:  # a reflection past a short segment's end may overshoot them
        out[6:] = np.clip(out[6:], limits[:, 0], limits[:, 1])
    return out


def _nearest_rotvec(rv: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The rotation vector of ``rv``'s rotation nearest ``ref`` (|r| may pass pi)."""
    angle = np.linalg.norm(rv)
    if angle < 1e-12:  # the identity: 0, or a full turn about ref's axis
        cands = [np.zeros(3)]
        if np.linalg.norm(ref) > 1e-12:
            u = ref / np.linalg.norm(ref)
            cands += [2 * np.pi * u, -2 * np.pi * u]
    else:
        axis = rv / angle
        cands = [axis * (angle + 2 * np.pi * m) for m in (-1, 0, 1)]
    return min(cands, key=lambda c: float(np.linalg.norm(c - ref)))


def smooth_poses(q: np.ndarray, sigma: float, restarts: np.ndarray | None = None,
                 limits: np.ndarray | None = None) -> np.ndarray:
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
    limits : ndarray, shape (20, 2), optional
        The joints' limits (``HandModel.dof_limits``): the smoothed joint angles are kept
        within them. A weighted mean of poses within the limits is within them; only
        the reflection beyond the end of a segment shorter than the window can overshoot.

    Returns
    -------
    ndarray, shape (T, 26)
    """
    smoother = LagSmoother(sigma, limits)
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

    def __init__(self, sigma: float, limits: np.ndarray | None = None):
        if not sigma >= 0:
            raise ValueError(f"sigma must be >= 0 frames, got {sigma}")
        self.sigma = float(sigma)
        self.limits = None if limits is None else np.asarray(limits, float)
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
            qs = seg[t].copy() if self.sigma == 0 else _smooth_at(seg, t, self.sigma, self.limits)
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
