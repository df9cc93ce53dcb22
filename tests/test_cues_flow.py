"""The optical-flow cue on drawn images (Sec. 3.2, Eq. 2)."""

from types import SimpleNamespace

import cv2
import numpy as np

from handtrack.cues import FlowCue, flow_forces, interior_mask, interior_points, lk_flow
from handtrack.cues._image import DEPTH_JUMP_MM
from handtrack.cues.flow import FB_MAX_PX, GRAD_MIN, MARGIN_PX, MAX_POINTS, STEP_PX
from handtrack.model import HandModel


def _texture(rng, shape=(480, 640)):
    noise = rng.normal(0, 1, shape).astype(np.float32)
    tex = cv2.GaussianBlur(noise, (0, 0), 2.0)
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    return (40 + 170 * tex).astype(np.float32)


def _shift(img, d):
    M = np.float32([[1, 0, d[0]], [0, 1, d[1]]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REFLECT)


def test_lk_recovers_a_subpixel_shift():
    rng = np.random.default_rng(0)
    for d in [(1.7, -0.8), (-3.2, 2.5), (0.4, 0.3)]:
        a = _texture(rng)
        b = _shift(a, d)
        uv = rng.uniform([100, 100], [540, 380], (200, 2))
        flow, ok, fb = lk_flow(a.astype(np.uint8), b.astype(np.uint8), uv)
        assert ok.mean() > 0.95
        err = np.linalg.norm(flow[ok] - d, axis=1)
        assert np.median(err) < 0.1  # sub-pixel
        assert np.all(fb[ok] <= FB_MAX_PX)


def test_forward_backward_check_rejects_an_occluded_region():
    rng = np.random.default_rng(1)
    a = _texture(rng)
    b = _shift(a, (2.0, 1.0))
    b[200:300, 300:400] = _texture(rng)[200:300, 300:400]  # new content: an occluder
    inside = np.stack(np.meshgrid(np.arange(315, 386, 10.0), np.arange(215, 286, 10.0)), -1)
    inside = inside.reshape(-1, 2)
    outside = rng.uniform([50, 50], [250, 180], (64, 2))
    _, ok_in, _ = lk_flow(a.astype(np.uint8), b.astype(np.uint8), inside)
    _, ok_out, _ = lk_flow(a.astype(np.uint8), b.astype(np.uint8), outside)
    assert ok_in.mean() < 0.3
    assert ok_out.mean() > 0.95


def test_interior_mask_keeps_a_margin_from_silhouette_and_depth_jumps():
    part = np.full((100, 160), -1, np.int16)
    depth = np.full((100, 160), np.inf)
    part[20:80, 20:140] = 0  # a palm
    depth[20:80, 20:140] = 400.0
    part[40:60, 60:100] = 5  # a finger in front: a depth jump
    depth[40:60, 60:100] = 370.0
    part[20:80, 140:150] = 1  # a phalanx continuing the palm: no depth jump
    depth[20:80, 140:150] = 400.5
    m = interior_mask(part, depth, margin=3.0, depth_jump_mm=4.0)
    ys, xs = np.nonzero(m)
    assert xs.min() >= 23 and xs.max() <= 146 and ys.min() >= 23 and ys.max() <= 76
    # nothing within the margin of the finger's outline (the box between pixel edges), either side
    lo, hi = np.array([59.5, 39.5]), np.array([99.5, 59.5])
    p = np.stack([xs, ys], -1).astype(float)
    outside = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0), axis=1)
    inside = np.minimum(p - lo, hi - p).min(axis=1)
    d = np.where(outside > 0, outside, np.abs(inside))
    assert d.min() >= 2.5  # the margin, less half a pixel of the discrete boundary
    assert m[30, 140]  # across the palm/phalanx seam (no jump) points are kept


def test_flow_forces_carry_the_model_points():
    rng = np.random.default_rng(2)
    model = HandModel.default()
    a = _texture(rng)
    b = _shift(a, (1.5, -1.0))
    part = np.full((480, 640), -1, np.int16)
    part[150:330, 200:440] = 0
    depth = np.where(part >= 0, 400.0, np.inf)
    local = np.zeros((480, 640, 3))
    local[..., 0] = np.arange(640)[None, :] / 1000.0  # a marker: u_x = column / 1000
    render = SimpleNamespace(part=part, depth=depth, local=local, normal=np.zeros((480, 640, 3)))
    cue = FlowCue()
    pts = interior_points(render, model, step=STEP_PX, margin=MARGIN_PX,
                          depth_jump_mm=DEPTH_JUMP_MM, gray=a / 255.0,
                          grad_min=GRAD_MIN, max_points=MAX_POINTS)
    assert 50 < len(pts) <= MAX_POINTS
    assert np.all(pts.uv % STEP_PX == 0)
    ff = flow_forces(a.astype(np.uint8), b.astype(np.uint8), pts, cue)
    assert len(ff) > 0.9 * len(pts)
    np.testing.assert_allclose(ff.local[:, 0], ff.uv[:, 0] / 1000.0)
    assert np.all(ff.link == model.part_link[0])
    assert np.median(np.linalg.norm(ff.f2d - [1.5, -1.0], axis=1)) < 0.1
