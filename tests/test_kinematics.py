"""Forward kinematics and Jacobians of the hand model (Sec. 2, 3.3)."""

import numpy as np
import pytest

from handtrack.kinematics import (
    forward_kinematics,
    hand_length,
    keypoints3d,
    left_jacobian_so3,
    point_jacobian,
    points_world,
    rotvec_to_matrix,
    shape_jacobian,
)
from handtrack.model import JOINT_NAMES, N_DOF, HandModel, default_shape


def random_pose(model, rng, depth=400.0):
    q = np.zeros(N_DOF)
    q[:3] = rng.normal(0, 30, 3) + [0, 0, depth]
    q[3:6] = rng.normal(0, 0.8, 3)
    lo, hi = model.dof_limits.T
    q[6:] = rng.uniform(lo, hi)
    return q


def random_points(model, rng, n=40):
    """Points on parts (not dummy links), in unit-local coordinates."""
    parts = rng.integers(0, 16, n)
    links = model.part_link[parts]
    u = rng.uniform(-0.5, 0.5, (n, 3))
    u[:, 1] = rng.uniform(0, 1, n)
    return links, u


@pytest.fixture(params=["right", "left"])
def model(request):
    return HandModel.default(request.param)


def test_rest_pose_is_an_adult_hand(model):
    k = keypoints3d(model, model.rest_pose())
    hand_length = np.linalg.norm(k[JOINT_NAMES.index("middle_tip")] - k[0])
    assert 180 < hand_length < 210  # ANSUR male mean about 194 mm
    # fingers extended along +y at zero angles, in the palm plane
    for f in ("index", "middle", "ring", "little"):
        tip = k[JOINT_NAMES.index(f"{f}_tip")]
        mcp = k[JOINT_NAMES.index(f"{f}_mcp")]
        assert tip[1] - mcp[1] > 60
        assert abs(tip[2] - mcp[2]) < 1e-9


def test_left_is_the_mirror_of_right():
    rng = np.random.default_rng(0)
    right, left = HandModel.default("right"), HandModel.default("left")
    for _ in range(5):
        q = random_pose(right, rng)
        q[:6] = [0, 0, 0, 0, 0, 0]  # palm frame = world frame
        kr, kl = keypoints3d(right, q), keypoints3d(left, q)
        np.testing.assert_allclose(kl, kr * [-1, 1, 1], atol=1e-9)


def test_rotvec_small_angle_branch_is_accurate():
    from scipy.spatial.transform import Rotation

    for r in [np.zeros(3), [1e-9, 0, 0], [3e-4, -2e-4, 1e-4], [0.7, -1.2, 2.0]]:
        np.testing.assert_allclose(
            rotvec_to_matrix(np.array(r)), Rotation.from_rotvec(r).as_matrix(), atol=1e-15
        )


@pytest.mark.parametrize("r", [[0, 0, 0], [2e-5, 1e-5, 0], [0.3, -0.5, 1.1], [2.5, 0.1, -0.4]])
def test_left_jacobian_so3_against_finite_differences(r):
    r = np.asarray(r, float)
    J = left_jacobian_so3(r)
    R = rotvec_to_matrix(r)
    h = 1e-6
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        dR = (rotvec_to_matrix(r + d) - rotvec_to_matrix(r - d)) / (2 * h)
        w = dR @ R.T  # = [J e_i]x
        np.testing.assert_allclose([w[2, 1], w[0, 2], w[1, 0]], J[:, i], atol=1e-8)


def test_point_jacobian_against_finite_differences(model):
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = random_pose(model, rng)
        shape = rng.uniform(0.85, 1.15, (16, 3))
        links, u = random_points(model, rng)
        J = point_jacobian(model, forward_kinematics(model, q, shape), links, u)
        h = 1e-6
        Jfd = np.zeros_like(J)
        for i in range(N_DOF):
            dq = np.zeros(N_DOF)
            dq[i] = h
            xp = points_world(forward_kinematics(model, q + dq, shape), links, u)
            xm = points_world(forward_kinematics(model, q - dq, shape), links, u)
            Jfd[:, :, i] = (xp - xm) / (2 * h)
        np.testing.assert_allclose(J, Jfd, atol=1e-5)  # mm per unit: exact to FD error


def test_shape_jacobian_against_finite_differences(model):
    rng = np.random.default_rng(2)
    q = random_pose(model, rng)
    shape = rng.uniform(0.85, 1.15, (16, 3))
    links, u = random_points(model, rng)
    Js = shape_jacobian(model, forward_kinematics(model, q, shape), links, u)
    h = 1e-6
    for i in range(48):
        ds = np.zeros(48)
        ds[i] = h
        xp = points_world(forward_kinematics(model, q, shape + ds.reshape(16, 3)), links, u)
        xm = points_world(forward_kinematics(model, q, shape - ds.reshape(16, 3)), links, u)
        np.testing.assert_allclose(Js[:, :, i], (xp - xm) / (2 * h), atol=1e-5)


def test_keypoints_follow_shape_scaling():
    model = HandModel.default()
    q = model.rest_pose()
    s = default_shape()
    i = model.part_names.index("middle_proximal")
    s[i, 1] = 1.2  # 20 % longer proximal phalanx of the middle finger
    k0, k1 = keypoints3d(model, q), keypoints3d(model, q, s)
    pip = JOINT_NAMES.index("middle_pip")
    mcp = JOINT_NAMES.index("middle_mcp")
    L0 = np.linalg.norm(k0[pip] - k0[mcp])
    L1 = np.linalg.norm(k1[pip] - k1[mcp])
    assert L1 == pytest.approx(1.2 * L0)
    # other fingers unchanged
    np.testing.assert_allclose(k0[5:9], k1[5:9])


def test_flexion_bends_toward_the_palm():
    """Positive flexion moves a fingertip to the palmar side (+z of the palm frame)."""
    model = HandModel.default()
    q = model.rest_pose(translation=(0, 0, 0))
    k0 = keypoints3d(model, q)
    for f, name in enumerate(("thumb", "index", "middle", "ring", "little")):
        qf = q.copy()
        qf[6 + 4 * f + 1 : 6 + 4 * f + 4] = 0.6
        tip = JOINT_NAMES.index(f"{name}_tip")
        k1 = keypoints3d(model, qf)
        palm_normal_side = (k1[tip] - k0[tip])[2]
        assert palm_normal_side > 5, name


def test_fk_rejects_a_wrong_pose_length():
    model = HandModel.default()
    with pytest.raises(ValueError, match="26"):
        forward_kinematics(model, np.zeros(25))


def test_hand_length_is_the_wrist_to_the_middle_tip_and_scales(model):
    """194 mm for the default hand (ANSUR's male mean, the default shape's source); the
    whole shape scaled by c is c times as long, one part longer only adds to it."""
    assert hand_length(model) == pytest.approx(194.0, abs=0.5)
    assert hand_length(model, 1.1 * default_shape()) == pytest.approx(1.1 * hand_length(model))
    longer = default_shape()
    longer[model.part_names.index("middle_proximal"), 1] = 1.2  # its length, 45 mm
    assert hand_length(model, longer) == pytest.approx(hand_length(model) + 9.0, abs=0.5)
    longer = default_shape()
    longer[model.part_names.index("ring_proximal"), 1] = 1.2  # not on the way
    assert hand_length(model, longer) == pytest.approx(hand_length(model))
    k = keypoints3d(model, np.zeros(N_DOF))
    assert hand_length(model) == pytest.approx(np.linalg.norm(k[12] - k[0]))


@pytest.mark.parametrize("hand", ["right", "left"])
def test_compiled_chain_equals_the_array_version(hand):
    """The numba chain gives the numpy chain's frames to rounding, small angles included."""
    from handtrack import kinematics

    m = HandModel.default(hand)
    rng = np.random.default_rng(0)
    for scale in (1.0, 1e-5, 0.0):  # the root's rotation: ordinary, series branch, none
        q = m.rest_pose() + np.r_[rng.normal(0, 50, 3), rng.normal(0, 2, 3),
                                  rng.normal(0, 0.5, 20)]
        q[3:6] *= scale
        shape = rng.uniform(0.7, 1.4, (16, 3))
        got = forward_kinematics(m, q, shape)
        R, p = np.empty((21, 3, 3)), np.empty((21, 3))
        axis = kinematics._chain_arrays(m, q, got.dims, R, p)
        np.testing.assert_allclose(got.R, R, atol=1e-13)
        np.testing.assert_allclose(got.p, p, atol=1e-10)  # mm
        np.testing.assert_allclose(got.joint_axis, axis, atol=1e-13)
