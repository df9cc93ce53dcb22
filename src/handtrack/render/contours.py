"""Visible occluding contours of rendered primitives: the model edges of Sec. 3.2.

Every contour generator here is analytic and is either a straight segment or an
ellipse in the primitive frame, seen from the camera centre ``o'`` (primitive frame):

* elliptic cylinder ``(x/a)^2 + (z/b)^2 = 1``: the two generators where the view ray
  grazes the side, ``(o'x/a) cos th + (o'z/b) sin th = 1`` (the normal
  ``(cos th / a, 0, sin th / b)`` is orthogonal to the ray), and the arcs of the two
  cap rims between a front-facing and a back-facing face;
* box: the edges between a front-facing and a back-facing face;
* tapered capsule (round cone in ``z' = z / z_ratio``): the two body generators where
  the cone's normal ``n`` satisfies ``n . o' = r0`` and, on each end sphere, the arc of
  its contour circle that lies on the cap;
* ellipsoid: its contour ellipse.

Samples are spaced about ``spacing_px`` apart in the image and kept when visible: the
pixel ``inward_px`` inside the silhouette (against the image normal) shows the same
primitive in the depth buffer, and the sample's own pixel does not show another solid
in front of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..kinematics import LinkFrames, cross
from ..model import HandModel
from .primitives import model_primitives
from .raycast import RenderResult, camera_poses, nearest_pixels

__all__ = ["ContourPoints", "contour_points", "occluding_contours"]

_I3 = np.eye(3)
_MAX_SAMPLES = 20000  # per piece: a guard against a solid touching the camera


@dataclass(frozen=True)
class ContourPoints:
    """Samples of visible occluding contours.

    Attributes
    ----------
    link : ndarray, shape (N,), int
    part : ndarray, shape (N,), int
    prim : ndarray, shape (N,), int
        Index into the rendered primitives.
    local : ndarray, shape (N, 3)
        Unit-local coordinates on ``link`` (``kinematics.points_world(frames, link, local)``
        gives the world point).
    points : ndarray, shape (N, 3), mm, camera frame
        The contour points (on the surface).
    uv : ndarray, shape (N, 2), px
        Their projections (ideal pinhole).
    normal2d : ndarray, shape (N, 2)
        Unit outward normal of the silhouette curve in the image (pointing off the part).
    """

    link: np.ndarray
    part: np.ndarray
    prim: np.ndarray
    local: np.ndarray
    points: np.ndarray
    uv: np.ndarray
    normal2d: np.ndarray

    def __len__(self) -> int:
        return len(self.link)


class _Pieces:
    """Contour pieces of all primitives, in their primitive frames."""

    def __init__(self):
        self.seg = []  # (pid, X0, X1, m): segments X0 -> X1, outward hint m
        self.ring = []  # (pid, C, E1, E2, P0, Dg, cap, k, flip): X = C + E1 cos + E2 sin

    def segment(self, i, X0, X1, m):
        self.seg.append((i, X0, X1, m))

    def ellipse(self, i, C, E1, E2, P0, Dg, cap, k, flip=False):
        """Ellipse ``X(b) = C + E1 cos b + E2 sin b``.

        Its outward hint is ``unit(Dg * (X - P0)) + cap`` (the smooth normal, plus the
        other face's normal at a crease); a sample is on the contour where
        ``(k0 + k1 cos b + k2 sin b < 0) != flip``.
        """
        self.ring.append((i, C, E1, E2, P0, Dg, cap, k, flip))


def _box(prim, o, i, pcs: _Pieces):
    lo, hi = prim.local_bounds()
    front = {}
    for k in range(3):
        front[k, -1] = o[k] < lo[k]
        front[k, 1] = o[k] > hi[k]
    for k in range(3):
        i1, i2 = [a for a in range(3) if a != k]
        for s1 in (-1, 1):
            for s2 in (-1, 1):
                if front[i1, s1] == front[i2, s2]:
                    continue
                X0 = np.zeros(3)
                X0[i1] = hi[i1] if s1 > 0 else lo[i1]
                X0[i2] = hi[i2] if s2 > 0 else lo[i2]
                X1 = X0.copy()
                X0[k], X1[k] = lo[k], hi[k]
                pcs.segment(i, X0, X1, s1 * _I3[i1] + s2 * _I3[i2])


def _cylinder(prim, o, i, pcs: _Pieces):
    a, length, b = prim.size[0] / 2, prim.size[1], prim.size[2] / 2
    A, B = o[0] / a, o[2] / b
    rho = np.hypot(A, B)
    if rho > 1:  # (o'x/a) cos th + (o'z/b) sin th = 1: the two grazing generators
        phi = np.arctan2(B, A)
        for th in (phi + np.arccos(1 / rho), phi - np.arccos(1 / rho)):
            c, s = np.cos(th), np.sin(th)
            pcs.segment(i, np.array([a * c, 0.0, b * s]), np.array([a * c, length, b * s]),
                        np.array([c / a, 0.0, s / b]))
    for yc, sgn in ((0.0, -1.0), (length, 1.0)):
        cap_front = bool(o[1] < 0) if sgn < 0 else bool(o[1] > length)
        C = np.array([0.0, yc, 0.0])
        # side at angle b faces the camera where 1 - A cos b - B sin b < 0
        pcs.ellipse(i, C, np.array([a, 0.0, 0.0]), np.array([0.0, 0.0, b]), C,
                    np.array([1 / a**2, 0.0, 1 / b**2]), np.array([0.0, sgn, 0.0]),
                    np.array([1.0, -A, -B]), flip=cap_front)


def _sphere(i, eye, q, r, sc, pcs: _Pieces, cap=None):
    """Contour circle of the sphere (centre q, radius r) of a space scaled by ``sc``."""
    v = eye - q
    dist = np.linalg.norm(v)
    if dist <= r:
        return
    vh = v / dist
    e1 = cross(vh, _I3[np.argmin(np.abs(vh))])
    e1 /= np.linalg.norm(e1)
    e2 = cross(vh, e1)
    cos_a = r / dist
    sin_a = np.sqrt(1 - cos_a * cos_a)
    if cap is None:
        k = np.array([-1.0, 0.0, 0.0])
    else:  # keep n'_y < s (cap "<") or n'_y > s (cap ">"), n' the round-space normal
        s, side = cap
        k = np.array([cos_a * vh[1] - s, sin_a * e1[1], sin_a * e2[1]])
        k = k if side == "<" else -k
    pcs.ellipse(i, sc * (q + r * cos_a * vh), sc * r * sin_a * e1, sc * r * sin_a * e2,
                sc * q, 1 / (r * sc**2), np.zeros(3), k)


def _capsule(prim, o, i, pcs: _Pieces):
    r0, r1, length, zr, s = prim.capsule_params()
    sc = np.array([1.0, 1.0, zr])
    c = o / sc  # the eye in the round space
    ca = np.sqrt(1 - s * s)
    rho = np.hypot(c[0], c[2])
    k = (r0 - s * c[1]) / ca  # body normal n = (ca cos f, s, ca sin f) with n . c = r0
    if rho > abs(k):
        psi = np.arctan2(c[2], c[0])
        for phi in (psi + np.arccos(k / rho), psi - np.arccos(k / rho)):
            n = np.array([ca * np.cos(phi), s, ca * np.sin(phi)])
            pcs.segment(i, sc * (r0 * n), sc * (length * _I3[1] + r1 * n), n / sc)
    _sphere(i, c, np.zeros(3), r0, sc, pcs, cap=(s, "<"))
    _sphere(i, c, length * _I3[1], r1, sc, pcs, cap=(s, ">"))


def _ellipsoid(prim, o, i, pcs: _Pieces):
    e = prim.size / 2
    _sphere(i, o / e, np.zeros(3), 1.0, e, pcs)


_BUILD = {"box": _box, "cylinder": _cylinder, "capsule": _capsule, "ellipsoid": _ellipsoid}


def _counts(length_px, spacing_px, minimum):
    n = np.ceil(np.nan_to_num(length_px, nan=0.0, posinf=0.0) / spacing_px)
    return np.clip(n, minimum, _MAX_SAMPLES).astype(np.intp)


def _ramp(n):
    """Index of each sample within its piece, and the piece of each sample."""
    piece = np.repeat(np.arange(len(n)), n)
    start = np.cumsum(n) - n
    return np.arange(piece.size) - start[piece], piece


def _to_cam(Rc, pc, pid, X):
    return np.einsum("nij,nj->ni", Rc[pid], X) + pc[pid]


def contour_points(
    primitives, camera: Camera, result: RenderResult, spacing_px: float = 2.0,
    inward_px: float = 1.0, occlusion_mm: float = 1.0, near_mm: float = 1.0,
) -> ContourPoints:
    """Visible occluding contours of rendered primitives (module docstring: which curves).

    Parameters
    ----------
    primitives : sequence of Primitive
        Those ``result`` was rendered from, in the same order.
    camera : Camera
        The camera ``result`` was rendered with.
    result : RenderResult
    spacing_px : float
        Approximate distance between neighbouring samples in the image, px.
    inward_px : float
        Offset of the visibility probe against the image normal, px. Above 0.71 px the
        probe's nearest pixel lies inside a locally straight silhouette.
    occlusion_mm : float
        A sample is also dropped when its own pixel shows another solid more than this
        in front of it (the sample is just behind an occluding edge).
    near_mm : float
        Samples closer to the camera plane are dropped.

    Returns
    -------
    ContourPoints
    """
    primitives = tuple(primitives)
    if len(primitives) != len(result.primitives):
        raise ValueError("primitives must be those the result was rendered from")
    Rc, pc = camera_poses(primitives, camera)
    pcs = _pieces(primitives, result, Rc, pc)
    samples = [(np.zeros(0, np.intp), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))]
    if pcs.seg:
        samples.append(_segment_samples(pcs.seg, Rc, pc, camera, spacing_px, near_mm))
    if pcs.ring:
        samples.append(_ring_samples(pcs.ring, Rc, pc, camera, spacing_px, near_mm))
    pid, Xp, Tp, mp = (np.concatenate(a) for a in zip(*samples, strict=True))

    Xc = _to_cam(Rc, pc, pid, Xp)
    front = Xc[:, 2] > near_mm
    pid, Xp, Xc, Tp, mp = pid[front], Xp[front], Xc[front], Tp[front], mp[front]
    uv = camera.project_camera(Xc)
    n2, ok = _image_normals(camera, Rc, pid, Xc, Tp, mp)
    # Visible: the pixel inward_px inside the silhouette shows the same primitive ...
    r, c, inside = nearest_pixels(uv - inward_px * n2, result.shape)
    vis = ok & inside & (result.prim[r, c] == pid)
    # ... and the point's own pixel does not show another solid in front of it
    r, c, inside = nearest_pixels(uv, result.shape)
    vis &= ~(inside & (result.prim[r, c] != pid) & (result.depth[r, c] < Xc[:, 2] - occlusion_mm))

    pid, Xp, Xc, uv, n2 = pid[vis], Xp[vis], Xc[vis], uv[vis], n2[vis]
    links = np.array([pr.link for pr in primitives], np.intp)[pid]
    parts = np.array([pr.part for pr in primitives], np.intp)[pid]
    return ContourPoints(link=links, part=parts, prim=pid, local=_unit_local(primitives, pid, Xp),
                         points=Xc, uv=uv, normal2d=n2)


def _pieces(primitives: tuple, result: RenderResult, Rc: np.ndarray, pc: np.ndarray) -> _Pieces:
    """The contour pieces of every primitive that shows in ``result``."""
    pcs = _Pieces()
    for i, prim in enumerate(primitives):
        v0, v1, u0, u1 = result.bboxes[i]
        if prim.is_empty or v1 <= v0 or u1 <= u0:
            continue
        if not np.any(result.prim[v0:v1, u0:u1] == i):
            continue  # hidden or off-screen
        _BUILD[prim.kind](prim, -Rc[i].T @ pc[i], i, pcs)
    return pcs


def _segment_samples(seg: list, Rc, pc, camera: Camera, spacing_px: float, near_mm: float):
    """Samples of the straight pieces: primitive, point, tangent, outward hint (primitive frame).

    Each segment in front of the camera gets samples about ``spacing_px`` apart in the
    image, both ends included.
    """
    sp = np.array([s[0] for s in seg])
    X0, X1, m = (np.array([s[j] for s in seg]) for j in (1, 2, 3))
    Z0, Z1 = _to_cam(Rc, pc, sp, X0), _to_cam(Rc, pc, sp, X1)
    ok = (Z0[:, 2] > near_mm) & (Z1[:, 2] > near_mm)
    with np.errstate(divide="ignore", invalid="ignore"):
        lpx = np.linalg.norm(camera.project_camera(Z1) - camera.project_camera(Z0), axis=1)
    n = np.where(ok, _counts(lpx, spacing_px, 1) + 1, 0)
    j, piece = _ramp(n)
    tau = (j / (n[piece] - 1))[:, None]
    return sp[piece], X0[piece] + tau * (X1 - X0)[piece], (X1 - X0)[piece], m[piece]


def _ring_samples(ring: list, Rc, pc, camera: Camera, spacing_px: float, near_mm: float):
    """Samples of the elliptic pieces, as :func:`_segment_samples`, on their contour arcs.

    Each ellipse in front of the camera gets samples about ``spacing_px`` apart along its
    image perimeter (at least 8); those off the arc (``(k0 + k1 cos b + k2 sin b < 0) !=
    flip``) are dropped.
    """
    rp = np.array([r[0] for r in ring])
    C, E1, E2, P0, Dg, cap, k = (np.array([r[j] for r in ring]) for j in range(1, 8))
    flip = np.array([r[8] for r in ring], bool)
    b8 = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    Xr = C[:, None] + E1[:, None] * np.cos(b8)[:, None] + E2[:, None] * np.sin(b8)[:, None]
    Zr = np.einsum("rij,rkj->rki", Rc[rp], Xr) + pc[rp][:, None]
    ok = np.all(Zr[..., 2] > near_mm, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv8 = camera.project_camera(Zr.reshape(-1, 3)).reshape(-1, 8, 2)
    perim = np.linalg.norm(uv8 - np.roll(uv8, 1, axis=1), axis=2).sum(1)
    n = np.where(ok, _counts(perim, spacing_px, 8), 0)
    j, piece = _ramp(n)
    beta = 2 * np.pi * j / n[piece]
    cb, sb = np.cos(beta)[:, None], np.sin(beta)[:, None]
    X = C[piece] + E1[piece] * cb + E2[piece] * sb
    ns = Dg[piece] * (X - P0[piece])
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    kk = k[piece]
    keep = (kk[:, 0] + kk[:, 1] * cb[:, 0] + kk[:, 2] * sb[:, 0] < 0) != flip[piece]
    return (rp[piece][keep], X[keep], (E2[piece] * cb - E1[piece] * sb)[keep],
            (ns + cap[piece])[keep])


def _image_normals(camera: Camera, Rc, pid, Xc, Tp, mp) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward image normals of the samples, shape (N, 2), and where they are defined.

    The image of the tangent ``Tp`` turned a quarter, on the side of the image of the
    outward hint ``mp`` (both primitive frame); ``Xc`` the samples, camera frame.
    """
    Hm = camera.H(Xc)
    t2 = np.einsum("nij,nj->ni", Hm, np.einsum("nij,nj->ni", Rc[pid], Tp))
    m2 = np.einsum("nij,nj->ni", Hm, np.einsum("nij,nj->ni", Rc[pid], mp))
    n2 = np.stack([t2[:, 1], -t2[:, 0]], 1)
    n2 *= np.where(np.sum(n2 * m2, 1) < 0, -1.0, 1.0)[:, None]
    nrm = np.linalg.norm(n2, axis=1)
    ok = nrm > 1e-12
    return n2 / np.where(ok, nrm, 1.0)[:, None], ok


def _unit_local(primitives: tuple, pid: np.ndarray, Xp: np.ndarray) -> np.ndarray:
    """Points ``Xp`` (N, 3) of primitives ``pid`` (primitive frame) in unit-local coordinates."""
    Rl = np.array([pr.R_local for pr in primitives]).reshape(-1, 3, 3)
    pl = np.array([pr.p_local for pr in primitives]).reshape(-1, 3)
    unit = np.array([pr.unit for pr in primitives]).reshape(-1, 3)
    return (np.einsum("nij,nj->ni", Rl[pid], Xp) + pl[pid]) / unit[pid]


def occluding_contours(
    model: HandModel, frames: LinkFrames, camera: Camera, result: RenderResult,
    spacing_px: float = 2.0,
) -> ContourPoints:
    """Visible occluding contours of the tracking model (the model edges of Sec. 3.2).

    Parameters
    ----------
    model : HandModel
    frames : LinkFrames
        The pose ``result`` was rendered at (``result`` is the rendering of
        ``model_primitives(model, frames)``, e.g. from ``render_model``).
    camera : Camera
    result : RenderResult
    spacing_px : float
        Approximate sample spacing along the image contour, px.

    Returns
    -------
    ContourPoints
        See :func:`contour_points`; ``prim == part`` for the tracking model.
    """
    return contour_points(model_primitives(model, frames), camera, result, spacing_px)
