"""Convex solids attached to links, and the tracking model of Sec. 2 as a list of them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics import LinkFrames
from ..model import HandModel

__all__ = ["KINDS", "Primitive", "model_primitives"]

KINDS = ("box", "cylinder", "capsule", "ellipsoid")


@dataclass(frozen=True)
class Primitive:
    """One convex solid attached to a link.

    The solid is described in its own *primitive frame*, posed in the link frame by
    ``R_local``, ``p_local`` (identity and zero by default: the link frame itself).
    ``size = (w, l, t)`` are full extents along the primitive frame's (x, y, z), mm:

    * ``"box"``: x in [-w/2, w/2], y in [0, l], z in [-t/2, t/2] (the tracking palm);
    * ``"cylinder"``: elliptic, ``(2x/w)^2 + (2z/t)^2 <= 1``, 0 <= y <= l, flat caps
      (the tracking phalanges);
    * ``"capsule"``: a tapered capsule (sphere-swept cone) along +y: spheres of radius
      ``r0 = w/2`` centred at y = 0 and ``r1 = taper * r0`` at y = l, so that the
      rounded ends reach y = -r0 and y = l + r1; every radius along z is the x radius
      times ``t / w`` (elliptic cross-section);
    * ``"ellipsoid"``: semi-axes ``(w, l, t) / 2`` about the primitive frame's origin.

    Attributes
    ----------
    kind : {"box", "cylinder", "capsule", "ellipsoid"}
    link : int
        Link the solid moves with.
    part : int
        Part id written into ``RenderResult.part`` (several primitives may share one).
    R : ndarray, shape (3, 3)
        World orientation of the link frame.
    p : ndarray, shape (3,), mm
        World origin of the link frame.
    size : ndarray, shape (3,), mm
        Full extents ``(w, l, t)``, see above.
    taper : float
        Capsule only: end radius over start radius, ``r1 / r0``.
    R_local : ndarray, shape (3, 3)
        Orientation of the primitive frame in the link frame.
    p_local : ndarray, shape (3,), mm
        Origin of the primitive frame in the link frame.
    unit : ndarray, shape (3,), mm
        Divisor from link-frame millimetres to the unit-local coordinates of
        :mod:`handtrack.kinematics` (``x = p_link + R_link (u * unit)``). Defaults to
        ``size``; the tracking model uses its part dimensions.
    """

    kind: str
    link: int
    part: int
    R: np.ndarray
    p: np.ndarray
    size: np.ndarray
    taper: float = 1.0
    R_local: np.ndarray = field(default_factory=lambda: np.eye(3))
    p_local: np.ndarray = field(default_factory=lambda: np.zeros(3))
    unit: np.ndarray | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, not {self.kind!r}")
        for name, shp in (("R", (3, 3)), ("p", (3,)), ("size", (3,)),
                          ("R_local", (3, 3)), ("p_local", (3,))):
            arr = np.asarray(getattr(self, name), float)
            if arr.shape != shp:
                raise ValueError(f"Primitive.{name} must have shape {shp}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        unit = self.size if self.unit is None else np.asarray(self.unit, float).reshape(3)
        object.__setattr__(self, "unit", np.where(unit > 0, unit, 1.0))
        object.__setattr__(self, "taper", float(self.taper))
        if self.kind == "capsule" and self.size[1] > 0:
            r0 = self.size[0] / 2
            if abs(r0 - self.taper * r0) >= self.size[1]:
                raise ValueError("capsule: |r0 - r1| must be smaller than its length")

    # ------------------------------------------------------------ named constructors
    @classmethod
    def box(cls, link: int, part: int, R, p, dims, **kw) -> Primitive:
        """A box ``x in [-w/2, w/2], y in [0, l], z in [-t/2, t/2]``; ``dims = (w, l, t)`` mm."""
        return cls("box", link, part, R, p, dims, **kw)

    @classmethod
    def cylinder(cls, link: int, part: int, R, p, dims, **kw) -> Primitive:
        """An elliptic cylinder along +y from 0 to ``l``; ``dims = (w, l, t)`` mm, flat caps."""
        return cls("cylinder", link, part, R, p, dims, **kw)

    @classmethod
    def capsule(cls, link: int, part: int, R, p, length: float, r0: float,
                r1: float | None = None, z_ratio: float = 1.0, **kw) -> Primitive:
        """A tapered capsule: spheres of radius ``r0`` at y = 0 and ``r1`` at y = ``length``.

        Parameters
        ----------
        length, r0, r1 : float, mm
            Distance between the sphere centres and their radii (``r1`` defaults to ``r0``).
        z_ratio : float
            Radius along local z over radius along local x (elliptic cross-section).
        """
        r1 = r0 if r1 is None else r1
        size = np.array([2 * r0, length, 2 * r0 * z_ratio])
        return cls("capsule", link, part, R, p, size, taper=r1 / r0, **kw)

    @classmethod
    def ellipsoid(cls, link: int, part: int, R, p, semi_axes, centre=(0.0, 0.0, 0.0),
                  **kw) -> Primitive:
        """An ellipsoid of ``semi_axes`` (3,) mm centred at ``centre`` (3,) mm in the link frame."""
        kw.setdefault("p_local", centre)
        return cls("ellipsoid", link, part, R, p, 2 * np.asarray(semi_axes, float), **kw)

    # ------------------------------------------------------------ geometry helpers
    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo, hi)``, each shape (3,), mm, in the primitive frame."""
        w, length, t = self.size
        if self.kind in ("box", "cylinder"):
            return np.array([-w / 2, 0.0, -t / 2]), np.array([w / 2, length, t / 2])
        if self.kind == "ellipsoid":
            return -self.size / 2, self.size / 2
        r0 = w / 2
        r1 = self.taper * r0
        rm = max(r0, r1)
        zr = t / w
        return np.array([-rm, -r0, -rm * zr]), np.array([rm, length + r1, rm * zr])

    def capsule_params(self) -> tuple[float, float, float, float, float]:
        """Capsule ``(r0, r1, length, z_ratio, s)`` with ``s = (r0 - r1) / length``.

        ``s`` is the sine of the cone's half-angle: every normal of the conical body has
        local y component ``s`` in the round space ``z' = z / z_ratio``.
        """
        r0, length = self.size[0] / 2, self.size[1]
        r1 = self.taper * r0
        return r0, r1, length, self.size[2] / self.size[0], (r0 - r1) / length

    @property
    def is_empty(self) -> bool:
        """True when a dimension is zero (nothing to draw)."""
        return bool(np.any(self.size <= 0))


def model_primitives(model: HandModel, frames: LinkFrames) -> list[Primitive]:
    """The tracking model's solids at one pose: the palm box and 15 elliptic cylinders.

    With ``model.rounded_tips`` (the default) each distal phalanx is instead a capsule of
    the cylinder's width and thickness whose rounded end reaches the fingertip; a tip
    shorter than 3/4 of its width stays a cylinder.

    Parameters
    ----------
    model : HandModel
    frames : LinkFrames
        From :func:`handtrack.kinematics.forward_kinematics` (world frame).

    Returns
    -------
    primitives : list of Primitive, length 16
        Item ``i`` is part ``i`` on link ``model.part_link[i]``; its ``unit`` is the
        scaled part dimensions, so ``RenderResult.local`` is the kinematics' unit-local
        ``u`` (``kinematics.points_world(frames, link, u)``).
    """
    out = []
    for part, link in enumerate(model.part_link):
        dims = frames.dims[link]
        w, length, t = dims
        if model.rounded_tips and part > 0 and part % 3 == 0 and length > 0.75 * w:
            # A fingertip: the cylinder's body ends in half a spheroid of radius w / 2
            # (t / 2 along z) that reaches the tip keypoint (y = length). A real tip is
            # rounded: against a flat end the outline cues find the tip short and bend
            # the finger to shorten it. The capsule's base sphere lies inside the joint,
            # as in the true hand of the synthetic sequences (synth.truehand).
            size = np.array([w, length - w / 2, t])
            out.append(Primitive("capsule", int(link), part, frames.R[link], frames.p[link],
                                 size, unit=dims))
            continue
        kind = "box" if part == 0 else "cylinder"
        out.append(Primitive(kind, int(link), part, frames.R[link], frames.p[link], dims))
    return out
