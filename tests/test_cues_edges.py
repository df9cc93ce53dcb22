"""The edge cue on drawn images (Sec. 3.2, Eq. 1)."""

from types import SimpleNamespace

import cv2
import numpy as np

from handtrack.cues import EdgeCue, edge_forces, edge_map
from handtrack.model import THUMB_PARTS, HandModel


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
        cue = EdgeCue()
        fe = edge_forces(edge_map(img, cue, around=cont.uv), cont, cue)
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
    cue = EdgeCue(window=12)
    fe = edge_forces(edge_map(img, cue, around=cont.uv), cont, cue)
    vertical = np.abs(fe.normal[:, 0]) > 0.5
    assert not np.any(vertical & (np.abs(fe.f2d[:, 0]) > 12.5))


def test_edges_whose_orientation_disagrees_are_rejected():
    img = np.full((480, 640), 40, np.uint8)
    img[240:] = 200  # one horizontal step edge
    # Points on the edge whose normal runs along it: the gradient is perpendicular.
    uv = np.stack([np.arange(100, 500, 10.0), np.full(40, 239.2)], -1)
    cont = SimpleNamespace(uv=uv, normal2d=np.tile([1.0, 0.0], (40, 1)), link=np.zeros(40, int),
                           local=np.zeros((40, 3)))
    strict = edge_forces(edge_map(img), cont, EdgeCue(min_cos=0.8))
    loose = edge_forces(edge_map(img), cont, EdgeCue(min_cos=0.0))
    assert len(strict) == 0
    assert len(loose) == 40


def test_region_of_interest_gives_the_full_frame_edges():
    rng = np.random.default_rng(2)
    img = cv2.GaussianBlur(rng.integers(0, 255, (480, 640)).astype(np.uint8), (0, 0), 3)
    cont = _rect_contour(200, 150, 400, 300)
    cue = EdgeCue()
    full = edge_map(img, cue).full()
    roi = edge_map(img, cue, around=cont.uv)
    h, w = roi.edges.shape
    inner = (slice(roi.y0 + 2, roi.y0 + h - 2), slice(roi.x0 + 2, roi.x0 + w - 2))
    # Away from the ROI's border (Sobel/hysteresis context), identical edges.
    np.testing.assert_array_equal(roi.full()[inner] > 0, full[inner] > 0)
    a = edge_forces(roi, cont, cue)
    b = edge_forces(edge_map(img, cue), cont, cue)
    np.testing.assert_allclose(a.f2d, b.f2d)


def test_an_edge_inside_another_finger_is_left_to_that_finger():
    """A phalanx does not take the edges in a neighbouring finger's projection."""
    rng = np.random.default_rng(3)
    img = _rect_image(206, 150, 406, 300, rng)  # the image's rectangle 6 px to the right
    cont = _rect_contour(200, 150, 400, 300)
    cue = EdgeCue()
    emap = edge_map(img, cue, around=cont.uv)
    right = cont.normal2d[:, 0] > 0.5  # the right side's points look for the edge at +6
    part_map = np.full(img.shape, -1)
    part_map[:, 403:420] = 10  # the model's ring finger (parts 10-12) is there
    own = np.full(len(cont.uv), 13)  # the points are on the little finger (parts 13-15)
    fe = edge_forces(emap, cont, cue)
    fe_nbr = edge_forces(emap, cont, cue, parts=(part_map, own))
    n_right = int(np.sum(fe.normal[:, 0] > 0.5))
    assert n_right == right.sum()  # matched at +6 px without the part map
    assert not np.any(fe_nbr.normal[:, 0] > 0.5)  # none inside the other finger
    assert len(fe_nbr) == len(fe) - n_right  # the other sides are untouched
    own[:] = 11  # the same finger's next phalanx: its edges stay open to the search
    assert len(edge_forces(emap, cont, cue, parts=(part_map, own))) == len(fe)


def test_the_thumb_parts_are_the_thumbs_phalanges():
    names = HandModel.default().part_names
    assert [names[p] for p in THUMB_PARTS] == [n for n in names if n.startswith("thumb")]
    assert len(THUMB_PARTS) == 3


def test_polarity_smoothed_around_the_probes_equals_the_whole_frame_smoothed():
    from handtrack.cues._image import SMOOTH_SIGMA, sample_bilinear, sample_smoothed, smoothed

    rng = np.random.default_rng(0)
    img = _rect_image(200, 150, 400, 330, rng)
    uv = _rect_contour(200, 150, 400, 330).uv
    # points in the hand's box, at the image's edges and off the image (clamped)
    uv = np.vstack([uv, [[0.0, 0.0], [639.4, 479.7], [-5.2, 100.3], [700.0, 500.0]]])
    uv = uv + rng.uniform(-0.5, 0.5, uv.shape)
    want = sample_bilinear(smoothed(img, SMOOTH_SIGMA), uv)
    np.testing.assert_allclose(sample_smoothed(img, uv, SMOOTH_SIGMA), want, rtol=0, atol=1e-6)
    inside = slice(0, -4)  # in the box the window's pixels are the whole frame's, bit for bit
    assert np.array_equal(sample_smoothed(img, uv[inside], SMOOTH_SIGMA), want[inside])
