"""The "true" hand of the synthetic sequences: a geometry that is *not* the tracking model.

The tracker's model (Sec. 2) is a palm box and 15 elliptic cylinders of the default
shape. Rendering test images with that very model would hide every modelling error,
so the synthetic hand shares only the kinematic tree (:class:`~handtrack.model.HandModel`,
so that ``q`` means the same and the ground-truth keypoints are
``kinematics.keypoints3d(model, q, true_shape)``) and has

- a *true shape*: every one of the 48 (width, length, thickness) factors differs from the
  default by between half and all of ``shape_error`` (seeded sign and size), the error
  the model refinement of Sec. 6 has to remove;
- a different solid geometry *of the same dimensions*: at ``shape_error = 0`` every part
  has the model's width, length and thickness, so the model fits the true hand up to
  its rounding, not up to a size error nobody asked for:

  * phalanges are tapered capsules with rounded ends and the model's elliptic
    cross-section ratio t / w, whose half-width averaged over the segment
    (0 <= y <= length) is the cylinder's w / 2; the distal one's rounded end reaches
    exactly the fingertip keypoint (y = length);
  * the palm is a rounded box: the model's box with every edge and corner rounded
    with a radius of a quarter of its thickness (the box minus that radius, swept by a
    sphere), about 2 mm fuller on each side across the width and thickness so that its
    outline is on average the box's over views up to 45 degrees off the face
    (:data:`PALM_BULGE`), plus a small thenar bulge;
  * a forearm stub continues the wrist out of the frame (part :data:`FOREARM_PART`).

All solids are :class:`handtrack.render.Primitive` on the links of the model, posed by
:func:`handtrack.kinematics.forward_kinematics` at the true shape. Their ``unit`` is 1,
so a rendering's ``local`` buffer holds link-frame millimetres (the skin texture of
:mod:`handtrack.synth.images` is a function of them, so it moves with the surface).
"""

from __future__ import annotations

import numpy as np

from ..kinematics import LinkFrames
from ..model import N_PARTS, HandModel
from ..render import Primitive

__all__ = [
    "FOREARM_PART",
    "PALM_BULGE",
    "PALM_EDGE_RADIUS",
    "PHALANX_TAPER",
    "phalanx_radii",
    "true_hand_primitives",
    "true_shape",
]

#: Part id of the forearm stub in renderings (the model's parts are 0..15).
FOREARM_PART = N_PARTS
#: Edge and corner radius ``rho`` of the rounded palm, as a fraction of its thickness.
PALM_EDGE_RADIUS = 0.25
#: How much fuller than the box the rounded palm is across its width and thickness, as a
#: fraction of ``rho``. An edge rounded by ``rho`` and seen at ``th`` from a face's normal
#: has its outline ``rho (cos th + sin th - 1)`` inside the sharp box's; the mean of that
#: over 0 <= th <= 45 degrees is ``(4 / pi - 1) rho``. So the outline is about 2 mm
#: outside the box's seen square on and 1 mm inside at 45 degrees.
PALM_BULGE = 4.0 / np.pi - 1.0
#: End radius over start radius of every phalanx capsule (fingers taper toward the tip).
PHALANX_TAPER = 0.9
#: A distal capsule's base radius at most this fraction of its length (short, wide tips).
_MAX_DISTAL_R0 = 0.75

_ONE = np.ones(3)
_ALONG_MINUS_Y = np.diag([-1.0, -1.0, 1.0])  # half turn about z: a capsule toward the forearm
_ALONG_MINUS_X = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +y -> -x
_ALONG_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +y -> +z


def true_shape(rng: np.random.Generator, shape_error: float) -> np.ndarray:
    """A seeded per-part perturbation of the default shape.

    Parameters
    ----------
    rng : numpy.random.Generator
    shape_error : float
        Fraction in [0, 0.5]. Every factor is ``1 +- m * shape_error`` with a random
        sign and ``m`` uniform in [0.5, 1]: each part's width, length and thickness are
        wrong by between half and all of the fraction.

    Returns
    -------
    shape : ndarray, shape (16, 3)
        Scale factors of (width, length, thickness) per part.
    """
    if not 0.0 <= shape_error <= 0.5:
        raise ValueError(f"shape_error must be in [0, 0.5], got {shape_error}")
    sign = rng.choice([-1.0, 1.0], size=(N_PARTS, 3))
    size = rng.uniform(0.5, 1.0, size=(N_PARTS, 3))
    return 1.0 + shape_error * sign * size


def _rounded_box(R: np.ndarray, p: np.ndarray, dims: np.ndarray, rho: float) -> list[Primitive]:
    """The palm box ``dims = (W, L, T)`` mm with edges and corners rounded by ``rho`` mm.

    The box shrunk by ``rho`` and swept by a sphere of radius ``rho``: three boxes, each
    inset by ``rho`` along two axes (the six faces), a capsule along each of the eight
    edges parallel to x or y (their end spheres are the corners) and a cylinder along
    each of the four edges parallel to z. Seen square on a face, its outline is the
    box's with the corners rounded (cut by ``(sqrt 2 - 1) rho`` along the diagonal).
    """
    W, L, T = dims
    a, c = W / 2 - rho, T / 2 - rho  # edge lines at x = +-a, z = +-c, y = rho and L - rho
    inner = L - 2 * rho
    out = [
        Primitive.box(0, 0, R, p, [W - 2 * rho, inner, T], p_local=[0.0, rho, 0.0], unit=_ONE),
        Primitive.box(0, 0, R, p, [W, inner, T - 2 * rho], p_local=[0.0, rho, 0.0], unit=_ONE),
        Primitive.box(0, 0, R, p, [W - 2 * rho, L, T - 2 * rho], unit=_ONE),
    ]
    for z in (-c, c):
        for x in (-a, a):  # radial and ulnar edges, wrist to knuckles
            out.append(Primitive.capsule(0, 0, R, p, inner, rho, p_local=[x, rho, z], unit=_ONE))
        for y in (rho, L - rho):  # wrist and knuckle edges, radial to ulnar
            out.append(Primitive.capsule(0, 0, R, p, 2 * a, rho, R_local=_ALONG_MINUS_X,
                                         p_local=[a, y, z], unit=_ONE))
    edge = np.array([2 * rho, 2 * c, 2 * rho])
    for x in (-a, a):  # the four edges through the thickness
        for y in (rho, L - rho):
            out.append(Primitive.cylinder(0, 0, R, p, edge, R_local=_ALONG_Z,
                                          p_local=[x, y, -c], unit=_ONE))
    return out


def _palm(model: HandModel, frames: LinkFrames) -> list[Primitive]:
    """The rounded palm, its thenar bulge and the forearm stub, on link 0.

    The palm is :func:`_rounded_box` of edge radius ``rho = PALM_EDGE_RADIUS * T``,
    ``PALM_BULGE * rho`` fuller than the box on the radial, ulnar, palmar and dorsal
    sides (see :data:`PALM_BULGE`).
    """
    R, p = frames.R[0], frames.p[0]
    W, L, T = frames.dims[0]
    sx = 1.0 if model.handedness == "right" else -1.0  # +x is radial on a right hand
    rho = PALM_EDGE_RADIUS * T
    bulge = PALM_BULGE * rho  # the wrist and knuckle ends stay at y = 0 and y = L
    out = _rounded_box(R, p, np.array([W + 2 * bulge, L, T + 2 * bulge]), rho)
    out += [
        # thenar eminence, bulging a little (0.04 T, about 1 mm) out of the palmar face
        # at the thumb's base
        Primitive.ellipsoid(0, 0, R, p, [0.2 * W, 0.3 * L, 0.42 * T],
                            [sx * 0.27 * W, 0.3 * L, 0.12 * T + bulge], unit=_ONE),
        # forearm stub: from the wrist away from the fingers, slightly widening
        Primitive.capsule(0, FOREARM_PART, R, p, 110.0, 0.34 * W, 0.38 * W,
                          z_ratio=2.0 * T / W, R_local=_ALONG_MINUS_Y,
                          p_local=[0.0, 0.08 * L, 0.0], unit=_ONE),
    ]
    return out


def phalanx_radii(
    width: float, length: float, distal: bool, taper: float = PHALANX_TAPER
) -> tuple[float, float, float]:
    """Capsule of a phalanx whose mean half-width over ``0 <= y <= length`` is ``width / 2``.

    Parameters
    ----------
    width, length : float, mm
        The part's width and joint-to-joint length (the model cylinder's).
    distal : bool
        The capsule's rounded end must end at ``y = length`` (the fingertip keypoint);
        otherwise the cone runs from joint to joint and its end spheres overlap the
        neighbours (rounded knuckles).
    taper : float
        End radius over base radius, ``r1 / r0``, in (0, 1].

    Returns
    -------
    axis, r0, r1 : float, mm
        Distance between the sphere centres and their radii.

    Notes
    -----
    The half-width profile is ``r(y) = r0 + (r1 - r0) y / axis`` along the cone (the
    sphere-swept cone's small tangent offset neglected) and, for a distal capsule, the
    quarter circle of radius ``r1`` from ``axis = length - r1`` to ``length``. Its area
    is set to the cylinder's, ``length * width / 2``:

    - not distal: ``length (r0 + r1) / 2``, so ``r0 = width / (1 + taper)``;
    - distal: ``(length - r1)(r0 + r1) / 2 + pi r1^2 / 4``, a quadratic in ``r0`` (its
      smaller root). A distal part shorter than about its width has no such capsule
      (the tip would swallow the segment); ``r0`` is then capped at 3/4 of its length
      and the mean half-width falls short of ``width / 2``.
    """
    if not distal:
        r0 = width / (1.0 + taper)
        return length, r0, taper * r0
    # A r0^2 + B r0 - C = 0 with A < 0 for taper in (0, 1]
    A = np.pi * taper**2 / 4 - taper * (1 + taper) / 2
    B = length * (1 + taper) / 2
    C = length * width / 2
    disc = B * B + 4 * A * C
    r0 = _MAX_DISTAL_R0 * length
    if disc >= 0:  # (-B + sqrt(disc)) / (2A), written without the cancellation
        r0 = min(r0, 2 * C / (B + np.sqrt(disc)))
    r1 = taper * r0
    return length - r1, r0, r1


def true_hand_primitives(model: HandModel, frames: LinkFrames) -> list[Primitive]:
    """The solids of the true hand at one pose.

    Parameters
    ----------
    model : HandModel
    frames : LinkFrames
        ``forward_kinematics(model, q, true_shape)``.

    Returns
    -------
    primitives : list of Primitive
        Part ids are the model's (0 palm pieces, 1..15 phalanges) and
        :data:`FOREARM_PART` for the forearm; ``unit`` is 1 (link-frame mm).
    """
    out = _palm(model, frames)
    for part in range(1, N_PARTS):
        link = int(model.part_link[part])
        w, length, t = frames.dims[link]
        axis, r0, r1 = phalanx_radii(w, length, distal=(part - 1) % 3 == 2)
        out.append(Primitive.capsule(link, part, frames.R[link], frames.p[link], axis, r0, r1,
                                     z_ratio=t / w, unit=_ONE))
    return out
