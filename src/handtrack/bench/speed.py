"""``handtrack bench --speed``: the whole ``handtrack track`` command timed as a process.

Every figure here is of a command a user runs, started as a child process:

* **pinned** runs are on one core (``os.sched_setaffinity`` in the child before it starts,
  and ``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` / ``NUMBA_NUM_THREADS`` /
  ``MKL_NUM_THREADS`` = 1), the overlay's background thread on that core too;
  **two-core** runs are neither pinned nor limited;
* the process's wall time is measured from its start to its exit, and its CPU time and peak
  resident memory come from ``os.wait4`` (this child's own ``ru_utime + ru_stime`` and
  ``ru_maxrss``);
* **start-up** is the same command with ``--max-frames 1``: Python, the imports, the
  networks' loading, the first frame's decode and the initial fit, the outputs written
  (measured once for the from-clicks runs with and once without the overlay, on the first
  scenario; once per image size, per length series and per clip). The
  *whole command's* cost per frame is ``(wall - start-up wall) / (frames - 1)``, so the
  frames after the first carry every cost that grows with the video;
* each run's own record gives its figures from inside the process: ``run.json`` beside
  ``poses.json`` (``handtrack track``: frames tracked, fps after the initial fit, ms per
  frame of each stage on the tracking thread, the overlay thread's CPU per frame) and
  ``handtrack detect --record`` (frames, ms a frame); no printed text is read;
* **the detector alone** is ``handtrack detect`` on the same frames and cores (MediaPipe
  Hands' two networks in MediaPipe's own tracking pipeline, decode included, start-up
  excluded), measured in the same bench run, so the ratio of the whole command's fps to it
  is the tracker's cost beside the detector. No MediaPipe Hands run is in this bench: no
  figure here is MediaPipe's own.

The machine is shared, so :func:`run_speed` records ``os.getloadavg()`` before and after
every process; the tables print it beside the figures.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import read_json
from ..synth import SCENARIOS, SynthConfig
from ..threads import ONE_THREAD_ENV
from .suite import SequenceCache

__all__ = [
    "PARTS",
    "REFERENCE_FOCAL",
    "SpeedPlan",
    "SpeedRun",
    "pingpong_folder",
    "run_command",
    "run_speed",
]

#: Focal length, px, of 640x480 at a 60 degree horizontal field of view: the image sizes
#: of the size curve keep it, so the hand keeps its size in pixels.
REFERENCE_FOCAL = 0.5 * 640 / math.tan(math.radians(30.0))
_NAN = float("nan")


@dataclass(frozen=True)
class SpeedPlan:
    """What ``handtrack bench --speed`` runs (the defaults are the command's).

    Attributes
    ----------
    scenarios : tuple of str
        The from-clicks sequences (``handtrack synth``), side light.
    frames : int
        Frames of each sequence.
    size : (int, int)
        Image size of the from-clicks runs, px.
    sizes : tuple of (int, int)
        The size curve's image sizes, px (``size_scenario``, overlay on); from 640x480 up
        the camera keeps :data:`REFERENCE_FOCAL`, below it the hand would not fit and the
        camera is the 60 degree one.
    size_scenario : str
    lengths : tuple of int
        Lengths of the length runs, frames: ``size_scenario``'s sequence at ``size``
        played forwards and backwards (:func:`pingpong_folder`).
    clips : tuple of str or None
        TI1K clips of the detector runs (None: all twelve).
    parts : tuple of str
        Which of :data:`PARTS` to run.
    """

    scenarios: tuple = SCENARIOS
    frames: int = 100
    size: tuple = (640, 480)
    sizes: tuple = ((320, 240), (640, 480), (1280, 720), (1920, 1080))
    size_scenario: str = "random"
    lengths: tuple = (100, 1000)
    clips: tuple | None = None
    parts: tuple = ("clicks", "sizes", "lengths", "detector")


#: The parts of ``handtrack bench --speed``, in the order they run.
PARTS = SpeedPlan().parts


@dataclass
class SpeedRun:
    """One process: its command, what it measured, and the record it wrote.

    Attributes
    ----------
    argv : list of str
    cores : str
        ``"1 (core N)"`` or ``"all"``.
    wall_s, cpu_s : float
        Process wall and CPU (user + system, every thread) time, s.
    peak_rss_mb : float
        The child's peak resident memory, MB.
    returncode : int
    record : dict or None
        The run's own record: ``run.json`` of ``handtrack track``, the ``--record`` file of
        ``handtrack detect`` (``docs/formats.md``); None where the run wrote none.
    error : str or None
        Why the run gave no figures: the last line it printed, or what is wrong with its
        record; None for a run that exited 0 with its record.
    load : tuple of float
        ``os.getloadavg()`` (1, 5, 15 min) before the process started.
    load_after : tuple of float
        ``os.getloadavg()`` after it exited.
    output_tail : str
        The last 600 characters of what it printed (stdout and stderr).
    """

    argv: list
    cores: str
    wall_s: float
    cpu_s: float
    peak_rss_mb: float
    returncode: int
    record: dict | None = None
    error: str | None = None
    load: tuple = ()
    load_after: tuple = ()
    output_tail: str = ""


def _number(value) -> float:
    """A record's number, NaN for its ``null``."""
    return _NAN if value is None else float(value)


def _pin(cores: tuple[int, ...]) -> Callable[[], None]:
    def preexec() -> None:
        os.sched_setaffinity(0, cores)
    return preexec


def _read_record(path: Path | None, returncode: int, output: str) -> tuple[dict | None, str | None]:
    """A finished run's record and, where it gives no figures, why."""
    if returncode != 0:
        return None, (output.strip().splitlines() or [f"exit status {returncode}"])[-1]
    if path is None:
        return None, None
    try:
        return read_json(path, ("run", "detect-run")), None
    except InputError as err:
        return None, str(err)


def run_command(argv: list, *, record: Path | None = None, pinned: bool = True,
                core: int = 0) -> SpeedRun:
    """Run ``argv`` as a child process, pinned to ``core`` or not, and measure it.

    Parameters
    ----------
    argv : list of str
    record : Path, optional
        Where the command writes its record (``run.json``, ``detect --record``): removed
        before the start, so that a failed run leaves no earlier run's figures, and read
        after a successful exit.
    pinned : bool
        One core and one thread per pool (module docstring); False: the machine's defaults.
    core : int
        The core of a pinned run.
    """
    env = dict(os.environ)
    if pinned:
        env.update(ONE_THREAD_ENV)
    if record is not None:
        Path(record).unlink(missing_ok=True)
    load = os.getloadavg()
    out_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"handtrack-speed-{os.getpid()}.txt"
    with open(out_path, "w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(a) for a in argv], stdout=out, stderr=subprocess.STDOUT,
                                env=env, preexec_fn=_pin((core,)) if pinned else None)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read()
    out_path.unlink(missing_ok=True)
    rec, error = _read_record(record, proc.returncode, text)
    return SpeedRun([str(a) for a in argv], f"1 (core {core})" if pinned else "all", wall,
                    usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, proc.returncode,
                    rec, error, tuple(round(v, 2) for v in load),
                    tuple(round(v, 2) for v in os.getloadavg()), text[-600:])


def pingpong_folder(frames: Path, total: int, out: Path) -> Path:
    """A folder of ``total`` symbolic links playing ``frames`` forwards and backwards.

    The tracker reads and decodes every link as a frame, so a long input costs no disk and
    no drawing; the motion stays smooth at the turns.
    """
    from .scaling import pingpong_index

    files = sorted(Path(frames).glob("*.png"))
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.png"):
        old.unlink()
    for k in range(total):
        (out / f"{k:06d}.png").symlink_to(files[pingpong_index(k, len(files))].resolve())
    return out


def _handtrack() -> list[str]:
    """The command as a user runs it: the ``handtrack`` script beside this Python."""
    script = Path(sys.executable).with_name("handtrack")
    return [str(script)] if script.exists() else [sys.executable, "-m", "handtrack.cli"]


def _per_frame(ms: float) -> float:
    """A rate from a time a frame: 1000 / ``ms`` fps (NaN where ``ms`` is not positive)."""
    return 1e3 / ms if ms > 0 else _NAN


def _row(kind: str, name: str, expected: int, run: SpeedRun, start: SpeedRun | None,
         detect: SpeedRun | None, **extra) -> dict:
    """One table row: the run, its start-up, and the detector alone on the same frames.

    The figures from inside a process are its record's (``run.json``: ``frames``, ``fps``,
    ``stage_ms``, ``sink_ms``; ``detect --record``: ``ms_per_frame``); ``expected``, the
    input's length, stands for the frames of a run without a record.
    """
    rec = run.record or {}
    frames = rec.get("frames") or expected
    n = max(frames - 1, 1)
    started = start is not None and start.error is None
    start_wall, start_cpu = (start.wall_s, start.cpu_s) if started else (_NAN, _NAN)
    whole_ms = 1e3 * (run.wall_s - start_wall) / n
    det_ms = _number((detect.record or {}).get("ms_per_frame")) if detect else _NAN
    return {
        "mode": kind, "input": name, "frames": frames, "cores": run.cores,
        "overlay": "--no-overlay" not in run.argv, **extra,
        "startup_s": start_wall, "wall_s": run.wall_s,
        "whole_ms": whole_ms, "whole_fps": _per_frame(whole_ms),
        "cpu_ms": 1e3 * (run.cpu_s - start_cpu) / n, "thread_fps": _number(rec.get("fps")),
        "stage_ms": dict(rec.get("stage_ms") or {}),
        "overlay_ms": _number((rec.get("sink_ms") or {}).get("overlay")),
        "detector_ms": det_ms, "detector_fps": _per_frame(det_ms),
        "ratio": _per_frame(whole_ms) * det_ms / 1e3 if det_ms > 0 else _NAN,
        "peak_rss_mb": run.peak_rss_mb, "returncode": run.returncode,
        "load": run.load, "load_after": run.load_after, "error": run.error,
        "runs": {"track": asdict(run), "startup": None if start is None else asdict(start),
                 "detect": None if detect is None else asdict(detect)},
    }


def _hand_px(seq) -> float:
    """Median over frames of the hand's bounding-box diagonal, px (ground-truth joints)."""
    j = seq.groundtruth.joints2d
    return float(np.median(np.linalg.norm(j.max(axis=1) - j.min(axis=1), axis=1)))


def _sum_rows(kind: str, rows: list[dict]) -> dict:
    """Clips summed: frames and times add, figures per frame are frame-weighted."""
    ok = [r for r in rows if r["error"] is None]
    n = sum(r["frames"] - 1 for r in ok) or 1

    def mean(key, src=None):
        vals = [(r["frames"] - 1) * (src(r) if src else r[key]) for r in ok]
        return float(np.sum(vals) / n) if vals else _NAN

    stages = list(dict.fromkeys(k for r in ok for k in r["stage_ms"]))
    whole_ms = mean("whole_ms")
    det_ms = mean("detector_ms")
    first = rows[0]
    return {
        **{k: first[k] for k in ("mode", "cores", "overlay")},
        "input": f"TI1K, {len(ok)} of {len(rows)} clips", "frames": sum(r["frames"] for r in ok),
        "startup_s": float(np.mean([r["startup_s"] for r in ok])) if ok else _NAN,
        "wall_s": sum(r["wall_s"] for r in ok), "whole_ms": whole_ms,
        "whole_fps": _per_frame(whole_ms), "cpu_ms": mean("cpu_ms"),
        "thread_fps": _per_frame(mean(None, lambda r: _per_frame(r["thread_fps"]))),
        "stage_ms": {s: mean(None, lambda r, s=s: r["stage_ms"].get(s, 0.0)) for s in stages},
        "overlay_ms": mean("overlay_ms"), "detector_ms": det_ms,
        "detector_fps": _per_frame(det_ms), "ratio": det_ms / whole_ms,
        "peak_rss_mb": max((r["peak_rss_mb"] for r in ok), default=_NAN),
        "returncode": max(r["returncode"] for r in rows),
        "load": first["load"], "load_after": rows[-1]["load_after"],
        "error": next((r["error"] for r in rows if r["error"]), None),
    }


@dataclass(frozen=True)
class _Where:
    """Where a part's processes run: the command, the runs' folder, the pinned core."""

    command: tuple
    runs: Path
    core: int


def _track(where: _Where, frames: Path, dest: str, extra: list, *, pinned: bool = True,
           max_frames: int | None = None) -> SpeedRun:
    """``handtrack track frames --out runs/dest`` timed, its ``run.json`` read."""
    argv = [*where.command, "track", frames, "--out", where.runs / dest, "--force", *extra]
    if max_frames is not None:
        argv += ["--max-frames", str(max_frames)]
    return run_command(argv, record=where.runs / dest / "run.json", pinned=pinned,
                       core=where.core)


def _detect(where: _Where, frames: Path, dest: str, *, pinned: bool = True) -> SpeedRun:
    """``handtrack detect frames`` timed, its ``--record`` read."""
    record = where.runs / f"{dest}.run.json"
    argv = [*where.command, "detect", frames, "--out", where.runs / f"{dest}.json",
            "--record", record, "--force"]
    return run_command(argv, record=record, pinned=pinned, core=where.core)


def _sequence(cache: SequenceCache, scenario: str, size: tuple, frames: int,
              focal: float | None = None):
    """The side-lit synthetic sequence and its folder (drawn once, :class:`SequenceCache`)."""
    return cache.get(SynthConfig(scenario=scenario, light="side", frames=frames,
                                 width=size[0], height=size[1], focal=focal))


def _clicks_args(folder: Path, overlay: bool) -> list:
    """``handtrack track``'s options of a from-clicks run on a synthetic sequence folder."""
    return ["--strategy", "image", "--init", folder / "init.json", "--camera",
            folder / "camera.json", *([] if overlay else ["--no-overlay"])]


def _say(row: dict) -> str:
    """A row as one progress line."""
    return (f"  {row['mode']:<9} {row['input']:<28} {row['cores']:<10} "
            f"overlay {'on ' if row['overlay'] else 'off'} {row['whole_ms']:7.1f} ms/frame "
            f"({row['whole_fps']:5.1f} fps, thread {row['thread_fps']:5.1f}), detector alone "
            f"{row['detector_fps']:5.1f} fps, load {row['load'][0]:.1f}")


def _clicks_rows(plan: SpeedPlan, where: _Where, cache: SequenceCache, log) -> list[dict]:
    """From clicks: every scenario, overlay on and off, one core, beside the detector."""
    rows, starts = [], {}
    for scenario in plan.scenarios:
        s, folder = _sequence(cache, scenario, plan.size, plan.frames)
        det = _detect(where, folder / "frames", f"clicks-{scenario}")
        for overlay in (True, False):
            extra = _clicks_args(folder, overlay)
            if overlay not in starts:  # start-up measured on the first scenario
                starts[overlay] = _track(where, folder / "frames", f"start-{overlay}", extra,
                                         max_frames=1)
            run = _track(where, folder / "frames", f"clicks-{scenario}-{overlay}", extra)
            rows.append(_row("clicks", scenario, len(s), run, starts[overlay], det,
                             size=list(plan.size)))
            log(_say(rows[-1]))
    return rows


def _size_rows(plan: SpeedPlan, where: _Where, cache: SequenceCache, log) -> list[dict]:
    """The image sizes, the hand the same size in pixels where it fits, overlay on."""
    rows = []
    for w, h in plan.sizes:
        # below 640x480 the hand would not fit: the 60 degree camera, the hand smaller
        focal = None if (w, h) == (640, 480) or h < 480 or w < 640 else REFERENCE_FOCAL
        s, folder = _sequence(cache, plan.size_scenario, (w, h), plan.frames, focal)
        extra = _clicks_args(folder, True)
        start = _track(where, folder / "frames", f"start-{w}x{h}", extra, max_frames=1)
        run = _track(where, folder / "frames", f"size-{w}x{h}", extra)
        rows.append(_row("size", f"{plan.size_scenario} {w}x{h}", len(s), run, start, None,
                         size=[w, h], focal_px=float(s.camera.fx), hand_px=_hand_px(s)))
        log(_say(rows[-1]))
    ref = next((r for r in rows if r["size"] == [640, 480]), None)
    for r in rows:
        r["vs_640x480"] = r["whole_ms"] / ref["whole_ms"] if ref else _NAN
    return rows


def _length_rows(plan: SpeedPlan, where: _Where, cache: SequenceCache, long: Path,
                 log) -> list[dict]:
    """One sequence played forwards and backwards to each length (links in ``long``)."""
    _, folder = _sequence(cache, plan.size_scenario, plan.size, plan.frames)
    extra = _clicks_args(folder, True)
    start = _track(where, folder / "frames", "start-length", extra, max_frames=1)
    rows = []
    for n in plan.lengths:
        frames = pingpong_folder(folder / "frames", n, long / f"{n}")
        run = _track(where, frames, f"length-{n}", extra)
        rows.append(_row("length", f"{plan.size_scenario} looped", n, run, start, None,
                         size=list(plan.size)))
        log(_say(rows[-1]))
    return rows


def _detector_rows(clips: list, where: _Where, log) -> tuple[list[dict], list[dict]]:
    """The built-in detector on the real clips, one core and two, beside the detector alone.

    Returns the rows of every clip and, a row a setting (one core with and without the
    overlay, two cores with it), the clips summed.
    """
    per_clip, summed = [], []
    for pinned, overlay in ((True, True), (True, False), (False, True)):
        rows = []
        for clip in clips:
            extra = [] if overlay else ["--no-overlay"]
            tag = f"{clip.name.replace('/', '-')}-{overlay}-{'pin' if pinned else 'all'}"
            start = _track(where, clip.video, f"start-{tag}", extra, pinned=pinned, max_frames=1)
            det = _detect(where, clip.video, f"detect-{tag}", pinned=pinned)
            run = _track(where, clip.video, f"detector-{tag}", extra, pinned=pinned)
            rows.append(_row("detector", clip.name, len(clip.labels_px), run, start, det))
        if rows:
            per_clip += rows
            summed.append(_sum_rows("detector", rows))
            log(_say(summed[-1]))
    return per_clip, summed


def run_speed(plan: SpeedPlan, out: Path, cache: SequenceCache, *, clips: list | None = None,
              core: int = 0, log: Callable[[str], None] | None = None) -> dict:
    """Run every part of ``handtrack bench --speed`` and return its rows.

    Parameters
    ----------
    plan : SpeedPlan
    out : Path
        Folder for the runs' outputs (``out/runs``) and the long inputs (``out/long``).
    cache : SequenceCache
        Where the synthetic sequences are drawn once.
    clips : list of Ti1kClip or None
        The TI1K clips of the detector part; None or empty: the part is skipped.
    core : int
        The core of the pinned runs.
    log : callable, optional
        Given a line per row as it is measured.

    Returns
    -------
    dict
        ``clicks``, ``detector`` (summed rows), ``detector_clips``, ``sizes``, ``lengths``:
        lists of rows (:func:`_row`); ``load_start``, ``load_end``.
    """
    log = log or (lambda msg: None)
    where = _Where(tuple(_handtrack()), out / "runs", core)
    parts = plan.parts
    result = {"load_start": os.getloadavg()}
    result["clicks"] = _clicks_rows(plan, where, cache, log) if "clicks" in parts else []
    result["sizes"] = _size_rows(plan, where, cache, log) if "sizes" in parts else []
    result["lengths"] = (_length_rows(plan, where, cache, out / "long", log)
                         if "lengths" in parts and plan.lengths else [])
    result["detector_clips"], result["detector"] = (
        _detector_rows(clips, where, log) if "detector" in parts and clips else ([], []))
    result["load_end"] = os.getloadavg()
    return result
