"""The detector's world landmarks as a cue (beyond the paper)."""

from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from handtrack.camera import Camera
from handtrack.cues import Detections, WorldLandmarkCue, similarity
from handtrack.cues.landmarks3d import scale_and_shift
from handtrack.kinematics import forward_kinematics, keypoints3d
from handtrack.model import HandModel
from handtrack.tracking import ModelView


def test_similarity_recovers_a_known_one():
    rng = np.random.default_rng(0)
    src = rng.normal(0, 50, (21, 3))
    R = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    dst = 1.2 * src @ R.T + [10.0, -5.0, 400.0]
    s, R2, t = similarity(src, dst)
    assert abs(s - 1.2) < 1e-9 and np.allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(src @ (s * R2).T + t, dst, atol=1e-9)
    s, R3, t = scale_and_shift(src, 0.8 * src + 3.0)
    assert abs(s - 0.8) < 1e-9 and np.array_equal(R3, np.eye(3))


def _setup(align):
    model = HandModel.default("right")
    camera = Camera.from_fov(640, 480, 60)
    q = model.rest_pose(translation=(0, 30, 400), rotvec=(np.pi, 0, 0))
    q_true = q.copy()
    q_true[6:] = np.clip(q[6:] + np.deg2rad(25), *model.dof_limits.T)  # every finger bent
    # the landmarks: the true hand's keypoints, hand-centred, 0.9 times the size, camera axes
    x_true = camera.world_to_camera(keypoints3d(model, q_true))
    world = 0.9 * (x_true - x_true.mean(axis=0))
    det = Detections(np.arange(21), np.zeros((21, 2)), np.zeros((21, 2)), world, 1.0)
    ctx = SimpleNamespace(model=model, camera=camera, detections=det)
    return model, camera, q, q_true, ctx, WorldLandmarkCue(align=align)


def _articulation_error(model, camera, q, q_true):
    a = camera.world_to_camera(keypoints3d(model, q))
    b = camera.world_to_camera(keypoints3d(model, q_true))
    s, R, t = similarity(a, b)
    return np.linalg.norm(a @ (s * R).T + t - b, axis=1).mean()


def test_the_rows_pull_the_fingers_toward_the_landmarks_articulation():
    for align in (similarity, scale_and_shift):
        model, camera, q, q_true, ctx, cue = _setup(align)
        before = _articulation_error(model, camera, q, q_true)
        for _ in range(5):  # Gauss-Newton on the cue's rows alone
            view = ModelView(q, forward_kinematics(model, q))
            A, b, w = cue.rows(ctx, view, cue.measure(ctx))
            assert A.shape == (63, 26) and np.all(w == cue.weight)
            dq = np.linalg.lstsq(A * np.sqrt(w)[:, None], b * np.sqrt(w), rcond=None)[0]
            q = model.clip(q + dq)
        after = _articulation_error(model, camera, q, q_true)
        assert before > 10.0 and after < 0.2 * before  # mm


def test_no_world_landmarks_no_rows():
    model, camera, q, _, ctx, cue = _setup(similarity)
    ctx.detections = Detections(np.arange(21), np.zeros((21, 2)), np.zeros((21, 2)))
    assert cue.measure(ctx) is None
    assert cue.rows(ctx, ModelView(q, forward_kinematics(model, q)), None) is None
