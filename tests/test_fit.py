"""Initial fit of the model to the user's 21 keypoints (Sec. 2, 3.1)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handtrack.camera import Camera
from handtrack.fit import OPEN_HAND_FACTORS, FitError, fit_keypoints, fit_open_hand
from handtrack.kinematics import keypoints3d
from handtrack.model import HandModel
from handtrack.synth.truehand import true_shape

CAM = Camera.from_fov(640, 480, 60)


def true_pose(model, rng):
    q = np.zeros(26)
    q[:3] = [rng.normal(0, 30), rng.normal(0, 20) + 80, rng.uniform(350, 500)]
    q[3:6] = np.array([np.pi, 0, 0]) + rng.normal(0, 0.3, 3)  # palm toward the camera
    q[6:] = rng.uniform(*model.dof_limits.T) * 0.4 + 0.1
    return model.clip(q)


@pytest.mark.parametrize("hand", ["right", "left"])
def test_exact_clicks_give_the_pose_back(hand):
    model = HandModel.default(hand)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = true_pose(model, rng)
        uv = CAM.project(keypoints3d(model, q))
        res = fit_keypoints(model, CAM, uv)
        assert res.rms_px < 0.5  # exact clicks are reproduced to sub-pixel
        assert abs(res.q[2] - q[2]) < 5  # depth from the average hand size, mm
        lo, hi = model.dof_limits.T
        assert np.all(res.q[6:] >= lo) and np.all(res.q[6:] <= hi)


def test_a_given_start_is_descended_from_alone():
    """From a start near the hand (the tracker's re-fit) one descent finds the pose."""
    model = HandModel.default()
    rng = np.random.default_rng(4)
    q = true_pose(model, rng)
    uv = CAM.project(keypoints3d(model, q))
    near = q.copy()
    near[:3] += [15.0, -10.0, 20.0]
    near[6:] = 0.15  # the fingers relaxed
    res = fit_keypoints(model, CAM, uv, starts=[near])
    assert res.candidates == 1
    assert res.rms_px < 0.5
    far = q.copy()
    far[3:6] = (Rotation.from_rotvec([0, 0, np.pi]) * Rotation.from_rotvec(q[3:6])).as_rotvec()
    assert fit_keypoints(model, CAM, uv).rms_px < 0.5  # the palm's own candidates
    with pytest.raises(FitError):  # upside down, one descent does not turn it back
        fit_keypoints(model, CAM, uv, starts=[far])


def test_noisy_clicks_are_robust():
    model = HandModel.default()
    rng = np.random.default_rng(1)
    errs, depth, palm_err = [], [], []
    for _ in range(4):
        q = true_pose(model, rng)
        k = keypoints3d(model, q)
        uv = CAM.project(k) + rng.normal(0, 3, (21, 2))  # 3 px of click error
        uv[8] += [25, -10]  # and one bad click
        res = fit_keypoints(model, CAM, uv)
        errs.append(np.median(res.residual_px))
        depth.append(abs(res.q[2] - q[2]))
        palm = [0, 5, 9, 13, 17]
        palm_err.append(np.linalg.norm(keypoints3d(model, res.q)[palm] - k[palm], axis=1).mean())
    assert np.mean(errs) < 4.0  # the fit explains the clicks to their noise level
    # 3 px on a ~120 px palm leaves the planar palm's tilt and depth a few % uncertain:
    # measured 18 mm (palm) and 17 mm (depth) on average over these seeds at 350-500 mm
    assert np.mean(palm_err) < 30
    assert np.mean(depth) < 25


def test_no_hand_fits_random_keypoints():
    model = HandModel.default()
    rng = np.random.default_rng(2)
    uv = rng.uniform([100, 100], [540, 380], (21, 2))
    with pytest.raises(FitError, match="no hand"):
        fit_keypoints(model, CAM, uv)


def test_degenerate_keypoints_are_refused():
    model = HandModel.default()
    with pytest.raises(FitError):
        fit_keypoints(model, CAM, np.full((21, 2), 320.0))
    bad = CAM.project(keypoints3d(model, true_pose(model, np.random.default_rng(3))))
    bad[4] = np.nan
    with pytest.raises(FitError, match="NaN"):
        fit_keypoints(model, CAM, bad)


# ---------------------------------------------------------------------- the open hand
def open_hand_pose(rotvec, extra=None):
    """An open, flat hand 400 mm away, its palm (or back) parallel to the image."""
    rot = Rotation.from_rotvec(rotvec) if extra is None else extra * Rotation.from_rotvec(rotvec)
    q = np.zeros(26)
    q[3:6] = rot.as_rotvec()
    q[:3] = np.array([0.0, 0.0, 400.0]) - rot.apply([15.0, 95.0, 0.0])
    return q


def _ratio_error(shape, truth):
    """RMS error of the measured factors once the overall scale is taken out."""
    est = np.array([shape[p, c] for p, c in OPEN_HAND_FACTORS])
    tru = np.array([truth[p, c] for p, c in OPEN_HAND_FACTORS])
    return float(np.sqrt(np.mean((est / est.mean() - tru / tru.mean()) ** 2)))


@pytest.mark.parametrize("rotvec", [(np.pi, 0, 0), (0, 0, np.pi)], ids=["palm", "back"])
def test_an_open_hand_gives_its_proportions(rotvec):
    """The clicks of an open hand measure its proportions; the average hand's fit is far off."""
    model = HandModel.default()
    rng = np.random.default_rng(4)
    open_err, avg_err, ratio, default_ratio = [], [], [], []
    for _ in range(3):
        shape = true_shape(rng, 0.1)
        q = open_hand_pose(rotvec)
        k = CAM.world_to_camera(keypoints3d(model, q, shape))
        uv = CAM.project(keypoints3d(model, q, shape)) + rng.normal(0, 3, (21, 2))
        res = fit_open_hand(model, CAM, uv)
        avg = fit_keypoints(model, CAM, uv)
        open_err.append(np.linalg.norm(CAM.world_to_camera(keypoints3d(model, res.q, res.shape))
                                       - k, axis=1).mean())
        avg_err.append(np.linalg.norm(CAM.world_to_camera(keypoints3d(model, avg.q)) - k,
                                      axis=1).mean())
        ratio.append(_ratio_error(res.shape, shape))
        default_ratio.append(_ratio_error(np.ones((16, 3)), shape))
        assert np.all(np.isfinite(res.shape_sigma[[p for p, _ in OPEN_HAND_FACTORS],
                                                  [c for _, c in OPEN_HAND_FACTORS]]))
        assert np.isinf(res.shape_sigma[1:, 0]).all()  # phalanx widths: not measured
    # measured (this test's seeds): keypoints 9.6 vs 39.0 mm (palm toward the camera),
    # 9.5 vs 30.1 mm (back); proportions 0.055 vs 0.074 and 0.059 vs 0.074 rms: 3 px
    # clicks on 20-40 px phalanges measure a finger's length better than its phalanges'
    assert np.mean(open_err) < 0.6 * np.mean(avg_err)
    assert np.mean(ratio) < 0.9 * np.mean(default_ratio)


def test_exact_clicks_of_an_open_average_hand_are_reproduced():
    model = HandModel.default()
    uv = CAM.project(keypoints3d(model, open_hand_pose((np.pi, 0, 0))))
    res = fit_open_hand(model, CAM, uv)
    assert res.rms_px < 0.05
    np.testing.assert_allclose(res.shape, 1.0, atol=1e-3)


def test_a_fist_or_a_turned_palm_is_not_an_open_hand():
    model = HandModel.default()
    fist = open_hand_pose((np.pi, 0, 0))
    fist[6:] = np.clip(1.2, *model.dof_limits.T)
    with pytest.raises(FitError, match="not an open hand"):
        fit_open_hand(model, CAM, CAM.project(keypoints3d(model, fist)))
    turned = open_hand_pose((np.pi, 0, 0), Rotation.from_rotvec([0, np.deg2rad(50), 0]))
    with pytest.raises(FitError, match="not an open hand"):
        fit_open_hand(model, CAM, CAM.project(keypoints3d(model, turned)))
