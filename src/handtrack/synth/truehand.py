"""The "true" hand of the synthetic sequences: a geometry that is *not* the tracking model.

The tracker's model (Sec. 2) is a palm box and 15 elliptic cylinders of the default
shape. Rendering test images with that very model would hide every modelling error,
so the synthetic hand shares only the kinematic tree (:class:`~handtrack.model.HandModel`,
so that ``q`` means the same and the ground-truth keypoints are
``kinematics.keypoints3d(model, q, true_shape)``) and has

- a *true shape*: every one of the 48 (width, length, thickness) factors differs from the
  default by between half and all of ``shape_error`` (seeded sign and size), the error
  the model refinement of Sec. 6 has to remove;
- a different solid geometry: phalanges are tapered capsules with rounded ends (the
  distal one ends exactly at the fingertip keypoint), the palm is a union of a flattened
  ellipsoid, a knuckle and a wrist capsule and a thenar bulge, and a forearm stub
  continues the wrist out of the frame.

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

__all__ = ["FOREARM_PART", "true_hand_primitives", "true_shape"]

#: Part id of the forearm stub in renderings (the model's parts are 0..15).
FOREARM_PART = N_PARTS

_ONE = np.ones(3)
_ALONG_MINUS_Y = np.diag([-1.0, -1.0, 1.0])  # half turn about z: a capsule toward the forearm


def _across(sx: float) -> np.ndarray:
    """Rotation laying a capsule's axis (+y) along ``-sx`` x of the palm: radial to ulnar."""
    return np.array([[0.0, -sx, 0.0], [sx, 0.0, 0.0], [0.0, 0.0, 1.0]])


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


def _palm(model: HandModel, frames: LinkFrames) -> list[Primitive]:
    """The rounded palm and the forearm stub, on link 0."""
    R, p = frames.R[0], frames.p[0]
    W, L, T = frames.dims[0]
    sx = 1.0 if model.handedness == "right" else -1.0  # +x is radial on a right hand
    out = [
        # body: a flattened ellipsoid, a little wider than the box at mid-palm
        Primitive.ellipsoid(0, 0, R, p, [0.55 * W, 0.58 * L, 0.5 * T], [0.0, 0.5 * L, 0.0],
                            unit=_ONE),
        # knuckle ridge across the finger bases, and the heel of the hand at the wrist
        Primitive.capsule(0, 0, R, p, 0.68 * W, 0.12 * L, z_ratio=0.34 * T / (0.12 * L),
                          R_local=_across(sx), p_local=[sx * 0.32 * W, 0.86 * L, 0.0], unit=_ONE),
        Primitive.capsule(0, 0, R, p, 0.55 * W, 0.14 * L, z_ratio=0.38 * T / (0.14 * L),
                          R_local=_across(sx), p_local=[sx * 0.27 * W, 0.14 * L, 0.0], unit=_ONE),
        # thenar eminence, bulging on the palmar side at the thumb's base
        Primitive.ellipsoid(0, 0, R, p, [0.2 * W, 0.3 * L, 0.42 * T],
                            [sx * 0.27 * W, 0.3 * L, 0.12 * T], unit=_ONE),
        # forearm stub: from the wrist away from the fingers, slightly widening
        Primitive.capsule(0, FOREARM_PART, R, p, 110.0, 0.34 * W, 0.38 * W,
                          z_ratio=2.0 * T / W, R_local=_ALONG_MINUS_Y,
                          p_local=[0.0, 0.08 * L, 0.0], unit=_ONE),
    ]  # fmt: skip
    return out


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
        distal = (part - 1) % 3 == 2
        r0 = 0.5 * w
        r1 = r0 * (0.8 if distal else 0.9)  # fingers taper toward the tip
        # The distal capsule's rounded end reaches the tip keypoint (y = length); the
        # others overlap their neighbours at the joints, which rounds the knuckles.
        axis = length - r1 if distal else length
        out.append(
            Primitive.capsule(link, part, frames.R[link], frames.p[link], axis, r0, r1,
                              z_ratio=t / w, unit=_ONE)
        )  # fmt: skip
    return out
