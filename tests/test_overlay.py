"""The projected wire frame (Fig. 3-4) and the overlay video."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.errors import InputError
from handtrack.io import PoseSequence, open_frames
from handtrack.kinematics import forward_kinematics, keypoints3d
from handtrack.model import HandModel
from handtrack.overlay import COLORS, draw_wireframe, wireframe, write_overlay_video
from handtrack.render import model_primitives, render


@pytest.fixture(scope="module")
def model():
    return HandModel.default()


@pytest.fixture(scope="module")
def camera():
    return Camera.from_fov(320, 240, 60)


def palm_view(model, spread=0.0):
    q = model.rest_pose(translation=(-10.0, 90.0, 400.0), rotvec=(np.pi, 0.0, 0.0))
    q[6:] += spread
    return model.clip(q)


def test_wireframe_structure(model, camera):
    q = palm_view(model)
    wf = wireframe(model, q, camera)
    palm = [p for p in wf.outlines if p.part == 0]
    assert len(palm) == 12  # box edges
    for part in range(1, 16):
        lines = [p for p in wf.outlines if p.part == part]
        tip = part % 3 == 0
        assert sum(p.closed for p in lines) == 2  # the end ellipses (a tip's: where it rounds)
        assert sum(not p.closed for p in lines) == 2 + tip  # two silhouette lines, a tip's arc
    assert len(wf.bones) == 21 and wf.keypoint_visible.all()
    flat = wireframe(replace(model, rounded_tips=False), q, camera)
    assert len(flat.outlines) == len(wf.outlines) - 5
    np.testing.assert_allclose(wf.keypoints2d, camera.project(keypoints3d(model, q)), atol=1e-9)


def test_wireframe_uses_the_lens_distortion(model, camera):
    dist = np.array([-0.2, 0.05, 0.0, 0.0, 0.0])
    cam = Camera(camera.width, camera.height, camera.K, dist)
    q = palm_view(model)
    wf = wireframe(model, q, cam)
    x = keypoints3d(model, q)
    expected, _ = cv2.projectPoints(x, np.zeros(3), np.zeros(3), cam.K, dist)
    np.testing.assert_allclose(wf.keypoints2d, expected.reshape(-1, 2), atol=1e-6)


def test_silhouette_lines_are_tangent_to_the_rendered_cylinder(model, camera):
    """The two side lines of a phalanx lie on the edge of its rendered image (< 1 px)."""
    shape = np.random.default_rng(0).uniform(0.9, 1.1, (16, 3))
    q = palm_view(model, spread=0.2)
    q[3:6] = [2.6, 0.5, 0.3]  # an oblique view
    frames = forward_kinematics(model, q, shape)
    wf = wireframe(model, q, camera, shape)
    prims = model_primitives(model, frames)
    for part in (2, 4, 8, 14):
        mask = render([prims[part]], camera).silhouette.astype(np.uint8)
        edge = mask - cv2.erode(mask, np.ones((3, 3), np.uint8))
        dist = cv2.distanceTransform(1 - edge, cv2.DIST_L2, 5)
        for line in (p for p in wf.outlines if p.part == part and not p.closed):
            t = np.linspace(0.1, 0.9, 9)[:, None]
            pts = line.uv[0] + t * (line.uv[1] - line.uv[0])
            u, v = np.rint(pts).astype(int).T
            assert dist[v, u].max() <= 1.5  # px


def test_a_rounded_tip_outline_lies_on_the_rendered_tip(model, camera):
    """The arc drawn for a rounded fingertip follows the edge of its rendered capsule."""
    q = palm_view(model, spread=0.2)
    q[3:6] = [2.6, 0.5, 0.3]  # an oblique view
    frames = forward_kinematics(model, q)
    wf = wireframe(model, q, camera)
    prims = model_primitives(model, frames)
    for part in (6, 9, 12):
        mask = render([prims[part]], camera).silhouette.astype(np.uint8)
        edge = mask - cv2.erode(mask, np.ones((3, 3), np.uint8))
        dist = cv2.distanceTransform(1 - edge, cv2.DIST_L2, 5)
        (arc,) = [p for p in wf.outlines if p.part == part and len(p.uv) > 2 and not p.closed]
        u, v = np.rint(arc.uv).astype(int).T
        assert len(arc.uv) >= 8 and dist[v, u].max() <= 1.5  # px


def test_parts_behind_the_camera_are_left_out(model, camera):
    q = model.rest_pose(translation=(0.0, 0.0, 60.0), rotvec=(-np.pi / 2, 0.0, 0.0))
    wf = wireframe(model, q, camera)  # fingers point at and through the camera
    assert not wf.keypoint_visible.all() and wf.keypoint_visible.any()
    assert len(wf.outlines) < 12 + 15 * 4
    out = draw_wireframe(np.zeros((240, 320, 3), np.uint8), model, q, camera)
    assert out.shape == (240, 320, 3)


def test_draw_wireframe_colours_and_input_untouched(model, camera):
    image = np.full((240, 320), 60, np.uint8)
    out = draw_wireframe(image, model, palm_view(model), camera, text="frame 3")
    assert image.max() == 60  # the input is not modified
    assert out.shape == (240, 320, 3)
    for name in ("palm", "thumb", "index", "middle", "ring", "little"):
        assert np.all(out == COLORS[name], axis=-1).sum() > 5, name


def sequence_frames(n, size=(160, 120)):
    return [np.full((size[1], size[0], 3), 30 + 10 * i, np.uint8) for i in range(n)]


def test_write_overlay_video(tmp_path, model):
    cam = Camera.from_fov(160, 120, 60)
    q = np.stack([palm_view(model, 0.1 * i) for i in range(4)])
    poses = PoseSequence.from_poses(model, cam, q[[0, 1, 3]], index=[0, 1, 3])
    frames = sequence_frames(4)
    path = write_overlay_video(
        frames, poses, model, cam, tmp_path / "o.mp4", png_dir=tmp_path / "p"
    )
    src = open_frames(path)
    assert (src.width, src.height, len(list(src))) == (160, 120, 4)
    pngs = sorted((tmp_path / "p").iterdir())
    assert [p.name for p in pngs] == [f"{i:06d}.png" for i in range(4)]
    np.testing.assert_array_equal(cv2.imread(str(pngs[2])), frames[2])  # frame 2: no pose
    assert np.any(cv2.imread(str(pngs[3])) != frames[3])
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no leftovers


def test_write_overlay_video_errors(tmp_path, model):
    cam = Camera.from_fov(160, 120, 60)
    q = palm_view(model)[None]
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        write_overlay_video(sequence_frames(1), q, model, cam, tmp_path / "dir.mp4")
    with pytest.raises(InputError, match="no frames to write"):
        write_overlay_video([], q, model, cam, tmp_path / "empty.mp4")
    assert not (tmp_path / "empty.mp4").exists()
