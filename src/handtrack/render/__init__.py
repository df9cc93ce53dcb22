"""Vectorised CPU renderer of convex primitives: depth, part ids, normals, contours.

Used by the tracker (to render the tracking model of Sec. 2: a palm box and 15 elliptic
cylinders) and by the synthetic-sequence generator (to render a different, "true" hand,
for example of tapered capsules and ellipsoids). It is analytic ray casting: for each
primitive the rays ``K^-1 [u, v, 1]`` of the pixels inside its projected bounding box
are intersected with it in closed form in its own frame, and a z-buffer keeps the
nearest hit. No Python loop runs over pixels; one runs over primitives.

The image is the ideal pinhole image of ``camera.K``: lens distortion is not applied
(compare with ``camera.undistort_image`` of a real frame, docs/conventions.md). Pixel
``(u, v)`` is the ray through its centre. Outputs are in the camera frame (x right,
y down, z forward, mm); primitives are posed in the world frame and moved to the
camera frame with the extrinsics ``x_c = R x + t``.

Public API
----------
``Primitive(kind, link, part, R, p, size, taper=1.0, R_local=I, p_local=0, unit=None)``
    One convex solid on a link: ``R`` (3, 3), ``p`` (3,) mm the link's world pose,
    ``R_local``/``p_local`` the primitive frame in the link frame, ``size = (w, l, t)``
    mm full extents. Kinds: ``"box"`` (x in [-w/2, w/2], y in [0, l], z in
    [-t/2, t/2]), ``"cylinder"`` (elliptic, along +y from 0 to l, flat caps),
    ``"capsule"`` (tapered: spheres of radius w/2 at y = 0 and taper * w/2 at y = l,
    z radii scaled by t/w), ``"ellipsoid"`` (semi-axes size/2). ``unit`` (3,) mm turns
    link-frame positions into unit-local coordinates (default ``size``). Named
    constructors ``Primitive.box/cylinder/capsule/ellipsoid``.
``model_primitives(model, frames) -> list[Primitive]``
    The tracking model at one pose: item ``i`` is part ``i`` on ``model.part_link[i]``.
``render(primitives, camera, *, need_normals=True, need_local=True, near_mm=1.0) -> RenderResult``
    ``depth`` (H, W) float32 camera z mm (inf background), ``part`` (H, W) int16
    (-1 background), ``prim`` (H, W) int16 index into ``primitives``, ``normal``
    (H, W, 3) float32 unit outward camera-frame normals, ``local`` (H, W, 3) float32
    unit-local hit coordinates on the pixel's ``link`` (property, (H, W) int16), so that
    ``kinematics.points_world(frames, link, local)`` is the 3D point; ``silhouette``
    (H, W) bool; ``points(camera)`` the foreground pixels' 3D points.
``render_model(model, q, shape, camera, **kw) -> RenderResult``
``Light(direction=(0, 0, -1), ambient=0.2, intensity=0.8)``; ``lambertian(result, albedo, light)``
    (H, W) float32 in [0, 1]; ``lambertian_intensity(normals, albedo, light)`` and its
    derivative ``lambertian_jacobian(normals, albedo, light)`` (..., 3): the Lambertian
    reflectance ``I = albedo * (ambient + intensity * max(0, n . l))`` of Sec. 4.
``visible(points_cam, camera, result, tol_mm=3.0) -> (N,) bool``
    In the image and not behind the depth buffer by more than ``tol_mm``.
``contour_points(primitives, camera, result, spacing_px=2.0) -> ContourPoints``,
``occluding_contours(model, frames, camera, result, spacing_px=2.0) -> ContourPoints``
    Visible occluding contours (the model edges the edge cue of Sec. 3.2 matches):
    ``link``, ``part``, ``prim`` (N,), ``local`` (N, 3) unit-local, ``points`` (N, 3)
    camera mm, ``uv`` (N, 2) px, ``normal2d`` (N, 2) unit outward image normals.
"""

from .contours import ContourPoints, contour_points, occluding_contours
from .primitives import KINDS, Primitive, model_primitives
from .raycast import RenderResult, foreground_box, render, render_model, visible
from .shading import Light, lambertian, lambertian_intensity, lambertian_jacobian

__all__ = [
    "KINDS",
    "ContourPoints",
    "Light",
    "Primitive",
    "RenderResult",
    "contour_points",
    "foreground_box",
    "lambertian",
    "lambertian_intensity",
    "lambertian_jacobian",
    "model_primitives",
    "occluding_contours",
    "render",
    "render_model",
    "visible",
]
