"""One video of a batch: the library's run of ``handtrack track``, into a folder renamed in whole.

:func:`run_video` is what a worker runs. It tracks into ``DIR/.partial/<name>.<id>/``,
writes the completion marker ``.done.json`` last, and then swaps that folder in as
``DIR/<name>/``: a run killed at any moment leaves no ``DIR/<name>/`` without its marker,
only a partial folder that the next run removes. The tracking itself is the one run path,
:func:`handtrack.run.plan` and :func:`handtrack.pipeline.execute`, on the options of
``handtrack track`` by their keywords, on one thread
(:func:`handtrack.bench.machine.single_thread`), so that a video's ``poses.json`` is the one
``handtrack track`` writes on one thread.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import socket
import time
import uuid
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from ..errors import InputError

__all__ = ["MARKER", "PARTIAL", "RUNNING", "VideoResult", "VideoTask", "read_marker",
           "run_video"]

#: The completion marker, written last in ``DIR/<name>/`` (kind ``batch-done``).
MARKER = ".done.json"
#: The folder of ``DIR`` where tasks write before their outputs are swapped in.
PARTIAL = ".partial"
#: Written first into a task's partial folder: who runs it (pid, host), since when.
RUNNING = ".running.json"


@dataclass(frozen=True)
class VideoTask:
    """What a worker needs to track one input: plain values, cheap to send.

    Attributes
    ----------
    name : str
        ``DIR/<name>/``.
    input : str
        The video or folder of frames.
    out : str
        The batch's ``DIR`` (a path every worker can reach).
    options : dict
        The keywords of :func:`handtrack.run.plan` (``handtrack track``'s options), but for
        the per-input ones (``camera``, ``init``, ``keypoints``, ``out``) and ``force``.
    files : dict
        The per-input options: ``{"init": path, "keypoints": path, "camera": path}``.
    options_hash : str
        Hex digest of the options and the per-input files' bytes, kept in the marker.
    """

    name: str
    input: str
    out: str
    options: dict
    files: dict
    options_hash: str


@dataclass
class VideoResult:
    """One input's row of the index.

    Attributes
    ----------
    name, input : str
    status : {"done", "failed", "skipped", "pending"}
    reason : str
        Why it failed or was skipped (one line); empty when done.
    frames, lost : int or None
        Frames tracked (``poses.json``'s), and of them flagged lost.
    video_fps : float or None
        The input's frame rate (``--fps``, else the video's; None for frames).
    fps : float or None
        Frames tracked per second of ``wall_s``.
    wall_s : float or None
        The task's wall time, seconds (reading, detection, tracking, writing).
    cpu_s : float or None
        The CPU time (user and system) of the task's process over the task, seconds: what
        a video costs on a core of its own, however loaded the machine.
    rss_mb, rss_peak_mb : float or None
        The worker's resident memory at the task's end and its peak so far, MB.
    attempt : int or None
        1, or more where a worker died in mid-video and the engine ran it again.
    worker : str
        ``host:pid`` of the process that ran it.
    outputs : list of str
        The output files, relative to ``DIR``.
    finished : str
        UTC time the task ended, ISO 8601.
    """

    name: str
    input: str
    status: str
    reason: str = ""
    frames: int | None = None
    lost: int | None = None
    video_fps: float | None = None
    fps: float | None = None
    wall_s: float | None = None
    cpu_s: float | None = None
    rss_mb: float | None = None
    rss_peak_mb: float | None = None
    attempt: int | None = None
    worker: str = ""
    outputs: list = field(default_factory=list)
    finished: str = ""

    def row(self) -> dict:
        """The row as plain JSON values."""
        return asdict(self)


def _cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_SELF)
    return use.ru_utime + use.ru_stime


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _earlier_attempts(partial: Path, name: str) -> int:
    """Remove the partial folders of this input's dead attempts; how many there were."""
    mine = re.compile(re.escape(name) + r"\.[0-9a-f]{12}(\.old)?")
    old = [p for p in partial.iterdir() if mine.fullmatch(p.name)] if partial.is_dir() else []
    for p in old:
        shutil.rmtree(p, ignore_errors=True)
    return len(old)


def _swap_in(tmp: Path, final: Path) -> None:
    """Make ``tmp`` ``final``: the old ``final`` moved aside first, then removed."""
    if final.exists() or final.is_symlink():
        aside = tmp.with_name(f"{tmp.name}.old")
        final.rename(aside)
        tmp.rename(final)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        tmp.rename(final)


def read_marker(folder: Path) -> dict | None:
    """The completion marker of ``DIR/<name>/``, or None where there is none or it is unreadable."""
    from ..io import read_json

    path = Path(folder) / MARKER
    if not path.is_file():
        return None
    try:
        return read_json(path, "batch-done")
    except InputError:
        return None


def run_video(task: VideoTask) -> VideoResult:
    """Track one input into ``DIR/<name>/``, the marker last; what the index records of it.

    Bad input (:class:`~handtrack.errors.InputError`: a missing or corrupt video, a bad
    init file) is a ``failed`` result, not an exception, so the engine does not retry
    it; any other exception propagates, for the engine to retry. Either way nothing is
    left in ``DIR/<name>/``.
    """
    from .. import __version__
    from ..bench.machine import rss_mb, single_thread
    from ..io import open_frames, read_poses, write_json
    from ..pipeline import execute
    from ..run import plan

    t0, cpu0 = time.perf_counter(), _cpu_s()
    out = Path(task.out)
    partial = out / PARTIAL
    attempt = 1 + _earlier_attempts(partial, task.name)
    tmp = partial / f"{task.name}.{uuid.uuid4().hex[:12]}"
    tmp.mkdir(parents=True)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    write_json(tmp / RUNNING, {"pid": os.getpid(), "host": socket.gethostname(),
                               "attempt": attempt, "started": _now()})
    base = VideoResult(task.name, task.input, "failed", attempt=attempt, worker=worker)
    try:
        frames = open_frames(task.input)  # a missing or corrupt input named first
        files = {k: (str(v) if v is not None else None) for k, v in task.files.items()}
        with single_thread():
            spec = plan(frames, files.get("camera"), init=files.get("init"),
                        keypoints=files.get("keypoints"), out=tmp, **task.options)
            execute(spec)
        poses = read_poses(tmp / "poses.json")
        fps_in = spec.fps if spec.fps is not None else frames.fps
    except InputError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        base.reason = str(err).splitlines()[0] if str(err) else "bad input"
        base.wall_s = time.perf_counter() - t0
        base.finished = _now()
        return base
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    (tmp / RUNNING).unlink()
    outputs = sorted(p.relative_to(tmp).as_posix() for p in tmp.iterdir())
    wall = time.perf_counter() - t0
    rss, peak = rss_mb()
    result = VideoResult(
        task.name, task.input, "done", frames=len(poses), attempt=attempt, worker=worker,
        lost=int(poses.lost.sum()) if poses.lost is not None else 0,
        video_fps=fps_in, fps=len(poses) / wall if wall > 0 else None, wall_s=wall,
        cpu_s=_cpu_s() - cpu0,
        rss_mb=None if rss != rss else round(rss, 1), rss_peak_mb=round(peak, 1),
        outputs=[f"{task.name}/{o}" for o in outputs], finished=_now(),
    )
    write_json(tmp / MARKER, {"format": "handtrack/batch-done/1", **result.row(),
                              "options_hash": task.options_hash, "options": task.options,
                              "files": {k: str(v) for k, v in task.files.items()},
                              "handtrack": __version__})
    _swap_in(tmp, out / task.name)
    return result
