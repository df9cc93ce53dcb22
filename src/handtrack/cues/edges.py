"""The edge cue (Lu et al. 2003, Sec. 3.2, Eq. 1).

Canny edges of the new frame (OpenCV), and for each visible model contour point
its corresponding image edge point: the nearest edge along the projected contour
normal, within ``CueConfig.edge_window`` pixels, whose gradient direction agrees
with the normal (``|cos| >= CueConfig.edge_min_cos``). The force is
``f_edge = p_{k+1} - p_k`` (Eq. 1): from the model's contour point ``p_k`` to the
edge point ``p_{k+1}``, along the normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._image import as_u8, bbox
from .config import CueConfig
from .forces import EdgeForces

__all__ = ["EdgeMap", "edge_forces", "edge_map"]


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
    config: CueConfig | None = None,
    around: np.ndarray | None = None,
) -> EdgeMap:
    """Canny edges of a frame (Sec. 3.2), optionally only near some pixels.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8 or float in [0, 1]
    config : CueConfig, optional
        ``canny_low``, ``canny_high`` (on the Sobel gradient, L2), ``edge_window`` and
        ``edge_roi_pad``.
    around : ndarray, shape (N, 2), px, optional
        Contour points: Canny runs only in their bounding box grown by the search
        window and the pad (the edges elsewhere are never searched).

    Returns
    -------
    EdgeMap
    """
    config = config or CueConfig()
    img = as_u8(gray)
    h, w = img.shape
    if around is None or len(around) == 0:
        x0, y0, x1, y1 = 0, 0, w, h
    else:
        pad = config.edge_window + config.edge_roi_pad + 2
        x0, y0, x1, y1 = bbox(np.asarray(around, float), pad, (h, w))
    roi = img[y0:y1, x0:x1]
    if roi.size == 0:
        z = np.zeros((0, 0), np.int16)
        return EdgeMap(np.zeros((0, 0), np.uint8), z, z, x0, y0, (h, w))
    dx = cv2.Sobel(roi, cv2.CV_16S, 1, 0, ksize=3)
    dy = cv2.Sobel(roi, cv2.CV_16S, 0, 1, ksize=3)
    edges = cv2.Canny(dx, dy, config.canny_low * 8.0, config.canny_high * 8.0, L2gradient=True)
    return EdgeMap(edges, dx, dy, x0, y0, (h, w))


def edge_forces(emap: EdgeMap, contours, config: CueConfig | None = None) -> EdgeForces:
    """Edge forces of Eq. (1) at the model's contour points.

    Parameters
    ----------
    emap : EdgeMap
        Edges of the new frame ``k + 1`` (:func:`edge_map`).
    contours
        Visible contour points of the model at its current pose: any object with
        ``link`` (N,), ``local`` (N, 3), ``uv`` (N, 2) px and ``normal2d`` (N, 2) unit
        image normal, such as ``handtrack.render.ContourPoints``.
    config : CueConfig, optional
        ``edge_window`` (half length of the search) and ``edge_min_cos``.

    Returns
    -------
    EdgeForces
        Only the points with a matching edge; ``weight`` is the orientation
        agreement ``|cos|``.
    """
    config = config or CueConfig()
    uv = np.asarray(contours.uv, float).reshape(-1, 2)
    nrm = np.asarray(contours.normal2d, float).reshape(-1, 2)
    link = np.asarray(contours.link, int)
    local = np.asarray(contours.local, float).reshape(-1, 3)
    W = int(config.edge_window)
    # Offsets in order of distance: 0, +1, -1, +2, -2, ... so the first hit is the nearest.
    s = np.zeros(2 * W + 1)
    s[1::2] = np.arange(1, W + 1)
    s[2::2] = -np.arange(1, W + 1)
    pts = uv[:, None, :] + s[None, :, None] * nrm[:, None, :]  # (N, S, 2)
    px = np.floor(pts + 0.5).astype(np.intp)  # round half up: never skip a pixel
    h, w = emap.edges.shape
    xi = px[..., 0] - emap.x0
    yi = px[..., 1] - emap.y0
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    xi = np.where(inside, xi, 0)
    yi = np.where(inside, yi, 0)
    if h == 0 or w == 0:
        hit = np.zeros(inside.shape, bool)
        cos = np.zeros(inside.shape)
    else:
        hit = inside & (emap.edges[yi, xi] > 0)
        gx = emap.dx[yi, xi].astype(float)
        gy = emap.dy[yi, xi].astype(float)
        gn = np.hypot(gx, gy)
        cos = np.abs(gx * nrm[:, None, 0] + gy * nrm[:, None, 1]) / np.maximum(gn, 1e-9)
        hit &= cos >= config.edge_min_cos
    found = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    sel = np.flatnonzero(found)
    k = first[sel]
    # p_{k+1}: the centre of the matched edge pixel, seen along the normal.
    edge_px = px[sel, k].astype(float)
    dist = np.einsum("ni,ni->n", edge_px - uv[sel], nrm[sel])
    f2d = dist[:, None] * nrm[sel]  # Eq. (1): f_edge = p_{k+1} - p_k
    c = cos[sel, k]
    return EdgeForces(
        link=link[sel],
        local=local[sel],
        uv=uv[sel],
        f2d=f2d,
        weight=c,
        normal=nrm[sel],
        cos=c,
    )
