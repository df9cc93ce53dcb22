"""``handtrack batch``: its inputs, the index, resuming, and faults on a local Dask cluster.

The sequences are tiny (160x120, 6 frames, ``--detector off`` from their init.json) so
that the cluster runs stay a few seconds each; what is asserted is what a user relies
on: the same poses.json as ``handtrack track``, every input in the index, and a batch
that ends complete, with a clean run's outputs, after a worker or the batch was killed.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from handtrack.batch import MARKER, PARTIAL, expand_inputs, read_marker
from handtrack.bench.machine import single_thread
from handtrack.cli import main
from handtrack.io import read_poses

TI1K = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ti1k"
SEQS = {"a": ("rotate-flex", 0), "b": ("grasp", 1), "c": ("count", 2), "d": ("flex-occlude", 3)}
TRACK = ["--strategy", "image"]
#: Generous: the cluster's start and the workers' imports on a loaded 2-core machine.
DEADLINE_S = 240.0

distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")


@pytest.fixture(scope="module")
def seqs(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch_seqs")
    for name, (scenario, seed) in SEQS.items():
        argv = ["synth", scenario, root / name, "--frames", "6", "--size", "160x120",
                "--seed", str(seed), "--quiet"]
        assert main([str(a) for a in argv]) == 0
    (root / "corrupt.mp4").write_bytes(b"not a video at all")
    return root


@pytest.fixture(scope="module")
def clean(seqs, tmp_path_factory):
    """An uninterrupted batch of every sequence, in this process: the reference outputs."""
    out = tmp_path_factory.mktemp("batch_clean") / "out"
    argv = ["batch", *[seqs / n for n in SEQS], seqs / "corrupt.mp4", seqs / "missing.mp4",
            "--out", out, "--workers", "0", "--quiet", *TRACK]
    assert main([str(a) for a in argv]) == 1  # two inputs failed
    return out


def _index(out):
    return {r["name"]: r for r in json.loads((out / "index.json").read_text())["inputs"]}


def _same_outputs(out, clean, names):
    for n in names:
        assert (out / n / "poses.json").read_bytes() == (clean / n / "poses.json").read_bytes(), n


def _console():
    return str(Path(sys.executable).with_name("handtrack"))


def _wait_for(condition, what):
    """Poll the file system for ``condition()`` (what the batch writes) up to the deadline."""
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _group_gone(pgid):
    """Wait until no process of the batch's session is left (its workers included)."""
    def gone():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        return False
    _wait_for(gone, "the batch's processes to end")


def _running(out):
    """``(partial folder, its .running.json)`` of a task running now, if any."""
    for path in sorted((out / PARTIAL).glob("*/.running.json")):
        try:
            return path.parent, json.loads(path.read_text())
        except (OSError, ValueError):  # being written, or the task just ended
            continue
    return None


def _batch(out, names, seqs, *extra):
    return [_console(), "batch", *[str(seqs / n) for n in names], "--out", str(out),
            "--quiet", *TRACK, *extra]


# --- the same results --------------------------------------------------------------------


def test_poses_are_handtrack_tracks_byte_for_byte(seqs, clean, tmp_path):
    """A batch's poses.json is the one ``handtrack track`` writes (on one thread)."""
    seq = seqs / "b"
    with single_thread():
        assert main(["track", str(seq / "frames"), "--init", str(seq / "init.json"),
                     "--camera", str(seq / "camera.json"), "--out", str(tmp_path / "t"),
                     "--quiet", *TRACK]) == 0
    assert (tmp_path / "t" / "poses.json").read_bytes() == (clean / "b" / "poses.json").read_bytes()


@pytest.mark.skipif(not TI1K.is_dir(), reason="../shared/data/ti1k is absent (a fresh clone)")
def test_ti1k_default_detector_mode_matches_track(tmp_path):
    """The default mode (the built-in detector, no init file) on a real clip, 3 frames."""
    video = TI1K / "rotation" / "1.mp4"
    assert main(["batch", str(video), "--out", str(tmp_path / "b"), "--workers", "0",
                 "--max-frames", "3", "--quiet"]) == 0
    with single_thread():
        assert main(["track", str(video), "--out", str(tmp_path / "t"), "--max-frames", "3",
                     "--quiet"]) == 0
    got = (tmp_path / "b" / "1" / "poses.json").read_bytes()
    assert got == (tmp_path / "t" / "poses.json").read_bytes()
    assert _index(tmp_path / "b")["1"]["frames"] == 3


# --- the index ---------------------------------------------------------------------------


def test_index_lists_every_input_with_its_outcome(seqs, clean):
    rows = _index(clean)
    assert list(rows) == [*SEQS, "corrupt", "missing"]  # the inputs' order
    for n in SEQS:
        r = rows[n]
        poses = read_poses(clean / n / "poses.json")
        assert r["status"] == "done" and r["reason"] == ""
        assert r["frames"] == len(poses) == 6
        assert r["lost"] == int(poses.lost.sum())
        assert r["outputs"] == [f"{n}/overlay.mp4", f"{n}/poses.json", f"{n}/run.json"]
        assert all((clean / o).is_file() for o in r["outputs"])
        assert r["wall_s"] > 0 and r["fps"] > 0 and r["attempt"] == 1
        assert 50 < r["rss_peak_mb"] < 4000  # a process's memory, MB: bounded, not zero
        assert read_marker(clean / n)["options_hash"]
    assert rows["corrupt"]["status"] == "failed"
    assert "corrupt.mp4: cannot open as a video" in rows["corrupt"]["reason"]
    assert rows["missing"]["status"] == "failed"
    assert "missing.mp4: no such file or folder" in rows["missing"]["reason"]
    assert not (clean / "corrupt").exists() and not (clean / PARTIAL).exists()
    with open(clean / "index.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [t["name"] for t in table] == list(rows)
    assert [t["status"] for t in table] == [r["status"] for r in rows.values()]
    assert table[0]["outputs"] == "a/overlay.mp4;a/poses.json;a/run.json"


# --- resuming ----------------------------------------------------------------------------


def test_resume_skips_done_redoes_half_written_and_force_redoes_all(seqs, clean, tmp_path):
    out = tmp_path / "out"
    argv = ["batch", str(seqs / "a"), str(seqs / "c"), "--out", str(out), "--workers", "0",
            "--quiet", *TRACK]
    assert main(argv) == 0
    a_time = (out / "a" / "poses.json").stat().st_mtime_ns
    (out / "c" / MARKER).unlink()  # c half-written: no marker
    (out / PARTIAL / "a.0123456789ab").mkdir(parents=True)  # a killed run's partial folder
    assert main(argv) == 0
    rows = _index(out)
    assert rows["a"]["status"] == "skipped" and "done earlier" in rows["a"]["reason"]
    assert rows["a"]["frames"] == 6  # from the marker
    assert (out / "a" / "poses.json").stat().st_mtime_ns == a_time  # untouched
    assert rows["c"]["status"] == "done" and read_marker(out / "c") is not None
    assert not (out / PARTIAL).exists()
    _same_outputs(out, clean, ["a", "c"])
    assert main([*argv, "--smooth", "0"]) == 0  # other options: not redone without --force
    rows = _index(out)
    assert {r["status"] for r in rows.values()} == {"skipped"}
    assert "other options; --force redoes it" in rows["a"]["reason"]
    assert main([*argv, "--force"]) == 0
    assert {r["status"] for r in _index(out).values()} == {"done"}
    assert (out / "a" / "poses.json").stat().st_mtime_ns != a_time
    _same_outputs(out, clean, ["a", "c"])


# --- faults on a local cluster of 2 workers ----------------------------------------------


def test_a_killed_worker_is_retried_and_the_batch_ends_complete(seqs, clean, tmp_path):
    out = tmp_path / "out"
    names = list(SEQS)
    proc = subprocess.Popen(_batch(out, names, seqs, "--workers", "2"), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        folder, info = _wait_for(lambda: _running(out), "a task to start")
        os.kill(info["pid"], signal.SIGKILL)  # the worker process, in mid-video
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode == 0, err
        _group_gone(proc.pid)  # the cluster closed: no worker left behind
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    rows = _index(out)
    assert {r["status"] for r in rows.values()} == {"done"}
    assert max(r["attempt"] for r in rows.values()) == 2  # the killed task ran again
    assert all(r["worker"] != f"{info['host']}:{info['pid']}" or r["attempt"] == 1
               for r in rows.values())
    assert "2 workers" in json.loads((out / "index.json").read_text())["engine"]
    _same_outputs(out, clean, names)


def test_a_killed_batch_started_again_ends_as_a_clean_run(seqs, clean, tmp_path):
    out = tmp_path / "out"
    names = list(SEQS)
    proc = subprocess.Popen(_batch(out, names, seqs, "--workers", "2"), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: list(out.glob(f"*/{MARKER}")) and _running(out),
                  "one input done and another running")
        os.kill(proc.pid, signal.SIGKILL)  # the batch itself: its scheduler goes with it
        proc.wait(timeout=DEADLINE_S)
        _group_gone(proc.pid)  # the workers follow their nanny's parent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    # nothing looks complete that is not: every DIR/<name>/ has its marker
    left = [p for p in out.iterdir() if p.is_dir() and p.name != PARTIAL]
    assert left and all(read_marker(p) is not None for p in left)
    assert (out / PARTIAL).is_dir()  # the killed tasks' partial folders
    done_before = {p.name for p in left}
    again = subprocess.run(_batch(out, names, seqs, "--workers", "2"), capture_output=True,
                           text=True, timeout=DEADLINE_S, start_new_session=True)
    assert again.returncode == 0, again.stderr
    rows = _index(out)
    assert {n for n, r in rows.items() if r["status"] == "skipped"} == done_before
    assert {n for n, r in rows.items() if r["status"] == "done"} == set(names) - done_before
    assert not (out / PARTIAL).exists()
    _same_outputs(out, clean, names)


# --- inputs and bad input ----------------------------------------------------------------


def test_inputs_globs_lists_sidecars_and_unique_names(tmp_path):
    for kind in ("rotation", "scale"):
        (tmp_path / kind).mkdir()
        for n in (1, 2):
            (tmp_path / kind / f"{n}.mp4").write_bytes(b"")
    (tmp_path / "rotation" / "1.init.json").write_text("{}")
    frames = tmp_path / "seq" / "frames"
    frames.mkdir(parents=True)
    (frames / "000000.png").write_bytes(b"")
    (tmp_path / "seq" / "init.json").write_text("{}")
    (tmp_path / "seq" / "camera.json").write_text("{}")
    listing = tmp_path / "inputs.txt"
    listing.write_text("# the scale clips\nscale/*.mp4\n\nseq  # a synth sequence\n")
    (tmp_path / "copy").mkdir()
    (tmp_path / "copy" / "1.mp4").symlink_to(tmp_path / "rotation" / "1.mp4")
    items = expand_inputs([str(tmp_path / "rotation" / "*.mp4"), str(listing),
                           str(tmp_path / "scale" / ".." / "rotation" / "1.mp4"),  # again: once
                           str(tmp_path / "copy" / "1.mp4")])  # a link: an input of its own
    assert [i.name for i in items] == ["rotation_1", "rotation_2", "scale_1", "scale_2", "seq",
                                       "copy_1"]
    assert items[0].files == {"init": tmp_path / "rotation" / "1.init.json"}
    assert items[1].files == {}
    assert items[4].path == frames
    assert items[4].files == {"init": tmp_path / "seq" / "init.json",
                              "camera": tmp_path / "seq" / "camera.json"}
    again = expand_inputs([str(tmp_path / "rotation" / "*.mp4"), str(listing),
                           str(tmp_path / "copy" / "1.mp4")])
    assert [i.name for i in again] == [i.name for i in items]  # deterministic


def test_bad_options_are_one_line_errors(cli, tmp_path):
    (tmp_path / "file").write_text("x")
    cli.one_line_error(["batch", "x.mp4", "--out", tmp_path / "o", "--init", "i.json"],
                       "--init", "per input")
    cli.one_line_error(["batch", "x.mp4", "--out", tmp_path / "file", "--workers", "0"],
                       "file", "not a folder")
    cli.one_line_error(["batch", str(tmp_path / "none*.mp4"), "--out", tmp_path / "o"],
                       "none*.mp4", "no file or folder matches")
    cli.one_line_error(["batch", "x.mp4"], "--out")


def test_without_dask_it_runs_in_this_process_and_says_so(seqs, clean, tmp_path, monkeypatch,
                                                          capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    assert main(["batch", str(seqs / "d"), "--out", str(tmp_path / "o"), "--quiet",
                 *TRACK]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "one after another in this process" in err
    assert "in this process" in json.loads((tmp_path / "o" / "index.json").read_text())["engine"]
    _same_outputs(tmp_path / "o", clean, ["d"])


def test_the_batch_leaves_its_inputs_alone(seqs, clean):
    """The reference run wrote nothing beside the inputs (no stray outputs in seqs/)."""
    assert sorted(p.name for p in seqs.iterdir()) == sorted([*SEQS, "corrupt.mp4"])


def test_an_unreachable_cluster_is_a_one_line_error(seqs, cli, tmp_path):
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        cli.one_line_error(["batch", seqs / "a", "--out", tmp_path / "o", "--cluster",
                            "tcp://127.0.0.1:9", *TRACK], "--cluster", "no Dask scheduler")


def test_the_progress_bar_counts_videos_and_frames(monkeypatch):
    import io

    from handtrack.batch import VideoResult
    from handtrack.batch.run import _progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    update, close = _progress(2, quiet=False)
    update(VideoResult("a", "a.mp4", "done", frames=50))
    close()
    shown = err.getvalue()
    assert "1/2" in shown and "50 frames" in shown and "frames/s" in shown
    assert _progress(2, quiet=True)[0](VideoResult("b", "b.mp4", "done")) is None


def test_cluster_address_runs_the_tasks_on_that_cluster(seqs, clean, tmp_path):
    """``--cluster tcp://...``: the tasks run on the given scheduler's workers."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        (pid,) = client.run(os.getpid).values()  # the one worker process
        proc = subprocess.run(_batch(tmp_path / "o", ["a"], seqs, "--cluster",
                                     cluster.scheduler_address),
                              capture_output=True, text=True, timeout=DEADLINE_S)
        assert proc.returncode == 0, proc.stderr
    (row,) = _index(tmp_path / "o").values()
    assert row["status"] == "done" and row["worker"].endswith(f":{pid}")  # that cluster's
    assert f"cluster at {cluster.scheduler_address}" in json.loads(
        (tmp_path / "o" / "index.json").read_text())["engine"]
    _same_outputs(tmp_path / "o", clean, ["a"])
