"""The silhouette cue: the colour model of the hand and the forces to its outline."""

from types import SimpleNamespace

import numpy as np
import pytest

from handtrack.cues import EdgeForces, SilhouetteCue, SkinModel, silhouette_forces

SKIN = np.array([120.0, 150.0, 205.0])  # BGR, lit
BACKGROUND = np.array([75.0, 65.0, 60.0])  # grey-blue


def _hand_image(cx, cy, r, rng, shade=True, noise=2.0):
    """A skin-coloured disc on a grey-blue ground, its right half in shadow darker than it."""
    h, w = 480, 640
    y, x = np.mgrid[:h, :w]
    disc = (x - cx) ** 2 + (y - cy) ** 2 <= r**2
    img = np.broadcast_to(BACKGROUND, (h, w, 3)).copy()
    lit = np.where(shade & (x > cx), 0.25, 1.0)[..., None]
    img[disc] = (SKIN * lit)[disc]
    img += rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), disc


def test_the_mask_keeps_the_shaded_side_that_a_grey_level_threshold_loses():
    rng = np.random.default_rng(0)
    img, disc = _hand_image(300, 240, 80, rng)
    # the shaded half is darker than the background: intensity alone cannot find it
    assert img[240, 340].mean() < BACKGROUND.mean()
    skin = SkinModel.learn(img, disc)
    again, disc2 = _hand_image(320, 230, 80, rng)  # the next frame, moved
    mask = skin.mask(again, near=disc, pad=60)
    iou = (mask & disc2).sum() / (mask | disc2).sum()
    assert iou > 0.95
    shaded = disc2 & (np.mgrid[:480, :640][1] > 320)
    assert mask[shaded].mean() > 0.95


def test_skin_coloured_regions_away_from_the_hand_are_dropped():
    rng = np.random.default_rng(1)
    img, disc = _hand_image(200, 240, 60, rng, shade=False)
    skin = SkinModel.learn(img, disc)
    two, _ = _hand_image(200, 240, 60, rng, shade=False)
    other, far = _hand_image(520, 240, 40, rng, shade=False)
    two[far] = other[far]
    assert skin.mask(two)[far].mean() > 0.9  # skin colour...
    assert not skin.mask(two, near=disc, pad=200)[far].any()  # ...but not the hand's region


def test_a_silhouette_too_small_to_learn_from_is_an_error():
    img, disc = _hand_image(300, 240, 3, np.random.default_rng(2))
    with pytest.raises(ValueError, match="too small"):
        SkinModel.learn(img, disc)


def _disc_contour(cx, cy, r, n=90):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    nrm = np.stack([np.cos(a), np.sin(a)], 1)
    uv = np.array([cx, cy]) + r * nrm
    return SimpleNamespace(uv=uv, normal2d=nrm, link=np.ones(n, int), local=np.zeros((n, 3)))


def _disc_render(cx, cy, r):
    y, x = np.mgrid[:480, :640]
    return SimpleNamespace(part=np.where((x - cx) ** 2 + (y - cy) ** 2 <= r**2, 1, -1))


@pytest.mark.parametrize("dr", [-6.0, 4.0, 25.0])
def test_forces_reach_the_mask_boundary_along_the_normal(dr):
    """A model disc of radius r on a hand disc of radius r + dr: every force is dr n."""
    cx, cy, r = 320, 240, 60
    y, x = np.mgrid[:480, :640]
    mask = (x - cx) ** 2 + (y - cy) ** 2 <= (r + dr) ** 2
    cont = _disc_contour(cx, cy, r)
    sf = silhouette_forces(mask, cont, _disc_render(cx, cy, r), SilhouetteCue())
    assert len(sf) == len(cont.uv)
    along = np.einsum("ni,ni->n", sf.f2d, sf.normal)
    assert np.all(np.abs(along - dr) <= 1.0)  # to the pixel
    cross = sf.f2d[:, 0] * sf.normal[:, 1] - sf.f2d[:, 1] * sf.normal[:, 0]
    assert np.all(np.abs(cross) < 1e-9)
    assert isinstance(sf, EdgeForces)  # the same normal rows as the edges in the solve


def test_the_outward_search_stops_at_another_part_of_the_model():
    """Two touching fingers in the image, the model's left one too thin: its right side
    must not be pulled across the neighbour to the far side of the merged mask."""
    y, x = np.mgrid[:480, :640]
    mask = (x >= 200) & (x < 260) & (y >= 100) & (y < 300)  # two fingers, no gap
    part = np.full((480, 640), -1)
    part[100:300, 200:225] = 1  # the model's left finger, 5 px too thin
    part[100:300, 232:260] = 2  # its neighbour
    n = 40
    cont = SimpleNamespace(uv=np.stack([np.full(n, 224.5), np.linspace(120, 280, n)], 1),
                           normal2d=np.tile([1.0, 0.0], (n, 1)), link=np.ones(n, int),
                           local=np.zeros((n, 3)))
    sf = silhouette_forces(mask, cont, SimpleNamespace(part=part), SilhouetteCue())
    assert len(sf) == 0  # blocked by the neighbour: no force rather than a wrong one


def test_points_with_no_boundary_in_the_window_get_no_force():
    cx, cy, r = 320, 240, 60
    y, x = np.mgrid[:480, :640]
    mask = (x - cx) ** 2 + (y - cy) ** 2 <= (r + 60) ** 2  # boundary beyond the window
    cue = SilhouetteCue(window=40)
    assert len(silhouette_forces(mask, _disc_contour(cx, cy, r), _disc_render(cx, cy, r), cue)) == 0


def test_snap_fingertips_moves_tips_to_the_end_of_the_mask():
    """Clicks 3 px short of or beyond a rounded fingertip land on the mask's end; the
    lateral offset and the other keypoints stay; a tip with no end in reach is left."""
    from handtrack.cues import snap_fingertips

    yy, xx = np.mgrid[0:120, 0:200]
    mask = np.zeros((120, 200), bool)
    kp = np.zeros((21, 2))
    ends = []
    for f in range(5):  # vertical fingers, 10 px wide, rounded ends at y = 30 + 4 f
        x = 20.0 + 35 * f
        top = 30.0 + 4 * f
        mask |= (np.abs(xx - x) <= 5) & (yy >= top + 5) & (yy < 110)
        mask |= (xx - x) ** 2 + (yy - top - 5) ** 2 <= 25  # the rounded end
        ends.append(top)
        kp[3 + 4 * f] = (x, top + 25.0)  # the DIP
        kp[4 + 4 * f] = (x + 0.4, top + (-3.0, 3.0, 0.0, 2.0, 14.0)[f])  # clicked tip
    snapped, moved = snap_fingertips(mask, kp, reach_px=10.0)
    for f in range(4):
        assert abs(snapped[4 + 4 * f, 1] - ends[f]) < 1.0  # px: on the end
        assert snapped[4 + 4 * f, 0] == pytest.approx(kp[4 + 4 * f, 0], abs=0.2)  # along the line
    assert np.sign(moved[:2]).tolist() == [-1.0, 1.0]  # beyond: back in; short: out
    assert np.isnan(moved[4]) and np.array_equal(snapped[20], kp[20])  # 14 px: out of reach
    keep = np.setdiff1d(np.arange(21), [4, 8, 12, 16, 20])
    np.testing.assert_array_equal(snapped[keep], kp[keep])


def test_the_measured_mask_in_the_hands_window_equals_the_whole_image_one():
    rng = np.random.default_rng(4)
    img, disc = _hand_image(300, 240, 80, rng)
    skin = SkinModel.learn(img, disc)
    again, _ = _hand_image(315, 235, 80, rng)
    ys, xs = np.nonzero(disc)
    render_k = SimpleNamespace(part=np.where(disc, 0, -1).astype(np.int16),
                               bboxes=np.array([[ys.min(), ys.max() + 1, xs.min(), xs.max() + 1]]))
    cue = SilhouetteCue()
    frame = SimpleNamespace(appearance=SimpleNamespace(skin=skin), color=again, render_k=render_k)
    mask = cue.measure(frame)
    assert mask is not None and mask.shape == disc.shape
    assert np.array_equal(mask, skin.mask(again, disc, pad=cue.window + 20))
