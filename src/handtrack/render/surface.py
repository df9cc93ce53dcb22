"""Surface normals and unit-local coordinates of rendered pixels, computed where read.

A rendering's depth and primitive buffers fix the surface point of every foreground
pixel; its outward normal (the ``n`` of the shading model, Sec. 4) and its unit-local
coordinates on its link (which name the model point a cue pulls on, Sec. 3.3) follow in
closed form. :class:`SurfaceBuffer` computes them only for the pixels indexed: the cues
read a few hundred pixels of a frame, far fewer than its foreground.
"""

from __future__ import annotations

import numpy as np

from .primitives import Primitive

__all__ = ["SurfaceBuffer"]

_I3 = np.eye(3)


class SurfaceBuffer:
    """A per-pixel surface quantity of a rendering, (H, W, 3) float32, computed where read.

    Indexing with two integer arrays ``buf[rows, cols]`` computes just those pixels,
    shape (N, 3) float32; a pair of slices ``buf[y0:y1, x0:x1]`` gives the buffer of
    that window (still lazy, indexed in window coordinates); ``np.asarray(buf)`` and
    any other index fill the whole frame once (cached). The cues read a few hundred
    pixels a frame, so filling the whole foreground would cost more than the casting.

    Parameters
    ----------
    ctx : dict
        What :func:`handtrack.render.render` cast, shared by the buffers of one
        rendering: ``pbuf`` (H, W) int16 primitive ids, ``zbuf`` (H, W) float32 depth
        mm, ``primitives``, ``Rc`` (P, 3, 3) and ``pc`` (P, 3) mm the primitive poses
        in the camera frame, ``xu``, ``yv``, ``kskew`` the pixel rays
        (:func:`.raycast.pixel_rays`). The dense frames are cached in it.
    which : {"normal", "local"}
        Unit outward normals, camera frame, or unit-local coordinates on the link.
    y0, x0 : int
        Top-left pixel of the window this buffer shows.
    size : tuple (h, w), optional
        Window size; default the whole image.
    """

    def __init__(self, ctx: dict, which: str, y0: int = 0, x0: int = 0, size=None):
        self._ctx, self._which, self._y0, self._x0 = ctx, which, y0, x0
        self._size = size or ctx["pbuf"].shape

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of the buffer (or of its window)."""
        return (*self._size, 3)

    def _dense(self) -> np.ndarray:
        cache = self._ctx.setdefault("dense", {})
        if self._which not in cache:
            c = self._ctx
            H, W = c["pbuf"].shape
            out = np.zeros((H, W, 3), np.float32)
            rows, cols = np.nonzero(c["pbuf"] >= 0)
            out[rows, cols] = _surface_at(c, rows, cols, self._which)
            cache[self._which] = out
        h, w = self._size
        return cache[self._which][self._y0 : self._y0 + h, self._x0 : self._x0 + w]

    def __array__(self, dtype=None, copy=None):
        a = self._dense()
        return a if dtype is None else a.astype(dtype)

    def __getitem__(self, key):
        if isinstance(key, tuple) and len(key) == 2:
            a, b = key
            if isinstance(a, slice) and isinstance(b, slice) and a.step is None and b.step is None:
                y0, y1, _ = a.indices(self._size[0])
                x0, x1, _ = b.indices(self._size[1])
                size = (max(y1 - y0, 0), max(x1 - x0, 0))
                return SurfaceBuffer(self._ctx, self._which, self._y0 + y0, self._x0 + x0, size)
            a, b = np.asarray(a), np.asarray(b)
            if a.dtype.kind in "iu" and b.dtype.kind in "iu" and "dense" not in self._ctx:
                rows, cols = np.broadcast_arrays(a + self._y0, b + self._x0)
                flat = _surface_at(self._ctx, rows.ravel(), cols.ravel(), self._which)
                return flat.reshape((*rows.shape, 3))
        return self._dense()[key]


def _surface_at(ctx: dict, rows: np.ndarray, cols: np.ndarray, which: str) -> np.ndarray:
    """Normals (``which="normal"``) or unit-local coordinates of pixels, (N, 3) float32.

    Each pixel's hit point is its ray ``K^-1 [u, v, 1]`` scaled by the depth buffer,
    moved into the frame of the primitive it shows.
    """
    pbuf, zbuf, prims = ctx["pbuf"], ctx["zbuf"], ctx["primitives"]
    Rc, pc, xu, yv, kskew = ctx["Rc"], ctx["pc"], ctx["xu"], ctx["yv"], ctx["kskew"]
    out = np.zeros((len(rows), 3), np.float32)
    pid = pbuf[rows, cols]
    z = zbuf[rows, cols].astype(float)
    Xc = np.stack([(xu[cols] + kskew * yv[rows]) * z, yv[rows] * z, z], 1)
    for i in np.unique(pid[pid >= 0]):
        sel = pid == i
        prim = prims[i]
        Xp = (Xc[sel] - pc[i]) @ Rc[i]  # primitive frame
        if which == "normal":
            out[sel] = _normals_local(prim, Xp) @ Rc[i].T
        else:
            if np.any(prim.p_local) or np.any(prim.R_local != _I3):
                Xp = Xp @ prim.R_local.T + prim.p_local  # link frame
            out[sel] = Xp / prim.unit
    return out


def _normals_local(prim: Primitive, X: np.ndarray) -> np.ndarray:
    """Outward unit normals at surface points of one primitive, in its frame.

    Parameters
    ----------
    prim : Primitive
    X : ndarray, shape (N, 3), mm, primitive frame
        Points on the primitive's surface. On a box or a cylinder the face a point is
        taken to lie on is the one it is closest to.

    Returns
    -------
    n : ndarray, shape (N, 3), primitive frame
    """
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    w, length, t = prim.size
    n = np.zeros_like(X)
    if prim.kind == "box":
        # distance to the nearer face of each slab, and the side of that face
        dx, dy, dz = w / 2 - np.abs(x), length / 2 - np.abs(y - length / 2), t / 2 - np.abs(z)
        kx = (dx <= dy) & (dx <= dz)
        ky = ~kx & (dy <= dz)
        kz = ~kx & ~ky
        n[:, 0] = np.where(kx, np.sign(x), 0.0)
        n[:, 1] = np.where(ky, np.sign(y - length / 2), 0.0)
        n[:, 2] = np.where(kz, np.sign(z), 0.0)
        return n
    if prim.kind == "cylinder":
        a, b = w / 2, t / 2
        side = np.abs(np.hypot(x / a, z / b) - 1.0) * min(a, b) <= np.minimum(
            np.abs(y), np.abs(length - y))
        n[:, 0] = np.where(side, x / a**2, 0.0)
        n[:, 2] = np.where(side, z / b**2, 0.0)
        n[:, 1] = np.where(side, 0.0, np.where(y > length / 2, 1.0, -1.0))
    elif prim.kind == "ellipsoid":
        n = X / (prim.size / 2) ** 2
    else:
        r0, r1, length, zr, s = prim.capsule_params()
        zp = z / zr  # round space
        ca = np.sqrt(1 - s * s)
        rad = np.hypot(x, zp)
        rad = np.where(rad > 0, rad, 1.0)
        body = np.stack([ca * x / rad, np.full_like(x, s), ca * zp / rad], 1)
        sph_a = np.stack([x, y, zp], 1) / r0
        sph_b = np.stack([x, y - length, zp], 1) / r1
        n = np.where((y < r0 * s)[:, None], sph_a,
                     np.where((y > length + r1 * s)[:, None], sph_b, body))
        n[:, 2] /= zr  # normals map with the inverse transpose of z = z_ratio z'
    return n / np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
