"""``handtrack bench --speed`` on a tiny case: its table and JSON, never its timings.

Speed is what the benchmark command prints; these tests check only that the figures are
there, parsed from the child processes' own summaries.
"""

import json

from handtrack.bench.speed import parse_summary, pingpong_folder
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
    md = (out / "speed.md").read_text()
    for text in ("Whole command", "cues ms", "detector alone fps", "Load average", "26 fps"):
        assert text in md
    assert "cues ms" in capsys.readouterr().out  # the table is printed too


def test_summary_lines_are_parsed():
    text = ("tracked 12 frames of x (right hand, from frame 0)\n"
            "speed: 8.0 fps after the initial fit (ms per frame on the tracking thread: "
            "cues 35.0, render 29.4, solve 17.8, refine 4.6, output 0.9, io 37.7)\n"
            "overlay: drawn and encoded in its own thread, 7.5 ms of CPU a frame\n")
    got = parse_summary(text)
    assert got["tracked"] == 12 and got["thread_fps"] == 8.0 and got["overlay_ms"] == 7.5
    assert got["stage_ms"] == {"cues": 35.0, "render": 29.4, "solve": 17.8, "refine": 4.6,
                               "output": 0.9, "io": 37.7}
    one = parse_summary("speed: nan fps after the initial fit (ms per frame on the tracking "
                        "thread: )\n")
    assert one["stage_ms"] == {} and one["tracked"] == 0
    det = parse_summary("wrote k.json: a right hand in 5 of 5 frames (palm detector run on 1), "
                        "41.5 ms a frame\n")
    assert det["detect_ms"] == 41.5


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
