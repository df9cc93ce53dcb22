"""``handtrack bench --speed`` on a tiny case: its table and JSON, never its timings.

Speed is what the benchmark command prints; these tests check only that the figures are
there, read from the records the child processes write (``run.json``, ``detect --record``,
``mediapipe_run.py --record``), and the ratios' arithmetic on known numbers. MediaPipe's
side is a fake interpreter here (a script that writes a record); the real one, where
``/opt/mpvenv`` has it, is asked only for its versions and one tiny run.
"""

import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from handtrack.bench.speed import (
    MEDIAPIPE_SCRIPT,
    MediaPipeSide,
    SpeedRun,
    _mediapipe,
    _row,
    _sum_rows,
    _Where,
    pingpong_folder,
    run_command,
)
from handtrack.bench.speed_report import plot_speed, speed_markdown
from handtrack.cli import main

MP_PYTHON = Path("/opt/mpvenv/bin/python")
needs_mpvenv = pytest.mark.skipif(not MP_PYTHON.exists(),
                                  reason="/opt/mpvenv (MediaPipe 0.10.21's interpreter) is absent")

#: A stand-in for MediaPipe's interpreter: answers mediapipe_run.py --check, and for a run
#: writes a record with the frames of the source folder and wall 0.2 s per max_num_hands.
FAKE_MEDIAPIPE = """#!{python}
import json, sys
from pathlib import Path
args = sys.argv[2:]  # after the script's path
record = args[args.index("--record") + 1]
if "--check" in args:
    out = {{"format": "handtrack/mediapipe-check/1", "mediapipe": "0.0-fake", "numpy": "1.26",
           "opencv": "4.11", "python": "3.11"}}
else:
    hands = int(args[args.index("--hands") + 1])
    frames = len(list(Path(args[0]).glob("*.png")))
    out = {{"format": "handtrack/mediapipe-run/1", "mediapipe": "0.0-fake", "hands": hands,
           "frames": frames, "with_hand": frames - 1, "startup_s": 1.25,
           "wall_s": 0.2 * hands, "cpu_s": 0.1 * hands, "fps": None}}
Path(record).write_text(json.dumps(out))
print(json.dumps(out))
"""


def _fake_mediapipe(folder: Path) -> Path:
    path = folder / "fake-python"
    path.write_text(FAKE_MEDIAPIPE.format(python=sys.executable))
    path.chmod(0o755)
    return path


def test_speed_bench_tables_the_stages_of_the_whole_command(tmp_path, capsys):
    out = tmp_path / "speed"
    fake = _fake_mediapipe(tmp_path)
    argv = ["bench", "--speed", "--speed-parts", "clicks", "--scenarios", "random",
            "--size", "160x120", "--frames", "5", "--no-real", "--no-plots", "--out", str(out),
            "--against-mediapipe", str(fake), "--mediapipe-hands", "1,2"]
    assert main(argv) == 0
    data = json.loads((out / "speed.json").read_text())
    assert data["detector_skipped"] == "--no-real" and len(data["load_start"]) == 3
    rows = data["clicks"]
    assert [(r["input"], r["overlay"]) for r in rows] == [("random", True), ("random", False)]
    for r in rows:
        assert r["returncode"] == 0 and r["frames"] == 5
        assert {"cues", "render", "solve", "io"} <= set(r["stage_ms"])
        assert r["thread_fps"] > 0 and r["startup_s"] > 0 and r["peak_rss_mb"] > 0
        assert r["runs"]["track"]["argv"][1] == "track" and r["cores"] == "1 (core 0)"
    assert rows[0]["overlay_ms"] is not None and rows[1]["overlay_ms"] is None
    # the figures are the run's own record, kept beside the timings
    record = rows[0]["runs"]["track"]["record"]
    assert record["format"] == "handtrack/run/1" and record["frames"] == 5
    assert rows[0]["stage_ms"] == record["stage_ms"] and rows[0]["error"] is None
    # MediaPipe's (fake) record beside each row: 5 frames, 4 after the first in 0.2 s a hand
    assert data["mediapipe"]["versions"]["mediapipe"] == "0.0-fake"
    for r in rows:
        assert [c["hands"] for c in r["mediapipe"]] == [1, 2]
        one, two = r["mediapipe"]
        assert one["error"] is None and one["frames"] == 5 and one["with_hand"] == 4
        assert math.isclose(one["fps"], 20.0) and math.isclose(two["fps"], 10.0)
        # no ratio where the load made the start-up run outlast the 5 frames (no fps: null
        # or NaN in the JSON), else handtrack's fps over MediaPipe's
        fps = r["whole_fps"]
        if fps is None or not math.isfinite(fps):
            assert one["ratio"] is None or not math.isfinite(one["ratio"])
        else:
            assert one["ratio"] == pytest.approx(fps / 20.0)
        assert r["runs"]["mediapipe"][0]["argv"][1] == str(MEDIAPIPE_SCRIPT)
        assert r["runs"]["mediapipe"][0]["cores"] == r["cores"]  # the same core
    md = (out / "speed.md").read_text()
    for text in ("Whole command", "cues ms", "detector alone fps", "Load average",
                 "Beside MediaPipe Hands 0.0-fake", "MediaPipe fps", "fps / MediaPipe",
                 "handtrack / MediaPipe (fps)", "2 (handtrack: 1)"):
        assert text in md
    assert "No MediaPipe Hands run" not in md
    assert "cues ms" in capsys.readouterr().out  # the table is printed too


def test_a_row_takes_its_figures_from_the_records():
    track = {"format": "handtrack/run/1", "frames": 11, "fps": 8.0,
             "stage_ms": {"cues": 35.0, "solve": 17.8}, "sink_ms": {"overlay": 7.5}}
    detect = {"format": "handtrack/detect-run/1", "frames": 11, "ms_per_frame": 40.0}
    run = SpeedRun(["handtrack", "track", "x"], "1 (core 0)", 2.5, 2.0, 300.0, 0, track)
    start = SpeedRun(["handtrack", "track", "x"], "1 (core 0)", 1.5, 1.0, 290.0, 0, track)
    det = SpeedRun(["handtrack", "detect", "x"], "1 (core 0)", 1.0, 1.0, 200.0, 0, detect)
    row = _row("clicks", "x", 99, run, start, det)
    assert row["frames"] == 11 and row["thread_fps"] == 8.0 and row["overlay_ms"] == 7.5
    assert row["stage_ms"] == {"cues": 35.0, "solve": 17.8}
    # the whole command: (2.5 s - 1.5 s of start-up) over the 10 frames after the first
    assert math.isclose(row["whole_ms"], 100.0)
    assert math.isclose(row["detector_fps"], 25.0) and math.isclose(row["ratio"], 0.4)
    # without a record (a failed run): the input's length, no figures from inside
    failed = SpeedRun(["handtrack", "track", "x", "--no-overlay"], "all", 1.0, 1.0, 1.0, 2,
                      error="handtrack track: error: x: no such file")
    row = _row("clicks", "x", 99, failed, None, None)
    assert row["frames"] == 99 and row["stage_ms"] == {} and math.isnan(row["thread_fps"])
    assert row["error"].endswith("no such file") and not row["overlay"]


def test_run_command_reads_the_record_the_process_wrote(tmp_path):
    record = tmp_path / "run.json"
    write = ("import json; json.dump({'format': 'handtrack/run/1', 'frames': 3}, "
             f"open({str(record)!r}, 'w'))")
    got = run_command([sys.executable, "-c", write], record=record, pinned=False)
    assert got.returncode == 0 and got.error is None and got.record["frames"] == 3
    assert got.wall_s > 0 and got.peak_rss_mb > 0 and len(got.load) == 3
    # a failed run: the earlier run's record is gone, the error is what it printed last
    fail = "import sys; print('starting'); sys.exit('bad input')"
    got = run_command([sys.executable, "-c", fail], record=record, pinned=False)
    assert got.returncode == 1 and got.record is None and got.error == "bad input"
    assert not record.exists()
    # a run that exits 0 without its record gives no figures, and says why
    got = run_command([sys.executable, "-c", "pass"], record=record, pinned=False)
    assert got.record is None and "no such file" in got.error


def test_pingpong_folder_links_frames_forwards_and_backwards(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for i in range(3):
        (src / f"{i:06d}.png").write_bytes(bytes([i]))
    out = pingpong_folder(src, 7, tmp_path / "long")
    got = [p.read_bytes()[0] for p in sorted(out.glob("*.png"))]
    assert got == [0, 1, 2, 1, 0, 1, 2]


def test_bad_speed_options_are_one_line_errors(tmp_path, cli):
    out = tmp_path / "s"
    cli.one_line_error(["bench", "--speed", "--speed-frames", "1", "--out", out], "--speed-frames")
    cli.one_line_error(["bench", "--speed", "--speed-parts", "warp", "--out", out], "warp")
    cli.one_line_error(["bench", "--speed", "--scenarios", "juggle", "--out", out], "juggle")
    cli.one_line_error(["bench", "--speed", "--speed-core", "999", "--out", out], "--speed-core")


def test_against_mediapipe_is_checked_before_any_run(tmp_path, cli):
    out = tmp_path / "s"
    base = ["bench", "--speed", "--speed-parts", "clicks", "--out", out]
    cli.one_line_error([*base, "--against-mediapipe", tmp_path / "nope" / "python"],
                       "--against-mediapipe", "no such file")
    silent = tmp_path / "silent"
    silent.write_text("#!/bin/sh\nexit 0\n")
    silent.chmod(0o755)
    cli.one_line_error([*base, "--against-mediapipe", silent], "--against-mediapipe",
                       "no answer to mediapipe_run.py --check")
    cli.one_line_error([*base, "--mediapipe-hands", "2"], "--mediapipe-hands",
                       "--against-mediapipe")
    fake = _fake_mediapipe(tmp_path)
    cli.one_line_error([*base, "--against-mediapipe", fake, "--mediapipe-hands", "0"],
                       "--mediapipe-hands")
    cli.one_line_error(["bench", "--speed", "--speed-parts", "sizes", "--out", out,
                        "--against-mediapipe", fake], "--against-mediapipe", "--speed-parts")
    assert not out.exists()  # nothing made, nothing run


@pytest.mark.skipif(importlib.util.find_spec("mediapipe") is not None,
                    reason="this interpreter has mediapipe")
def test_an_interpreter_without_mediapipe_is_a_one_line_error(tmp_path, cli):
    err = cli.one_line_error(["bench", "--speed", "--out", tmp_path / "s",
                              "--against-mediapipe", sys.executable],
                             "--against-mediapipe", sys.executable, "no mediapipe")
    assert "ModuleNotFoundError" in err


def _track_run(frames: int, wall: float) -> SpeedRun:
    record = {"format": "handtrack/run/1", "frames": frames, "fps": 8.0, "stage_ms": {}}
    return SpeedRun(["handtrack", "track", "x"], "1 (core 0)", wall, wall, 300.0, 0, record)


def _mediapipe_run(frames: int, wall: float, hands: int = 1) -> SpeedRun:
    record = {"format": "handtrack/mediapipe-run/1", "hands": hands, "frames": frames,
              "with_hand": frames, "startup_s": 1.0, "wall_s": wall, "cpu_s": wall / 2}
    return SpeedRun(["python", "mediapipe_run.py"], "1 (core 0)", wall + 1, wall, 100.0, 0,
                    record, load=(1.0, 1.0, 1.0), load_after=(2.0, 2.0, 2.0))


def test_the_ratio_is_the_whole_commands_fps_over_mediapipes():
    start = SpeedRun(["handtrack", "track", "x"], "1 (core 0)", 1.5, 1.0, 290.0, 0)
    # handtrack: (2.5 s - 1.5 s of start-up) over the 10 frames after the first: 10 fps
    row = _row("detector", "a", 11, _track_run(11, 2.5), start, None,
               beside={1: _mediapipe_run(11, 0.4), 2: _mediapipe_run(11, 0.8, 2)})
    one, two = row["mediapipe"]
    # MediaPipe: the 10 frames after its first in 0.4 s, 25 fps; 0.8 s with two hands
    assert math.isclose(row["whole_fps"], 10.0) and math.isclose(one["fps"], 25.0)
    assert math.isclose(one["ratio"], 0.4) and math.isclose(two["ratio"], 0.8)
    assert math.isclose(one["cpu_ms"], 20.0) and one["startup_s"] == 1.0
    assert one["load"] == (1.0, 1.0, 1.0) and one["error"] is None
    # a second clip: 20 frames after the first in 1.0 s (50 ms), MediaPipe's in 0.5 s
    other = _row("detector", "b", 21, _track_run(21, 2.5), start, None,
                 beside={1: _mediapipe_run(21, 0.5), 2: _mediapipe_run(21, 1.0, 2)})
    pooled = _sum_rows("detector", [row, other])
    # pooled, frames and seconds add: handtrack 2 s for 30 frames (15 fps), MediaPipe
    # 0.9 s (33.3 fps): 0.45; the ratio of the pooled rates, not a mean of the two ratios
    assert math.isclose(pooled["whole_fps"], 15.0)
    one = pooled["mediapipe"][0]
    assert one["frames"] == 32 and math.isclose(one["fps"], 30 / 0.9)
    assert math.isclose(one["ratio"], 0.45) and one["load_after"] == (2.0, 2.0, 2.0)
    assert math.isclose(pooled["mediapipe"][1]["ratio"], 0.9)


def test_mediapipe_on_other_frames_or_failed_gives_no_ratio():
    start = SpeedRun(["handtrack", "track", "x"], "1 (core 0)", 1.5, 1.0, 290.0, 0)
    failed = SpeedRun(["python", "mediapipe_run.py"], "1 (core 0)", 1.0, 1.0, 1.0, 2,
                      error="x.mp4: no frames read")
    row = _row("detector", "a", 11, _track_run(11, 2.5), start, None,
               beside={1: _mediapipe_run(10, 0.4), 2: failed})
    short, bad = row["mediapipe"]
    assert short["error"] == "MediaPipe read 10 frames, handtrack 11"
    assert math.isnan(short["fps"]) and math.isnan(short["ratio"])
    assert bad["error"] == "x.mp4: no frames read" and math.isnan(bad["ratio"])
    good = _row("detector", "b", 11, _track_run(11, 2.5), start, None,
                beside={1: _mediapipe_run(11, 0.4), 2: _mediapipe_run(11, 0.4, 2)})
    pooled = _sum_rows("detector", [row, good])["mediapipe"][0]
    assert math.isnan(pooled["ratio"]) and pooled["error"].startswith("MediaPipe read 10")


def test_a_mediapipe_run_is_read_from_its_record(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(4):
        (folder / f"{i:06d}.png").write_bytes(b"")
    side = MediaPipeSide.from_python(_fake_mediapipe(tmp_path), (1, 2))
    assert side.versions["mediapipe"] == "0.0-fake" and os.path.isabs(side.python)
    runs = _mediapipe(_Where(("handtrack",), tmp_path, 0, side), folder, "clip", pinned=False)
    assert list(runs) == [1, 2]
    assert runs[2].record["hands"] == 2 and runs[2].record["frames"] == 4
    assert runs[1].error is None and runs[1].argv[-2:] == ["--record",
                                                           str(tmp_path / "clip.mediapipe-1.json")]
    assert _mediapipe(_Where(("handtrack",), tmp_path, 0), folder, "clip") == {}


def test_without_mediapipe_the_table_says_so_in_one_line(tmp_path):
    start = SpeedRun(["handtrack", "track", "x"], "1 (core 0)", 1.5, 1.0, 290.0, 0)
    row = _row("clicks", "random", 11, _track_run(11, 2.5), start, None)
    result = {"clicks": [row], "detector": [], "detector_clips": [], "sizes": [],
              "lengths": [], "load_start": (1.0, 1.0, 1.0), "load_end": (1.0, 1.0, 1.0),
              "mediapipe": None}
    md = speed_markdown(result)
    assert sum("No MediaPipe Hands run is in this table" in ln for ln in md.splitlines()) == 1
    assert "MediaPipe fps" not in md and "Beside MediaPipe" not in md
    # with one: its columns, its table, and a panel in the plot
    row = _row("clicks", "random", 11, _track_run(11, 2.5), start, None,
               beside={1: _mediapipe_run(11, 0.4)})
    result |= {"clicks": [row], "mediapipe": {"python": "/x/python", "hands": (1,), "versions": {
        "mediapipe": "0.10.21", "numpy": "1.26.4", "opencv": "4.11.0", "python": "3.11.7"}}}
    md = speed_markdown(result)
    assert "Beside MediaPipe Hands 0.10.21" in md and "| 0.40 " in md
    assert plot_speed(result, tmp_path / "speed.png").stat().st_size > 0


@needs_mpvenv
def test_the_real_mediapipe_interpreter_answers_and_runs(tmp_path):
    side = MediaPipeSide.from_python(MP_PYTHON)
    assert side.versions["mediapipe"] == "0.10.21"
    assert int(side.versions["numpy"].split(".")[0]) < 2
    folder = tmp_path / "frames"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(folder / f"{i:06d}.png"), rng.integers(0, 255, (96, 128, 3), np.uint8))
    run = _mediapipe(_Where(("handtrack",), tmp_path, 0, side), folder, "noise", pinned=False)[1]
    assert run.error is None, run.output_tail
    rec = run.record
    assert rec["format"] == "handtrack/mediapipe-run/1" and rec["frames"] == 3
    assert rec["with_hand"] == 0 and rec["hands"] == 1  # noise: no hand
    assert rec["startup_s"] > 0 and rec["wall_s"] > 0 and rec["fps"] > 0
