"""Finger segmentation of the hand outline (Lu et al. 2003, Sec. 3.2, Fig. 1d).

The outline of the hand is split into the five fingers by base points:

* between two neighbouring fingers the base point (``B_i``, ``B_j`` of Fig. 1d) is
  the most concave point of the outline between their tips, found with a
  k-curvature operator (the curvature-finding operator of [6]);
* for the end fingers (thumb, little finger) curvature cannot find the outer base
  point ``B_0``; by symmetry it is the outline point at the same arc length from
  the tip as the inner base point ``B_1``.

The edges between a finger's two base points are that finger's segment. Because the
base points move between frames, corresponding points are matched after a
normalisation by arc length: each side of a finger (base to tip, tip to base) is
resampled at the same fractions of its length in both frames, so that base points
match base points and tips match tips (Sec. 3.2). The displacement of matched
points is the edge force of Eq. (1).

This path suits the open, roughly fronto-parallel hand of Fig. 1(b, d), where the
five fingers are separate on the outline; fingertips are labelled by the nearest
projected model fingertip.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..model import HandModel
from .forces import PointForces

__all__ = [
    "FingerSegmentation",
    "OutlineForces",
    "hand_mask",
    "hand_outline",
    "k_curvature",
    "match_fingers",
    "outline_forces",
    "segment_fingers",
]


def hand_mask(gray: np.ndarray, dark_background: bool = True, k: float = 5.0) -> np.ndarray:
    """Hand silhouette of a frame with a plain background: a threshold and the largest region.

    Otsu's threshold splits the frame into a background class and the rest; the
    background's median and spread (median absolute deviation) then set the final
    threshold ``median + k * 1.4826 MAD``, low enough to keep the shaded side of the
    hand that Otsu's threshold alone cuts off.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8 or float in [0, 1]
    dark_background : bool
        The hand is brighter than the background (else the image is inverted first).
    k : float
        Threshold in background standard deviations.

    Returns
    -------
    mask : ndarray, shape (H, W), bool
    """
    g = np.asarray(gray)
    if g.dtype != np.uint8:
        g = np.clip(np.rint(g * 255.0), 0, 255).astype(np.uint8)
    if not dark_background:
        g = 255 - g
    t, _ = cv2.threshold(g, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    bg = g[g <= t].astype(float)
    med = float(np.median(bg)) if bg.size else 0.0
    mad = float(np.median(np.abs(bg - med))) if bg.size else 0.0
    thr = min(t, med + k * max(1.4826 * mad, 1.0))
    bw = (g > thr).astype(np.uint8)
    bw = cv2.morphologyEx(bw, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(bw, connectivity=8)
    if n <= 1:
        return np.zeros(g.shape, bool)
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return lab == big


def hand_outline(mask: np.ndarray) -> np.ndarray:
    """The outer outline of the largest region of a mask.

    Returns
    -------
    outline : ndarray, shape (M, 2), px
        Every boundary pixel in order (``cv2.CHAIN_APPROX_NONE``), counter-clockwise
        in the image (y down) as OpenCV returns outer contours.
    """
    m = np.ascontiguousarray(np.asarray(mask, bool).astype(np.uint8))
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=cv2.contourArea)
    return c.reshape(-1, 2).astype(float)


def k_curvature(outline: np.ndarray, k: int) -> np.ndarray:
    """Signed k-curvature: the turning angle from ``p[i-k] -> p[i]`` to ``p[i] -> p[i+k]``.

    Parameters
    ----------
    outline : ndarray, shape (M, 2)
        A closed outline (:func:`hand_outline`).
    k : int
        Support of the operator, in outline points.

    Returns
    -------
    angle : ndarray, shape (M,), radians in (-pi, pi]
        Of the same sign as the outline's overall turning at convex points
        (fingertips) and of the opposite sign at concave ones (finger valleys); the
        sign is normalised so that convex is positive.
    """
    p = np.asarray(outline, float)
    a = p - np.roll(p, k, axis=0)
    b = np.roll(p, -k, axis=0) - p
    ang = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))
    # Orientation of the whole outline (shoelace): make convex turns positive.
    area2 = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    return ang if area2 >= 0 else -ang


@dataclass(frozen=True)
class FingerSegmentation:
    """The outline split into fingers (Fig. 1d).

    Attributes
    ----------
    outline : ndarray, shape (M, 2), px
    tips : ndarray, shape (5,), int
        Outline index of each fingertip, thumb .. little.
    bases : ndarray, shape (5, 2), int
        Outline indices of each finger's two base points, in outline order around
        the finger (the segment runs ``bases[f, 0] -> tips[f] -> bases[f, 1]``).
    valleys : ndarray, shape (4,), int
        The four curvature base points between neighbouring fingers.
    """

    outline: np.ndarray
    tips: np.ndarray
    bases: np.ndarray
    valleys: np.ndarray

    def side(self, f: int, which: int) -> np.ndarray:
        """Outline points of one side of finger ``f``, always from the base to the tip.

        ``which = 0`` is the side ``bases[f, 0] -> tip``; ``which = 1`` the side
        ``bases[f, 1] -> tip`` (traversed backwards).
        """
        m = len(self.outline)
        if which == 0:
            idx = _arc(self.bases[f, 0], self.tips[f], m)
        else:
            idx = _arc(self.tips[f], self.bases[f, 1], m)[::-1]
        return self.outline[idx]


def _arc(i: int, j: int, m: int) -> np.ndarray:
    """Indices from ``i`` to ``j`` inclusive, increasing modulo ``m``."""
    n = (j - i) % m
    return (i + np.arange(n + 1)) % m


def _arclen(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def segment_fingers(
    outline: np.ndarray, tips_hint: np.ndarray, k: int | None = None
) -> FingerSegmentation:
    """Split a hand outline into the five fingers (Sec. 3.2).

    Parameters
    ----------
    outline : ndarray, shape (M, 2), px
        Hand outline (:func:`hand_outline`).
    tips_hint : ndarray, shape (5, 2), px
        Approximate fingertips, thumb .. little (e.g. the projected model
        fingertips); each is snapped to the nearest outline point.
    k : int, optional
        Support of the curvature operator; default ``M / 60`` (at least 3).

    Returns
    -------
    FingerSegmentation

    Raises
    ------
    ValueError
        If the tips are not in thumb .. little order around the outline.
    """
    p = np.asarray(outline, float)
    m = len(p)
    k = max(3, m // 60) if k is None else int(k)
    curv = k_curvature(p, k)
    d = np.linalg.norm(p[None, :, :] - np.asarray(tips_hint, float)[:, None, :], axis=2)
    tips = np.argmin(d, axis=1)
    # The fingers must appear in order around the outline (either direction).
    order = np.argsort(tips)
    cyc = [list(np.roll(order, -s)) for s in range(5)]
    if list(range(5)) in cyc:
        step = 1
    elif list(range(4, -1, -1)) in cyc:
        step = -1
    else:
        raise ValueError("fingertips are not in thumb..little order along the outline")
    if step == -1:  # walk the outline the other way so that thumb -> little increases
        p = p[::-1].copy()
        curv = curv[::-1].copy()
        tips = (m - 1 - tips) % m
    valleys = np.zeros(4, int)
    for f in range(4):  # the most concave point between neighbouring tips
        idx = _arc(tips[f], tips[f + 1], m)[1:-1]
        valleys[f] = idx[np.argmin(curv[idx])]
    bases = np.zeros((5, 2), int)
    for f in range(1, 4):
        bases[f] = [valleys[f - 1], valleys[f]]
    # End fingers: symmetry about the tip (the outer base at the inner base's arc length).
    bases[0] = [_walk(p, tips[0], -1, _arclen(p[_arc(tips[0], valleys[0], m)])[-1]), valleys[0]]
    bases[4] = [valleys[3], _walk(p, tips[4], +1, _arclen(p[_arc(valleys[3], tips[4], m)])[-1])]
    return FingerSegmentation(outline=p, tips=tips, bases=bases, valleys=valleys)


def _walk(p: np.ndarray, start: int, direction: int, length: float) -> int:
    """Index reached walking the outline from ``start`` until the arc length ``length``."""
    m = len(p)
    idx = (start + direction * np.arange(m // 2)) % m
    s = _arclen(p[idx])
    return int(idx[min(int(np.searchsorted(s, length)), len(idx) - 1)])


def _resample(side: np.ndarray, n: int) -> np.ndarray:
    """``n`` points at equal fractions of the arc length of a polyline (base to tip)."""
    s = _arclen(side)
    if s[-1] <= 0:
        return np.repeat(side[:1], n, axis=0)
    t = np.linspace(0.0, 1.0, n) * s[-1]
    return np.stack([np.interp(t, s, side[:, 0]), np.interp(t, s, side[:, 1])], -1)


def match_fingers(
    seg_k: FingerSegmentation, seg_k1: FingerSegmentation, n_per_side: int = 20
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corresponding outline points of two frames after the normalisation of Sec. 3.2.

    Each finger side is resampled at the same fractions of its length in both
    frames (base points and tips correspond; the segment lengths are normalised).

    Returns
    -------
    p_k, p_k1 : ndarray, shape (10 n, 2), px
        Matched points in frame ``k`` and ``k + 1``.
    finger : ndarray, shape (10 n,), int
        Finger of each pair, 0 thumb .. 4 little.
    """
    a, b, fid = [], [], []
    for f in range(5):
        for which in (0, 1):
            a.append(_resample(seg_k.side(f, which), n_per_side))
            b.append(_resample(seg_k1.side(f, which), n_per_side))
            fid.append(np.full(n_per_side, f))
    return np.concatenate(a), np.concatenate(b), np.concatenate(fid)


@dataclass(frozen=True)
class OutlineForces(PointForces):
    """Edge forces from matched finger outlines (Eq. 1 with the Sec. 3.2 segmentation).

    Unlike :class:`~handtrack.cues.forces.EdgeForces` the displacement is a full 2-D
    vector (the normalisation also matches points along the finger).

    Attributes
    ----------
    finger : ndarray, shape (N,), int
    """

    finger: np.ndarray = None  # type: ignore[assignment]

    @property
    def cue(self) -> str:  # noqa: D102
        return "edge"


def outline_forces(
    render,
    model: HandModel,
    seg_model: FingerSegmentation,
    seg_image: FingerSegmentation,
    n_per_side: int = 20,
) -> OutlineForces:
    """Edge forces ``f = p_{k+1} - p_k`` (Eq. 1) from the segmented outlines.

    Parameters
    ----------
    render
        The model's projection (``part``, ``local`` per pixel) whose silhouette gave
        ``seg_model``.
    model : HandModel
    seg_model : FingerSegmentation
        Segmentation of the model's projected outline (frame ``k``).
    seg_image : FingerSegmentation
        Segmentation of the hand outline in frame ``k + 1``.
    n_per_side : int

    Returns
    -------
    OutlineForces
        At the model points under the matched model-outline points.
    """
    p_k, p_k1, finger = match_fingers(seg_model, seg_image, n_per_side)
    part = np.asarray(render.part)
    h, w = part.shape
    x = np.clip(np.rint(p_k[:, 0]).astype(int), 0, w - 1)
    y = np.clip(np.rint(p_k[:, 1]).astype(int), 0, h - 1)
    pid = part[y, x].astype(int)
    ok = pid >= 0
    return OutlineForces(
        link=np.asarray(model.part_link)[pid[ok]],
        local=np.asarray(render.local, float)[y[ok], x[ok]],
        uv=p_k[ok],
        f2d=(p_k1 - p_k)[ok],  # Eq. (1)
        weight=np.ones(int(ok.sum())),
        finger=finger[ok],
    )
