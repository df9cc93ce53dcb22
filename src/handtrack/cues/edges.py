"""The edge cue (Lu et al. 2003, Sec. 3.2, Eq. 1).

Canny edges of the new frame (OpenCV), and for each visible model contour point
its corresponding image edge point: the nearest edge along the projected contour
normal, within ``EdgeCue.window`` pixels, whose gradient direction agrees
with the normal (``|cos| >= EdgeCue.min_cos``) and, optionally, whose
polarity (dark-to-bright or bright-to-dark across the contour) is the one the
contour has in the frame the model fits. Contour samples with no image edge
behind them (between two phalanges of one finger) are left out first. The force is
``f_edge = p_{k+1} - p_k`` (Eq. 1): from the model's contour point ``p_k`` to the
edge point ``p_{k+1}``, along the normal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from ._image import DEPTH_JUMP_MM, SMOOTH_SIGMA, as_u8, bbox, sample_bilinear, sample_smoothed
from .forces import EdgeForces

__all__ = [
    "EdgeCue",
    "EdgeMap",
    "contour_edge_forces",
    "contour_polarity",
    "edge_forces",
    "edge_map",
    "occluding_mask",
]

#: Distance along the normal of the probes that read a contour's polarity and what lies
#: outside it, px.
PROBE_PX = 2.0
#: Contrast across a contour (intensity in [0, 1]) below which its polarity is not trusted.
POLARITY_MIN = 0.03
#: Margin of the region in which Canny runs beyond the search window, px.
ROI_PAD = 4
#: Low hysteresis threshold of ``cv2.Canny`` (3x3 Sobel of the uint8 frame, L2), grey levels/px.
CANNY_LOW = 5.0
#: High hysteresis threshold of ``cv2.Canny``, grey levels per pixel.
CANNY_HIGH = 20.0


@dataclass(frozen=True)
class EdgeCue:
    """The edge cue's settings (Sec. 3.2, Eq. 1).

    Attributes
    ----------
    weight : float, px^-2
        Weight of one contour sample's normal residual in the solve.
    window : int, px
        Half length of the search along the projected contour normal.
    min_cos : float
        An image edge is a candidate only if ``|cos|`` of the angle between its gradient
        and the contour normal is at least this (orientation agreement).
    """

    weight: float = 2.0
    window: int = 12
    min_cos: float = 0.8
    name: ClassVar[str] = "edges"

    #: Whether the cue's residuals also inform the shape refinement (Sec. 6).
    informs_shape: ClassVar[bool] = True

    def __post_init__(self):
        if not (self.weight > 0 and self.window >= 1 and 0 <= self.min_cos <= 1):
            raise ValueError("EdgeCue: weight > 0, window >= 1 and 0 <= min_cos <= 1 are "
                             f"required, got {self}")

    @property
    def reach_px(self) -> int:
        """How far from a contour point the search reads the frame, px."""
        return self.window + ROI_PAD + 2

    def measure(self, frame) -> EdgeForces | None:
        """The forces at the pose of frame ``k``, in the frame's region of interest.

        Only when the frame's first iteration starts there (``frame.contours_k`` traced).
        """
        if frame.contours_k is None:
            return None
        crop = frame.crop
        return contour_edge_forces(frame.gray, frame.contours_k, frame.render_k, self,
                                   prev_gray=crop.prev_smooth, emap=edge_map(crop.gray_u8, self),
                                   offset=crop.offset, part_map=crop.part)

    def forces(self, frame, view, measured) -> EdgeForces:
        """Eq. (1) at the model's pose ``view``: toward the edges of the new frame."""
        if view.at_k and measured is not None:
            return measured
        return contour_edge_forces(frame.gray, view.contours, view.render, self,
                                   prev_gray=frame.prev_gray)

    def shape_forces(self, frame, view, measured, *, palm_length: bool = False) -> EdgeForces:
        """The forces the shape refinement uses: those of the rounded ends left out.

        A fingertip's end (and, with ``palm_length``, the palm's end where the fingers
        start) is modelled square where the hand is rounded: its edge lies inside, a
        bias the pose step lives with but the shape step would learn.
        """
        fe = self.forces(frame, view, None)
        part = frame.model.link_part[fe.link]
        cap = (fe.local[:, 1] > 0.98) & (part > 0) & (part % 3 == 0)
        if palm_length:
            cap |= (part == 0) & (fe.local[:, 1] > 0.8)
        return fe.subset(~cap)


@dataclass(frozen=True)
class EdgeMap:
    """Canny edges and the Sobel gradient they came from, in a region of interest.

    Attributes
    ----------
    edges : ndarray, shape (h, w), uint8
        Non-zero on edge pixels of the region.
    dx, dy : ndarray, shape (h, w), int16
        OpenCV's unnormalised 3x3 Sobel derivatives of the uint8 frame (8 x gray
        levels per px).
    x0, y0 : int
        Top-left pixel of the region in the frame.
    shape : tuple of int
        ``(H, W)`` of the whole frame.
    """

    edges: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    x0: int
    y0: int
    shape: tuple[int, int]

    def full(self) -> np.ndarray:
        """The edge map at frame size, shape (H, W), uint8 (zero outside the region)."""
        out = np.zeros(self.shape, np.uint8)
        h, w = self.edges.shape
        out[self.y0 : self.y0 + h, self.x0 : self.x0 + w] = self.edges
        return out


def edge_map(
    gray: np.ndarray,
    cue: EdgeCue = EdgeCue(),
    *,
    around: np.ndarray | None = None,
) -> EdgeMap:
    """Canny edges of a frame (Sec. 3.2), optionally only near some pixels.

    The hysteresis thresholds are ``CANNY_LOW`` and ``CANNY_HIGH``.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8 or float in [0, 1]
    cue : EdgeCue
        ``window``.
    around : ndarray, shape (N, 2), px, optional
        Contour points: Canny runs only in their bounding box grown by the search
        window and the pad (the edges elsewhere are never searched).

    Returns
    -------
    EdgeMap
    """
    img = as_u8(gray)
    h, w = img.shape
    if around is None or len(around) == 0:
        x0, y0, x1, y1 = 0, 0, w, h
    else:
        pad = cue.window + ROI_PAD + 2
        x0, y0, x1, y1 = bbox(np.asarray(around, float), pad, (h, w))
    roi = img[y0:y1, x0:x1]
    if roi.size == 0:
        z = np.zeros((0, 0), np.int16)
        return EdgeMap(np.zeros((0, 0), np.uint8), z, z, x0, y0, (h, w))
    dx = cv2.Sobel(roi, cv2.CV_16S, 1, 0, ksize=3)
    dy = cv2.Sobel(roi, cv2.CV_16S, 0, 1, ksize=3)
    edges = cv2.Canny(dx, dy, CANNY_LOW * 8.0, CANNY_HIGH * 8.0, L2gradient=True)
    return EdgeMap(edges, dx, dy, x0, y0, (h, w))


def contour_polarity(
    prev_gray: np.ndarray,
    uv: np.ndarray,
    normal: np.ndarray,
    *,
    presmoothed: bool = False,
) -> np.ndarray:
    """Edge polarity of the model's contour points in the frame the model fits.

    Parameters
    ----------
    prev_gray : ndarray, shape (H, W)
        Frame ``k`` (the model's pose fits it).
    uv : ndarray, shape (N, 2), px
    normal : ndarray, shape (N, 2)
        Outward unit image normals.
    presmoothed : bool
        ``prev_gray`` is already the float frame smoothed with ``SMOOTH_SIGMA``.

    Returns
    -------
    polarity : ndarray, shape (N,)
        +1 where the outside is brighter than the inside, -1 where darker, 0 where the
        contrast is below ``POLARITY_MIN`` (either polarity is then accepted).
    """
    d = PROBE_PX * np.asarray(normal, float)
    probes = np.vstack([uv + d, uv - d])
    if presmoothed:
        s = sample_bilinear(prev_gray, probes)
    else:  # the frame smoothed around the probes only
        s = sample_smoothed(prev_gray, probes, SMOOTH_SIGMA)
    diff = s[: len(uv)] - s[len(uv):]
    return np.where(np.abs(diff) >= POLARITY_MIN, np.sign(diff), 0.0)


def occluding_mask(contours, render) -> np.ndarray:
    """Contour points that are true image edges: background or a depth jump outside.

    A contour sample of one segment whose outside neighbour (``PROBE_PX``
    along the outward normal) is the adjacent segment at nearly the same depth (a
    joint between phalanges) has no image edge to match and is left out.

    Parameters
    ----------
    contours
        Contour points (``uv``, ``normal2d``, ``points`` camera-frame mm).
    render
        The model's projection they came from (``part``, ``depth``).

    Returns
    -------
    keep : ndarray, shape (N,), bool
    """
    uv = np.asarray(contours.uv, float).reshape(-1, 2)
    out = uv + PROBE_PX * np.asarray(contours.normal2d, float).reshape(-1, 2)
    depth = np.asarray(render.depth)
    h, w = depth.shape
    x = np.clip(np.floor(out[:, 0] + 0.5).astype(int), 0, w - 1)
    y = np.clip(np.floor(out[:, 1] + 0.5).astype(int), 0, h - 1)
    z_out = depth[y, x]
    z_in = np.asarray(contours.points, float).reshape(-1, 3)[:, 2]
    bg = np.asarray(render.part)[y, x] < 0
    return bg | (z_out - z_in > DEPTH_JUMP_MM)


def edge_forces(
    emap: EdgeMap,
    contours,
    cue: EdgeCue = EdgeCue(),
    *,
    polarity: np.ndarray | None = None,
    parts: tuple[np.ndarray, np.ndarray] | None = None,
) -> EdgeForces:
    """Edge forces of Eq. (1) at the model's contour points.

    Parameters
    ----------
    emap : EdgeMap
        Edges of the new frame ``k + 1`` (:func:`edge_map`).
    contours
        Visible contour points of the model at its current pose: any object with
        ``link`` (N,), ``local`` (N, 3), ``uv`` (N, 2) px and ``normal2d`` (N, 2) unit
        outward image normal, such as ``handtrack.render.ContourPoints`` (select the
        true image edges first with :func:`occluding_mask`).
    cue : EdgeCue
        ``window`` (half length of the search) and ``min_cos``.
    polarity : ndarray, shape (N,), optional
        Expected sign of ``grad I . n`` (:func:`contour_polarity`); edges of the
        other sign are rejected, 0 accepts both.
    parts : (part_map, part), optional
        The model's part map (in the pixels of ``uv``) and each point's part. An edge
        met inside another finger's projection is left to that finger: a phalanx's
        search does not stop there. Without it a finger that has lost its own edges
        (hidden, or just reappearing) is drawn onto its neighbour's, and the two
        then stay together.

    Returns
    -------
    EdgeForces
        Only the points with a matching edge; ``weight`` is the orientation
        agreement ``|cos|``.
    """
    uv = np.asarray(contours.uv, float).reshape(-1, 2)
    nrm = np.asarray(contours.normal2d, float).reshape(-1, 2)
    link = np.asarray(contours.link, int)
    local = np.asarray(contours.local, float).reshape(-1, 3)
    px = _search_pixels(uv, nrm, int(cue.window))
    hit, cos = _edge_hits(emap, px, nrm, cue.min_cos, polarity, parts)
    found = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    sel = np.flatnonzero(found)
    k = first[sel]
    # p_{k+1}: the centre of the matched edge pixel, seen along the normal.
    edge_px = px[sel, k].astype(float)
    dist = np.einsum("ni,ni->n", edge_px - uv[sel], nrm[sel])
    f2d = dist[:, None] * nrm[sel]  # Eq. (1): f_edge = p_{k+1} - p_k
    c = cos[sel, k]
    return EdgeForces(link=link[sel], local=local[sel], uv=uv[sel], f2d=f2d, weight=c,
                      normal=nrm[sel], cos=c)


def _search_pixels(uv: np.ndarray, nrm: np.ndarray, W: int) -> np.ndarray:
    """The pixels along each contour normal within ``W``, nearest first, shape (N, 2 W + 1, 2).

    Offsets 0, +1, -1, +2, -2, ... so that the first hit is the nearest; each point
    rounded half up (never skipping a pixel).
    """
    s = np.zeros(2 * W + 1)
    s[1::2] = np.arange(1, W + 1)
    s[2::2] = -np.arange(1, W + 1)
    pts = uv[:, None, :] + s[None, :, None] * nrm[:, None, :]  # (N, S, 2)
    return np.floor(pts + 0.5).astype(np.intp)


def _edge_hits(emap: EdgeMap, px: np.ndarray, nrm: np.ndarray, min_cos: float,
               polarity: np.ndarray | None,
               parts: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """Which search pixels ``px`` (N, S, 2) are matching edges, and their ``|cos|``, (N, S).

    An edge pixel of ``emap`` matches when its gradient agrees with the contour normal
    (``|cos| >= min_cos``) and, as :func:`edge_forces` says, in polarity and finger.
    """
    h, w = emap.edges.shape
    hit = np.zeros(px.shape[:2], bool)
    cos = np.zeros(px.shape[:2])
    if not (h and w and len(px)):
        return hit, cos
    xi = px[..., 0] - emap.x0
    yi = px[..., 1] - emap.y0
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    lin = np.where(inside, yi * w + xi, 0).ravel()
    cand = np.flatnonzero(inside.ravel() & (emap.edges.ravel()[lin] > 0))
    # Orientation (and polarity) only at the edge pixels met.
    li = lin[cand]
    gx = emap.dx.ravel()[li].astype(float)
    gy = emap.dy.ravel()[li].astype(float)
    point = cand // px.shape[1]
    ni = nrm[point]
    signed = (gx * ni[:, 0] + gy * ni[:, 1]) / np.maximum(np.hypot(gx, gy), 1e-9)
    ok = np.abs(signed) >= min_cos
    if parts is not None:
        ok &= ~_in_other_finger(parts, px.reshape(-1, 2)[cand], point)
    if polarity is not None:
        pol = np.asarray(polarity, float).reshape(-1)[point]
        ok &= (pol == 0) | (np.sign(signed) == pol)
    hit.ravel()[cand[ok]] = True
    cos.ravel()[cand] = np.abs(signed)
    return hit, cos


def _in_other_finger(parts: tuple[np.ndarray, np.ndarray], pp: np.ndarray,
                     point: np.ndarray) -> np.ndarray:
    """Whether each pixel ``pp`` (n, 2) lies in the projection of another finger than its point's.

    ``parts`` is ``(part_map, part)``, as in :func:`edge_forces`; ``point`` indexes ``part``.
    """
    pmap, own = parts
    ph, pw = pmap.shape
    there = pmap[np.clip(pp[:, 1], 0, ph - 1), np.clip(pp[:, 0], 0, pw - 1)]
    mine = np.asarray(own, int)[point]
    # fingers are parts 1-15, three a finger; the palm (0) and background (-1)
    return (there > 0) & (mine > 0) & ((there - 1) // 3 != (mine - 1) // 3)


@dataclass(frozen=True)
class _Contours:
    link: np.ndarray
    local: np.ndarray
    uv: np.ndarray
    normal2d: np.ndarray


def contour_edge_forces(
    gray: np.ndarray,
    contours,
    render,
    cue: EdgeCue = EdgeCue(),
    *,
    prev_gray: np.ndarray | None = None,
    emap: EdgeMap | None = None,
    offset: np.ndarray | None = None,
    part_map: np.ndarray | None = None,
) -> EdgeForces:
    """The whole edge cue: true-edge contour samples, Canny near them, Eq. (1) forces.

    Parameters
    ----------
    gray : ndarray, shape (H, W)
        Frame ``k + 1`` (or, with ``emap``, only the frame's size matters).
    contours
        The model's visible occluding contours (``handtrack.render.ContourPoints``).
    render
        The model's projection the contours came from.
    cue : EdgeCue
    prev_gray : ndarray, shape (H, W), optional
        Frame ``k``: if given, matched edges must have the contour's polarity in it.
    emap : EdgeMap, optional
        Precomputed edges of ``gray`` (otherwise computed around the contours).
    offset : ndarray, shape (2,), px, optional
        With ``emap``, ``prev_gray`` and ``part_map`` cropped to a region of interest
        (``prev_gray`` then smoothed with ``SMOOTH_SIGMA``): the region's top-left pixel.
        The returned forces are in full-frame pixels either way.
    part_map : ndarray, shape (h, w), int, optional
        The rendering's part map in the pixels of the region (default ``render.part``).

    Returns
    -------
    EdgeForces
    """
    keep = occluding_mask(contours, render)
    off = np.zeros(2) if offset is None else np.asarray(offset, float)
    uv = np.asarray(contours.uv, float).reshape(-1, 2) - off
    nrm = np.asarray(contours.normal2d, float).reshape(-1, 2)
    pol = None
    if prev_gray is not None:
        pol = contour_polarity(prev_gray, uv, nrm, presmoothed=offset is not None)[keep]
    c = _Contours(link=np.asarray(contours.link)[keep], local=np.asarray(contours.local)[keep],
                  uv=uv[keep], normal2d=nrm[keep])
    if emap is None:
        emap = edge_map(gray, cue, around=c.uv)
    parts = None
    if getattr(contours, "part", None) is not None:
        pmap = np.asarray(render.part) if part_map is None else part_map
        parts = (pmap, np.asarray(contours.part)[keep])
    fe = edge_forces(emap, c, cue, polarity=pol, parts=parts)
    if offset is not None:
        fe.uv[:] += off  # a fresh array: back to full-frame pixels
    return fe
