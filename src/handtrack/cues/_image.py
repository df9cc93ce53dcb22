"""Small image helpers shared by the cues (private)."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["as_float", "as_u8", "bbox", "sample_bilinear", "sample_smoothed", "smoothed"]

#: A jump of the model's depth between neighbouring pixels larger than this is a depth
#: discontinuity (a self-occlusion edge), mm.
DEPTH_JUMP_MM = 4.0
#: Gaussian pre-smoothing of the frames for the polarity probes and the gradients of
#: Eq. (7) and (9), px.
SMOOTH_SIGMA = 1.0


def as_u8(gray: np.ndarray) -> np.ndarray:
    """A gray frame as uint8: uint8 is kept, floats in [0, 1] are scaled by 255."""
    gray = np.asarray(gray)
    if gray.ndim != 2:
        raise ValueError(f"a gray frame must be 2-D, got shape {gray.shape}")
    if gray.dtype == np.uint8:
        return gray
    return np.clip(np.rint(gray * 255.0), 0, 255).astype(np.uint8)


def as_float(gray: np.ndarray) -> np.ndarray:
    """A gray frame as float32 intensities in [0, 1] (uint8 is divided by 255)."""
    gray = np.asarray(gray)
    if gray.ndim != 2:
        raise ValueError(f"a gray frame must be 2-D, got shape {gray.shape}")
    if gray.dtype == np.uint8:
        return gray.astype(np.float32) * np.float32(1.0 / 255.0)
    return gray.astype(np.float32, copy=False)


def smoothed(gray: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing, float32, kernel cut at 2 sigma; ``sigma <= 0``: the float frame."""
    g = as_float(gray)
    if sigma <= 0:
        return g
    k = 2 * int(np.ceil(2 * sigma)) + 1
    return cv2.GaussianBlur(g, (k, k), sigma)


def bbox(uv: np.ndarray, pad: float, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer box ``(x0, y0, x1, y1)`` (exclusive ends) around pixels ``uv`` (N, 2)."""
    h, w = shape
    if len(uv) == 0:
        return 0, 0, 0, 0
    lo = np.floor(uv.min(0) - pad).astype(int)
    hi = np.ceil(uv.max(0) + pad).astype(int) + 1
    return max(lo[0], 0), max(lo[1], 0), min(hi[0], w), min(hi[1], h)


def sample_bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` (H, W) at pixels ``uv`` (N, 2); edges are clamped."""
    h, w = img.shape
    u = np.clip(uv[:, 0], 0, w - 1.000001)
    v = np.clip(uv[:, 1], 0, h - 1.000001)
    x0 = u.astype(np.intp)
    y0 = v.astype(np.intp)
    ax = u - x0
    ay = v - y0
    if not (ax.any() or ay.any()):  # pixel centres (the cues' grid points): no blending
        return img[y0, x0]
    i00 = img[y0, x0]
    i01 = img[y0, x0 + 1]
    i10 = img[y0 + 1, x0]
    i11 = img[y0 + 1, x0 + 1]
    return (i00 * (1 - ax) + i01 * ax) * (1 - ay) + (i10 * (1 - ax) + i11 * ax) * ay


def sample_smoothed(gray: np.ndarray, uv: np.ndarray, sigma: float) -> np.ndarray:
    """``sample_bilinear(smoothed(gray, sigma), uv)``, smoothing only the window read.

    The window holds the samples' pixels and a margin of the kernel's half width, so
    its smoothed pixels are the whole frame's: the cost follows the points, not the
    frame.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8 or float in [0, 1]
    uv : ndarray, shape (N, 2), px
    sigma : float, px

    Returns
    -------
    samples : ndarray, shape (N,), intensity in [0, 1]
    """
    gray = np.asarray(gray)
    uv = np.asarray(uv, float).reshape(-1, 2)
    if not len(uv) or not np.isfinite(uv).all():
        return sample_bilinear(smoothed(gray, sigma), uv)
    h, w = gray.shape
    m = int(np.ceil(2 * sigma)) + 1 if sigma > 0 else 0
    u = np.clip(uv[:, 0], 0, w - 1.000001)
    v = np.clip(uv[:, 1], 0, h - 1.000001)
    x0, y0 = max(int(u.min()) - m, 0), max(int(v.min()) - m, 0)
    x1, y1 = min(int(u.max()) + 2 + m, w), min(int(v.max()) + 2 + m, h)
    g = smoothed(gray[y0:y1, x0:x1], sigma)
    return sample_bilinear(g, uv - np.array([x0, y0], float))
