"""The Python API (``handtrack.track``, ``handtrack.follow``), the README's examples, and
``handtrack track --device`` with a video where the camera would be."""

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import handtrack
from _runs import track_frames
from handtrack.cli import main
from handtrack.io import open_device, read_camera, read_init, read_poses
from handtrack.model import DOF_NAMES
from handtrack.tracking import TrackerConfig

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    """rotate-flex at 320x240 (the palm detector finds the rendered hand), 12 frames, and
    the same frames as an mp4."""
    out = tmp_path_factory.mktemp("api") / "seq"
    assert main(["synth", "rotate-flex", str(out), "--frames", "12", "--size", "320x240",
                 "--quiet"]) == 0
    files = sorted((out / "frames").glob("*.png"))
    writer = cv2.VideoWriter(str(out / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30,
                             (320, 240))
    for f in files:
        writer.write(cv2.imread(str(f)))
    writer.release()
    return out


def test_the_top_level_lists_what_a_user_needs():
    for name in ("track", "follow", "Tracker", "TrackerConfig", "PoseSequence", "Detector",
                 "Camera", "FrameResult"):
        assert name in handtrack.__all__ and hasattr(handtrack, name)
        assert name in handtrack.__doc__  # help(handtrack)


def test_track_is_the_pipeline_with_the_commands_defaults(seq):
    """``track`` with the clicks: the poses of the run path with the strategy's config,
    from a folder, a video and a list of images alike."""
    camera, init = read_camera(seq / "camera.json"), read_init(seq / "init.json")
    ref = track_frames(seq / "frames", camera, init, TrackerConfig.for_strategy("image"),
                       max_frames=4).poses
    got = handtrack.track(seq / "frames", seq / "camera.json", strategy="image",
                          init=seq / "init.json", max_frames=4)
    np.testing.assert_array_equal(got.q, ref.q)
    images = [cv2.imread(str(f)) for f in sorted((seq / "frames").glob("*.png"))]
    from_list = handtrack.track(images, camera, strategy="image", init=init, max_frames=4)
    np.testing.assert_array_equal(from_list.q, ref.q)
    with pytest.raises(handtrack.errors.InputError, match="init"):
        handtrack.track(seq / "frames", camera, strategy="image")


def test_follow_yields_the_frames_as_tracked(seq):
    camera, init = read_camera(seq / "camera.json"), read_init(seq / "init.json")
    results = list(handtrack.follow(seq / "frames", camera, strategy="image", init=init,
                                    max_frames=4, smooth=0))
    ref = handtrack.track(seq / "frames", camera, strategy="image", init=init, max_frames=4,
                          smooth=0)
    assert [r.index for r in results] == [0, 1, 2, 3]
    np.testing.assert_array_equal(np.stack([r.q for r in results]), ref.q)


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_the_readme_examples_run(seq, tmp_path, monkeypatch, capsys):
    """Every Python block of the README, as written: ``video.mp4`` is the synthetic video,
    and camera 0 is that video read as a camera (``open_device``)."""
    blocks = _python_blocks(README.read_text())
    assert any("handtrack.follow(0)" in b for b in blocks)
    (tmp_path / "video.mp4").symlink_to(seq / "video.mp4")
    (tmp_path / "seq").symlink_to(seq)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("handtrack.run.open_device",
                        lambda n: open_device(str(tmp_path / "video.mp4")))
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 - the README's own
    printed = capsys.readouterr().out.splitlines()
    assert "(12, 21, 3)" in printed  # the video's 12 frames
    live = [line for line in printed if re.match(r"\d+ \[", line)]
    assert len(live) >= 12  # the live loop's 12 frames, then the loop of the last block


def test_device_prints_a_json_line_a_frame_and_stops_on_ctrl_c(seq, tmp_path):
    """``--device VIDEO``: the detector starts the track (no --init), one JSON line a frame
    on stdout; SIGINT at frame 4 ends it with exit 130 and valid outputs."""
    out = tmp_path / "live"
    argv = [sys.executable, "-m", "handtrack.cli", "track", "--device", str(seq / "video.mp4"),
            "--out", str(out), "--detector", "lite"]
    lines = []
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as proc:
        for line in proc.stdout:
            lines.append(json.loads(line))
            if lines[-1]["frame"] == 4:
                proc.send_signal(signal.SIGINT)
                break
        lines += [json.loads(x) for x in proc.stdout.read().splitlines()]
        err = proc.stderr.read()
        assert proc.wait(timeout=120) == 130, err
    assert "tracked" in err and "Traceback" not in err  # the summary went to stderr
    first = lines[0]
    assert set(first) == {"frame", "time", "confidence", "lost", "joints3d", "joints2d",
                          "angles"}
    assert list(first["angles"]) == list(DOF_NAMES[6:])
    assert np.shape(first["joints3d"]) == (21, 3) and np.shape(first["joints2d"]) == (21, 2)
    assert first["time"] == 0.0 and lines[1]["time"] == pytest.approx(1 / 30, abs=1e-6)  # s
    assert 0.0 <= first["confidence"] <= 1.0
    poses = read_poses(out / "poses.json")
    assert poses.incomplete and [x["frame"] for x in lines] == list(poses.index)
    np.testing.assert_allclose(poses.joints3d[2], lines[2]["joints3d"], atol=1e-3)  # unsmoothed
