"""Runs that survive: a signal mid-run, frames that cannot be decoded, a truncated video,
outputs written atomically, ``--out`` inside the input. Each fault is injected for real."""

import json
import os
import shutil
import signal
import struct
import subprocess
import sys

import cv2
import numpy as np
import pytest

from handtrack.cli import main
from handtrack.errors import InputError
from handtrack.io import PoseSequence, open_frames, read_poses, write_poses

FRAMES = 40


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    """rotate-flex at 160x120, 40 frames: small enough for a subprocess run in seconds."""
    out = tmp_path_factory.mktemp("robust") / "seq"
    assert main(["synth", "rotate-flex", str(out), "--frames", str(FRAMES), "--size", "160x120",
                 "--quiet"]) == 0
    return out


def _track_argv(seq, source, out, *extra):
    return ["track", source, "--strategy", "image", "--camera", seq / "camera.json",
            "--init", seq / "init.json", "--out", out, "--refine-frames", "2", *extra]


def _video(seq, path, n=FRAMES):
    """The sequence's frames as an mp4 (OpenCV's mp4v: one chunk, the index at the end)."""
    files = sorted((seq / "frames").glob("*.png"))[:n]
    first = cv2.imread(str(files[0]))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30,
                             (first.shape[1], first.shape[0]))
    for f in files:
        writer.write(cv2.imread(str(f)))
    writer.release()
    return path


def _atom(buf: bytes, path: list[str], start=0, end=None) -> tuple[int, int]:
    """(offset, size) of the mp4 box at ``path`` (e.g. moov/trak/mdia/minf/stbl/stsz)."""
    end = len(buf) if end is None else end
    i = start
    while i < end:
        size, kind = struct.unpack(">I4s", buf[i:i + 8])
        if kind.decode() == path[0]:
            return (i, size) if len(path) == 1 else _atom(buf, path[1:], i + 8, i + size)
        i += size
    raise KeyError(path[0])


_STBL = ["moov", "trak", "mdia", "minf", "stbl"]


def _samples(buf: bytes) -> list[tuple[int, int]]:
    """(offset, size) of every video sample (frame) of a one-chunk mp4."""
    i, _ = _atom(buf, _STBL + ["stsz"])
    n = struct.unpack(">I", buf[i + 16:i + 20])[0]
    sizes = struct.unpack(f">{n}I", buf[i + 20:i + 20 + 4 * n])
    j, _ = _atom(buf, _STBL + ["stco"])
    (chunk,) = struct.unpack(">I", buf[j + 16:j + 20])
    offsets = chunk + np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return list(zip(offsets.tolist(), sizes, strict=True))


def _faststart(buf: bytes) -> bytes:
    """The mp4 with its index (moov) before the frames, as cameras and the web write it."""
    m, msize = _atom(buf, ["moov"])
    moov = bytearray(buf[m:m + msize])
    j, _ = _atom(bytes(moov), _STBL + ["stco"], 0)
    n = struct.unpack(">I", moov[j + 12:j + 16])[0]
    for k in range(n):
        at = j + 16 + 4 * k
        moov[at:at + 4] = struct.pack(">I", struct.unpack(">I", moov[at:at + 4])[0] + msize)
    f, _ = _atom(buf, ["ftyp"])
    fsize = struct.unpack(">I", buf[f:f + 4])[0]
    rest = buf[fsize:m] + buf[m + msize:]
    return buf[:fsize] + bytes(moov) + rest


def _count_frames(path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


# ---------------------------------------------------------------------- signals
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_run_writes_the_frames_done(seq, tmp_path, sig):
    """A signal at frame 20 of ``handtrack track``: exit 130, a valid poses.json of the
    frames done marked incomplete, an overlay that plays with as many frames."""
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "handtrack.cli",
            *map(str, _track_argv(seq, seq / "frames", out, "--jsonl"))]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as proc:
        for line in proc.stdout:
            frame = json.loads(line)["frame"]
            if frame == 10:  # mid-run: nothing half-written where the outputs go
                assert not (out / "poses.json").exists()
                assert not (out / "overlay.mp4").exists()
            if frame == 20:
                proc.send_signal(sig)
                break
        proc.stdout.read()
        err = proc.stderr.read()
        assert proc.wait(timeout=120) == 130, err
    assert "Traceback" not in err and "interrupted after" in err
    poses = read_poses(out / "poses.json")
    assert poses.incomplete
    assert 21 <= len(poses) < FRAMES  # frame 20 was out; the run stopped a frame or two on
    np.testing.assert_array_equal(poses.index, np.arange(len(poses)))
    assert json.loads((out / "poses.json").read_text())["incomplete"] is True
    assert _count_frames(out / "overlay.mp4") == len(poses)
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temp left


# ---------------------------------------------------------------------- broken frames
def test_a_corrupt_png_is_skipped_listed_and_counted(seq, tmp_path, cli, capsys):
    frames = tmp_path / "frames"
    shutil.copytree(seq / "frames", frames)
    victim = sorted(frames.glob("*.png"))[5]
    victim.write_bytes(victim.read_bytes()[:200])  # a PNG cut short: cv2.imread gives None
    capsys.readouterr()
    assert cli(_track_argv(seq, frames, tmp_path / "run", "--max-frames", "9")) == 0
    printed = capsys.readouterr().out
    assert "skipped frames: 1 that could not be decoded (5;" in printed
    poses = read_poses(tmp_path / "run" / "poses.json")
    assert list(poses.index) == [0, 1, 2, 3, 4, 6, 7, 8, 9]
    assert list(poses.skipped) == [5] and not poses.incomplete
    assert _count_frames(tmp_path / "run" / "overlay.mp4") == 9


def test_a_damaged_video_packet_is_skipped_and_later_frames_decode(seq, tmp_path, cli,
                                                                   capsys):
    """Frame 10's packet overwritten with noise: OpenCV's read fails on it and the next
    read gives frame 11 (not frame 10 again), so the indices after it stay right."""
    clip = _video(seq, tmp_path / "clip.mp4", 16)
    buf = bytearray(clip.read_bytes())
    at, size = _samples(bytes(buf))[10]
    buf[at:at + size] = np.random.default_rng(0).integers(0, 256, size, np.uint8).tobytes()
    (tmp_path / "bad.mp4").write_bytes(bytes(buf))
    src = open_frames(tmp_path / "bad.mp4")
    got = dict(src)
    assert sorted(got) == [i for i in range(16) if i != 10] and src.skipped == [10]
    assert src.ended_early is None
    good = dict(open_frames(clip))
    for i in (9, 12, 15):  # decoded as before the damage (12, 15: a key frame came since)
        assert np.abs(got[i].astype(float) - good[i]).mean() < 1.0
    capsys.readouterr()
    assert cli(_track_argv(seq, tmp_path / "bad.mp4", tmp_path / "run")) == 0
    assert "skipped frames: 1 that could not be decoded (10;" in capsys.readouterr().out
    poses = read_poses(tmp_path / "run" / "poses.json")
    assert 10 not in poses.index and list(poses.skipped) == [10] and len(poses) == 15


def test_a_truncated_video_gives_the_frames_before_the_cut(seq, tmp_path, cli, capsys):
    clip = _video(seq, tmp_path / "clip.mp4", 24)
    fast = tmp_path / "fast.mp4"
    fast.write_bytes(_faststart(clip.read_bytes()))
    assert _count_frames(fast) == 24  # the rewrite alone keeps every frame
    cut_at, _ = _samples(fast.read_bytes())[12]
    subprocess.run(["truncate", "-s", str(cut_at), str(fast)], check=True)  # before frame 12
    capsys.readouterr()
    assert cli(_track_argv(seq, fast, tmp_path / "run")) == 0
    printed = capsys.readouterr().out
    assert "ends after 12 of the 24 frames its header gives" in printed
    poses = read_poses(tmp_path / "run" / "poses.json")
    assert list(poses.index) == list(range(12)) and not len(poses.skipped)
    # an mp4 whose index is at its end (OpenCV's own) cannot be opened once cut: one line
    subprocess.run(["truncate", "-s", str(clip.stat().st_size // 2), str(clip)], check=True)
    cli.one_line_error(_track_argv(seq, clip, tmp_path / "run2"), "clip.mp4", "cannot open")


# ---------------------------------------------------------------------- outputs
def test_out_inside_the_input_folder_is_refused(seq, tmp_path, cli):
    frames = tmp_path / "frames"
    shutil.copytree(seq / "frames", frames)
    for out in (frames / "run", frames):
        cli.one_line_error(_track_argv(seq, frames, out), "--out", "inside the input folder")
    assert not (frames / "run").exists()


def test_a_failed_run_leaves_the_earlier_outputs_as_they_were(seq, tmp_path, cli):
    out = tmp_path / "run"
    assert cli(_track_argv(seq, seq / "frames", out, "--max-frames", "3", "--quiet")) == 0
    before = {n: (out / n).read_bytes() for n in ("poses.json", "overlay.mp4")}
    init = json.loads((seq / "init.json").read_text())
    init["keypoints2d"] = np.random.default_rng(0).uniform(10, 60, (21, 2)).tolist()
    (tmp_path / "bad_init.json").write_text(json.dumps(init))
    argv = ["track", seq / "frames", "--strategy", "image", "--camera", seq / "camera.json",
            "--init", tmp_path / "bad_init.json", "--out", out, "--force"]
    cli.one_line_error(argv, "bad_init.json")
    assert {n: (out / n).read_bytes() for n in before} == before
    assert sorted(p.name for p in out.iterdir()) == ["overlay.mp4", "poses.json", "run.json"]


def test_no_overlay_writes_poses_alone(seq, tmp_path, cli, capsys):
    out = tmp_path / "run"
    capsys.readouterr()
    assert cli(_track_argv(seq, seq / "frames", out, "--max-frames", "3", "--no-overlay")) == 0
    printed = capsys.readouterr().out
    assert "overlay:" not in printed and "output 0.0" in printed
    assert sorted(p.name for p in out.iterdir()) == ["poses.json", "run.json"]


def test_incomplete_and_skipped_round_trip_and_are_checked(tmp_path):
    rng = np.random.default_rng(0)
    base = PoseSequence(np.array([0, 1, 3]), rng.normal(size=(3, 26)),
                        rng.normal(size=(3, 21, 3)), rng.normal(size=(3, 21, 2)), "right",
                        np.ones((16, 3)), np.tile([-1.0, 1.0], (26, 1)))
    data = json.loads(write_poses(tmp_path / "a.json", base).read_text())
    assert "incomplete" not in data and "skipped" not in data  # earlier files unchanged
    run = PoseSequence(**{**base.__dict__, "incomplete": True, "skipped": np.array([2])})
    back = read_poses(write_poses(tmp_path / "b.json", run))
    assert back.incomplete and list(back.skipped) == [2]
    for bad, what in ((1, "incomplete"), ("[2, 2]", "increasing"), ("[1]", "frames holds")):
        key = "incomplete" if what == "incomplete" else "skipped"
        d = dict(data, **{key: json.loads(str(bad)) if key == "skipped" else bad})
        with pytest.raises(InputError, match=what):
            PoseSequence.from_dict(d, "p.json")


def test_the_jsonl_sink_and_a_live_stream_read_once(seq, tmp_path):
    """``--device`` reads a video as a camera: once, frame 0 included."""
    from handtrack.io import open_device

    clip = _video(seq, tmp_path / "clip.mp4", 5)
    src = open_device(str(clip))
    assert src.kind == "device" and [i for i, _ in src] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="read once"):
        list(src)
    with pytest.raises(InputError, match="device 97"):
        open_device(97)


def test_interrupting_from_python_writes_and_raises(seq, tmp_path):
    """A KeyboardInterrupt inside a run (a library user's Ctrl-C): the frames done are
    written, marked incomplete, the overlay closed, and the interrupt raised."""
    from _runs import track_frames
    from handtrack.io import read_camera, read_init
    from handtrack.tracking import TrackerConfig

    class Interrupt:
        def __init__(self, model, camera, *, fps):
            self.n = 0

        def write(self, image, result):
            self.n += 1
            if self.n == 4:
                raise KeyboardInterrupt

        def close(self, ok):
            assert ok

    with pytest.raises(KeyboardInterrupt):
        track_frames(seq / "frames", read_camera(seq / "camera.json"),
                     read_init(seq / "init.json"), TrackerConfig.for_strategy("image"),
                       out=tmp_path, sinks=[Interrupt], max_frames=12)
    poses = read_poses(tmp_path / "poses.json")
    assert poses.incomplete and 4 <= len(poses) < 12
    assert _count_frames(tmp_path / "overlay.mp4") == len(poses)
    assert sorted(os.listdir(tmp_path)) == ["overlay.mp4", "poses.json", "run.json"]  # no temp
