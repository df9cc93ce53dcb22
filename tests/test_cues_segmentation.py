"""Finger segmentation of the hand outline on drawn hands (Sec. 3.2, Fig. 1d)."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from handtrack.cues import hand_mask, hand_outline, outline_forces, segment_fingers
from handtrack.cues.segmentation import _arc, _arclen
from handtrack.model import HandModel

# A right palm seen from the front: thumb on the right, then index .. little leftwards.
BASES = [(390, 320), (380, 225), (340, 222), (300, 222), (260, 225)]
ANGLES = [-30, 74, 84, 92, 100]  # degrees from +u, image up
LENGTHS = [90, 110, 120, 112, 90]
WIDTHS = [26, 22, 23, 22, 19]


def draw_hand(shift=(0, 0), extend=(0, 0, 0, 0, 0)):
    """A drawn hand mask and its five fingertips (thumb .. little), px."""
    m = np.zeros((480, 640), np.uint8)
    sx, sy = shift
    cv2.rectangle(m, (250 + sx, 220 + sy), (390 + sx, 360 + sy), 255, -1)
    tips = []
    for (bx, by), a, L, w, e in zip(BASES, ANGLES, LENGTHS, WIDTHS, extend, strict=True):
        t = np.deg2rad(a)
        d = np.array([np.cos(t), -np.sin(t)])
        end = np.array([bx, by]) + (L + e) * d + [sx, sy]
        e_px = tuple(int(v) for v in np.rint(end))
        cv2.line(m, (bx + sx, by + sy), e_px, 255, w)
        cv2.circle(m, e_px, w // 2, 255, -1)
        tips.append(end + w / 2 * d)
    return m > 0, np.array(tips)


def _render_of(mask):
    """A stand-in for the model's projection: one part (the palm) where the mask is."""
    part = np.where(mask, 0, -1).astype(np.int16)
    local = np.zeros(mask.shape + (3,))
    local[..., 0] = np.arange(mask.shape[1])[None, :]
    return SimpleNamespace(part=part, local=local)


def test_base_points_are_the_valleys_between_fingers_and_symmetric_at_the_ends():
    mask, tips = draw_hand()
    seg = segment_fingers(hand_outline(mask), tips)
    v = seg.outline[seg.valleys]
    # thumb | index: where the thumb leaves the palm's side (u = 390, v ~ 300..320)
    assert abs(v[0, 0] - 390) <= 3 and 295 <= v[0, 1] <= 320
    # the three valleys between the long fingers lie on the palm's top edge (v = 220)
    assert np.all(np.abs(v[1:, 1] - 220) <= 4)
    assert np.all(np.diff(v[1:, 0]) < 0)  # right to left: index|middle, middle|ring, ring|little
    # symmetry: the outer base of an end finger is as far (along the outline) from its tip
    m = len(seg.outline)
    p = seg.outline
    thumb_in = _arclen(p[_arc(seg.tips[0], seg.bases[0, 1], m)])[-1]
    thumb_out = _arclen(p[_arc(seg.bases[0, 0], seg.tips[0], m)])[-1]
    assert abs(thumb_in - thumb_out) <= 1.5
    little_in = _arclen(p[_arc(seg.bases[4, 0], seg.tips[4], m)])[-1]
    little_out = _arclen(p[_arc(seg.tips[4], seg.bases[4, 1], m)])[-1]
    assert abs(little_in - little_out) <= 1.5


def test_matched_outline_forces_recover_a_translation():
    model = HandModel.default()
    mask0, tips0 = draw_hand()
    mask1, tips1 = draw_hand(shift=(6, -4))
    seg0 = segment_fingers(hand_outline(mask0), tips0)
    seg1 = segment_fingers(hand_outline(mask1), tips1)
    fo = outline_forces(_render_of(mask0), model, seg0, seg1, n_per_side=20)
    assert len(fo) == 200  # 5 fingers x 2 sides x 20
    err = np.linalg.norm(fo.f2d - [6, -4], axis=1)
    assert np.median(err) < 0.5 and err.max() < 2.0
    np.testing.assert_allclose(fo.local[:, 0], np.rint(fo.uv[:, 0]))  # the model points


def test_normalisation_follows_a_longer_finger():
    model = HandModel.default()
    mask0, tips0 = draw_hand()
    mask1, tips1 = draw_hand(extend=(0, 0, 14, 0, 0))  # the middle finger 14 px longer
    seg0 = segment_fingers(hand_outline(mask0), tips0)
    seg1 = segment_fingers(hand_outline(mask1), tips1)
    fo = outline_forces(_render_of(mask0), model, seg0, seg1, n_per_side=20)
    mid = fo.finger == 2
    d = np.array([np.cos(np.deg2rad(84)), -np.sin(np.deg2rad(84))])
    along = fo.f2d[mid] @ d
    # the tip moves by the extension, the base not at all, linearly in between
    assert along.max() == pytest.approx(14, abs=2)
    assert np.abs(along).min() < 1.5
    assert np.all(np.linalg.norm(fo.f2d[~mid], axis=1) < 1.5)  # the other fingers stay


def test_tips_out_of_order_are_refused_and_the_mask_is_found():
    mask, tips = draw_hand()
    with pytest.raises(ValueError):
        segment_fingers(hand_outline(mask), tips[[0, 2, 1, 3, 4]])
    rng = np.random.default_rng(0)
    gray = np.where(mask, 170, 30) + rng.normal(0, 5, mask.shape)
    found = hand_mask(np.clip(gray, 0, 255).astype(np.uint8))
    assert np.mean(found != mask) < 0.005


def test_rendered_hand_outline_forces_follow_a_translation():
    from handtrack.cues._scene import LIGHTS, SCENE_CAMERA, base_pose, textured_frame
    from handtrack.kinematics import keypoints3d

    model, camera = HandModel.default(), SCENE_CAMERA()
    q = base_pose(model)
    q[6:] = 0.0
    q[[6 + 0, 6 + 4, 6 + 12, 6 + 16]] = [0.3, 0.15, 0.1, 0.25]  # spread the fingers
    q1 = q.copy()
    q1[:2] += [3.0, -2.0]  # mm, parallel to the image plane
    _, rr0 = textured_frame(model, q, camera, LIGHTS["top"])
    img1, _ = textured_frame(model, q1, camera, LIGHTS["top"], noise=0.01,
                             rng=np.random.default_rng(0))
    tips = [4, 8, 12, 16, 20]
    seg0 = segment_fingers(hand_outline(rr0.part >= 0), camera.project(keypoints3d(model, q)[tips]))
    seg1 = segment_fingers(hand_outline(hand_mask(img1)),  # frame k+1: from the image
                           camera.project(keypoints3d(model, q1)[tips]))
    fo = outline_forces(rr0, model, seg0, seg1)
    shift = camera.project(keypoints3d(model, q1)) - camera.project(keypoints3d(model, q))
    err = np.linalg.norm(fo.f2d - shift.mean(0), axis=1)
    assert len(fo) > 180
    # Pixel outlines and the arc-length matching leave ~1 px per point (up to 3 px along
    # the little finger's outer side, whose base comes from symmetry); no bias overall.
    assert np.median(err) < 1.2 and np.percentile(err, 90) < 2.5  # px
    assert np.linalg.norm(fo.f2d.mean(0) - shift.mean(0)) < 0.5  # px
    assert set(np.unique(fo.link)) <= set(model.part_link)  # forces sit on model points
