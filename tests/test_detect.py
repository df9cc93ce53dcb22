"""The built-in hand detector (handtrack.detect) and ``handtrack detect``.

The geometry (anchors, suppression, crops) is tested on made-up numbers; the networks on a
few stored frames of one TI1K clip against MediaPipe's own output (skipped without
``../shared``), and on synthetic frames without a hand.
"""

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from handtrack.datasets import find_ti1k
from handtrack.detect import (
    Detector,
    Rect,
    TrackState,
    landmarks_rect,
    palm_rect,
    run_landmarks,
    ssd_anchors,
    step,
    weighted_nms,
)
from handtrack.detect._runtime import Network
from handtrack.detect.palm import PalmDetection, decode_palms
from handtrack.detect.rect import crop, crop_affine, crop_to_image, transform_rect
from handtrack.errors import InputError
from handtrack.io import KeypointDetections, read_json, read_keypoints, write_keypoints

ROOT = find_ti1k()
needs_ti1k = pytest.mark.skipif(ROOT is None, reason="../shared/data/ti1k is not present")
CLIP = "rotation/1"  # a left hand, found in every frame by MediaPipe
N_FRAMES = 4


@pytest.fixture(scope="module")
def detector():
    return Detector.load()


@pytest.fixture(scope="module")
def clip_frames():
    if ROOT is None:
        pytest.skip("../shared/data/ti1k is not present")
    cap = cv2.VideoCapture(str(ROOT / f"{CLIP}.mp4"))
    frames = [cap.read()[1] for _ in range(N_FRAMES)]
    cap.release()
    assert all(f is not None for f in frames)
    return frames


# ------------------------------------------------------------------------ palm detector
def test_anchors_are_mediapipes_2016_centres():
    a = ssd_anchors()
    assert a.shape == (2016, 2)
    # 24 x 24 cells of 2 anchors (stride 8), then 12 x 12 cells of 6 (strides 16, 16, 16)
    np.testing.assert_allclose(a[0], a[1])
    np.testing.assert_allclose(a[0], [0.5 / 24, 0.5 / 24])
    np.testing.assert_allclose(a[2], [1.5 / 24, 0.5 / 24])  # x runs fastest
    np.testing.assert_allclose(a[1151], [23.5 / 24, 23.5 / 24])
    np.testing.assert_allclose(a[1152:1158], [[0.5 / 12, 0.5 / 12]] * 6)
    np.testing.assert_allclose(a[-1], [11.5 / 12, 11.5 / 12])


def test_decode_puts_a_zero_offset_box_on_its_anchor():
    anchors = ssd_anchors()
    raw = np.zeros((2016, 18))
    raw[5, 2:4] = [38.4, 19.2]  # 0.2 x 0.1 of the input
    raw[5, 4:6] = [19.2, 0.0]  # first keypoint 0.1 right of the anchor
    logits = np.full(2016, -10.0)
    logits[5] = 3.0
    boxes, kps, scores = decode_palms(raw, logits, anchors, min_score=0.5)
    assert boxes.shape == (1, 4) and kps.shape == (1, 7, 2)
    cx, cy = anchors[5]
    np.testing.assert_allclose(boxes[0], [cx - 0.1, cy - 0.05, cx + 0.1, cy + 0.05])
    np.testing.assert_allclose(kps[0, 0], [cx + 0.1, cy])
    assert scores[0] == pytest.approx(1 / (1 + math.exp(-3.0)))


def test_weighted_nms_merges_overlaps_and_keeps_the_best_score():
    boxes = np.array(
        [[0.0, 0.0, 1.0, 1.0], [0.1, 0.0, 1.1, 1.0], [3.0, 3.0, 4.0, 4.0], [0.0, 0.0, 0.2, 0.2]]
    )
    kps = boxes[:, None, :2].repeat(2, axis=1)
    scores = np.array([0.9, 0.6, 0.95, 0.7])  # box 3 overlaps box 0 by IoU 0.04 only
    out = weighted_nms(boxes, kps, scores, threshold=0.3)
    assert [s for _, _, s in out] == [0.95, 0.9, 0.7]  # best first, the best score kept
    np.testing.assert_allclose(out[0][0], boxes[2])
    merged = (0.9 * boxes[0] + 0.6 * boxes[1]) / 1.5  # score-weighted corners
    np.testing.assert_allclose(out[1][0], merged)
    np.testing.assert_allclose(out[1][1], merged[None, :2].repeat(2, axis=0))
    np.testing.assert_allclose(out[2][0], boxes[3])


def test_palm_rect_is_turned_shifted_and_grown():
    # the fingers point right: wrist centre at the left, middle MCP at the right
    kps = np.zeros((7, 2))
    kps[0], kps[2] = (100.0, 200.0), (140.0, 200.0)
    rect = palm_rect(PalmDetection(np.array([90.0, 170.0, 150.0, 230.0]), kps, 0.9))
    assert rect.rotation == pytest.approx(math.pi / 2)
    assert rect.size == pytest.approx((156.0, 156.0))  # 60 px square, 2.6 times
    assert rect.center == pytest.approx((150.0, 200.0))  # half a box toward the fingers


# ------------------------------------------------------------------------ rects and crops
def test_a_point_goes_through_the_crop_and_back():
    rect = Rect((300.0, 200.0), (180.0, 120.0), 0.7)
    rng = np.random.default_rng(0)
    pts = rng.uniform(100, 400, (10, 2))
    m = crop_affine(rect, 224, 224)
    in_crop = pts @ m[:, :2].T + m[:, 2]
    np.testing.assert_allclose(crop_to_image(in_crop, rect, 224, 224), pts, atol=1e-9)
    # the rect's corners are the crop's
    corners = rect.corners() @ m[:, :2].T + m[:, 2]
    np.testing.assert_allclose(corners, [[0, 0], [224, 0], [224, 224], [0, 224]], atol=1e-9)


def test_the_crop_samples_the_image_where_the_affine_says():
    image = np.zeros((240, 320, 3), np.uint8)
    image[150, 200] = 255  # one bright pixel at (u, v) = (200, 150)
    rect = Rect((180.0, 130.0), (112.0, 112.0), -0.4)
    tensor = crop(image, rect, 224, 224)
    assert tensor.shape == (1, 224, 224, 3) and tensor.dtype == np.float32
    v, u = np.unravel_index(np.argmax(tensor[0, :, :, 0]), (224, 224))
    m = crop_affine(rect, 224, 224)
    expected = m[:, :2] @ [200.0, 150.0] + m[:, 2]
    assert np.hypot(u - expected[0], v - expected[1]) < 1.5  # within the 2x zoom's pixel


def test_transform_rect_shifts_along_the_rect_and_squares():
    up = transform_rect(Rect((50.0, 50.0), (20.0, 10.0), 0.0), scale=2.0, shift_y=-0.1)
    assert up.center == pytest.approx((50.0, 49.0)) and up.size == pytest.approx((40.0, 40.0))
    turned = transform_rect(Rect((50.0, 50.0), (20.0, 10.0), math.pi / 2), scale=1, shift_y=-1)
    assert turned.center == pytest.approx((60.0, 50.0))  # the rect's "up" is the image's right


def test_landmarks_rect_points_the_hand_up():
    rng = np.random.default_rng(1)
    hand = np.zeros((21, 2))
    hand[1:] = rng.uniform(-40, 40, (20, 2))
    hand[0] = (0.0, 60.0)  # wrist below
    hand[[5, 9, 13]] = [(-20.0, -20.0), (0.0, -25.0), (20.0, -20.0)]  # knuckles above
    upright = landmarks_rect(hand + (320, 240))
    assert abs(upright.rotation) < 0.01
    assert upright.size[0] == pytest.approx(upright.size[1])  # square
    # the same hand turned 90 degrees clockwise on screen: the crop turns with it
    turned = landmarks_rect(hand @ np.array([[0.0, 1.0], [-1.0, 0.0]]) + (320, 240))
    assert turned.rotation == pytest.approx(math.pi / 2, abs=0.01)
    assert turned.size == pytest.approx(upright.size, rel=1e-6)


class _FakeInterpreter:
    """Returns fixed outputs: the landmark network's four, in its order."""

    def __init__(self, outputs):
        self.outputs = outputs

    def set_tensor(self, index, value):
        assert value.shape == (1, 224, 224, 3)

    def invoke(self):
        pass

    def get_tensor(self, index):
        return self.outputs[index]


def test_landmark_outputs_in_image_pixels_and_world_millimetres():
    raw = np.zeros((21, 3), np.float32)
    raw[:, :2] = 112.0  # the crop's centre
    raw[1] = (112.0, 56.0, 22.4)  # a quarter of the crop up; z of 0.1 crop widths / 0.4
    world = np.zeros((21, 3), np.float32)
    world[1] = (0.01, 0.0, 0.02)  # 1 cm along the crop's x, 2 cm away
    outputs = [raw.reshape(1, 63), np.array([[0.9]]), np.array([[0.2]]), world.reshape(1, 63)]
    net = Network("fake", _FakeInterpreter(outputs), 0, (224, 224), (0, 1, 2, 3))
    rect = Rect((300.0, 200.0), (160.0, 160.0), math.pi / 2)  # the crop's up = image right
    out = run_landmarks(net, np.zeros((480, 640, 3), np.uint8), rect)
    np.testing.assert_allclose(out.keypoints2d[0], [300.0, 200.0])
    np.testing.assert_allclose(out.keypoints2d[1], [340.0, 200.0], atol=1e-9)
    assert out.depth[1] == pytest.approx(22.4 / 224 / 0.4 * 160)  # px, scaled like x
    np.testing.assert_allclose(out.world3d[1], [0.0, 10.0, 20.0], atol=1e-6)  # mm, turned
    assert (out.presence, out.left_score) == pytest.approx((0.9, 0.2))


# ------------------------------------------------------------------------ against MediaPipe
@needs_ti1k
def test_same_landmarks_as_mediapipe_on_stored_frames(detector, clip_frames):
    """Palm detection on frame 0, then tracked: MediaPipe's landmarks to a fraction of a px."""
    ref = read_keypoints(ROOT / f"{CLIP}.mediapipe3d.json")
    state = TrackState()
    for i, image in enumerate(clip_frames):
        hand, state = step(detector, state, image)
        assert hand is not None and (hand.palm is not None) == (i == 0)
        err2d = np.linalg.norm(hand.keypoints2d - ref.at(i), axis=1)
        err3d = np.linalg.norm(hand.world3d - ref.world3d[i], axis=1)
        assert np.median(err2d) < 0.5 and err2d.max() < 2.0  # px: the same landmarks
        assert np.median(err3d) < 1.0  # mm
        assert np.abs(hand.depth_rel - ref.depth_rel[i]).max() < 3.0  # px
        assert hand.handedness == ref.handedness == "left"  # anatomical, unmirrored
        assert hand.presence > 0.9


@needs_ti1k
def test_world_landmarks_are_millimetres_of_a_hand(detector, clip_frames):
    hand, _ = step(detector, TrackState(), clip_frames[0])
    w = hand.world3d
    extent = np.linalg.norm(w[:, None] - w[None], axis=-1).max()
    assert 50 < extent < 250  # mm (a hand's span; 0.05-0.25 in metres, 5-25 in cm)
    assert np.abs(hand.world3d.mean(0)).max() < 40  # hand-centred


@needs_ti1k
def test_mirrored_swaps_the_label(detector, clip_frames):
    hand, _ = step(replace(detector, mirrored=True), TrackState(), clip_frames[0])
    assert hand.handedness == "right"


def test_no_hand_in_a_blank_frame(detector):
    hand, state = step(detector, TrackState(), np.full((480, 640, 3), 128, np.uint8))
    assert hand is None and state.rect is None
    with pytest.raises(ValueError, match="uint8 BGR"):
        step(detector, TrackState(), np.zeros((48, 64), np.uint8))


# ------------------------------------------------------------------------ keypoints.json
def test_keypoints_json_keeps_world3d_and_depth(tmp_path):
    rng = np.random.default_rng(0)
    kp = rng.uniform(0, 640, (3, 21, 2))
    kp[1] = np.nan
    world, depth = rng.normal(0, 30, (3, 21, 3)), rng.normal(0, 10, (3, 21))
    world[1], depth[1] = np.nan, np.nan
    det = KeypointDetections(np.arange(3), kp, np.array([0.9, 0.0, 0.8]), "left", (640, 480),
                             world, depth)
    back = read_keypoints(write_keypoints(tmp_path / "k.json", det))
    np.testing.assert_array_equal(back.world3d, world)
    np.testing.assert_array_equal(back.depth_rel, depth)
    plain = read_keypoints(write_keypoints(tmp_path / "p.json", replace(det, world3d=None,
                                                                       depth_rel=None)))
    assert plain.world3d is None and plain.depth_rel is None


def test_keypoints_json_refuses_a_bad_world3d(tmp_path):
    path = tmp_path / "k.json"
    path.write_text('{"frames": [{"keypoints2d": ' + str([[1, 2]] * 21)
                    + ', "world3d": ' + str([[1, 2]] * 21) + "}]}")
    with pytest.raises(InputError, match=r"frames\[0\].world3d must be 21 x \[x, y, z\]"):
        read_keypoints(path)


# ------------------------------------------------------------------------ the command
@needs_ti1k
def test_detect_command_writes_a_keypoints_file(tmp_path, cli, clip_frames, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, image in enumerate(clip_frames[:3]):
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
    out, record = tmp_path / "keypoints.json", tmp_path / "run.json"
    assert cli(["detect", folder, "--out", out, "--record", record]) == 0
    assert "left hand in 3 of 3 frames" in capsys.readouterr().out
    det = read_keypoints(out)
    assert det.image_size == (640, 480) and det.handedness == "left"
    assert np.isfinite(det.keypoints2d).all() and det.world3d.shape == (3, 21, 3)
    assert det.depth_rel.shape == (3, 21) and (det.score > 0.9).all()
    rec = read_json(record, "detect-run")
    assert rec["format"] == "handtrack/detect-run/1" and rec["model"] == "full"
    assert (rec["frames"], rec["found"], rec["handedness"]) == (3, 3, "left")
    assert 1 <= rec["palm_runs"] <= 3 and rec["seconds"] > 0
    assert rec["ms_per_frame"] == pytest.approx(1e3 * rec["seconds"] / 3)
    cli.one_line_error(["detect", folder, "--out", out], out, "--force")
    cli.one_line_error(["detect", folder, "--out", tmp_path / "k2.json", "--record", record],
                       record, "--force")
    # the timings are in the record alone: the same input gives the same keypoints file
    first = out.read_bytes()
    assert cli(["detect", folder, "--out", out, "--force", "--quiet"]) == 0
    assert out.read_bytes() == first
    assert cli(["detect", folder, "--out", out, "--force", "--quiet", "--model", "lite"]) == 0


def test_detect_command_bad_input(tmp_path, cli):
    out = tmp_path / "k.json"
    cli.one_line_error(["detect", tmp_path / "nope.mp4", "--out", out], "nope.mp4", "no such")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    cli.one_line_error(["detect", bad, "--out", out], "bad.mp4", "video")
    cli.one_line_error(["detect", bad, "--out", out, "--min-detection-confidence", "1.5"],
                       "--min-detection-confidence", "between 0 and 1")
    cli.one_line_error(["detect", bad, "--out", out, "--model", "huge"], "--model")
    cli.one_line_error(["detect", bad, "--out", out, "--record", out], "--record", "--out")
    cli.one_line_error(["detect", bad, "--out", out, "--record", tmp_path], tmp_path, "folder")
    assert not out.exists()


def test_detect_command_without_a_hand_writes_nothing(tmp_path, cli):
    folder = tmp_path / "empty"
    folder.mkdir()
    for i in range(2):
        cv2.imwrite(str(folder / f"{i}.png"), np.full((120, 160, 3), 90 + 40 * i, np.uint8))
    out = tmp_path / "k.json"
    cli.one_line_error(["detect", folder, "--out", out], folder, "no hand", "2 frames")
    assert not out.exists() and not list(Path(tmp_path).glob(".k.json*"))
