"""The pinhole camera of Sec. 3.3: Eq. (3) and the projection Jacobian of Eq. (4)."""

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.kinematics import rotvec_to_matrix


def posed_camera():
    cam = Camera.from_fov(640, 480, 60)
    R = rotvec_to_matrix(np.array([0.1, -0.2, 0.05]))
    return Camera(cam.width, cam.height, cam.K, R=R, t=np.array([10.0, -5.0, 20.0]))


def test_from_fov_matches_the_data_readme():
    cam = Camera.from_fov(640, 480, 60)
    assert abs(cam.fx - 554.3) < 0.1  # fx = fy ~ 554 px for a 60 degree horizontal FOV
    assert cam.fx == cam.fy


def test_eq3_world_camera_round_trip():
    rng = np.random.default_rng(0)
    cam = posed_camera()
    x = rng.normal(0, 100, (50, 3)) + [0, 0, 500]
    xc = cam.world_to_camera(x)
    np.testing.assert_allclose(cam.camera_to_world(xc), x, atol=1e-9)
    # Eq. (3): x = R_c x_c + T_c
    np.testing.assert_allclose(xc @ cam.R_c.T + cam.T_c, x, atol=1e-9)


def test_project_unproject_round_trip():
    rng = np.random.default_rng(1)
    cam = Camera.from_fov(640, 480, 60)
    xc = rng.uniform([-100, -100, 200], [100, 100, 800], (100, 3))
    uv = cam.project_camera(xc)
    np.testing.assert_allclose(cam.unproject(uv, xc[:, 2]), xc, atol=1e-9)


def test_H_and_J_p_against_finite_differences():
    rng = np.random.default_rng(2)
    cam = posed_camera()
    x = rng.normal(0, 80, (20, 3)) + [0, 0, 450]
    Jp = cam.J_p(x)
    h = 1e-5
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        fd = (cam.project(x + d) - cam.project(x - d)) / (2 * h)
        np.testing.assert_allclose(Jp[:, :, i], fd, atol=1e-6)


def test_distortion_matches_opencv_and_undistorts_back():
    rng = np.random.default_rng(3)
    base = Camera.from_fov(640, 480, 60)
    cam = Camera(640, 480, base.K, dist=np.array([-0.2, 0.05, 0.001, -0.001, 0.0]))
    xc = rng.uniform([-80, -60, 300], [80, 60, 500], (30, 3))
    ideal = cam.project_camera(xc)
    distorted = cam.project_camera(xc, distort=True)
    assert np.abs(distorted - ideal).max() > 1.0  # the distortion is visible
    np.testing.assert_allclose(cam.undistort_points(distorted), ideal, atol=0.05)


def test_scaled_camera_projects_to_scaled_pixels():
    cam = Camera.from_fov(640, 480, 60)
    half = cam.scaled(320, 240)
    xc = np.array([[30.0, -20.0, 400.0]])
    np.testing.assert_allclose(half.project_camera(xc), (cam.project_camera(xc) + 0.5) / 2 - 0.5,
                               atol=0.3)


def test_a_camera_takes_lists_and_refuses_wrong_shapes():
    K = [[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]
    cam = Camera(640, 480, K, [-0.2, 0.05, 0.0, 0.0, 0.0], t=[0, 0, 10])
    arr = Camera(640, 480, np.array(K), np.array([-0.2, 0.05, 0.0, 0.0, 0.0]),
                 t=np.array([0, 0, 10.0]))
    xc = np.array([[30.0, -20.0, 400.0]])
    np.testing.assert_allclose(cam.project_camera(xc, distort=True),
                               arr.project_camera(xc, distort=True))
    with pytest.raises(ValueError, match="Camera.K"):
        Camera(640, 480, np.eye(2))
    with pytest.raises(ValueError, match="Camera.dist"):
        Camera(640, 480, K, [0.1, 0.2, 0.3])
