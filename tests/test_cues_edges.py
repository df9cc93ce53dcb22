"""The edge cue on drawn images (Sec. 3.2, Eq. 1)."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from handtrack.cues import CueConfig, contour_edge_forces, edge_forces, edge_map
from handtrack.cues.edges import contrast_mask, predicted_contrast
from handtrack.model import THUMB_PARTS, HandModel
from handtrack.render import Light


def _rect_image(x0, y0, x1, y1, rng, noise=2.0):
    img = np.full((480, 640), 40.0)
    img[y0:y1, x0:x1] = 190.0
    img += rng.normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _rect_contour(x0, y0, x1, y1, step=4):
    """Points on the boundary of the pixel rectangle [x0, x1) x [y0, y1), outward normals."""
    pts, nrm = [], []
    for x in np.arange(x0 + 5, x1 - 5, step):
        pts += [(x, y0 - 0.5), (x, y1 - 0.5)]
        nrm += [(0, -1), (0, 1)]
    for y in np.arange(y0 + 5, y1 - 5, step):
        pts += [(x0 - 0.5, y), (x1 - 0.5, y)]
        nrm += [(-1, 0), (1, 0)]
    uv = np.array(pts, float)
    n = len(uv)
    return SimpleNamespace(uv=uv, normal2d=np.array(nrm, float), link=np.zeros(n, int),
                           local=np.zeros((n, 3)))


def test_edge_force_is_the_displacement_to_the_image_edge_along_the_normal():
    rng = np.random.default_rng(0)
    for dx, dy in [(3, -2), (-5, 4), (0, 7), (-8, -1)]:
        img = _rect_image(200 + dx, 150 + dy, 400 + dx, 300 + dy, rng)
        cont = _rect_contour(200, 150, 400, 300)
        cfg = CueConfig()
        fe = edge_forces(edge_map(img, cfg, around=cont.uv), cont, cfg)
        # every point finds its edge but those moved past the rectangle's corners
        assert len(fe) >= len(cont.uv) - 4
        expected = np.where(fe.normal[:, :1] != 0, [dx, 0.0], [0.0, dy])
        err = np.linalg.norm(fe.f2d - expected, axis=1)
        assert err.max() <= 1.0  # within Canny's one-pixel localisation
        cross = fe.f2d[:, 0] * fe.normal[:, 1] - fe.f2d[:, 1] * fe.normal[:, 0]
        assert np.all(np.abs(cross) < 1e-9)  # along the normal


def test_edges_beyond_the_search_window_are_not_matched():
    rng = np.random.default_rng(1)
    img = _rect_image(220, 150, 420, 300, rng)  # left/right edges moved by 20 px
    cont = _rect_contour(200, 150, 400, 300)
    cfg = CueConfig(edge_window=12)
    fe = edge_forces(edge_map(img, cfg, around=cont.uv), cont, cfg)
    vertical = np.abs(fe.normal[:, 0]) > 0.5
    assert not np.any(vertical & (np.abs(fe.f2d[:, 0]) > 12.5))


def test_edges_whose_orientation_disagrees_are_rejected():
    img = np.full((480, 640), 40, np.uint8)
    img[240:] = 200  # one horizontal step edge
    # Points on the edge whose normal runs along it: the gradient is perpendicular.
    uv = np.stack([np.arange(100, 500, 10.0), np.full(40, 239.2)], -1)
    cont = SimpleNamespace(uv=uv, normal2d=np.tile([1.0, 0.0], (40, 1)), link=np.zeros(40, int),
                           local=np.zeros((40, 3)))
    strict = edge_forces(edge_map(img), cont, CueConfig(edge_min_cos=0.8))
    loose = edge_forces(edge_map(img), cont, CueConfig(edge_min_cos=0.0))
    assert len(strict) == 0
    assert len(loose) == 40


def test_region_of_interest_gives_the_full_frame_edges():
    rng = np.random.default_rng(2)
    img = cv2.GaussianBlur(rng.integers(0, 255, (480, 640)).astype(np.uint8), (0, 0), 3)
    cont = _rect_contour(200, 150, 400, 300)
    cfg = CueConfig()
    full = edge_map(img, cfg).full()
    roi = edge_map(img, cfg, around=cont.uv)
    h, w = roi.edges.shape
    inner = (slice(roi.y0 + 2, roi.y0 + h - 2), slice(roi.x0 + 2, roi.x0 + w - 2))
    # Away from the ROI's border (Sobel/hysteresis context), identical edges.
    np.testing.assert_array_equal(roi.full()[inner] > 0, full[inner] > 0)
    a = edge_forces(roi, cont, cfg)
    b = edge_forces(edge_map(img, cfg), cont, cfg)
    np.testing.assert_allclose(a.f2d, b.f2d)


def test_an_edge_inside_another_finger_is_left_to_that_finger():
    """A phalanx does not take the edges in a neighbouring finger's projection."""
    rng = np.random.default_rng(3)
    img = _rect_image(206, 150, 406, 300, rng)  # the image's rectangle 6 px to the right
    cont = _rect_contour(200, 150, 400, 300)
    cfg = CueConfig()
    emap = edge_map(img, cfg, around=cont.uv)
    right = cont.normal2d[:, 0] > 0.5  # the right side's points look for the edge at +6
    part_map = np.full(img.shape, -1)
    part_map[:, 403:420] = 10  # the model's ring finger (parts 10-12) is there
    own = np.full(len(cont.uv), 13)  # the points are on the little finger (parts 13-15)
    fe = edge_forces(emap, cont, cfg)
    fe_nbr = edge_forces(emap, cont, cfg, parts=(part_map, own))
    n_right = int(np.sum(fe.normal[:, 0] > 0.5))
    assert n_right == right.sum()  # matched at +6 px without the part map
    assert not np.any(fe_nbr.normal[:, 0] > 0.5)  # none inside the other finger
    assert len(fe_nbr) == len(fe) - n_right  # the other sides are untouched
    own[:] = 11  # the same finger's next phalanx: its edges stay open to the search
    assert len(edge_forces(emap, cont, cfg, parts=(part_map, own))) == len(fe)


def _finger_over_palm(contrast: float, finger_normal=(0.0, 0.0, -1.0)):
    """A finger over a palm of the same skin, a crease 6 px to the finger's right.

    Returns the frame, its predecessor, the model's projection and the finger's contour
    samples: its right side (over the palm) and its top end (over the background).
    """
    img = np.full((480, 640), 40.0)
    img[100:400, 150:450] = 150.0  # the palm
    img[50:300, 280:320] = 150.0 + contrast  # the finger, over the palm from y = 100
    img[150:300, 326:328] = 90.0  # a crease in the palm
    img = img.astype(np.uint8)
    part = np.full(img.shape, -1)
    depth = np.full(img.shape, np.inf)
    part[100:400, 150:450], depth[100:400, 150:450] = 0, 400.0
    part[50:300, 280:320], depth[50:300, 280:320] = 4, 390.0  # 10 mm nearer
    normal = np.zeros((*img.shape, 3))
    normal[part == 0] = (0.0, 0.0, -1.0)  # the palm faces the camera
    normal[part == 4] = np.asarray(finger_normal) / np.linalg.norm(finger_normal)
    render = SimpleNamespace(part=part, depth=depth, normal=normal)
    side = np.stack([np.full(27, 319.5), np.arange(160.0, 295.0, 5.0)], -1)
    top = np.stack([np.arange(285.0, 316.0, 5.0), np.full(7, 49.5)], -1)
    uv = np.vstack([side, top])
    n = len(uv)
    nrm = np.vstack([np.tile([1.0, 0.0], (len(side), 1)), np.tile([0.0, -1.0], (len(top), 1))])
    cont = SimpleNamespace(uv=uv, normal2d=nrm, link=np.full(n, 5), local=np.zeros((n, 3)),
                           points=np.tile([0.0, 0.0, 390.0], (n, 1)), part=np.full(n, 4))
    return img, img, render, cont, len(side)


def test_an_inner_contour_without_contrast_finds_no_edge():
    """A finger over the palm: its side is matched only where the last frame shows it."""
    img, prev, render, cont, n_side = _finger_over_palm(contrast=0.0)
    check = CueConfig(inner_edge_contrast="image")
    on = contour_edge_forces(img, cont, render, check, prev_gray=prev)
    off = contour_edge_forces(img, cont, render, CueConfig(), prev_gray=prev)  # the default
    on_side = on.normal[:, 0] > 0.5
    off_side = off.normal[:, 0] > 0.5
    # without the check the side runs to the crease's near edge, 5.5 px off
    assert off_side.sum() >= n_side - 2
    assert np.all(np.abs(off.f2d[off_side, 0] - 5.5) <= 1.0)
    assert not on_side.any()  # with it, the side has no edge to match
    # the end over the background is matched either way, at its edge (0-1 px)
    assert (~on_side).sum() == (~off_side).sum() >= 5
    assert np.abs(on.f2d[~on_side]).max() <= 1.0
    # a finger that stands out from the palm keeps its side
    img, prev, render, cont, n_side = _finger_over_palm(contrast=40.0)
    seen = contour_edge_forces(img, cont, render, check, prev_gray=prev)
    side = seen.normal[:, 0] > 0.5
    assert side.sum() >= n_side - 2
    assert np.abs(seen.f2d[side, 0]).max() <= 1.0


def test_contrast_mask_keeps_the_background_contours():
    inner = np.array([True, True, False, False])
    pol = np.array([0.0, 1.0, 0.0, -1.0])
    check = CueConfig(inner_edge_contrast="image")
    np.testing.assert_array_equal(contrast_mask(inner, pol, check), [False, True, True, True])
    assert contrast_mask(inner, None, check).all()  # no last frame: all kept
    assert contrast_mask(inner, pol, CueConfig()).all()  # off by default
    pred = np.array([0.0, np.nan, 0.5, 0.0])  # NaN: a probe off the model, unknown
    model = CueConfig(inner_edge_contrast="model")
    np.testing.assert_array_equal(contrast_mask(inner, pol, model, pred), [False, True, True, True])
    either = CueConfig(inner_edge_contrast="either")
    np.testing.assert_array_equal(contrast_mask(inner, pol, either, np.array([0.5, 0, 0, 0])),
                                  [True, True, True, True])  # fmt: skip
    # where the model cannot tell (NaN), the image decides
    np.testing.assert_array_equal(contrast_mask(inner, pol, either, np.array([np.nan] * 4)),
                                  [False, True, True, True])  # fmt: skip
    assert contrast_mask(inner, pol, model, None).all()  # no light: all kept


def test_the_thumb_scope_checks_only_the_thumbs_inner_contours():
    """Two inner points without contrast, one on the thumb's proximal phalanx (part 1)
    and one on the index's (part 4): with ``inner_edge_scope="thumb"`` only the thumb's
    loses its search; the background point keeps it either way."""
    inner = np.array([True, True, False])
    pol = np.zeros(3)
    part = np.array([THUMB_PARTS[0], 4, THUMB_PARTS[0]])
    hand = CueConfig(inner_edge_contrast="image")
    thumb = CueConfig(inner_edge_contrast="image", inner_edge_scope="thumb")
    np.testing.assert_array_equal(contrast_mask(inner, pol, hand, part=part), [False, False, True])
    np.testing.assert_array_equal(contrast_mask(inner, pol, thumb, part=part), [False, True, True])
    # without the parts the scope cannot tell the thumb: every inner point is checked
    np.testing.assert_array_equal(contrast_mask(inner, pol, thumb), [False, False, True])
    with pytest.raises(ValueError, match="inner_edge_scope"):
        CueConfig(inner_edge_scope="fingers")


def test_the_thumb_scope_reaches_the_edge_search():
    """The finger over the palm without contrast, under the model's light: checked on
    every part its side finds no edge; with the thumb scope an index phalanx (part 4)
    keeps its side, and the same contour on the thumb's (part 1) loses it."""
    light = Light(direction=(0.0, 0.0, -1.0))
    img, prev, render, cont, n_side = _finger_over_palm(contrast=0.0)
    hand = CueConfig(inner_edge_contrast="either")
    thumb = CueConfig(inner_edge_contrast="either", inner_edge_scope="thumb")

    def n_matched_side(contours, cfg):
        fe = contour_edge_forces(img, contours, render, cfg, prev_gray=prev, light=light)
        return int((fe.normal[:, 0] > 0.5).sum())

    assert n_matched_side(cont, hand) == 0
    assert n_matched_side(cont, thumb) >= n_side - 2
    on_thumb = SimpleNamespace(**{**vars(cont), "part": np.full(len(cont.uv), THUMB_PARTS[0])})
    assert n_matched_side(on_thumb, thumb) == 0


def test_the_thumb_parts_are_the_thumbs_phalanges():
    names = HandModel.default().part_names
    assert [names[p] for p in THUMB_PARTS] == [n for n in names if n.startswith("thumb")]
    assert len(THUMB_PARTS) == 3


def test_the_models_shading_predicts_the_contrast():
    """Lambertian shading (light toward the camera) across the finger's side: none where
    the finger faces the camera as the palm does, 0.8 (1 - cos 45 deg) ~ 0.23 where it is
    turned 45 degrees."""
    light = Light(direction=(0.0, 0.0, -1.0), ambient=0.2, intensity=0.8)
    for normal, expected in (((0, 0, -1), 0.0), ((1, 0, -1), 0.8 * (1 - np.sqrt(0.5)))):
        _, _, render, cont, n_side = _finger_over_palm(0.0, normal)
        c = predicted_contrast(render, cont.uv, cont.normal2d, light)
        np.testing.assert_allclose(c[:n_side], expected, atol=1e-9)
        assert np.isnan(c[n_side:]).all()  # the top end: its outside is the background


def test_the_model_decides_which_inner_contours_are_matched():
    """``"model"``: the finger's side over the palm is matched when the model's shading
    predicts an edge there, whatever the last frame showed; ``"either"`` also keeps it
    where only the last frame shows one."""
    light = Light(direction=(0.0, 0.0, -1.0))
    model, either = CueConfig(inner_edge_contrast="model"), CueConfig(inner_edge_contrast="either")

    def side(contrast, normal, cfg):
        img, prev, render, cont, n_side = _finger_over_palm(contrast, normal)
        fe = contour_edge_forces(img, cont, render, cfg, prev_gray=prev, light=light)
        return fe.f2d[fe.normal[:, 0] > 0.5], n_side

    flat, turned = (0, 0, -1), (1, 0, -1)
    f, _ = side(0.0, flat, model)
    assert len(f) == 0  # no edge predicted, none searched (not the crease 5.5 px off)
    f, n_side = side(40.0, turned, model)
    assert len(f) >= n_side - 2 and np.abs(f[:, 0]).max() <= 1.0  # predicted and found
    f, _ = side(40.0, flat, model)
    assert len(f) == 0  # the model alone decides
    f, n_side = side(40.0, flat, either)
    assert len(f) >= n_side - 2 and np.abs(f[:, 0]).max() <= 1.0  # the image shows it
