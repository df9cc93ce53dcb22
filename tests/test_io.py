"""File formats (docs/formats.md): round trips, files without "format", every bad input."""

import dataclasses
import json

import cv2
import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.errors import InputError
from handtrack.io import (
    InitKeypoints,
    KeypointDetections,
    PoseSequence,
    format_tag,
    open_frames,
    read_camera,
    read_init,
    read_keypoints,
    read_poses,
    write_camera,
    write_init,
    write_json,
    write_keypoints,
    write_poses,
)
from handtrack.kinematics import rotvec_to_matrix
from handtrack.model import HandModel


def posed_camera():
    cam = Camera.from_fov(320, 240, 55)
    R = rotvec_to_matrix(np.array([0.1, -0.2, 0.05]))
    dist = np.array([-0.1, 0.01, 0.001, -0.002, 0.0005])
    return Camera(cam.width, cam.height, cam.K, dist, R, np.array([10.0, -5.0, 20.0]))


def pose_sequence(kind="groundtruth", n=4, handedness="right"):
    rng = np.random.default_rng(0)
    model = HandModel.default(handedness)
    q = np.stack([model.rest_pose(rotvec=(np.pi, 0, 0)) for _ in range(n)])
    q[:, 6:] += rng.uniform(0, 0.3, (n, 20))
    q = model.clip(q)
    shape = rng.uniform(0.9, 1.1, (16, 3))
    return PoseSequence.from_poses(model, posed_camera(), q, shape, kind=kind)


def assert_camera_equal(a, b):
    assert (a.width, a.height) == (b.width, b.height)
    for name in ("K", "dist", "R", "t"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def assert_poses_equal(a, b):
    for f in dataclasses.fields(PoseSequence):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y, f.name


def strip_format(path):
    data = json.loads(path.read_text())
    del data["format"]
    path.write_text(json.dumps(data))


def expect_error(fn, path, fragment):
    with pytest.raises(InputError) as info:
        fn(path)
    assert str(path) in str(info.value)  # the message names the file
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)  # one line


# ---------------------------------------------------------------------- camera.json
@pytest.mark.parametrize("cam", [Camera.from_fov(640, 480, 60), posed_camera()])
def test_camera_round_trip(tmp_path, cam):
    path = write_camera(tmp_path / "camera.json", cam)
    assert json.loads(path.read_text())["format"] == "handtrack/camera/1"
    assert_camera_equal(read_camera(path), cam)
    strip_format(path)
    assert_camera_equal(read_camera(path), cam)


def test_camera_minimal_file_defaults(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"width": 64, "height": 48, "K": np.eye(3).tolist()}))
    cam = read_camera(path)
    np.testing.assert_array_equal(cam.R, np.eye(3))
    np.testing.assert_array_equal(cam.t, np.zeros(3))
    np.testing.assert_array_equal(cam.dist, np.zeros(5))


GOOD_CAMERA = {"width": 64, "height": 48, "K": [[50, 0, 32], [0, 50, 24], [0, 0, 1]]}


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"width": None}, "missing 'width'"),
        ({"width": -3}, "width must be >= 1"),
        ({"height": 4.5}, "height must be an integer"),
        ({"K": [[1, 0, 0], [0, 1, 0]]}, "K must be a 3x3 matrix"),
        ({"K": [[0, 0, 0], [0, 1, 0], [0, 0, 1]]}, "positive focal lengths"),
        ({"K": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, "K must be [[fx"),
        ({"K": "abc"}, "K must be"),
        ({"dist": [0.1, 0.2, 0.3]}, "dist must have 4, 5, 8, 12 or 14"),
        ({"R": np.diag([1.0, 1.0, -1.0]).tolist()}, "not a rotation"),
        ({"R": (2 * np.eye(3)).tolist()}, "not a rotation"),
        ({"t": [1, 2]}, "t must be 3 numbers"),
        ({"format": "handtrack/init/1"}, "format is 'handtrack/init/1'"),
        ({"K": [[50, 0, 32], [0, float("nan"), 24], [0, 0, 1]]}, "non-finite"),
    ],
)
def test_camera_bad_content(tmp_path, change, fragment):
    data = {**GOOD_CAMERA, **change}
    data = {k: v for k, v in data.items() if v is not None}
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(data))
    expect_error(read_camera, path, fragment)


def test_missing_and_malformed_json(tmp_path):
    expect_error(read_camera, tmp_path / "nope.json", "no such file")
    expect_error(read_camera, tmp_path, "is a folder")
    bad = tmp_path / "bad.json"
    bad.write_text('{"width": 64,\n "height": }')
    expect_error(read_camera, bad, "not valid JSON (line 2")
    arr = tmp_path / "list.json"
    arr.write_text("[1, 2, 3]")
    expect_error(read_camera, arr, "expected a JSON object")
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    expect_error(read_camera, binary, "cannot read")


# ---------------------------------------------------------------------- init.json
def test_init_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    init = InitKeypoints(rng.uniform(0, 640, (21, 2)), "left", 7)
    path = write_init(tmp_path / "init.json", init)
    back = read_init(path)
    np.testing.assert_array_equal(back.keypoints2d, init.keypoints2d)
    assert (back.handedness, back.frame) == ("left", 7)
    strip_format(path)
    assert read_init(path).handedness == "left"


def test_init_frame_defaults_to_zero(tmp_path):
    path = tmp_path / "init.json"
    path.write_text(json.dumps({"handedness": "right", "keypoints2d": [[1, 2]] * 21}))
    assert read_init(path).frame == 0


@pytest.mark.parametrize(
    "data, fragment",
    [
        ({"handedness": "right", "keypoints2d": [[1, 2]] * 20}, "keypoints2d must be 21 x [u, v]"),
        ({"handedness": "right", "keypoints2d": [[1, 2, 3]] * 21}, "keypoints2d must be 21"),
        ({"handedness": "right", "keypoints2d": [[1, "a"]] * 21}, "keypoints2d must be"),
        ({"handedness": "right"}, "missing 'keypoints2d'"),
        ({"handedness": "both", "keypoints2d": [[1, 2]] * 21}, "handedness must be"),
        ({"keypoints2d": [[1, 2]] * 21}, "missing 'handedness'"),
        ({"handedness": "right", "keypoints2d": [[1, 2]] * 21, "frame": -1}, "frame must be >= 0"),
        ({"format": "handtrack/init/2", "handedness": "right"}, "format is"),
    ],
)
def test_init_bad_content(tmp_path, data, fragment):
    path = tmp_path / "init.json"
    path.write_text(json.dumps(data))
    expect_error(read_init, path, fragment)


# ---------------------------------------------------------------------- keypoints.json
def test_keypoints_round_trip_with_a_missing_frame(tmp_path):
    rng = np.random.default_rng(2)
    kp = rng.uniform(0, 640, (3, 21, 2))
    kp[1] = np.nan  # no hand found
    det = KeypointDetections(np.array([4, 5, 9]), kp, np.array([0.9, 0.0, 1.0]))
    back = read_keypoints(write_keypoints(tmp_path / "keypoints.json", det))
    np.testing.assert_array_equal(back.index, det.index)
    np.testing.assert_array_equal(back.keypoints2d, det.keypoints2d)  # nan where null
    np.testing.assert_array_equal(back.score, det.score)
    np.testing.assert_array_equal(back.at(9), kp[2])
    assert back.at(5) is None and back.at(6) is None and back.at(100) is None
    assert back.handedness is None and back.first() == 4
    labelled = read_keypoints(write_keypoints(tmp_path / "k2.json",
                                              dataclasses.replace(det, handedness="right")))
    assert labelled.handedness == "right"
    sized = write_keypoints(tmp_path / "k3.json", dataclasses.replace(det, image_size=(64, 48)))
    assert read_keypoints(sized).image_size == (64, 48)


def test_keypoints_read_a_mediapipe_style_file(tmp_path):
    # no format tag, no indices (the list position is the frame), null frames
    path = tmp_path / "mp.json"
    frame = {"keypoints2d": [[1.0, 2.0]] * 21, "handedness": "left", "score": 0.99}
    path.write_text(json.dumps({"source": "a detector", "frames": [frame, None, frame]}))
    det = read_keypoints(path)
    np.testing.assert_array_equal(det.index, [0, 1, 2])
    assert det.at(1) is None and det.at(2) is not None
    assert det.handedness == "left" and det.first() == 0


@pytest.mark.parametrize(
    "data, fragment",
    [
        ({"frames": [{"keypoints2d": [[1, 2]] * 20}]}, "frames[0].keypoints2d must be 21"),
        ({"frames": []}, "frames must be a non-empty list"),
        ({}, "missing 'frames'"),
        ({"frames": [{"index": 3}, {"index": 2}]}, "strictly increasing"),
        ({"frames": [{"keypoints2d": None, "score": 2}]}, "score must be a number in [0, 1]"),
        ({"frames": [[1, 2]]}, "frames[0] must be an object or null"),
        ({"frames": [{}], "image_size": [640]}, "image_size must be [width, height]"),
        ({"frames": [{"index": 1e20}]}, "frames[0].index must be an integer"),
        ({"frames": [{"index": float("nan")}]}, "frames[0].index must be an integer"),
        ({"frames": [{"keypoints2d": [[1, 2]] * 21, "handedness": "Left"}]}, "handedness must"),
        ({"format": "handtrack/init/1", "frames": []}, "format is"),
    ],
)
def test_keypoints_bad_content(tmp_path, data, fragment):
    path = tmp_path / "keypoints.json"
    path.write_text(json.dumps(data))
    expect_error(read_keypoints, path, fragment)


# ---------------------------------------------------------------------- poses.json
@pytest.mark.parametrize("kind", ["poses", "groundtruth"])
def test_poses_round_trip_is_exact(tmp_path, kind):
    seq = pose_sequence(kind)
    path = write_poses(tmp_path / f"{kind}.json", seq)
    data = json.loads(path.read_text())
    assert data["format"] == format_tag(kind)
    assert data["model"]["dof_limits"][:6] == [None] * 6  # the global DOF have no limits
    assert len(data["frames"][0]["joints3d"]) == 21
    assert_poses_equal(read_poses(path), seq)


def test_poses_carry_the_frame_rate(tmp_path):
    """``fps`` is optional: written when known, read back as it was, absent otherwise."""
    seq = dataclasses.replace(pose_sequence("poses"), fps=12.5)
    path = write_poses(tmp_path / "p.json", seq)
    assert json.loads(path.read_text())["fps"] == 12.5
    assert_poses_equal(read_poses(path), seq)
    plain = write_poses(tmp_path / "q.json", pose_sequence("poses"))
    assert "fps" not in json.loads(plain.read_text()) and read_poses(plain).fps is None


def test_poses_without_format_read_as_poses(tmp_path):
    seq = pose_sequence("poses")
    path = write_poses(tmp_path / "p.json", seq)
    strip_format(path)
    assert_poses_equal(read_poses(path), seq)


def test_from_poses_projects_the_camera_frame_joints():
    seq = pose_sequence(n=2)
    cam = posed_camera()
    np.testing.assert_allclose(seq.joints2d[1], cam.project_camera(seq.joints3d[1], True))
    assert np.all(seq.joints3d[..., 2] > 0)  # camera frame: in front of the camera


def _mutate(data, where, value):
    keys = where.split(".")
    target = data
    for k in keys[:-1]:
        target = target[int(k)] if k.isdigit() else target[k]
    last = keys[-1]
    if value is KeyError:
        del target[last]
    else:
        target[int(last) if last.isdigit() else last] = value


@pytest.mark.parametrize(
    "where, value, fragment",
    [
        ("joint_names", ["wrist"] * 21, "joint_names must be"),
        ("joint_names", KeyError, "missing 'joint_names'"),
        ("model.dof_names", ["x"] * 26, "dof_names must be"),
        ("model.dof_limits", [None] * 26, "dof_limits[6] must be [lo, hi]"),
        ("model.dof_limits", [None] * 20, "dof_limits must be 26"),
        ("model.handedness", "up", "handedness must be"),
        ("model.shape", [[1, 1, 1]] * 15, "model.shape must be 16 x 3"),
        ("model.shape", [[1, 1, -1]] * 16, "positive"),
        ("model", KeyError, "missing 'model'"),
        ("frames", [], "frames must be a non-empty list"),
        ("frames.0.q", [0.0] * 25, "frames[0].q must be 26"),
        ("frames.1.joints3d", [[0, 0, 0]] * 20, "frames[1].joints3d must be 21 x [x, y, z]"),
        ("frames.2.joints2d", [[0, 0]] * 22, "frames[2].joints2d must be 21 x [u, v]"),
        ("frames.0.joints2d", KeyError, "missing 'joints2d'"),
        ("frames.1.index", 0, "strictly increasing"),
        ("frames.1.index", "one", "frames[1].index must be an integer"),
        ("format", "handtrack/camera/1", "format is 'handtrack/camera/1'"),
        ("fps", 0, "fps must be a frame rate"),
        ("fps", "30", "fps must be a frame rate"),
    ],
)
def test_poses_bad_content(tmp_path, where, value, fragment):
    path = write_poses(tmp_path / "groundtruth.json", pose_sequence())
    data = json.loads(path.read_text())
    _mutate(data, where, value)
    path.write_text(json.dumps(data))
    expect_error(read_poses, path, fragment)


def test_write_json_is_atomic_and_refuses_nan(tmp_path):
    path = tmp_path / "x.json"
    write_json(path, {"a": 1})
    with pytest.raises(ValueError):
        write_json(path, {"a": float("nan")})
    assert json.loads(path.read_text()) == {"a": 1}  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_write_json_takes_a_list_as_an_iterator(tmp_path):
    """A long list (a run's frames) may come as an iterator, written an item at a time: the
    same text as the list, and a nan part-way still leaves the old file as it was."""
    frames = [{"index": i, "q": [0.5 * i, 1.0], "m": [[1, 2], [3, 4]] * 2} for i in range(5)]
    write_json(tmp_path / "a.json", {"format": "x", "frames": frames, "empty": []})
    write_json(tmp_path / "b.json", {"format": "x", "frames": iter(frames), "empty": iter([])})
    assert (tmp_path / "a.json").read_text() == (tmp_path / "b.json").read_text()
    assert json.loads((tmp_path / "b.json").read_text())["frames"] == frames
    bad = iter([*frames[:3], {"index": 3, "q": [float("nan")]}])
    with pytest.raises(ValueError):
        write_json(tmp_path / "a.json", {"frames": bad})
    assert json.loads((tmp_path / "a.json").read_text())["frames"] == frames
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]
    seq = pose_sequence(n=3)
    write_poses(tmp_path / "p.json", seq)
    assert json.loads((tmp_path / "p.json").read_text()) == seq.to_dict()


# ---------------------------------------------------------------------- frames
def write_pngs(folder, n, size=(32, 24)):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        img = np.full((size[1], size[0], 3), 20 * i, np.uint8)
        cv2.imwrite(str(folder / f"f{i}.png"), img)


def test_prefetched_reads_ahead_in_order_and_hands_on_errors(tmp_path):
    """The reader thread gives every frame in order; its error comes out at the frame it
    stopped at; an early stop ends it."""
    import threading

    from handtrack.io import prefetched

    write_pngs(tmp_path / "frames", 6)
    plain = [(i, img.copy()) for i, img in open_frames(tmp_path / "frames")]
    ahead = list(prefetched(iter(open_frames(tmp_path / "frames"))))
    assert [i for i, _ in ahead] == [i for i, _ in plain] == list(range(6))
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(ahead, plain, strict=True))

    def failing():
        yield 0
        yield 1
        raise InputError("clip.mp4", "cannot be read")

    got = []
    with pytest.raises(InputError, match="clip.mp4: cannot be read"):
        for item in prefetched(failing()):
            got.append(item)
    assert got == [0, 1]
    stream = prefetched(iter(range(1000)), depth=2)
    assert next(stream) == 0
    stream.close()  # the reader stops and its thread ends
    assert not any(t.name == "handtrack-reader" for t in threading.enumerate())


def test_frame_folder_sorted_naturally(tmp_path):
    write_pngs(tmp_path / "frames", 12)
    (tmp_path / "frames" / "notes.txt").write_text("not a frame")
    src = open_frames(tmp_path / "frames")
    assert (src.kind, len(src), src.width, src.height) == ("folder", 12, 32, 24)
    values = [int(img[0, 0, 0]) for _, img in src]
    assert values == [20 * i for i in range(12)]  # f2 before f10


def test_frame_video(tmp_path):
    path = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48))
    for i in range(5):
        writer.write(np.full((48, 64, 3), 40 * i, np.uint8))
    writer.release()
    src = open_frames(path)
    assert (src.kind, src.width, src.height) == ("video", 64, 48)
    assert src.fps == pytest.approx(25.0)
    frames = list(src)
    assert len(frames) == 5 and len(src) == 5
    assert abs(float(frames[3][1].mean()) - 120) < 6  # lossy codec


def test_frame_errors(tmp_path, capfd):
    expect_error(open_frames, tmp_path / "missing", "no such file or folder")
    (tmp_path / "empty").mkdir()
    expect_error(open_frames, tmp_path / "empty", "no image frames")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "000000.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"000000\.png: cannot read image"):
        open_frames(bad)
    video = tmp_path / "bad.mp4"
    video.write_bytes(b"\x00garbage" * 100)
    expect_error(open_frames, video, "cannot open as a video")
    mixed = tmp_path / "mixed"
    write_pngs(mixed, 2)
    cv2.imwrite(str(mixed / "f2.png"), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(InputError, match=r"f2\.png: frame is 10x10, the first frame is 32x24"):
        list(open_frames(mixed))
    # OpenCV and FFmpeg stay silent: our one-line error is all the user sees
    captured = capfd.readouterr()
    assert captured.err == ""


# ---------------------------------------------------------------------- the package
PUBLIC_NAMES = [
    "FrameSource",
    "IMAGE_SUFFIXES",
    "InitKeypoints",
    "KeypointDetections",
    "PoseSequence",
    "camera_from_dict",
    "format_tag",
    "open_device",
    "open_frames",
    "prefetched",
    "read_camera",
    "read_init",
    "read_json",
    "read_keypoints",
    "read_poses",
    "write_camera",
    "write_init",
    "write_json",
    "write_keypoints",
    "write_poses",
]


def test_package_exports_every_public_name_of_its_modules():
    import handtrack.io as hio
    from handtrack.io import detections, frames, inputs, poses

    assert sorted(hio.__all__) == PUBLIC_NAMES  # what other modules import from handtrack.io
    for module in (detections, frames, inputs, poses):
        for name in module.__all__:
            assert getattr(hio, name) is getattr(module, name), name
    assert hio.read_json.__module__ == "handtrack.io._json"


def test_keypoints_file_entries(tmp_path):
    kp = np.random.default_rng(0).uniform(0, 300, (2, 21, 2))
    kp[1] = np.nan
    det = KeypointDetections(np.array([0, 2]), kp, np.array([0.5, 0.0]), "left")
    frames = json.loads(write_keypoints(tmp_path / "kp.json", det).read_text())["frames"]
    assert list(frames[0]) == ["index", "keypoints2d", "score", "handedness"]
    assert frames[0]["keypoints2d"] == kp[0].tolist()
    assert frames[1] == {"index": 2, "keypoints2d": None, "score": 0.0}  # no hand, no label
