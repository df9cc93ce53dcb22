"""Compiled z-buffer loop of :func:`handtrack.render.render`.

The array version in :mod:`.raycast` casts each primitive's pixel window with some
thirty whole-window numpy operations (ray directions, the quadric's roots, the slab,
the masks), each writing a temporary window: the renderings are then the largest stage
of a tracked frame (docs/benchmarks.md). This loop does the same arithmetic per pixel, in
the same order and in float64 (``error_model="numpy"``: a division by zero gives
inf or nan as in numpy), compiled by numba, so it writes the same depth, primitive
and part buffers. Per-primitive constants are computed by the caller exactly as the
array version computes them (:func:`.raycast._kernel_params`). Without numba the
array version is used instead: this loop as plain Python would be far slower.
"""

from __future__ import annotations

import math

from .._numba import HAVE_NUMBA, njit  # without numba raycast keeps its array version

__all__ = ["BOX", "CAPSULE", "CYLINDER", "ELLIPSOID", "HAVE_NUMBA", "cast"]

BOX, CYLINDER, CAPSULE, ELLIPSOID = 0, 1, 2, 3
_INF = math.inf
_NAN = math.nan


@njit(cache=True, inline="always")
def _max(a, b):
    """``np.maximum`` of two floats: nan if either is nan."""
    if a != a or b != b:
        return _NAN
    return a if a >= b else b


@njit(cache=True, inline="always")
def _min(a, b):
    """``np.minimum`` of two floats: nan if either is nan."""
    if a != a or b != b:
        return _NAN
    return a if a <= b else b


@njit(cache=True, inline="always", error_model="numpy")
def _sphere(o0, o1, o2, d0, d1, d2, r):
    """Near root and discriminant of ``|o + t d| = r`` (``raycast._sphere_hit``)."""
    A = d0 * d0 + d1 * d1 + d2 * d2
    B = o0 * d0 + o1 * d1 + o2 * d2
    c0 = o1 * d2 - o2 * d1
    c1 = o2 * d0 - o0 * d2
    c2 = o0 * d1 - o1 * d0
    disc = r * r * A - (c0 * c0 + c1 * c1 + c2 * c2)
    return (-B - math.sqrt(_max(disc, 0.0))) / A, disc


@njit(cache=True, error_model="numpy")
def cast(kinds, par, M, o, bboxes, parts, xu, yv, kskew, near, zbuf, pbuf, qbuf):
    """Cast every primitive's pixel window into the z-buffer, in primitive order.

    Parameters
    ----------
    kinds : int64 (P,)
        :data:`BOX`, :data:`CYLINDER`, :data:`CAPSULE` or :data:`ELLIPSOID`.
    par : float64 (P, 8)
        Per-primitive constants (:func:`.raycast._kernel_params`).
    M : float64 (P, 3, 3)
        Camera-to-primitive rotations.
    o : float64 (P, 3)
        The camera centre in each primitive frame (the capsule's in its round space).
    bboxes : int64 (P, 4)
        Pixel windows ``(v0, v1, u0, u1)``.
    parts : int64 (P,)
    xu, yv, kskew
        :func:`.raycast.pixel_rays`.
    near : float
    zbuf : float32 (H, W); pbuf, qbuf : int16 (H, W)
        Updated in place: a hit nearer than the buffer and beyond ``near`` wins.
    """
    for i in range(kinds.shape[0]):
        v0, v1, u0, u1 = bboxes[i, 0], bboxes[i, 1], bboxes[i, 2], bboxes[i, 3]
        if v1 <= v0 or u1 <= u0:
            continue
        kind = kinds[i]
        p = par[i]
        ox, oy, oz = o[i, 0], o[i, 1], o[i, 2]
        m00, m01, m02 = M[i, 0, 0], M[i, 0, 1], M[i, 0, 2]
        m10, m11, m12 = M[i, 1, 0], M[i, 1, 1], M[i, 1, 2]
        m20, m21, m22 = M[i, 2, 0], M[i, 2, 1], M[i, 2, 2]
        # d_k = (M_k0 x + M_k2) + (M_k1 + M_k0 k) y, as raycast.render groups it
        g0, g1, g2 = m01 + m00 * kskew, m11 + m10 * kskew, m21 + m20 * kskew
        for v in range(v0, v1):
            y = yv[v]
            for u in range(u0, u1):
                x = xu[u]
                d0 = (m00 * x + m02) + g0 * y
                d1 = (m10 * x + m12) + g1 * y
                d2 = (m20 * x + m22) + g2 * y
                if kind == BOX:  # p = lo (3), hi (3)
                    i0 = 1.0 / d0
                    a, b = (p[0] - ox) * i0, (p[3] - ox) * i0
                    tn, tf = _min(a, b), _max(a, b)
                    i1 = 1.0 / d1
                    a, b = (p[1] - oy) * i1, (p[4] - oy) * i1
                    tn, tf = _max(tn, _min(a, b)), _min(tf, _max(a, b))
                    i2 = 1.0 / d2
                    a, b = (p[2] - oz) * i2, (p[5] - oz) * i2
                    tn, tf = _max(tn, _min(a, b)), _min(tf, _max(a, b))
                    t, hit = tn, tn <= tf
                elif kind == CYLINDER:  # p = 1/a, 1/b, length; o = (o_x/a, o_y, o_z/b)
                    dx, dz = d0 * p[0], d2 * p[1]
                    A = dx * dx + dz * dz
                    B = ox * dx + oz * dz
                    cr = ox * dz - oz * dx
                    disc = A - cr * cr
                    sq = math.sqrt(_max(disc, 0.0))
                    t0 = (-B - sq) / A
                    t1 = (-B + sq) / A
                    i1 = 1.0 / d1
                    a, b = (0.0 - oy) * i1, (p[2] - oy) * i1
                    tn = _max(t0, _min(a, b))
                    tf = _min(t1, _max(a, b))
                    t, hit = tn, (disc >= 0) and (tn <= tf)
                elif kind == CAPSULE:  # p = r0, r1, length, 1/zr, c2, r0 s, k0, r1 s
                    dz = d2 * p[3]
                    m4 = d0 * d0 + d1 * d1 + dz * dz
                    m3 = ox * d0 + oy * d1 + oz * dz
                    k2 = p[4] * m4 - d1 * d1
                    k1 = p[4] * m3 - oy * d1 + p[5] * d1
                    h = k1 * k1 - p[6] * k2
                    tb = (-k1 - math.sqrt(_max(h, 0.0))) / k2
                    yb = oy + tb * d1
                    body = (h >= 0) and (yb > p[5]) and (yb < p[2] + p[7])
                    ta, da = _sphere(ox, oy, oz, d0, d1, dz, p[0])
                    tc, dc = _sphere(ox, oy - p[2], oz, d0, d1, dz, p[1])
                    if body:
                        t = tb
                    else:
                        t = _min(ta if da >= 0 else _INF, tc if dc >= 0 else _INF)
                    hit = body or (da >= 0) or (dc >= 0)
                else:  # ELLIPSOID, p = 1/e (3); o = o / e
                    t, disc = _sphere(ox, oy, oz, d0 * p[0], d1 * p[1], d2 * p[2], 1.0)
                    hit = disc >= 0
                if hit and t > near and t < zbuf[v, u]:
                    zbuf[v, u] = t
                    pbuf[v, u] = i
                    qbuf[v, u] = parts[i]
