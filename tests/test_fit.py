"""Initial fit of the model to the user's 21 keypoints (Sec. 2, 3.1)."""

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.fit import FitError, fit_keypoints
from handtrack.kinematics import keypoints3d
from handtrack.model import HandModel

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
