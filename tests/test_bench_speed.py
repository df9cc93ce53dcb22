"""``handtrack bench --speed`` on a tiny case: its table and JSON, never its timings.

Speed is what the benchmark command prints; these tests check only that the figures are
there, read from the records the child processes write (``run.json``, ``detect --record``).
"""

import json
import math
import sys

from handtrack.bench.speed import SpeedRun, _row, pingpong_folder, run_command
from handtrack.cli import main


def test_speed_bench_tables_the_stages_of_the_whole_command(tmp_path, capsys):
    out = tmp_path / "speed"
    argv = ["bench", "--speed", "--speed-parts", "clicks", "--scenarios", "random",
            "--size", "160x120", "--frames", "5", "--no-real", "--no-plots", "--out", str(out)]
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
    md = (out / "speed.md").read_text()
    for text in ("Whole command", "cues ms", "detector alone fps", "Load average",
                 "No MediaPipe Hands run is in this bench"):
        assert text in md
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
