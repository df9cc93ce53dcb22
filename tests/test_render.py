from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from handtrack import Camera, HandModel
from handtrack.kinematics import forward_kinematics, points_world, rotvec_to_matrix
from handtrack.render import (
    Light,
    Primitive,
    contour_points,
    lambertian,
    lambertian_intensity,
    lambertian_jacobian,
    model_primitives,
    occluding_contours,
    raycast,
    render,
    render_model,
    visible,
)
from handtrack.render import _kernels as render_kernels

I3 = np.eye(3)


@pytest.fixture(scope="module")
def cam():
    return Camera.from_fov(320, 240, 60.0)


@pytest.fixture(scope="module")
def model():
    return HandModel.default()


def hand_pose(model, rng=None):
    """Palm toward the camera, fingers up, centred at ~400 mm, mildly flexed."""
    q = model.rest_pose(translation=(0.0, 95.0, 400.0), rotvec=(np.pi, 0.0, 0.0))
    q[6:] = np.deg2rad(12.0)
    if rng is not None:
        q[3:6] += rng.normal(0, 0.25, 3)
        q[6:] += rng.normal(0, 0.3, 20)
    return model.clip(q)


def rays(camera):
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    xn = (u - camera.K[0, 2]) / camera.fx
    yn = (v - camera.K[1, 2]) / camera.fy
    return xn, yn


def rand_rot(rng):
    return rotvec_to_matrix(rng.normal(0, 1.0, 3))


# ---------------------------------------------------------------------- depth, parts
def test_box_front_face_depth_is_analytic(cam):
    w, length, t = 40.0, 30.0, 10.0
    p = np.array([-20.0, -15.0, 300.0])
    res = render([Primitive.box(0, 7, I3, p, (w, length, t))], cam)
    xn, yn = rays(cam)
    zf = p[2] - t / 2
    x, y = xn * zf, yn * zf
    inner = (x > p[0] - w / 2 + 0.5) & (x < p[0] + w / 2 - 0.5) \
        & (y > p[1] + 0.5) & (y < p[1] + length - 0.5)
    assert inner.sum() > 500
    np.testing.assert_allclose(res.depth[inner], zf, atol=1e-3)  # mm
    assert np.all(res.part[inner] == 7)
    np.testing.assert_allclose(res.normal[inner], np.tile([0.0, 0.0, -1.0], (inner.sum(), 1)))
    # nothing outside the box's projection (with the side faces seen in perspective)
    zb = p[2] + t / 2
    outer = ((xn * zb < p[0] - w / 2 - 0.5) & (xn * zf < p[0] - w / 2 - 0.5)) | (
        (yn * zb > p[1] + length + 0.5) & (yn * zf > p[1] + length + 0.5))
    assert np.all(res.part[outer] == -1) and np.all(np.isinf(res.depth[outer]))


def test_cylinder_side_depth_is_analytic(cam):
    a, b, length = 12.0, 7.0, 60.0
    p = np.array([6.0, -30.0, 250.0])  # axis along camera +y
    res = render([Primitive.cylinder(3, 2, I3, p, (2 * a, length, 2 * b))], cam)
    xn, yn = rays(cam)
    # ((xn z - px)/a)^2 + ((z - pz)/b)^2 = 1, nearer root
    A = xn**2 / a**2 + 1 / b**2
    B = -2 * (xn * p[0] / a**2 + p[2] / b**2)
    C = p[0] ** 2 / a**2 + p[2] ** 2 / b**2 - 1
    disc = B * B - 4 * A * C
    z = (-B - np.sqrt(np.maximum(disc, 0))) / (2 * A)
    y = yn * z
    sel = (disc > 0) & (y > p[1] + 1) & (y < p[1] + length - 1)
    sel &= np.abs(xn * z - p[0]) < 0.95 * a  # away from the grazing edge
    assert sel.sum() > 1000
    np.testing.assert_allclose(res.depth[sel], z[sel], atol=1e-3)
    assert np.all(res.part[sel] == 2)
    # the centre column sees the nearest point of the side, z = pz - b
    u0, v0 = cam.project_camera(np.array([[p[0], p[1] + length / 2, p[2] - b]]))[0]
    assert res.depth[int(round(v0)), int(round(u0))] == pytest.approx(p[2] - b, abs=0.05)


def _round_cone_f(P, r0, r1, length, zr):
    """Implicit function of a tapered capsule: min over the axis of |P - C| - r (<0 inside)."""
    yc = np.linspace(0.0, length, 2001)
    rc = r0 + (r1 - r0) * yc / length
    Q = P / [1.0, 1.0, zr]
    d = np.sqrt(Q[:, None, 0] ** 2 + (Q[:, None, 1] - yc) ** 2 + Q[:, None, 2] ** 2) - rc
    return d.min(1)


@pytest.mark.parametrize("taper,zr", [(1.0, 1.0), (0.6, 0.8), (1.3, 1.2)])
def test_capsule_hits_lie_on_its_surface(cam, taper, zr):
    rng = np.random.default_rng(0)
    r0, length = 9.0, 40.0
    R = rand_rot(rng)
    prim = Primitive.capsule(4, 3, R, [0.0, 0.0, 200.0], length, r0, taper * r0, z_ratio=zr,
                             unit=(1.0, 1.0, 1.0))
    res = render([prim], cam)
    fg = res.silhouette
    assert fg.sum() > 500
    X = res.local[fg].astype(float)  # link frame mm (unit = 1)
    f = _round_cone_f(X, r0, taper * r0, length, zr)
    assert np.abs(f).max() < 2e-3 * r0  # on the surface
    # a point 0.05 mm before the hit along the ray is outside
    uv, xc = res.points(cam)
    before = (xc * (1 - 0.05 / xc[:, 2:3]) - [0.0, 0.0, 200.0]) @ R
    assert np.all(_round_cone_f(before, r0, taper * r0, length, zr) > 0)
    # the normal is the gradient of the implicit function
    n_loc = res.normal[fg].astype(float) @ R
    eps = 1e-3
    g = np.stack([(_round_cone_f(X + eps * e, r0, taper * r0, length, zr)
                   - _round_cone_f(X - eps * e, r0, taper * r0, length, zr)) / (2 * eps)
                  for e in I3], 1)
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    assert np.percentile(np.sum(g * n_loc, 1), 1) > 0.999
    # missed rays near the silhouette never enter the solid
    ring = cv2.dilate(fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~fg
    v, u = np.nonzero(ring)
    ts = np.linspace(150.0, 250.0, 400)
    for k in rng.choice(len(u), 40, replace=False):
        d = cam.unproject([[u[k], v[k]]], [1.0])[0]
        P = (ts[:, None] * d - [0.0, 0.0, 200.0]) @ R
        assert _round_cone_f(P, r0, taper * r0, length, zr).min() > 0


def test_ellipsoid_depth_and_normals(cam):
    e = np.array([20.0, 12.0, 8.0])
    c = np.array([10.0, -5.0, 240.0])
    res = render([Primitive.ellipsoid(0, 0, I3, np.zeros(3), e, centre=c)], cam)
    fg = res.silhouette
    uv, xc = res.points(cam)
    q = (xc - c) / e
    np.testing.assert_allclose(np.sum(q * q, 1), 1.0, atol=1e-5)
    n = (xc - c) / e**2
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(res.normal[fg], n, atol=1e-4)
    # the apex towards the camera
    v0, u0 = np.unravel_index(np.argmin(res.depth), res.depth.shape)
    assert res.depth[v0, u0] == pytest.approx(c[2] - e[2], abs=0.05)


def test_hand_parts_normals_and_local_round_trip(cam, model):
    rng = np.random.default_rng(1)
    shape = np.clip(1 + rng.normal(0, 0.08, (16, 3)), 0.8, 1.2)
    q = hand_pose(model, rng)
    res = render_model(model, q, shape, cam)
    fg = res.silhouette
    assert set(np.unique(res.part[fg])) <= set(range(16))
    assert len(np.unique(res.part[fg])) >= 12
    np.testing.assert_array_equal(res.prim, res.part)
    assert np.all(np.isinf(res.depth[~fg])) and np.all(res.part[~fg] == -1)
    n = res.normal[fg].astype(float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    uv, xc = res.points(cam)
    facing = np.sum(n * xc, 1) / np.linalg.norm(xc, axis=1)
    assert facing.max() < 1e-3  # every visible normal faces the camera
    assert np.mean(n[:, 2] < 0) > 0.99
    frames = forward_kinematics(model, q, shape)
    xw = points_world(frames, res.link[fg], res.local[fg].astype(float))
    err = np.linalg.norm(xw - xc, axis=1)  # camera = world frame here
    assert err.max() < 0.1  # mm


def test_general_extrinsics_match_camera_frame_render(model):
    rng = np.random.default_rng(2)
    R = rotvec_to_matrix([0.1, -0.2, 0.3])
    t = np.array([20.0, -10.0, 50.0])
    base = Camera.from_fov(320, 240, 60.0)
    cam = Camera(base.width, base.height, base.K, R=R, t=t)
    q = hand_pose(model, rng)
    # the hand posed in the world so that the camera sees it where the identity camera would
    q_world = q.copy()
    Rw = R.T @ rotvec_to_matrix(q[3:6])
    from scipy.spatial.transform import Rotation

    q_world[3:6] = Rotation.from_matrix(Rw).as_rotvec()
    q_world[:3] = R.T @ (q[:3] - t)
    a = render_model(model, q, None, base)
    b = render_model(model, q_world, None, cam)
    assert np.mean(a.part == b.part) > 0.999
    fg = a.silhouette & b.silhouette
    np.testing.assert_allclose(a.depth[fg], b.depth[fg], atol=1e-3)
    np.testing.assert_allclose(a.normal[fg], b.normal[fg], atol=1e-4)
    np.testing.assert_allclose(a.local[fg], b.local[fg], atol=1e-4)
    frames = forward_kinematics(model, q_world)
    uv, xc = b.points(cam)
    xw = points_world(frames, b.link[b.silhouette], b.local[b.silhouette].astype(float))
    assert np.abs(cam.world_to_camera(xw) - xc).max() < 0.1


def test_left_hand_renders_mirrored(cam):
    right, left = HandModel.default("right"), HandModel.default("left")
    q = hand_pose(right)
    q[0] = 0.0  # mirror plane x = 0 is the image's centre column
    a = render_model(right, q, None, cam)
    b = render_model(left, q, None, cam)
    assert a.silhouette.sum() > 3000
    agree = a.part[:, ::-1] == b.part
    assert agree.mean() > 0.999
    fg = a.silhouette[:, ::-1] & b.silhouette & agree
    np.testing.assert_allclose(a.depth[:, ::-1][fg], b.depth[fg], atol=1e-3)
    np.testing.assert_allclose(a.normal[:, ::-1][fg] * [-1, 1, 1], b.normal[fg], atol=1e-4)


# ---------------------------------------------------------------------- visibility
def test_point_behind_another_part_is_not_visible(cam):
    front = Primitive.box(0, 0, I3, [0.0, -10.0, 200.0], (20.0, 20.0, 10.0))
    back = Primitive.box(1, 1, I3, [0.0, -40.0, 260.0], (80.0, 80.0, 10.0))
    res = render([front, back], cam)
    pts = np.array([
        [0.0, 0.0, 195.0],  # front face of the near box
        [0.0, 0.0, 255.0],  # far box, right behind the near box
        [-35.0, -35.0, 255.0],  # far box, in the open
        [0.0, 0.0, 240.0],  # in front of the far box, behind the near one
        [5000.0, 0.0, 255.0],  # outside the image
        [0.0, 0.0, -50.0],  # behind the camera
    ])
    np.testing.assert_array_equal(visible(pts, cam, res), [1, 0, 1, 0, 0, 0])


# ---------------------------------------------------------------------- contours
def _boundary_pixels(mask):
    """(u, v) centres of the mask's pixels that touch a pixel off the mask."""
    m = mask.astype(np.uint8)
    edge = mask & ~cv2.erode(m, np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
    v, u = np.nonzero(edge)
    return np.stack([u, v], 1).astype(float)


def _check_contours(res, cp, max_dist=1.5):  # sqrt(2) at a corner
    assert len(cp) > 0
    np.testing.assert_allclose(np.linalg.norm(cp.normal2d, axis=1), 1.0, atol=1e-9)
    H, W = res.shape
    for k in np.unique(cp.prim):
        sel = cp.prim == k
        mask = res.prim == k
        uv = cp.uv[sel]
        dist, _ = cKDTree(_boundary_pixels(mask)).query(uv)
        # on the part's mask edge: the edge pixels' centres lie within ~1 px of the curve
        assert np.percentile(dist, 95) <= 1.12, k
        assert dist.max() <= max_dist, k
        out = uv + 1.5 * cp.normal2d[sel]
        ro = np.clip(np.rint(out[:, 1]).astype(int), 0, H - 1)
        co = np.clip(np.rint(out[:, 0]).astype(int), 0, W - 1)
        assert np.mean(~mask[ro, co]) > 0.97, k  # the normal points off the part
        inn = uv - 1.0 * cp.normal2d[sel]  # the probe of the visibility test
        ri = np.clip(np.rint(inn[:, 1]).astype(int), 0, H - 1)
        ci = np.clip(np.rint(inn[:, 0]).astype(int), 0, W - 1)
        assert np.all(mask[ri, ci]), k


def test_hand_contours_on_silhouette_edges(cam, model):
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = hand_pose(model, rng)
        frames = forward_kinematics(model, q)
        res = render_model(model, q, None, cam)
        cp = occluding_contours(model, frames, cam, res, spacing_px=2.0)
        _check_contours(res, cp)
        # the samples are model points: (link, local) gives back the contour point
        np.testing.assert_allclose(points_world(frames, cp.link, cp.local), cp.points,
                                   atol=1e-9)
        np.testing.assert_array_equal(cp.part, model.link_part[cp.link])
        # every part seen has contour samples, spaced about 2 px along each piece
        seen = np.unique(res.part[res.silhouette])
        counts = np.bincount(res.part[res.silhouette], minlength=16)
        assert set(np.unique(cp.part)) >= {p for p in seen if counts[p] > 80}
        assert visible(cp.points, cam, res, tol_mm=10.0).mean() > 0.95


def test_contour_samples_are_spaced(cam):
    prim = Primitive.cylinder(1, 1, rotvec_to_matrix([0.0, 0.0, 0.5]), [0.0, -40.0, 300.0],
                              (20.0, 80.0, 16.0))
    res = render([prim], cam)
    cp = contour_points([prim], cam, res, spacing_px=2.0)
    gen = (cp.local[:, 1] > 0.05) & (cp.local[:, 1] < 0.95)  # the two side generators
    uv = cp.uv[gen]
    side = np.sign(cp.normal2d[gen] @ [np.cos(0.5), np.sin(0.5)])
    for s in (-1, 1):
        pts = uv[side == s]
        order = np.argsort(pts[:, 1])
        gaps = np.linalg.norm(np.diff(pts[order], axis=0), axis=1)
        assert 1.5 < np.median(gaps) <= 2.0


def test_cylinder_generators_are_the_analytic_tangents(cam):
    r, D = 10.0, 300.0
    prim = Primitive.cylinder(1, 1, I3, [0.0, -40.0, D], (2 * r, 80.0, 2 * r))
    res = render([prim], cam)
    cp = contour_points([prim], cam, res, spacing_px=3.0)
    gen = (cp.local[:, 1] > 0.05) & (cp.local[:, 1] < 0.95)
    # tangent rays from the centre to the circle |(x, z) - (0, D)| = r: x/z = +-r/sqrt(D^2-r^2)
    du = cp.uv[gen, 0] - cam.K[0, 2]
    expect = cam.fx * r / np.sqrt(D**2 - r**2)
    np.testing.assert_allclose(np.abs(du), expect, atol=1e-6)
    np.testing.assert_allclose(np.sign(cp.normal2d[gen, 0]), np.sign(du))
    assert np.all(np.abs(cp.normal2d[gen, 1]) < 1e-9)
    # the grazing points lie on the surface with the normal orthogonal to the ray
    x, z = cp.points[gen, 0], cp.points[gen, 2]
    np.testing.assert_allclose(x**2 + (z - D) ** 2, r * r, rtol=1e-9)
    np.testing.assert_allclose(x * x + z * (z - D), 0.0, atol=1e-6)
    _check_contours(res, cp)


def test_contours_of_capsules_boxes_ellipsoids(cam):
    rng = np.random.default_rng(4)
    prims = [
        Primitive.capsule(1, 1, rand_rot(rng), [-30.0, -10.0, 260.0], 40.0, 9.0, 6.0, z_ratio=0.8),
        Primitive.box(0, 0, rand_rot(rng), [25.0, 10.0, 300.0], (40.0, 30.0, 15.0)),
        Primitive.ellipsoid(2, 2, rand_rot(rng), [20.0, -40.0, 280.0], (18.0, 10.0, 7.0)),
        Primitive.capsule(3, 3, rand_rot(rng), [0.0, 20.0, 240.0], 35.0, 6.0, 9.0),
    ]
    res = render(prims, cam)
    cp = contour_points(prims, cam, res, spacing_px=1.5)
    assert set(np.unique(cp.prim)) == {0, 1, 2, 3}
    _check_contours(res, cp)


def test_occluded_contours_are_dropped(cam):
    front = Primitive.box(0, 0, I3, [0.0, -30.0, 200.0], (60.0, 60.0, 10.0))
    back = Primitive.cylinder(1, 1, I3, [0.0, -20.0, 300.0], (10.0, 40.0, 10.0))
    res = render([front, back], cam)
    assert not np.any(res.prim == 1)
    cp = contour_points([front, back], cam, res)
    assert np.all(cp.prim == 0) and len(cp) > 100


# ---------------------------------------------------------------------- shading
def test_lambertian_matches_the_formula(cam, model):
    rng = np.random.default_rng(5)
    light = Light(np.array([0.3, -0.4, -1.0]), ambient=0.25, intensity=0.7)
    n = rng.normal(size=(500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rho = rng.uniform(0.3, 1.0, 500)
    ll = light.direction
    expect = rho * (0.25 + 0.7 * np.maximum(n @ ll, 0))
    np.testing.assert_allclose(lambertian_intensity(n, rho, light), expect, rtol=1e-12)
    # the derivative w.r.t. the normal, against central differences
    J = lambertian_jacobian(n, rho, light)
    eps = 1e-6
    fd = np.stack([(lambertian_intensity(n + eps * e, rho, light)
                    - lambertian_intensity(n - eps * e, rho, light)) / (2 * eps) for e in I3], 1)
    away = np.abs(n @ ll) > 1e-4
    np.testing.assert_allclose(J[away], fd[away], atol=1e-8)
    # image: per-part albedo, background value
    res = render_model(model, hand_pose(model), None, cam)
    albedo = np.linspace(0.5, 0.9, 16)
    img = lambertian(res, albedo, light, background=0.1)
    assert img.dtype == np.float32
    fg = res.silhouette
    nn = res.normal[fg].astype(float)
    ref = albedo[res.part[fg]] * (0.25 + 0.7 * np.maximum(nn @ ll, 0))
    np.testing.assert_allclose(img[fg], ref, atol=1e-6)
    assert np.all(img[~fg] == np.float32(0.1))
    # a scalar albedo and a per-pixel map agree
    np.testing.assert_array_equal(lambertian(res, 0.8, light),
                                  lambertian(res, np.full(res.shape, 0.8), light))


def test_light_is_normalised_and_validated():
    light = Light([0.0, 3.0, -4.0])
    np.testing.assert_allclose(light.direction, [0.0, 0.6, -0.8])
    with pytest.raises(ValueError):
        Light([0.0, 0.0, 0.0])


def test_primitive_validation():
    with pytest.raises(ValueError):
        Primitive("cone", 0, 0, I3, np.zeros(3), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        Primitive.box(0, 0, I3, np.zeros(2), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError):  # one end sphere would swallow the other
        Primitive.capsule(0, 0, I3, np.zeros(3), 5.0, 10.0, 2.0)


def test_model_primitives_layout(model):
    frames = forward_kinematics(model, hand_pose(model))
    prims = model_primitives(model, frames)
    assert [p.part for p in prims] == list(range(16))
    assert [p.link for p in prims] == list(model.part_link)
    tips = {3, 6, 9, 12, 15}  # distal phalanges: rounded by default
    assert prims[0].kind == "box"
    assert all(p.kind == ("capsule" if p.part in tips else "cylinder") for p in prims[1:])
    flat = model_primitives(replace(model, rounded_tips=False), frames)
    assert flat[0].kind == "box" and all(p.kind == "cylinder" for p in flat[1:])


def test_a_rounded_fingertip_ends_at_the_tip_keypoint(model, cam):
    """Face on, the rounded tip's outline reaches the fingertip keypoint along the finger's
    axis, as the flat end does, and leaves out the flat end's corners."""
    q = model.rest_pose(translation=(0.0, 95.0, 300.0), rotvec=(np.pi, 0.0, 0.0))
    frames = forward_kinematics(model, q)
    part = 9  # the middle finger's distal phalanx
    link = model.part_link[part]
    w, length, _ = frames.dims[link]
    tip = cam.project(points_world(frames, [link], [[0.0, 1.0, 0.0]]))[0]
    corner = cam.project(points_world(frames, [link], [[0.45, 0.98, 0.0]]))[0]
    inner = cam.project(points_world(frames, [link], [[0.0, 0.97, 0.0]]))[0]
    axis = tip - cam.project(points_world(frames, [link], [[0.0, 0.0, 0.0]]))[0]
    axis /= np.linalg.norm(axis)
    for rounded in (True, False):
        m = replace(model, rounded_tips=rounded)
        part_map = render(model_primitives(m, frames), cam, need_normals=False).part

        def at(uv, part_map=part_map):
            return part_map[int(round(uv[1])), int(round(uv[0]))]

        assert at(inner) == part and at(tip - axis) == part  # inside, a pixel before the tip
        # background beyond it (the flat cap's near rim, 7 mm toward the camera, reaches
        # 2 px further in this view)
        assert at(tip + (1.5 if rounded else 3.5) * axis) < 0
        assert (at(corner) == part) != rounded  # the flat end's corner: only the cylinder's
    assert 0.45 * w < 0.5 * w < length  # the corner point is inside the flat end's width


def test_primitive_behind_or_through_camera(cam):
    behind = Primitive.box(0, 0, I3, [-10.0, -10.0, -100.0], (20.0, 20.0, 10.0))
    res = render([behind], cam)
    assert not res.silhouette.any()
    # a long box reaching behind the camera: only its part in front is drawn
    through = Primitive.box(0, 0, I3, [-10.0, 30.0, -50.0], (20.0, 10.0, 300.0))
    res = render([through], cam)
    assert res.silhouette.any() and np.all(res.depth[res.silhouette] > 1.0)


def test_local_coordinates_with_a_primitive_frame_and_a_skewed_camera():
    rng = np.random.default_rng(6)
    K = np.array([[300.0, 2.5, 150.0], [0.0, 310.0, 118.0], [0.0, 0.0, 1.0]])
    cam = Camera(320, 240, K)
    R, p = rand_rot(rng), np.array([5.0, -8.0, 260.0])
    unit = np.array([20.0, 50.0, 10.0])
    prims = [
        Primitive.capsule(3, 1, R, p, 30.0, 8.0, 6.0, z_ratio=0.7, R_local=rand_rot(rng),
                          p_local=[4.0, 10.0, -2.0], unit=unit),
        Primitive.ellipsoid(3, 1, R, p, (15.0, 9.0, 6.0), centre=[-10.0, 30.0, 3.0],
                            R_local=rand_rot(rng), unit=unit),
        Primitive.box(3, 2, R, p, (30.0, 40.0, 12.0), R_local=rand_rot(rng),
                      p_local=[0.0, -20.0, 0.0], unit=unit),
    ]
    res = render(prims, cam)
    fg = res.silhouette
    assert set(np.unique(res.prim[fg])) == {0, 1, 2}
    uv, xc = res.points(cam)  # camera.unproject handles the skew
    back = p + (res.local[fg].astype(float) * unit) @ R.T
    assert np.abs(back - xc).max() < 0.05  # mm
    cp = contour_points(prims, cam, res, spacing_px=2.0)
    np.testing.assert_allclose(p + (cp.local * unit) @ R.T, cp.points, atol=1e-9)
    np.testing.assert_allclose(cam.project_camera(cp.points), cp.uv, atol=1e-9)
    _check_contours(res, cp)


@pytest.mark.skipif(not render_kernels.HAVE_NUMBA, reason="numba is not installed")
@pytest.mark.parametrize("skew", [0.0, 2.5])
def test_compiled_zbuffer_matches_the_array_version(model, skew):
    # render() casts with the compiled loop; the array version is its reference and
    # what runs without numba. The two write the same buffers, bit for bit.
    rng = np.random.default_rng(11)
    K = np.array([[300.0, skew, 160.0], [0.0, 310.0, 120.0], [0.0, 0.0, 1.0]])
    cam = Camera(320, 240, K)
    xu, yv, k = raycast.pixel_rays(cam)
    for _ in range(6):
        prims = model_primitives(model, forward_kinematics(model, hand_pose(model, rng)))
        p = np.array([0.0, 60.0, 330.0]) + rng.normal(0, 10, 3)  # in front of the hand
        prims += [
            Primitive.capsule(0, 16, rand_rot(rng), p - [70, 0, 0], 30.0, 8.0, 5.0, z_ratio=0.7),
            Primitive.ellipsoid(0, 17, rand_rot(rng), p + [70, 0, 0], (15.0, 9.0, 6.0)),
            Primitive.box(0, 18, rand_rot(rng), p - [0, 60, 0], (30.0, 20.0, 12.0)),
        ]
        Rc, pc = raycast.camera_poses(prims, cam)
        bb = raycast._bboxes(prims, Rc, pc, cam, 1.0)
        bufs = []
        for compiled in (False, True):
            z = np.full((240, 320), np.inf, np.float32)
            pb, qb = np.full((240, 320), -1, np.int16), np.full((240, 320), -1, np.int16)
            if compiled:
                kinds, par, M, o = raycast._kernel_params(prims, Rc, pc)
                parts = np.array([pr.part for pr in prims], np.int64)
                render_kernels.cast(kinds, par, M, o, bb.astype(np.int64), parts, xu, yv,
                                    float(k), 1.0, z, pb, qb)
            else:
                raycast._cast_arrays(prims, Rc, pc, bb, xu, yv, k, 1.0, z, pb, qb)
            bufs.append((z, pb, qb))
        (z0, p0, q0), (z1, p1, q1) = bufs
        assert set(np.unique(p0)) >= {-1, 0, 16, 17, 18}  # every kind is seen
        np.testing.assert_array_equal(p1, p0)
        np.testing.assert_array_equal(q1, q0)
        np.testing.assert_array_equal(z1, z0)


def test_a_rendering_on_recycled_buffers_equals_a_fresh_one(model):
    # the hand fills a small window of a large image: the memory of a collected
    # rendering is re-used with only its window reset to the background
    cam = Camera.from_fov(960, 720, 30.0)
    q_a, q_b = hand_pose(model), hand_pose(model, np.random.default_rng(3))
    q_b[:3] += [40.0, -30.0, 0.0]  # elsewhere in the image
    raycast._POOL.clear()
    fresh = render_model(model, q_b, None, cam)
    fresh = {k: getattr(fresh, k).copy() for k in ("depth", "prim", "part")}
    a = render_model(model, q_a, None, cam)
    del a  # its buffers go back to the pool
    assert raycast._POOL[(cam.height, cam.width)]
    again = render_model(model, q_b, None, cam)
    for k, want in fresh.items():
        assert np.array_equal(getattr(again, k), want), k


def test_the_foreground_box_holds_every_foreground_pixel(cam, model):
    res = render_model(model, hand_pose(model), None, cam)
    x0, y0, x1, y1 = raycast.foreground_box(res)
    inside = np.zeros(res.shape, bool)
    inside[y0:y1, x0:x1] = True
    assert res.silhouette.any() and not (res.silhouette & ~inside).any()
    assert inside.sum() < 0.5 * inside.size  # a window, not the image
