"""The intensity monitor of Sec. 1 / Fig. 2(d)."""

import logging
from types import SimpleNamespace

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.cues import IntensityMonitor, choose_patches, patch_means
from handtrack.cues.monitor import MONITOR_THRESHOLD, PATCHES
from handtrack.kinematics import forward_kinematics
from handtrack.model import HandModel


def test_patch_means_average_a_square_and_ignore_patches_off_the_frame():
    img = np.zeros((50, 60), np.float32)
    img[20:25, 30:35] = 1.0
    m = patch_means(img, np.array([[32.0, 22.0], [32.0, 25.0], [1.0, 1.0]]), radius=2)
    assert m[0] == 1.0
    assert abs(m[1] - 0.4) < 1e-6  # rows 23..27, two of them bright
    assert np.isnan(m[2])


def test_monitor_switches_the_shading_term_on_significant_changes(caplog):
    model = HandModel.default()
    camera = Camera.from_fov(640, 480, 60)
    frames = forward_kinematics(model, model.rest_pose((0, 0, 450), (np.pi, 0, 0)))
    link = model.part_link[[0, 0, 2, 5]]
    local = np.array([[0.0, 0.5, -0.5], [0.2, 0.3, -0.5], [0.0, 0.5, 0.0], [0.0, 0.5, 0.0]])
    mon = IntensityMonitor(link, local, 0.005)
    levels = [0.5, 0.5, 0.502, 0.52, 0.54, 0.54]
    with caplog.at_level(logging.INFO, logger="handtrack.cues"):
        use = [mon.update(np.full((480, 640), v), frames, camera).use_shading for v in levels]
    assert use == [False, False, False, True, True, False]
    changes = [r.change for r in mon.history]
    np.testing.assert_allclose(changes, [0, 0, 0.002, 0.018, 0.02, 0], atol=1e-6)
    msgs = [r.getMessage() for r in caplog.records]
    assert len(msgs) == 2 and "frame 3" in msgs[0] and "on" in msgs[0]
    assert "frame 5" in msgs[1] and msgs[1].endswith("off")


def test_patches_are_chosen_in_smooth_flat_areas():
    rng = np.random.default_rng(0)
    model = HandModel.default()
    part = np.full((200, 300), -1, np.int16)
    part[20:180, 20:150] = 0
    part[20:180, 160:280] = 4
    depth = np.where(part >= 0, 400.0, np.inf)
    local = np.zeros((200, 300, 3))
    local[..., 0], local[..., 1] = np.meshgrid(np.arange(300), np.arange(200))
    normal = np.zeros((200, 300, 3))
    normal[..., 2] = -1.0
    render = SimpleNamespace(part=part, depth=depth, local=local, normal=normal)
    gray = rng.uniform(0, 1, (200, 300)).astype(np.float32)  # rough everywhere ...
    gray[100:112, 60:72] = 0.5  # ... but one smooth spot on part 0
    gray[40:52, 200:212] = 0.3  # ... and one on part 4
    link, loc = choose_patches(render, model, gray)  # patches of radius monitor.RADIUS_PX = 2
    assert len(link) == PATCHES
    link, loc = link[:2], loc[:2]  # the smoothest first
    assert sorted(link) == sorted(model.part_link[[0, 4]])
    for lk, (x, y) in zip(link, loc[:, :2], strict=True):
        if lk == model.part_link[0]:
            assert 62 <= x <= 69 and 102 <= y <= 109
        else:
            assert 202 <= x <= 209 and 42 <= y <= 49


@pytest.mark.parametrize(
    ("light", "motion", "on"),
    [("side", "turn", True), ("top", "turn", False), ("side", "shift", False),
     ("top", "flex", False)],
)
def test_monitor_sees_the_side_light_shading_change_of_fig_2d(light, motion, on):
    # Fig. 2(d): under a side light a turning hand's smooth areas change dramatically;
    # from the top, or for translations, they do not. Measured median changes per frame
    # (3 seeds x 5 frames): side turn 0.0195, top turn 0.0024, side shift 0.0018, top
    # flexion 0.0019 (noise floor ~0.002 for noise 0.01); MONITOR_THRESHOLD 0.006.
    from handtrack.kinematics import left_jacobian_so3
    from scenes import LIGHTS, SCENE_CAMERA, base_pose, textured_frame

    model, camera = HandModel.default(), SCENE_CAMERA()
    rng = np.random.default_rng(0)
    q = base_pose(model)
    img, rr = textured_frame(model, q, camera, LIGHTS[light], texture=0.1, noise=0.01, rng=rng)
    mon = IntensityMonitor(*choose_patches(rr, model, img), MONITOR_THRESHOLD)
    mon.update(img, forward_kinematics(model, q), camera)
    use = []
    for _ in range(4):
        if motion == "turn":  # 0.03 rad per frame about the camera's vertical axis
            q[3:6] += np.linalg.solve(left_jacobian_so3(q[3:6]), [0.0, 0.03, 0.0])
        elif motion == "shift":
            q[:3] += [2.0, 1.0, 3.0]
        else:
            q[6:] += 0.04 * (np.arange(20) % 4 != 0)
        img, _ = textured_frame(model, q, camera, LIGHTS[light], texture=0.1, noise=0.01, rng=rng)
        use.append(mon.update(img, forward_kinematics(model, q), camera).use_shading)
    assert use == [on] * 4


def test_patch_means_of_a_uint8_frame_are_those_of_its_float_image():
    from handtrack.cues._image import as_float

    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (120, 160), dtype=np.uint8)
    uv = np.array([[10.2, 20.7], [80.0, 60.0], [158.0, 5.0], [1.0, 1.0]])
    want = patch_means(as_float(img), uv, 2)  # the whole frame converted first
    assert np.isnan(want[2:]).all()  # off the frame
    np.testing.assert_array_equal(patch_means(img, uv, 2), want)
