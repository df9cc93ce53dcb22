"""Synthetic sequences: scenarios, the true hand, ground truth, images (Sec. 7, Fig. 2-4)."""

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from handtrack.camera import Camera
from handtrack.errors import InputError
from handtrack.kinematics import forward_kinematics, keypoints3d
from handtrack.model import JOINT_NAMES, HandModel
from handtrack.render import model_primitives, occluding_contours, render, render_model
from handtrack.render.raycast import nearest_pixels
from handtrack.synth import (
    DEFAULT_FRAMES,
    FOREARM_PART,
    SCENARIOS,
    SynthConfig,
    synthesize,
    trajectory,
    true_hand_primitives,
    true_shape,
)
from handtrack.synth.images import SKIN_RGB
from handtrack.synth.truehand import PALM_EDGE_RADIUS

SMALL = dict(width=160, height=120)
MIDDLE_TIP = JOINT_NAMES.index("middle_tip")


# ---------------------------------------------------------------------- scenarios
@pytest.fixture(scope="module")
def model():
    return HandModel.default()


@pytest.fixture(scope="module", params=SCENARIOS)
def scenario(request, model):
    return request.param, trajectory(request.param, model=model, seed=3)


def test_default_frame_counts(scenario):
    name, q = scenario
    assert q.shape == (DEFAULT_FRAMES[name], 26)


def test_poses_within_joint_limits(scenario, model):
    _, q = scenario
    lo, hi = model.dof_limits.T
    assert np.all(q[:, 6:] >= lo - 1e-12) and np.all(q[:, 6:] <= hi + 1e-12)


def test_motion_is_smooth_like_30fps_video(scenario, model):
    _, q = scenario
    cam = Camera.from_fov(640, 480, 60)
    uv = np.stack([cam.project(keypoints3d(model, qi)) for qi in q])
    step = np.linalg.norm(np.diff(uv, axis=0), axis=-1).max(axis=1)  # fastest keypoint
    assert step.max() < 15.0  # px per frame at 640x480
    assert np.median(step) < 10.0
    assert np.all((uv[..., 0] > 0) & (uv[..., 0] < 640) & (uv[..., 1] > 0) & (uv[..., 1] < 480))


def _phalanx_axes(model, q):
    fr = forward_kinematics(model, q)
    out = []
    for part in range(1, 16):
        link = model.part_link[part]
        a = fr.p[link]
        b = a + fr.R[link][:, 1] * fr.dims[link, 1]
        out.append(((part - 1) // 3, a, b, 0.5 * fr.dims[link, [0, 2]].max()))
    return fr, out


def test_fingers_do_not_cross(scenario, model):
    """Phalanx axes of different fingers stay a sum of radii apart (they may touch)."""
    _, q = scenario
    t = np.linspace(0, 1, 9)[:, None]
    worst = np.inf
    for qi in q[::2]:
        _, axes = _phalanx_axes(model, qi)
        for i, (fi, a, b, r) in enumerate(axes):
            for fj, c, d, s in axes[i + 1 :]:
                if fi == fj:
                    continue
                P, Q = a + t * (b - a), c + t * (d - c)
                dist = np.linalg.norm(P[:, None] - Q[None], axis=-1).min()
                worst = min(worst, dist / (r + s))
    assert worst > 0.9  # adjacent fingers touch at their bases in the default model (~0.99)


def test_fingers_stay_out_of_the_palm(scenario, model):
    _, q = scenario
    for qi in q[::2]:
        fr, axes = _phalanx_axes(model, qi)
        half = fr.dims[0] / 2
        for k, (_, a, b, r) in enumerate(axes):
            if k % 3 == 0:  # first phalanges start inside the palm at their base joint
                continue
            P = a + np.linspace(0, 1, 9)[:, None] * (b - a)
            local = (P - fr.p[0]) @ fr.R[0] - [0, half[1], 0]
            outside = np.linalg.norm(np.maximum(np.abs(local) - half, 0), axis=1)
            assert outside.min() > 0.8 * r


def test_random_scenario_depends_on_seed_only(model):
    a = trajectory("random", 30, model, seed=1)
    np.testing.assert_array_equal(a, trajectory("random", 30, model, seed=1))
    assert np.abs(a - trajectory("random", 30, model, seed=2)).max() > 0.1
    np.testing.assert_array_equal(
        trajectory("grasp", 9, model, 1), trajectory("grasp", 9, model, 2)
    )


def test_left_hand_moves_as_the_mirror_image(model):
    left = HandModel.default("left")
    for name in SCENARIOS:
        qr, ql = trajectory(name, 7, model, seed=0), trajectory(name, 7, left, seed=0)
        for a, b in zip(qr, ql, strict=True):
            mirrored = keypoints3d(model, a) * [-1, 1, 1]
            np.testing.assert_allclose(keypoints3d(left, b), mirrored, atol=1e-9)


def test_unknown_scenario():
    with pytest.raises(ValueError, match="unknown scenario"):
        trajectory("wave")


def test_rotate_flex_rotates_and_comes_back(model):
    """Fig. 3: a large rotation of the whole hand, the fingers bend, then back to the start."""
    q = trajectory("rotate-flex", model=model)
    np.testing.assert_allclose(q[-1], q[0], atol=1e-9)
    R0 = forward_kinematics(model, q[0]).R[0]
    cos = [(np.trace(R0.T @ forward_kinematics(model, qi).R[0]) - 1) / 2 for qi in q]
    assert np.degrees(np.arccos(np.clip(min(cos), -1, 1))) > 30
    assert q[:, 6 + 4 + 1 :: 4].max() > np.radians(20)  # every finger's MCP flexes


# ---------------------------------------------------------------------- true shape
@pytest.mark.parametrize("err", [0.0, 0.05, 0.2, 0.5])
def test_true_shape_differs_by_the_requested_fraction(err):
    s = true_shape(np.random.default_rng(4), err)
    assert s.shape == (16, 3)
    dev = np.abs(s - 1)
    assert np.all(dev <= err + 1e-12) and np.all(dev >= err / 2 - 1e-12)
    if err:
        assert (s > 1).any() and (s < 1).any()
        np.testing.assert_array_equal(s, true_shape(np.random.default_rng(4), err))


def test_true_shape_range_checked():
    with pytest.raises(ValueError):
        true_shape(np.random.default_rng(0), 0.6)


# ---------------------------------------------------------------------- ground truth
@pytest.fixture(scope="module", params=[0, 1, 2])
def seq(request):
    return synthesize(SynthConfig(scenario="rotate-flex", seed=request.param, **SMALL))


def test_groundtruth_projection_is_consistent(seq):
    gt = seq.groundtruth
    for j3, j2 in zip(gt.joints3d, gt.joints2d, strict=True):
        err = np.linalg.norm(seq.camera.project_camera(j3) - j2, axis=1)
        assert err.max() < 0.5  # px: joints2d is the projection of joints3d


def test_groundtruth_joints_use_the_true_shape(seq):
    gt = seq.groundtruth
    np.testing.assert_array_equal(gt.shape, seq.true_shape)
    np.testing.assert_allclose(gt.joints3d[5], keypoints3d(seq.model, seq.q[5], seq.true_shape))


def test_bone_lengths_constant_over_the_sequence(seq):
    from handtrack.overlay import BONES

    j = seq.groundtruth.joints3d
    lengths = np.stack([np.linalg.norm(j[:, a] - j[:, b], axis=1) for a, b in BONES], 1)
    assert np.ptp(lengths, axis=0).max() < 1e-6  # mm


def test_an_adult_hand(seq):
    j = seq.groundtruth.joints3d[0]
    length = np.linalg.norm(j[MIDDLE_TIP] - j[0])
    assert 160 < length < 220  # mm, wrist to middle fingertip
    assert 300 < j[:, 2].min() and j[:, 2].max() < 500  # about 400 mm from the camera


def test_init_noise_has_the_requested_std():
    err = []
    for seed in range(6):
        s = synthesize(SynthConfig(frames=1, seed=seed, init_noise=3.0, **SMALL))
        assert s.init.frame == 0 and s.init.handedness == "right"
        err.append(s.init.keypoints2d - s.groundtruth.joints2d[0])
    err = np.concatenate(err).ravel()  # 252 samples
    assert abs(err.std() - 3.0) < 0.45 and abs(err.mean()) < 0.6
    s0 = synthesize(SynthConfig(frames=1, init_noise=0.0, **SMALL))
    np.testing.assert_array_equal(s0.init.keypoints2d, s0.groundtruth.joints2d[0])


def test_hold_keeps_the_last_pose_after_the_same_motion():
    base = synthesize(SynthConfig(scenario="flex-occlude", frames=8, **SMALL))
    held = synthesize(SynthConfig(scenario="flex-occlude", frames=8, hold=5, **SMALL))
    assert len(held.q) == 13
    np.testing.assert_array_equal(held.q[:8], base.q)
    np.testing.assert_array_equal(held.q[8:], np.repeat(base.q[-1:], 5, axis=0))
    np.testing.assert_array_equal(held.init.keypoints2d, base.init.keypoints2d)


# ---------------------------------------------------------------------- the true hand
def test_true_hand_is_not_the_tracking_model(seq):
    """Same skeleton and dimensions, different (rounded) solids: close but not equal."""
    for i in (0, len(seq) // 2):
        r = seq.render(i)
        hand = r.silhouette & (r.part != FOREARM_PART)
        model_sil = render_model(seq.model, seq.q[i], seq.true_shape, seq.camera).silhouette
        iou = (hand & model_sil).sum() / (hand | model_sil).sum()
        assert 0.85 < iou < 0.98  # the model's dimensions, but rounded ends and palm


def _boundary_offsets(mask, uv, normal, reach_px=30.0, step_px=0.25):
    """Signed distance, px, along ``normal`` from ``uv`` to the boundary of ``mask``.

    Positive when the boundary lies outside ``uv`` (the mask extends beyond the point);
    NaN when no boundary is within ``reach_px`` (e.g. the palm's wrist edge, which runs
    on into the forearm).
    """
    s = np.arange(-reach_px, reach_px + step_px / 2, step_px)
    pts = uv[:, None, :] + s[None, :, None] * normal[:, None, :]
    val = map_coordinates(mask.astype(np.float32), [pts[..., 1], pts[..., 0]], order=1)
    inside = val >= 0.5
    k0 = len(s) // 2  # s[k0] == 0
    out = np.full(len(uv), np.nan)
    for i, (row, v) in enumerate(zip(inside, val, strict=True)):
        if row[k0]:  # first sample outside, going outward
            j = k0 + np.argmax(~row[k0:])
            if not row[j]:
                out[i] = s[j - 1] + (v[j - 1] - 0.5) / (v[j - 1] - v[j]) * step_px
        else:  # first sample inside, going inward
            j = k0 - 1 - np.argmax(row[k0 - 1 :: -1])
            if row[j]:
                out[i] = s[j] + (v[j] - 0.5) / (v[j] - v[j + 1]) * step_px
    return out


@pytest.fixture(scope="module")
def contour_offsets():
    """Model contour offsets to the true silhouette at the true pose and shape, 640x480.

    Only the model's outer silhouette (2 px outside is background in the model's own
    rendering), where an edge of the true hand's silhouette is expected.
    """
    s = synthesize(SynthConfig(frames=20, shape_error=0.0))
    out = {"palm": [], "phalanges": [], "self": []}
    for i in (0, 6, 12):  # palm toward the camera, then turned by ~35 degrees
        frames = forward_kinematics(s.model, s.q[i], s.true_shape)
        mr = render_model(s.model, s.q[i], s.true_shape, s.camera)
        cp = occluding_contours(s.model, frames, s.camera, mr)
        rows, cols, _ = nearest_pixels(cp.uv + 2.0 * cp.normal2d, mr.silhouette.shape)
        outer = ~mr.silhouette[rows, cols]
        d = _boundary_offsets(s.render(i).silhouette, cp.uv[outer], cp.normal2d[outer])
        part = cp.part[outer]
        out["palm"].append(d[part == 0])
        out["phalanges"].append(d[part > 0])
        out["self"].append(_boundary_offsets(mr.silhouette, cp.uv[outer], cp.normal2d[outer]))
    return {k: np.concatenate(v) for k, v in out.items()}


def test_offset_measure_is_unbiased(contour_offsets):
    d = contour_offsets["self"]  # the model's contour against its own silhouette
    assert np.isfinite(d).mean() > 0.95 and abs(np.nanmean(d)) < 0.2  # px


def test_model_contours_lie_on_the_true_silhouette_at_shape_error_0(contour_offsets):
    """The rounded true hand has the model's dimensions: no systematic contour offset.

    (Before the palm was a rounded box and the capsules' mean radius the cylinders',
    the model's contour lay 2-10 px outside the true silhouette.)
    """
    palm, phal = contour_offsets["palm"], contour_offsets["phalanges"]
    assert np.isfinite(phal).mean() > 0.99 and np.isfinite(palm).mean() > 0.6
    assert abs(np.nanmean(palm)) < 2.0  # px: rounded edges, slightly fuller than the box
    assert abs(np.nanmean(phal)) < 1.0  # px: mean capsule radius is the cylinder's
    assert np.nanmean(np.abs(phal)) > 0.5  # px: still a different surface


def _swept_half_width(prim, y):
    """Half-width (local x) of a capsule's outline at ``y`` (N,) mm: the swept spheres."""
    r0, r1, length, _, _ = prim.capsule_params()
    c = np.linspace(0.0, length, 2001)  # sphere centres along the axis
    r = r0 + (r1 - r0) * c / length
    h2 = r[None] ** 2 - (y[:, None] - c[None]) ** 2
    return np.sqrt(np.maximum(h2, 0.0).max(axis=1))


@pytest.mark.parametrize("err", [0.0, 0.3])
def test_phalanges_are_tapered_capsules_of_the_cylinders_mean_width(model, err):
    shape = true_shape(np.random.default_rng(5), err)
    frames = forward_kinematics(model, np.zeros(26), shape)
    prims = [p for p in true_hand_primitives(model, frames) if 1 <= p.part < FOREARM_PART]
    assert len(prims) == 15
    for prim in prims:
        w, length, t = frames.dims[prim.link]
        y = np.linspace(0.0, length, 801)
        mean_half = _swept_half_width(prim, y).mean()
        assert abs(mean_half - w / 2) < 0.02 * w / 2  # the cylinder's mean width (2%)
        assert prim.taper < 1.0 and np.isclose(prim.size[2] / prim.size[0], t / w)
        if (prim.part - 1) % 3 == 2:  # distal: the rounded end is the fingertip keypoint
            assert np.isclose(prim.local_bounds()[1][1], length)


def test_large_shape_error_builds_a_valid_hand():
    """Seed 2 at shape error 0.5 has a short, wide distal phalanx (once a capsule error)."""
    s = synthesize(SynthConfig(frames=1, seed=2, shape_error=0.5, **SMALL))
    assert s.render(0).silhouette.sum() > 500


def test_palm_is_a_rounded_box_following_the_box_outline(model):
    """Seen square on, the true palm covers the box but for its rounded corners."""
    frames = forward_kinematics(model, np.zeros(26))
    W, L, T = frames.dims[0]
    palm = [p for p in true_hand_primitives(model, frames) if p.part == 0]
    # palm frame = camera frame, the palm 5 m away (nearly orthographic, 4 px/mm), face on
    R, t = frames.R[0].T, -frames.R[0].T @ frames.p[0] + [0, -L / 2, 5000.0]
    K = np.array([[20000.0, 0, 320], [0, 20000, 240], [0, 0, 1]])
    cam = Camera(640, 480, K, np.zeros(5), R, t)
    true = render(palm, cam, need_normals=False, need_local=False).silhouette
    box = render(model_primitives(model, frames)[:1], cam, need_normals=False).silhouette
    px_mm = 20000.0 / 5000.0
    corners = 4 * (1 - np.pi / 4) * (PALM_EDGE_RADIUS * T * px_mm) ** 2
    assert (box & ~true).sum() < corners  # px^2: only the corners are cut off
    rim_mm = (true & ~box).sum() / (2 * L * px_mm) / px_mm  # mean bulge per side
    assert 1.0 < rim_mm < 3.0  # "a slight bulge": 1-3 mm fuller than the box each side


def test_true_hand_is_built_on_the_skeleton():
    """Every keypoint but the tips (which lie on the surface) projects onto the hand."""
    s = synthesize(SynthConfig(frames=1, width=320, height=240))
    sil = s.render(0).silhouette
    uv = np.rint(s.groundtruth.joints2d[0]).astype(int)
    inner = [k for k, n in enumerate(JOINT_NAMES) if not n.endswith("tip")]
    assert sil[uv[inner, 1], uv[inner, 0]].all()


def test_little_finger_hidden_in_flex_occlude():
    """Fig. 4: the little finger flexes behind the palm until it is fully hidden."""
    s = synthesize(SynthConfig(scenario="flex-occlude", frames=11, width=320, height=240))
    visible = [np.isin(s.render(i).part, [13, 14, 15]).sum() for i in range(len(s))]
    assert visible[0] > 200  # px: straight and in view at the start
    assert visible[5] == 0  # flexed away from the camera, behind the palm
    assert visible[-1] > 0  # the quarter turn shows it again, in profile


# ---------------------------------------------------------------------- images
def png_bytes(image):
    ok, buf = cv2.imencode(".png", image)
    assert ok
    return buf.tobytes()


def test_frames_are_deterministic_for_a_seed():
    cfg = SynthConfig(frames=2, background="clutter", **SMALL)
    a = [png_bytes(f) for f in synthesize(cfg).frames()]
    b = [png_bytes(f) for f in synthesize(cfg).frames()]
    assert a == b
    c = [png_bytes(f) for f in synthesize(SynthConfig(frames=2, seed=1, **SMALL)).frames()]
    assert c != a


def test_skin_colour_texture_and_noise():
    s = synthesize(SynthConfig(frames=1, noise=0.0, width=320, height=240))
    img = s.frame(0).astype(float)
    r = s.render(0)
    fg = cv2.erode(r.silhouette.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    b, g, red = img[fg].mean(axis=0)
    assert red > g > b  # skin-like: SKIN_RGB is red > green > blue
    assert np.allclose(np.array([red, g, b]) / red, SKIN_RGB / SKIN_RGB[0], atol=0.08)
    # the texture: brightness varies inside a flat, evenly lit patch of the palm
    palm = fg & (r.part == 0)
    assert img[palm].std() > 3.0
    noisy = synthesize(SynthConfig(frames=1, noise=4.0, width=320, height=240)).frame(0)
    bg = ~cv2.dilate(r.silhouette.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    sigma = noisy[bg].astype(float).std(axis=0)  # per channel: a plain background is only noise
    assert np.all(np.abs(sigma - 4.0) < 0.3)


def _palm_patch_mean(s, i):
    """Mean grey of a small patch around the palm centre (Fig. 2(c)-(d))."""
    grey = cv2.cvtColor(s.frame(i), cv2.COLOR_BGR2GRAY).astype(float)
    centre = s.camera.project(
        forward_kinematics(s.model, s.q[i], s.true_shape).p[0:1]
        + forward_kinematics(s.model, s.q[i], s.true_shape).R[0] @ [0, 50, 0]
    )[0]
    u, v = np.rint(centre).astype(int)
    return grey[v - 2 : v + 3, u - 2 : u + 3].mean()


def test_side_light_changes_shading_strongly():
    """Fig. 2(d): with side light a patch's intensity changes far more as the hand turns."""
    spread = {}
    for light in ("top", "side"):
        s = synthesize(SynthConfig(frames=9, light=light, width=320, height=240))
        means = [_palm_patch_mean(s, i) for i in range(5)]  # the rotation phase
        spread[light] = np.ptp(means) / np.mean(means)  # relative change
    assert spread["side"] > 2.5 * spread["top"]


@pytest.mark.parametrize("background", ["plain", "texture", "clutter"])
def test_backgrounds(background):
    s = synthesize(SynthConfig(frames=1, background=background, noise=0.0, **SMALL))
    bg = s.background
    assert bg.shape == (120, 160, 3) and bg.min() >= 0 and bg.max() <= 1
    assert (np.ptp(bg, axis=(0, 1)).max() == 0) == (background == "plain")


def test_a_fixed_focal_length_keeps_the_hands_pixel_size():
    small = synthesize(SynthConfig(frames=3))
    large = synthesize(SynthConfig(frames=3, width=1920, height=1080, focal=small.camera.fx))
    centre = np.array([[(w - 1) / 2, (h - 1) / 2] for w, h in ((640, 480), (1920, 1080))])
    a = small.groundtruth.joints2d - centre[0]
    b = large.groundtruth.joints2d - centre[1]
    np.testing.assert_allclose(a, b, atol=1e-6)  # the same pixels about the image centre
    with pytest.raises(InputError, match="focal"):
        SynthConfig(focal=0.0).validate()
