"""The edge cue (Lu et al. 2003, Sec. 3.2, Eq. 1).

Canny edges of the new frame (OpenCV), and for each visible model contour point
its corresponding image edge point: the nearest edge along the projected contour
normal, within ``CueConfig.edge_window`` pixels, whose gradient direction agrees
with the normal (``|cos| >= CueConfig.edge_min_cos``) and, optionally, whose
polarity (dark-to-bright or bright-to-dark across the contour) is the one the
contour has in the frame the model fits. Contour samples with no image edge
behind them (between two phalanges of one finger) are left out first. The force is
``f_edge = p_{k+1} - p_k`` (Eq. 1): from the model's contour point ``p_k`` to the
edge point ``p_{k+1}``, along the normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..model import THUMB_PARTS
from ..render.raycast import nearest_pixels
from ..render.shading import lambertian_intensity
from ._image import as_u8, bbox, sample_bilinear, smoothed
from .config import CueConfig
from .forces import EdgeForces

__all__ = [
    "EdgeMap",
    "contour_edge_forces",
    "contrast_mask",
    "contour_polarity",
    "edge_forces",
    "edge_map",
    "occluding_mask",
    "predicted_contrast",
]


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


def contour_polarity(
    prev_gray: np.ndarray,
    uv: np.ndarray,
    normal: np.ndarray,
    config: CueConfig | None = None,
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
    config : CueConfig, optional
        ``edge_probe_px`` (distance of the two probes), ``edge_polarity_min`` and
        ``smooth_sigma``.
    presmoothed : bool
        ``prev_gray`` is already the float frame smoothed with ``smooth_sigma``.

    Returns
    -------
    polarity : ndarray, shape (N,)
        +1 where the outside is brighter than the inside, -1 where darker, 0 where the
        contrast is below ``edge_polarity_min`` (either polarity is then accepted).
    """
    config = config or CueConfig()
    g = prev_gray if presmoothed else smoothed(prev_gray, config.smooth_sigma)
    d = config.edge_probe_px * np.asarray(normal, float)
    diff = sample_bilinear(g, uv + d) - sample_bilinear(g, uv - d)
    return np.where(np.abs(diff) >= config.edge_polarity_min, np.sign(diff), 0.0)


def occluding_mask(
    contours, render, config: CueConfig | None = None, *, with_inner: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Contour points that are true image edges: background or a depth jump outside.

    A contour sample of one segment whose outside neighbour (``edge_probe_px``
    along the outward normal) is the adjacent segment at nearly the same depth (a
    joint between phalanges) has no image edge to match and is left out.

    Parameters
    ----------
    contours
        Contour points (``uv``, ``normal2d``, ``points`` camera-frame mm).
    render
        The model's projection they came from (``part``, ``depth``).
    config : CueConfig, optional
        ``edge_probe_px``, ``depth_jump_mm``.

    Returns
    -------
    keep : ndarray, shape (N,), bool
    inner : ndarray, shape (N,), bool
        With ``with_inner``: the points whose outside is the hand itself (a finger
        over the palm or over another finger), not the background.
    """
    config = config or CueConfig()
    uv = np.asarray(contours.uv, float).reshape(-1, 2)
    out = uv + config.edge_probe_px * np.asarray(contours.normal2d, float).reshape(-1, 2)
    depth = np.asarray(render.depth)
    h, w = depth.shape
    x = np.clip(np.floor(out[:, 0] + 0.5).astype(int), 0, w - 1)
    y = np.clip(np.floor(out[:, 1] + 0.5).astype(int), 0, h - 1)
    z_out = depth[y, x]
    z_in = np.asarray(contours.points, float).reshape(-1, 3)[:, 2]
    bg = np.asarray(render.part)[y, x] < 0
    keep = bg | (z_out - z_in > config.depth_jump_mm)
    return (keep, ~bg) if with_inner else keep


def predicted_contrast(render, uv: np.ndarray, normal: np.ndarray, light, albedo=1.0,
                       config: CueConfig | None = None) -> np.ndarray:
    """The contrast the model's own shading predicts across its contour points.

    The Lambertian intensity ``L(l_p, q)`` of Eq. (5) (the light fitted in the first
    frame, the rendering's normals) read ``edge_probe_px`` inside and outside each
    point: a finger over the palm whose side faces the light as the palm does is
    predicted to show no edge there.

    Parameters
    ----------
    render
        The model's projection the points came from (``part``, ``normal``).
    uv : ndarray, shape (N, 2), px
    normal : ndarray, shape (N, 2)
        Outward unit image normals.
    light : handtrack.render.Light
    albedo : float or ndarray, shape (n_parts,)
    config : CueConfig, optional

    Returns
    -------
    contrast : ndarray, shape (N,)
        ``|L_out - L_in|``; NaN where a probe falls on the background.
    """
    config = config or CueConfig()
    uv = np.asarray(uv, float).reshape(-1, 2)
    d = config.edge_probe_px * np.asarray(normal, float).reshape(-1, 2)
    part = np.asarray(render.part)
    a = np.asarray(albedo, float)
    side = []
    for p in (uv + d, uv - d):
        r, c, ok = nearest_pixels(p, part.shape)
        pid = np.where(ok, part[r, c], -1)
        n = np.asarray(render.normal[r, c], float).reshape(-1, 3)
        rho = a[np.maximum(pid, 0)] if a.ndim == 1 else a
        side.append(np.where(pid >= 0, lambertian_intensity(n, rho, light), np.nan))
    return np.abs(side[0] - side[1])


def contrast_mask(inner: np.ndarray, polarity: np.ndarray | None, config: CueConfig,
                  predicted: np.ndarray | None = None,
                  part: np.ndarray | None = None) -> np.ndarray:
    """Which contour points to match: an inner contour only where an edge is expected.

    Where a finger lies over the palm or another finger the model puts an occluding
    contour, but skin meets skin there and the image often has no edge: the search
    then stops at whatever edge is nearest (a crease, a shading boundary) and drags the
    finger onto it. On the synthetic rotate-flex sequence under a side light, with the
    true shape, the thumb over the palm was pulled this way: its MCP 7.5 px off on
    average, 1.9 px with the inner contours kept only where the last frame's contrast
    across them reaches ``edge_polarity_min``. ``CueConfig.inner_edge_contrast`` says
    which contrast decides: ``"image"``, frame ``k``'s (a curled finger the model has
    not yet reached loses its contours too, its probes both on the palm); ``"model"``,
    the model's predicted shading (:func:`predicted_contrast`); ``"either"``; ``"off"``
    keeps all. A point on the background keeps its search whatever its contrast.
    ``CueConfig.inner_edge_scope`` ``"thumb"`` checks the thumb's contours only: the
    thumb is the finger that lies over the palm, while the other fingers' inner
    contours are mostly a curled finger's, which the check drops when the model lags.

    Parameters
    ----------
    inner : ndarray, shape (N,), bool
        From :func:`occluding_mask` (``with_inner``).
    polarity : ndarray, shape (N,) or None
        :func:`contour_polarity` in frame ``k`` (0: no contrast); None: unknown.
    config : CueConfig
    predicted : ndarray, shape (N,), optional
        :func:`predicted_contrast` (NaN: unknown); None: unknown.
    part : ndarray, shape (N,), int, optional
        Each point's model part (``ContourPoints.part``); needed by the ``"thumb"``
        scope, without it every point is checked.
    """
    mode = config.inner_edge_contrast
    img = None if polarity is None else np.asarray(polarity) != 0
    pred = None if predicted is None else np.asarray(predicted, float)
    if mode == "image":
        seen = img
    elif mode == "model":
        seen = None if pred is None else ~(pred < config.edge_polarity_min)  # NaN: keep
    elif mode == "either":
        if pred is None or img is None:
            seen = img if pred is None else ~(pred < config.edge_polarity_min)
        else:  # where the model cannot tell (NaN), the image decides
            seen = img | (pred >= config.edge_polarity_min)
    else:
        seen = None
    if seen is None:
        return np.ones(len(inner), bool)
    return ~_checked_points(inner, config, part) | seen


def _checked_points(inner: np.ndarray, config: CueConfig, part: np.ndarray | None = None):
    """Which contour points :func:`contrast_mask` checks: the inner ones in the scope.

    The callers predict the contrast of these only.
    """
    checked = np.asarray(inner, bool)
    if config.inner_edge_scope == "thumb" and part is not None:
        checked = checked & np.isin(part, THUMB_PARTS)
    return checked


def _predicted_where(checked, render, uv, normal, light, albedo, config) -> np.ndarray:
    """:func:`predicted_contrast` at the ``checked`` points, NaN at the others."""
    pred = np.full(len(checked), np.nan)
    if checked.any():
        pred[checked] = predicted_contrast(render, uv[checked], normal[checked], light, albedo,
                                           config)  # fmt: skip
    return pred


def edge_forces(
    emap: EdgeMap,
    contours,
    config: CueConfig | None = None,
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
    config : CueConfig, optional
        ``edge_window`` (half length of the search) and ``edge_min_cos``.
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
    hit = np.zeros(px.shape[:2], bool)
    cos = np.zeros(px.shape[:2])
    if h and w and len(uv):
        xi = px[..., 0] - emap.x0
        yi = px[..., 1] - emap.y0
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        lin = np.where(inside, yi * w + xi, 0).ravel()
        cand = np.flatnonzero(inside.ravel() & (emap.edges.ravel()[lin] > 0))
        # Orientation (and polarity) only at the edge pixels met.
        li = lin[cand]
        gx = emap.dx.ravel()[li].astype(float)
        gy = emap.dy.ravel()[li].astype(float)
        ni = nrm[cand // px.shape[1]]
        signed = (gx * ni[:, 0] + gy * ni[:, 1]) / np.maximum(np.hypot(gx, gy), 1e-9)
        ok = np.abs(signed) >= config.edge_min_cos
        if parts is not None:
            pmap, own = parts
            ph, pw = pmap.shape
            pp = px.reshape(-1, 2)[cand]
            there = pmap[np.clip(pp[:, 1], 0, ph - 1), np.clip(pp[:, 0], 0, pw - 1)]
            mine = np.asarray(own, int)[cand // px.shape[1]]
            # fingers are parts 1-15, three a finger; the palm (0) and background (-1)
            other = (there > 0) & (mine > 0) & ((there - 1) // 3 != (mine - 1) // 3)
            ok &= ~other
        if polarity is not None:
            pol = np.asarray(polarity, float).reshape(-1)[cand // px.shape[1]]
            ok &= (pol == 0) | (np.sign(signed) == pol)
        hit.ravel()[cand[ok]] = True
        cos.ravel()[cand] = np.abs(signed)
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
    config: CueConfig | None = None,
    *,
    prev_gray: np.ndarray | None = None,
    emap: EdgeMap | None = None,
    light=None,
    albedo=1.0,
) -> EdgeForces:
    """The whole edge cue: true-edge contour samples, Canny near them, Eq. (1) forces.

    Parameters
    ----------
    gray : ndarray, shape (H, W)
        Frame ``k + 1``.
    contours
        The model's visible occluding contours (``handtrack.render.ContourPoints``).
    render
        The model's projection the contours came from.
    config : CueConfig, optional
    prev_gray : ndarray, shape (H, W), optional
        Frame ``k``: if given, matched edges must have the contour's polarity in it.
    emap : EdgeMap, optional
        Precomputed edges of ``gray`` (otherwise computed around the contours).
    light : handtrack.render.Light, optional
        With ``albedo``, for the model's predicted contrast (:func:`contrast_mask`).
    albedo : float or ndarray, shape (n_parts,)

    Returns
    -------
    EdgeForces
    """
    config = config or CueConfig()
    keep, inner = occluding_mask(contours, render, config, with_inner=True)
    uv = np.asarray(contours.uv, float).reshape(-1, 2)
    nrm = np.asarray(contours.normal2d, float).reshape(-1, 2)
    pol = None if prev_gray is None else contour_polarity(prev_gray, uv, nrm, config)
    pred, part = None, getattr(contours, "part", None)
    if light is not None and config.inner_edge_contrast in ("model", "either"):
        pred = _predicted_where(_checked_points(inner, config, part), render, uv, nrm, light,
                                albedo, config)  # fmt: skip
    keep &= contrast_mask(inner, pol, config, pred, part)
    c = _Contours(
        link=np.asarray(contours.link)[keep],
        local=np.asarray(contours.local)[keep],
        uv=uv[keep],
        normal2d=nrm[keep],
    )
    pol = None if pol is None else pol[keep]
    if emap is None:
        emap = edge_map(gray, config, around=c.uv)
    parts = None
    if getattr(contours, "part", None) is not None:
        parts = (np.asarray(render.part), np.asarray(contours.part)[keep])
    return edge_forces(emap, c, config, polarity=pol, parts=parts)
