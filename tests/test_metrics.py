"""Evaluation metrics against ground truth."""

import numpy as np
import pytest

from handtrack.metrics import average_size_mpjpe, evaluate, jitter, pck_auc, size_ratio


def test_pck_auc_limits_and_a_known_value():
    assert pck_auc(np.zeros(10)) == pytest.approx(1.0)  # every joint within 20 mm
    assert pck_auc(np.full(10, 60.0)) == pytest.approx(0.0)  # none within 50 mm
    # errors uniform on the threshold range: PCK rises linearly, area one half
    assert pck_auc(np.linspace(20, 50, 3001)) == pytest.approx(0.5, abs=0.01)


def test_jitter_of_uniform_motion_is_zero_and_of_noise_is_positive():
    t = np.arange(20)[:, None, None]
    x = np.zeros((20, 21, 3)) + t * [1.0, 2.0, 0.5]
    assert jitter(x) == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(0)
    noisy = x + rng.normal(0, 1.0, x.shape)
    # second difference of iid N(0, s^2) noise has std sqrt(6) s per axis
    assert 3.0 < jitter(noisy) < 4.5


def test_evaluate_absolute_vs_root_relative():
    rng = np.random.default_rng(1)
    gt = rng.normal(0, 50, (10, 21, 3)) + [0, 0, 400]
    shifted = gt + [0, 0, 30.0]  # a pure depth error of 30 mm
    ev = evaluate(shifted, gt)
    assert ev.mpjpe_mm == pytest.approx(30.0)
    assert ev.mpjpe_rr_mm == pytest.approx(0.0, abs=1e-9)
    assert ev.lost_frames == 0
    far = gt + [0, 0, 80.0]
    assert evaluate(far, gt).lost_frames == 10
    assert set(ev.per_joint_mm) >= {"wrist", "index_tip"}
    assert "MPJPE" in ev.table()


def test_a_hand_scaled_about_the_camera_is_wrong_in_size_only():
    """The image of a hand c times as large at c times the distance is the same: the
    size-aligned MPJPE removes exactly that, and the ratio is c."""
    rng = np.random.default_rng(2)
    gt = rng.normal(0, 50, (12, 21, 3)) + [10, -20, 400]
    big = 1.04 * gt
    ev = evaluate(big, gt)
    assert ev.size_ratio == pytest.approx(1.04)
    assert ev.mpjpe_size_mm == pytest.approx(0.0, abs=1e-9)
    assert ev.mpjpe_mm > 15.0  # ~4 % of 400 mm
    # a pose error stays after the alignment, a depth shift mostly too (not a scaling)
    noisy = big + rng.normal(0, 3.0, gt.shape)
    assert evaluate(noisy, gt).mpjpe_size_mm == pytest.approx(np.sqrt(8 / np.pi) * 3 / 1.04,
                                                             rel=0.1)
    assert evaluate(gt + [40.0, 0, 0], gt).mpjpe_size_mm > 35.0
    assert "size-aligned" in ev.table()


def test_size_ratio_skips_lost_frames_and_refuses_opposite_hands():
    rng = np.random.default_rng(3)
    gt = rng.normal(0, 50, (6, 21, 3)) + [0, 0, 400]
    p = 0.9 * gt
    p[2, 5] = np.nan
    assert size_ratio(p, gt) == pytest.approx(0.9)
    assert np.isnan(size_ratio(-gt, gt))
    assert np.isnan(size_ratio(np.full_like(gt, np.nan), gt))


def test_the_average_size_costs_the_size_ratio_of_the_distance():
    """A hand 4 % longer than the average, taken at the average size, is placed 4 % too
    near: every joint off by 4 % of its distance from the camera."""
    gt = np.zeros((3, 21, 3)) + [0.0, 0.0, 400.0]
    assert average_size_mpjpe(gt, 202.0, 194.0) == pytest.approx(400.0 * 8 / 202)
    assert average_size_mpjpe(gt, 194.0, 194.0) == 0.0
    # the scaled ground truth itself, evaluated: the same figure, and size-aligned zero
    ev = evaluate(gt * 194 / 202, gt)
    assert ev.mpjpe_mm == pytest.approx(average_size_mpjpe(gt, 202.0, 194.0))
    assert ev.mpjpe_size_mm == pytest.approx(0.0, abs=1e-9)


def test_evaluate_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="21, 3"):
        evaluate(np.zeros((5, 21, 3)), np.zeros((4, 21, 3)))
