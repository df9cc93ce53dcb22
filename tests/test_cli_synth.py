"""``handtrack synth``, ``overlay``, ``eval``, ``demo`` and ``track``'s options: outputs, bad input.

Every bad input ends with one line on stderr naming the file or option and exit status 2.
"""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from handtrack.cli import main
from handtrack.io import open_frames, read_camera, read_init, read_poses

SMALL = ["--frames", "3", "--size", "160x120"]


def run_cli(argv):
    """``main(argv)``'s exit status, argparse's SystemExit included."""
    try:
        return main([str(a) for a in argv])
    except SystemExit as exc:
        return exc.code


def expect_one_line_error(capsys, argv, *fragments):
    capsys.readouterr()
    assert run_cli(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    for fragment in fragments:
        assert str(fragment) in err, err
    return err


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "seq"
    assert main(["synth", "rotate-flex", str(out), "--seed", "5", *SMALL, "--quiet"]) == 0
    return out


# ---------------------------------------------------------------------- synth
def test_synth_writes_a_consistent_sequence(sequence):
    names = sorted(p.name for p in sequence.iterdir())
    assert names == ["camera.json", "frames", "groundtruth.json", "init.json"]
    frames = sorted((sequence / "frames").iterdir())
    assert [p.name for p in frames] == ["000000.png", "000001.png", "000002.png"]
    cam = read_camera(sequence / "camera.json")
    gt = read_poses(sequence / "groundtruth.json")
    init = read_init(sequence / "init.json")
    assert (cam.width, cam.height) == (160, 120)
    assert cv2.imread(str(frames[0])).shape == (120, 160, 3)
    assert gt.kind == "groundtruth" and list(gt.index) == [0, 1, 2]
    assert init.frame == 0 and init.keypoints2d.shape == (21, 2)
    assert json.loads((sequence / "init.json").read_text())["format"] == "handtrack/init/1"
    assert np.abs(gt.shape - 1).max() > 0.04  # the default 10 % shape error


def test_synth_prints_a_summary(tmp_path, capsys):
    assert main(["synth", "count", str(tmp_path / "s"), "--frames", "2", "--size", "64x48"]) == 0
    out = capsys.readouterr().out
    assert "wrote 2 frames of count (64x48" in out and "ms/frame" in out


@pytest.mark.parametrize(
    "args, fragments",
    [
        (["wave", "OUT"], ["invalid choice: 'wave'"]),
        (["grasp", "OUT", "--size", "640x"], ["--size", "640x"]),
        (["grasp", "OUT", "--size", "x480"], ["--size"]),
        (["grasp", "OUT", "--size", "big"], ["--size"]),
        (["grasp", "OUT", "--size", "0x0"], ["--size", "between 16 and"]),
        (["grasp", "OUT", "--frames", "-3"], ["--frames", "-3"]),
        (["grasp", "OUT", "--frames", "0"], ["--frames"]),
        (["grasp", "OUT", "--frames", "two"], ["--frames", "'two'"]),
        (["grasp", "OUT", "--shape-error", "0.7"], ["--shape-error", "[0, 0.5]"]),
        (["grasp", "OUT", "--shape-error", "-0.1"], ["--shape-error"]),
        (["grasp", "OUT", "--init-noise", "-1"], ["--init-noise"]),
        (["grasp", "OUT", "--noise", "-2"], ["--noise"]),
        (["grasp", "OUT", "--seed", "-1"], ["--seed"]),
        (["grasp", "OUT", "--hold", "-3"], ["--hold"]),
        (["grasp", "OUT", "--light", "front"], ["--light", "'front'"]),
        (["grasp", "OUT", "--background", "sky"], ["--background"]),
        (["grasp"], ["OUT"]),
    ],
)
def test_synth_bad_options(tmp_path, capsys, args, fragments):
    out = tmp_path / "out"
    args = [str(out) if a == "OUT" else a for a in args]
    expect_one_line_error(capsys, ["synth", *args], *fragments)
    assert not out.exists()  # nothing written


def test_synth_refuses_a_non_empty_out(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    expect_one_line_error(capsys, ["synth", "grasp", out, *SMALL], out, "not empty", "--force")
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    afile = tmp_path / "afile"
    afile.write_text("x")
    expect_one_line_error(capsys, ["synth", "grasp", afile, *SMALL], afile, "not a folder")
    assert afile.read_text() == "x"


def test_synth_force_replaces_the_sequence_only(tmp_path):
    out = tmp_path / "out"
    assert run_cli(["synth", "grasp", out, *SMALL, "--quiet"]) == 0
    (out / "notes.txt").write_text("mine")
    first = (out / "frames" / "000000.png").read_bytes()
    argv = ["synth", "grasp", out, "--frames", "2", "--size", "160x120", "--seed", "9"]
    assert run_cli([*argv, "--force", "--quiet"]) == 0
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["000000.png", "000001.png"]
    assert (out / "frames" / "000000.png").read_bytes() != first
    assert len(read_poses(out / "groundtruth.json")) == 2
    assert (out / "notes.txt").read_text() == "mine"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


# ---------------------------------------------------------------------- overlay
def overlay_args(sequence, out, **change):
    args = {
        "frames": sequence / "frames",
        "poses": sequence / "groundtruth.json",
        "--camera": sequence / "camera.json",
        "--init": sequence / "init.json",
        "--out": out,
    }
    args.update(change)
    argv = ["overlay", args.pop("frames"), args.pop("poses")]
    for k, v in args.items():
        if v is not None:
            argv += [k, v]
    return argv


def test_overlay_writes_the_video(sequence, tmp_path, capsys):
    out = tmp_path / "o.mp4"
    assert run_cli(overlay_args(sequence, out, **{"--png": tmp_path / "png"})) == 0
    assert len(list(open_frames(out))) == 3
    assert len(list((tmp_path / "png").iterdir())) == 3
    assert "wrote" in capsys.readouterr().out
    before = out.stat().st_mtime_ns
    # camera.json beside FRAMES is the default camera; --force replaces the video
    assert run_cli([*overlay_args(sequence, out, **{"--camera": None}), "--force"]) == 0
    assert out.stat().st_mtime_ns != before and len(list(open_frames(out))) == 3


def test_overlay_keeps_the_source_videos_frame_rate(sequence, tmp_path):
    """A 12 fps video gives a 12 fps overlay (it was always 30); --fps still overrides."""
    video = tmp_path / "clip.mp4"
    images = [img for _, img in open_frames(sequence / "frames")]
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 12.0,
                             images[0].shape[1::-1])
    for img in images:
        writer.write(img)
    writer.release()
    out = tmp_path / "o.mp4"
    assert run_cli(overlay_args(sequence, out, frames=video)) == 0
    assert open_frames(out).fps == pytest.approx(12.0)
    assert run_cli([*overlay_args(sequence, out, frames=video), "--fps", "25", "--force"]) == 0
    assert open_frames(out).fps == pytest.approx(25.0)


def write(path, text):
    path.write_text(text)
    return path


def test_overlay_bad_files(sequence, tmp_path, capsys):
    out = tmp_path / "o.mp4"
    gt = json.loads((sequence / "groundtruth.json").read_text())
    gt["frames"][1]["joints2d"] = gt["frames"][1]["joints2d"][:20]
    bad_gt = write(tmp_path / "gt.json", json.dumps(gt))
    init = json.loads((sequence / "init.json").read_text())
    init["keypoints2d"] = init["keypoints2d"][:19]
    bad_init = write(tmp_path / "init.json", json.dumps(init))
    bad_cam = write(tmp_path / "camera.json", '{"width": 160, "height": 120, "K": [1, 2]}')
    big_cam = json.loads((sequence / "camera.json").read_text())
    big_cam["width"] = 320
    big_cam = write(tmp_path / "big.json", json.dumps(big_cam))
    (tmp_path / "empty").mkdir()
    video = write(tmp_path / "broken.mp4", "not a video")
    cases = [
        ({"--camera": tmp_path / "none.json"}, [tmp_path / "none.json", "no such file"]),
        ({"--camera": bad_cam}, [bad_cam, "K must be a 3x3 matrix"]),
        ({"--camera": write(tmp_path / "c2.json", "{")}, ["not valid JSON"]),
        ({"poses": bad_gt}, [bad_gt, "frames[1].joints2d must be 21 x [u, v], got 20 entries"]),
        ({"poses": tmp_path / "none.json"}, ["no such file"]),
        ({"--init": bad_init}, [bad_init, "keypoints2d must be 21 x [u, v], got 19 entries"]),
        ({"frames": tmp_path / "nothing"}, [tmp_path / "nothing", "no such file or folder"]),
        ({"frames": tmp_path / "empty"}, [tmp_path / "empty", "no image frames"]),
        ({"frames": video}, [video, "cannot open as a video"]),
        ({"--camera": big_cam}, ["frames are 160x120", "320x120"]),
        ({"--fps": "0"}, ["--fps"]),
    ]
    for change, fragments in cases:
        expect_one_line_error(capsys, overlay_args(sequence, out, **change), *fragments)
        assert not out.exists()
    out.write_text("old")
    expect_one_line_error(capsys, overlay_args(sequence, out), out, "exists", "--force")
    assert out.read_text() == "old"


def test_eval_names_a_malformed_groundtruth(sequence, tmp_path, capsys):
    bad = write(tmp_path / "groundtruth.json", '{"format": "handtrack/groundtruth/1"}')
    poses = sequence / "groundtruth.json"
    expect_one_line_error(capsys, ["eval", poses, bad], bad, "missing 'joint_names'")


def test_compare_poses_counts_the_frames_the_tracker_missed(sequence):
    from dataclasses import replace

    from handtrack.evaluate import compare_poses

    gt = read_poses(sequence / "groundtruth.json")
    cmp = compare_poses(gt, gt)
    assert cmp.evaluation.mpjpe_mm == 0.0 and cmp.missing_frames == 0
    assert cmp.true_hand_length_mm != pytest.approx(cmp.average_hand_length_mm)  # 10 % error
    assert cmp.average_size_mpjpe_mm > 0.0  # the average size cannot be at the true depth
    first = replace(gt, index=gt.index[:1], q=gt.q[:1], joints3d=gt.joints3d[:1],
                    joints2d=gt.joints2d[:1])
    assert compare_poses(first, gt).missing_frames == 2
    with pytest.raises(ValueError, match="the ground truth is right"):
        compare_poses(replace(gt, handedness="left"), gt)
    with pytest.raises(ValueError, match="in common with gt.json"):
        compare_poses(replace(first, index=first.index + 10), gt, gt_name="gt.json")


# ---------------------------------------------------------------------- track's options
def _track_args(*extra):
    from handtrack.cli import build_parser

    return build_parser().parse_args(["track", "in", "--camera", "c.json", "--out", "o", *extra])


def tracker_config(args):
    """The tracker settings ``handtrack track`` runs with for these parsed options."""
    from handtrack.cli.track import plan_options
    from handtrack.run import TUNING, resolve_config

    options = plan_options(args)
    return resolve_config(options["strategy"], **{k: options[k] for k in TUNING})


def test_track_options_start_from_the_tracker_defaults():
    """No option given: the strategy's own configuration."""
    from handtrack.tracking import TrackerConfig

    assert tracker_config(_track_args()) == TrackerConfig()
    assert tracker_config(_track_args("--strategy", "image")) == \
        TrackerConfig.for_strategy("image")
    cfg = tracker_config(_track_args("--refine-frames", "0", "--no-rounded-tips",
                                     "--dynamics", "first", "--keypoint-weight", "3",
                                     "--hand-length", "190", "--cues", "edges, flow"))
    assert (cfg.refine.frames, cfg.rounded_tips, cfg.dynamics.mode) == (0, False, "first")
    assert (cfg.keypoints.weight, cfg.refine.hand_length_mm) == (3.0, 190.0)
    assert cfg.cue_names == ("edges", "flow")


@pytest.mark.parametrize("extra, option", [
    (["--hand-length", "nan"], "--hand-length"),
    (["--refine-frames", "-2"], "--refine-frames"),
    (["--cues", "edges,colour"], "--cues"),
])
def test_track_values_the_config_refuses_name_the_option(extra, option):
    from handtrack.cli import worded
    from handtrack.errors import OptionError

    with pytest.raises(OptionError) as err:
        tracker_config(_track_args(*extra))
    assert err.value.option == option[2:].replace("-", "_")
    assert worded(err.value).startswith(f"{option}: ") and "\n" not in str(err.value)


# ---------------------------------------------------------------------- demo
def test_demo_writes_poses_and_overlay(tmp_path, capsys):
    out = tmp_path / "demo"
    for _ in range(2):  # re-running rewrites its own outputs
        assert run_cli(["demo", "--out", out, "--frames", "3"]) == 0
    printed = capsys.readouterr().out
    assert "overlay.mp4" in printed and "poses.json" in printed
    assert "MPJPE, camera space" in printed  # the demo tracks and evaluates
    poses = read_poses(out / "poses.json")
    gt = read_poses(out / "sequence" / "groundtruth.json")
    assert poses.kind == "poses" and gt.kind == "groundtruth"
    np.testing.assert_array_equal(poses.index, gt.index)  # every frame tracked
    assert not np.array_equal(poses.joints3d, gt.joints3d)  # tracked, not copied
    src = open_frames(out / "overlay.mp4")
    assert (src.width, src.height, len(list(src))) == (640, 480, 3)


def test_demo_out_is_a_file(tmp_path, capsys):
    afile = write(tmp_path / "demo", "x")
    expect_one_line_error(capsys, ["demo", "--out", afile], afile, "not a folder")


# ---------------------------------------------------------------------- console script
def console_script():
    path = Path(sys.executable).with_name("handtrack")
    if not path.exists():
        pytest.skip("the handtrack console script is not installed beside this python")
    return path


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["synth", "wave", "OUT"], "invalid choice"),
        (["synth", "grasp", "OUT", "--size", "640x"], "--size"),
        (["overlay", "MISSING", "MISSING.json", "--out", "OUT/o.mp4"], "no such file"),
    ],
)
def test_console_script_errors_without_traceback(tmp_path, argv, fragment):
    argv = [
        a.replace("OUT", str(tmp_path / "out")).replace("MISSING", str(tmp_path / "m"))
        for a in argv
    ]
    proc = subprocess.run([console_script(), *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and fragment in proc.stderr


def test_a_given_focal_length_keeps_the_hand_size_in_pixels():
    from handtrack.synth import SynthConfig, synthesize

    small = synthesize(SynthConfig(frames=1, focal=554.3))
    large = synthesize(SynthConfig(frames=1, width=1920, height=1080, focal=554.3))
    span = [np.ptp(s.groundtruth.joints2d[0], axis=0) for s in (small, large)]
    np.testing.assert_allclose(span[0], span[1], rtol=1e-9)  # the same hand, in pixels
    assert large.camera.fx == 554.3 and large.camera.K[0, 2] == (1920 - 1) / 2
