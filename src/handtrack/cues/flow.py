"""The optical-flow cue (Lu et al. 2003, Sec. 3.2, Eq. 2).

Pyramidal Lucas-Kanade flow (``cv2.calcOpticalFlowPyrLK``) from frame ``k`` to
frame ``k + 1`` at model points inside the projection of each segment, a margin
away from the silhouette and from depth discontinuities (Sec. 3.2: flow near the
finger edges is unreliable), at pixels of significant gradient magnitude. A
forward-backward check rejects inconsistent vectors. Each kept vector
``e = (u, v)`` is a force at its model point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import cv2
import numpy as np

from ..kinematics import points_world
from ..model import HandModel
from ._image import DEPTH_JUMP_MM, as_u8, bbox
from .forces import FlowForces

__all__ = ["FlowCue", "InteriorPoints", "interior_mask", "interior_points", "flow_forces",
           "lk_flow"]

#: Lucas-Kanade iterations per pyramid level at most, and the update (px) below which it stops.
LK_ITERS, LK_EPS = 10, 0.03
#: Forward-backward consistency: a vector is kept if tracking its end back lands within this
#: distance of its start, px.
FB_MAX_PX = 0.5
#: Flow (and shading) points lie at least this far from the projected silhouette and from
#: any depth discontinuity of the model's projection (Sec. 3.2: flow near edges is
#: unreliable), px.
MARGIN_PX = 3.0
#: "Significant gradient magnitude" of Sec. 3.2 on the smoothed frame, intensity per px.
GRAD_MIN = 0.01
#: Grid step of the candidate flow points, px.
STEP_PX = 4
#: At most this many flow points, shared out over the segments round-robin.
MAX_POINTS = 200


@dataclass(frozen=True)
class FlowCue:
    """The optical-flow cue's settings (Sec. 3.2, Eq. 2).

    Attributes
    ----------
    weight : float, px^-2
        Weight of one flow target's residual (two rows, u and v) in the solve.
    window : int, px
        Side of the Lucas-Kanade integration window (odd).
    levels : int
        Pyramid levels above the base image (``maxLevel`` of ``calcOpticalFlowPyrLK``).
    """

    weight: float = 1.0
    window: int = 11
    levels: int = 2
    name: ClassVar[str] = "flow"

    def __post_init__(self):
        if not (self.weight > 0 and self.window % 2 == 1 and self.levels >= 0):
            raise ValueError("FlowCue: weight > 0, an odd window and levels >= 0 are "
                             f"required, got {self}")

    informs_shape: ClassVar[bool] = True

    @property
    def reach_px(self) -> int:
        """How far from a point the pyramid reads, px."""
        return (self.window // 2 + 4) * 2**self.levels

    def measure(self, frame) -> FlowForces:
        """The flow from frame ``k`` to ``k + 1`` at the model's interior points (Eq. 2).

        Measured in the frame's region of interest at pose ``k``; ``uv + f2d`` are the
        flow targets.
        """
        crop = frame.crop
        pts = interior_points(crop.render, frame.model, step=STEP_PX, margin=MARGIN_PX,
                              depth_jump_mm=DEPTH_JUMP_MM, gray=crop.prev_smooth,
                              grad_min=GRAD_MIN, max_points=MAX_POINTS,
                              mask=crop.interior)
        ff = flow_forces(crop.prev_u8, crop.gray_u8, pts, self, frame.flow_guess)
        ff.uv[:] += crop.offset
        return ff

    def forces(self, frame, view, measured) -> FlowForces | None:
        """Forces from the model's points at pose ``view`` to their flow targets."""
        if measured is None or not len(measured):
            return None
        target = measured.uv + measured.f2d  # Eq. (2): p_{k+1}
        uv_now = frame.camera.project(points_world(view.frames, measured.link, measured.local))
        return replace(measured, uv=uv_now, f2d=target - uv_now)

    def shape_forces(self, frame, view, measured, *, palm_length: bool = False):
        """The forces the shape refinement uses: :meth:`forces`."""
        return self.forces(frame, view, measured)


@dataclass(frozen=True)
class InteriorPoints:
    """Model points sampled inside the projected segments.

    Attributes
    ----------
    link : ndarray, shape (N,), int
    local : ndarray, shape (N, 3)
        Unit local coordinates (the renderer's hit point at the pixel).
    part : ndarray, shape (N,), int
    uv : ndarray, shape (N, 2), px
        Pixel centres.
    normal : ndarray, shape (N, 3)
        Camera-frame surface normals at the points.
    """

    link: np.ndarray
    local: np.ndarray
    part: np.ndarray
    uv: np.ndarray
    normal: np.ndarray

    def __len__(self) -> int:
        return len(self.link)

    def subset(self, keep: np.ndarray) -> InteriorPoints:
        """The points selected by a boolean mask or an index array."""
        return InteriorPoints(
            self.link[keep], self.local[keep], self.part[keep], self.uv[keep], self.normal[keep]
        )


def interior_mask(part: np.ndarray, depth: np.ndarray, margin: float, depth_jump_mm: float):
    """Pixels at least ``margin`` px from the silhouette and from depth jumps.

    Parameters
    ----------
    part : ndarray, shape (h, w), int
        Part index per pixel, -1 for the background.
    depth : ndarray, shape (h, w), mm
    margin : float, px
    depth_jump_mm : float, mm
        Neighbours whose depths differ by more than this are on a discontinuity.

    Returns
    -------
    mask : ndarray, shape (h, w), bool
    """
    fg = np.asarray(part) >= 0
    # Depth with the background far away: a fg/bg boundary is then a depth jump too.
    d = np.where(fg, np.asarray(depth, np.float32), np.float32(1e6)).astype(np.float32)
    cross3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    # A pixel is on a discontinuity if a 4-neighbour's depth differs by more than the jump.
    edge = (cv2.dilate(d, cross3) - d > depth_jump_mm) | (d - cv2.erode(d, cross3) > depth_jump_mm)
    free = (fg & ~edge).astype(np.uint8)
    if margin <= 0:
        return free.astype(bool)
    # Keep the pixels with no discontinuity closer than ``margin`` (a disk erosion).
    r = int(np.ceil(margin))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disk = ((xx * xx + yy * yy) < margin * margin).astype(np.uint8)
    return cv2.erode(free, disk, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)


def interior_points(
    render,
    model: HandModel,
    *,
    step: int,
    margin: float,
    depth_jump_mm: float,
    gray: np.ndarray | None = None,
    grad_min: float = 0.0,
    max_points: int | None = None,
    mask: np.ndarray | None = None,
) -> InteriorPoints:
    """Model points on a pixel grid inside the projected segments (Sec. 3.2).

    Parameters
    ----------
    render
        The model's projection at its current pose: an object with ``part``
        (H, W) int (-1 background), ``depth`` (H, W) mm, ``local`` (H, W, 3) unit
        local hit coordinates and ``normal`` (H, W, 3) camera-frame normals, such as
        ``handtrack.render.RenderResult``.
    model : HandModel
    step : int, px
        Grid step (the grid is aligned to multiples of ``step`` in the frame).
    margin, depth_jump_mm : float
        See :func:`interior_mask`.
    gray : ndarray, shape (H, W), float, optional
        A (smoothed) frame: with ``grad_min > 0`` only points whose central-difference
        gradient magnitude is at least ``grad_min`` (intensity per px) are kept.
    max_points : int, optional
        Keep at most this many, shared out over the segments round-robin (within a
        segment the largest gradients first if ``gray`` is given, otherwise spread
        over the segment).
    mask : ndarray, shape (H, W), bool, optional
        A precomputed :func:`interior_mask` of ``render`` (then ``margin`` and
        ``depth_jump_mm`` are not used).

    Returns
    -------
    InteriorPoints
    """
    part = np.asarray(render.part)
    H, W = part.shape
    ys, xs = np.nonzero(part[::step, ::step] >= 0)
    if len(xs) == 0:
        return _empty_points()
    ys, xs = ys * step, xs * step
    if mask is None:
        # Work in the bounding box of the silhouette (plus one pixel for the differences).
        x0, y0, x1, y1 = bbox(np.stack([xs, ys], -1).astype(float), step + 1, (H, W))
        mask = interior_mask(part[y0:y1, x0:x1], np.asarray(render.depth)[y0:y1, x0:x1],
                             margin, depth_jump_mm)
        keep = mask[ys - y0, xs - x0]
    else:
        keep = np.asarray(mask, bool)[ys, xs]
    xs, ys = xs[keep], ys[keep]
    score = None
    if gray is not None and grad_min > 0 and len(xs):
        g = np.asarray(gray, np.float32)
        xm, xp = np.clip(xs - 1, 0, W - 1), np.clip(xs + 1, 0, W - 1)
        ym, yp = np.clip(ys - 1, 0, H - 1), np.clip(ys + 1, 0, H - 1)
        gm = np.hypot(0.5 * (g[ys, xp] - g[ys, xm]), 0.5 * (g[yp, xs] - g[ym, xs]))
        sig = gm >= grad_min
        xs, ys, score = xs[sig], ys[sig], gm[sig]
    if max_points is not None and len(xs) > max_points:
        sel = _spread(part[ys, xs], score, max_points)
        xs, ys = xs[sel], ys[sel]
    p = part[ys, xs].astype(int)
    return InteriorPoints(
        link=np.asarray(model.part_link)[p],
        local=render.local[ys, xs].astype(float),
        part=p,
        uv=np.stack([xs, ys], -1).astype(float),
        normal=render.normal[ys, xs].astype(float),
    )


def _spread(part: np.ndarray, score: np.ndarray | None, n: int) -> np.ndarray:
    """Indices of ``n`` points shared out over the parts, round-robin.

    Within each part the points are ranked (by ``score`` descending, else in grid
    order, which interleaves them spatially when strided); then all parts' first
    points are taken, then their second ones, ... so that small segments (distal
    phalanges) keep their share instead of losing it to the textured palm.
    """
    m = len(part)
    if score is None:
        # Evenly strided within each part: a bit-reversal-like rank by position.
        key = np.zeros(m)
    else:
        key = -np.asarray(score, float)
    order = np.lexsort((key, part))  # by part, then best first
    sp = part[order]
    start = np.r_[0, np.flatnonzero(np.diff(sp)) + 1]
    counts = np.diff(np.r_[start, m])
    rank = np.arange(m) - np.repeat(start, counts)
    if score is None:
        # spread within a part: rank by position in the part's stride
        rank = _stride_rank(rank, np.repeat(counts, counts))
    pick = order[np.lexsort((key[order], rank))[:n]]
    return np.sort(pick)


def _stride_rank(i: np.ndarray, count: np.ndarray) -> np.ndarray:
    """A rank that visits ``0..count-1`` coarse-to-fine (by the bit-reversed index)."""
    bits = np.maximum(1, np.ceil(np.log2(np.maximum(count, 2)))).astype(int)
    out = np.zeros_like(i)
    for b in range(int(bits.max())):
        out |= ((i >> b) & 1) << np.maximum(bits - 1 - b, 0)
    return out


def _empty_points() -> InteriorPoints:
    return InteriorPoints(
        np.zeros(0, int), np.zeros((0, 3)), np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 3))
    )


def lk_flow(
    prev_gray: np.ndarray,
    gray: np.ndarray,
    uv: np.ndarray,
    cue: FlowCue = FlowCue(),
    guess: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pyramidal Lucas-Kanade flow with a forward-backward check (Sec. 3.2, Eq. 2).

    Both frames are cropped to the points' bounding box grown by the pyramid's
    reach before the pyramids are built.

    Parameters
    ----------
    prev_gray, gray : ndarray, shape (H, W), uint8 or float in [0, 1]
        Frames ``k`` and ``k + 1``.
    uv : ndarray, shape (N, 2), px
        Points in frame ``k``.
    cue : FlowCue
        ``window`` and ``levels``.
    guess : ndarray, shape (2,), px, optional
        A displacement of the whole hand to start from (``OPTFLOW_USE_INITIAL_FLOW``),
        for a jump beyond the pyramid's reach.

    Returns
    -------
    flow : ndarray, shape (N, 2), px
        Displacement from frame ``k`` to ``k + 1``.
    ok : ndarray, shape (N,), bool
        Tracked both ways with a forward-backward error within ``FB_MAX_PX``.
    fb_error : ndarray, shape (N,), px
    """
    uv = np.asarray(uv, float).reshape(-1, 2)
    n = len(uv)
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0)
    a, b = as_u8(prev_gray), as_u8(gray)
    win = (cue.window, cue.window)
    reach = cue.reach_px
    d = np.zeros(2) if guess is None else np.asarray(guess, float).reshape(2)
    x0, y0, x1, y1 = bbox(np.vstack([uv, uv + d]), reach, a.shape)
    a, b = a[y0:y1, x0:x1], b[y0:y1, x0:x1]
    p0 = (uv - [x0, y0]).astype(np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, LK_ITERS, LK_EPS)
    lvl = cue.levels
    if guess is None:
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(
            a, b, p0, None, winSize=win, maxLevel=lvl, criteria=crit)
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            b, a, p1, None, winSize=win, maxLevel=lvl, criteria=crit)
    else:
        init = cv2.OPTFLOW_USE_INITIAL_FLOW
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(
            a, b, p0, (p0 + d).astype(np.float32), winSize=win, maxLevel=lvl, criteria=crit,
            flags=init)
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            b, a, p1, (p1 - d).astype(np.float32), winSize=win, maxLevel=lvl, criteria=crit,
            flags=init)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1).astype(float)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb <= FB_MAX_PX)
    flow = (p1 - p0).reshape(-1, 2).astype(float)
    return flow, ok, fb


def flow_forces(
    prev_gray: np.ndarray,
    gray: np.ndarray,
    points: InteriorPoints,
    cue: FlowCue = FlowCue(),
    guess: np.ndarray | None = None,
) -> FlowForces:
    """Optical-flow forces of Eq. (2) at interior model points.

    Parameters
    ----------
    prev_gray, gray : ndarray, shape (H, W)
        Frame ``k`` (which the model's current pose fits) and frame ``k + 1``.
    points : InteriorPoints
        Flow points in frame ``k``, from :func:`interior_points` with
        ``grad_min = GRAD_MIN``.
    cue : FlowCue
    guess : ndarray, shape (2,), px, optional
        The hand's displacement to start from (:func:`lk_flow`).

    Returns
    -------
    FlowForces
        The vectors that pass the forward-backward check; ``weight`` is 1.
    """
    flow, ok, fb = lk_flow(prev_gray, gray, points.uv, cue, guess)
    return FlowForces(
        link=points.link[ok],
        local=points.local[ok],
        uv=points.uv[ok],
        f2d=flow[ok],  # Eq. (2): the flow e = (u, v) is the force
        weight=np.ones(int(ok.sum())),
        fb_error=fb[ok],
    )
