"""``handtrack bench --speed``: the whole ``handtrack track`` command timed as a process.

Every figure is of a command a user runs, a child process: **pinned** to one core
(``os.sched_setaffinity`` before it starts, :data:`~handtrack.threads.ONE_THREAD_ENV`; the
overlay's thread shares the core) or, the **two-core** runs, neither pinned nor limited. Its
wall time runs from its start to its exit, its CPU time (every thread) and peak memory are
its own (``os.wait4``); its other figures are its record's (``run.json``, ``handtrack
detect --record``, ``mediapipe_run.py --record``), never its printed text; the load
average before and after it is kept (a shared machine).

* **Start-up** is the same command with ``--max-frames 1`` (Python, the imports, the
  networks, the first frame and the initial fit, the outputs written; once per from-clicks
  overlay setting, image size, length series and clip). The *whole command's* cost a frame
  is ``(wall - start-up wall) / (frames - 1)``: every cost that grows with the video.
* **The detector alone** is ``handtrack detect`` on the same frames and cores.
* **MediaPipe Hands itself** (:class:`MediaPipeSide`) is :data:`MEDIAPIPE_SCRIPT` run by an
  interpreter of its own on the same input and cores right after each from-clicks and
  detector run (handtrack, MediaPipe, handtrack, ...: a drift of the load reaches both); its
  fps counts the frames after the first, as the whole command's does, and a row's
  ``ratio`` there is the whole command's fps over it.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import read_json
from ..synth import SCENARIOS, SynthConfig
from ..threads import ONE_THREAD_ENV
from .speed_report import progress_line
from .suite import SequenceCache

__all__ = ["MEDIAPIPE_SCRIPT", "PARTS", "REFERENCE_FOCAL", "MediaPipeSide", "SpeedPlan",
           "SpeedRun", "pingpong_folder", "run_command", "run_speed"]

#: Focal length, px, of 640x480 at a 60 degree horizontal field of view: the image sizes
#: of the size curve keep it, so the hand keeps its size in pixels.
REFERENCE_FOCAL = 0.5 * 640 / math.tan(math.radians(30.0))
#: The script MediaPipe's interpreter runs, by its path: handtrack never imports it.
MEDIAPIPE_SCRIPT = Path(__file__).with_name("mediapipe_run.py")
_NAN = float("nan")


@dataclass(frozen=True)
class SpeedPlan:
    """What ``handtrack bench --speed`` runs (the defaults are the command's).

    Attributes
    ----------
    scenarios : tuple of str
        The from-clicks sequences (``handtrack synth``, side light), ``frames`` long.
    frames : int
    size : (int, int)
        Image size of the from-clicks runs, px.
    sizes : tuple of (int, int)
        The size curve's image sizes, px (``size_scenario``, overlay on; the focal length
        :data:`REFERENCE_FOCAL` from 640x480 up, below it the 60 degree camera).
    size_scenario : str
    lengths : tuple of int
        Lengths of the length runs, frames: ``size_scenario`` at ``size`` played forwards
        and backwards (:func:`pingpong_folder`).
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
    wall_s, cpu_s, peak_rss_mb : float
        Process wall and CPU (user + system, every thread) time, s; peak resident memory.
    returncode : int
    record : dict or None
        The run's own record (``run.json``, ``detect --record``: ``docs/formats.md``;
        :data:`MEDIAPIPE_SCRIPT`'s ``--record``); None where the run wrote none.
    error : str or None
        Why the run gave no figures: the last line it printed, or what is wrong with its
        record; None for a run that exited 0 with its record.
    load, load_after : tuple of float
        ``os.getloadavg()`` (1, 5, 15 min) before the process started and after it exited.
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


@dataclass(frozen=True)
class MediaPipeSide:
    """MediaPipe Hands run by an interpreter of its own: the other side of every ratio.

    Attributes
    ----------
    python : str
        The interpreter, its full path.
    versions : dict
        ``mediapipe``, ``numpy``, ``opencv``, ``python``: what ``--check`` found there.
    hands : tuple of int
        MediaPipe's ``max_num_hands`` of the runs beside each handtrack run, in order.
    """

    python: str
    versions: dict
    hands: tuple = (1,)

    @classmethod
    def from_python(cls, python: str | Path, hands: tuple = (1,)) -> MediaPipeSide:
        """Ask ``python`` to run :data:`MEDIAPIPE_SCRIPT` ``--check``, once, before any run.

        Raises :class:`~handtrack.errors.InputError` naming ``python`` where it is not there
        or cannot run MediaPipe Hands (why: the last line it printed).
        """
        path = shutil.which(str(python))
        if path is None:
            raise InputError(python, "not executable" if Path(python).exists() else "no such file")
        with tempfile.TemporaryDirectory() as tmp:
            record = Path(tmp) / "check.json"
            try:
                run = run_command([path, MEDIAPIPE_SCRIPT, "--check", "--record", record],
                                  record=record, pinned=False)
            except OSError as err:
                raise InputError(python, f"cannot run ({err.strerror})") from None
        if run.record is None:
            why = run.error if run.returncode else f"no answer to {MEDIAPIPE_SCRIPT.name} --check"
            raise InputError(python, f"cannot run MediaPipe Hands: {why}")
        return cls(str(Path(path).absolute()), run.record, tuple(hands))


def _number(value) -> float:
    """A record's number, NaN for its ``null``."""
    return _NAN if value is None else float(value)


def run_command(argv: list, *, record: Path | None = None, pinned: bool = True,
                core: int = 0) -> SpeedRun:
    """Run ``argv`` as a child process, pinned to ``core`` or not, and measure it.

    Parameters
    ----------
    argv : list of str
    record : Path, optional
        Where the command writes its record: removed before the start (a failed run leaves
        no earlier run's figures), read after a successful exit.
    pinned : bool
        One core and one thread per pool (module docstring); False: the machine's defaults.
    core : int
        The core of a pinned run.
    """
    env = {**os.environ, **(ONE_THREAD_ENV if pinned else {})}
    pin = partial(os.sched_setaffinity, 0, (core,)) if pinned else None
    if record is not None:
        Path(record).unlink(missing_ok=True)
    load = os.getloadavg()
    with tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(a) for a in argv], stdout=out, stderr=subprocess.STDOUT,
                                env=env, preexec_fn=pin)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read()
    rec, error = None, None  # the record, and where it gives no figures, why
    if proc.returncode != 0:
        error = (text.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
    elif record is not None:
        try:
            rec = read_json(record, ("run", "detect-run", "mediapipe-run", "mediapipe-check"))
        except InputError as err:
            error = str(err)
    return SpeedRun([str(a) for a in argv], f"1 (core {core})" if pinned else "all", wall,
                    usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, proc.returncode,
                    rec, error, tuple(round(v, 2) for v in load),
                    tuple(round(v, 2) for v in os.getloadavg()), text[-600:])


def pingpong_folder(frames: Path, total: int, out: Path) -> Path:
    """A folder of ``total`` symbolic links playing ``frames`` forwards and backwards.

    Every link is read and decoded as a frame: no disk, no drawing, smooth at the turns.
    """
    from .scaling import pingpong_index

    files = sorted(Path(frames).glob("*.png"))
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.png"):
        old.unlink()
    for k in range(total):
        (out / f"{k:06d}.png").symlink_to(files[pingpong_index(k, len(files))].resolve())
    return out


def _per_frame(ms: float) -> float:
    """A rate from a time a frame: 1000 / ``ms`` fps (NaN where ``ms`` is not positive)."""
    return 1e3 / ms if ms > 0 else _NAN


def _row(kind: str, name: str, expected: int, run: SpeedRun, start: SpeedRun | None,
         detect: SpeedRun | None, *, beside: dict | None = None, **extra) -> dict:
    """One table row: the run, its start-up, the detector alone and MediaPipe on its frames.

    The figures from inside a process are its record's (``run.json``: ``frames``, ``fps``,
    ``stage_ms``, ``sink_ms``; ``detect --record``: ``ms_per_frame``); ``expected``, the
    input's length, stands for the frames of a run without one. ``beside``: MediaPipe's runs.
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
        "mediapipe": [_mediapipe_cell(h, r, _per_frame(whole_ms), frames)
                      for h, r in (beside or {}).items()],
        "runs": {**{k: v and asdict(v) for k, v in (("track", run), ("startup", start),
                                                      ("detect", detect))},
                 "mediapipe": [asdict(r) for r in (beside or {}).values()]},
    }


def _beside(hands: int, parts: list[dict], whole_fps: float, load: tuple, load_after: tuple,
            error: str | None) -> dict:
    """MediaPipe's figures over ``parts`` (its records, or cells to pool), and the ratio.

    Frames and seconds add: ``fps`` is the frames after each part's first over their
    ``wall_s``, ``cpu_ms`` their ``cpu_s`` a frame, ``ratio`` ``whole_fps / fps``; none of
    these with an ``error``.
    """
    total = {k: sum(p[k] for p in parts) for k in ("frames", "with_hand", "wall_s", "cpu_s")}
    after = total["frames"] - len(parts)
    wall, cpu = (_NAN, _NAN) if error or not parts else (total["wall_s"], total["cpu_s"])
    fps = after / wall if wall > 0 else _NAN
    return {"hands": hands, "frames": total["frames"], "with_hand": total["with_hand"],
            "startup_s": float(np.mean([p["startup_s"] for p in parts])) if parts else _NAN,
            "wall_s": wall, "cpu_s": cpu, "cpu_ms": 1e3 * cpu / max(after, 1), "fps": fps,
            "ratio": whole_fps / fps if fps > 0 else _NAN, "load": load,
            "load_after": load_after, "error": error}


def _mediapipe_cell(hands: int, run: SpeedRun, whole_fps: float, frames: int) -> dict:
    """MediaPipe's run beside a row of ``frames`` frames (other frames: no figures)."""
    rec, error = run.record or {}, run.error
    if error is None and rec.get("frames") != frames:
        error = f"MediaPipe read {rec.get('frames')} frames, handtrack {frames}"
    return _beside(hands, [] if error else [rec], whole_fps, run.load, run.load_after, error)


def _sum_rows(kind: str, rows: list[dict]) -> dict:
    """Clips summed: frames and times add, figures a frame are frame-weighted (MediaPipe's too)."""
    ok = [r for r in rows if r["error"] is None]
    n = sum(r["frames"] - 1 for r in ok) or 1

    def mean(key, src=None):
        vals = [(r["frames"] - 1) * (src(r) if src else r[key]) for r in ok]
        return float(np.sum(vals) / n) if vals else _NAN

    stages = list(dict.fromkeys(k for r in ok for k in r["stage_ms"]))
    whole_ms, det_ms = mean("whole_ms"), mean("detector_ms")
    return {
        **{k: rows[0][k] for k in ("mode", "cores", "overlay")},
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
        "load": rows[0]["load"], "load_after": rows[-1]["load_after"],
        "error": next((r["error"] for r in rows if r["error"]), None),
        "mediapipe": [_beside(c[0]["hands"], [x for x in c if x["error"] is None],
                              _per_frame(whole_ms), c[0]["load"], c[-1]["load_after"],
                              next((x["error"] for x in c if x["error"]), None))
                      for c in zip(*(r["mediapipe"] for r in ok), strict=True)],
    }


@dataclass(frozen=True)
class _Where:
    """Where a part's processes run: the command, the runs' folder, the core, MediaPipe's."""

    command: tuple
    runs: Path
    core: int
    mediapipe: MediaPipeSide | None = None


def _track(where: _Where, frames: Path, dest: str, extra: list, *, pinned: bool = True,
           max_frames: int | None = None) -> SpeedRun:
    """``handtrack track frames --out runs/dest`` timed, its ``run.json`` read."""
    argv = [*where.command, "track", frames, "--out", where.runs / dest, "--force", *extra,
            *([] if max_frames is None else ["--max-frames", max_frames])]
    return run_command(argv, record=where.runs / dest / "run.json", pinned=pinned,
                       core=where.core)


def _detect(where: _Where, frames: Path, dest: str, *, pinned: bool = True) -> SpeedRun:
    """``handtrack detect frames`` timed, its ``--record`` read."""
    record = where.runs / f"{dest}.run.json"
    argv = [*where.command, "detect", frames, "--out", where.runs / f"{dest}.json",
            "--record", record, "--force"]
    return run_command(argv, record=record, pinned=pinned, core=where.core)


def _mediapipe(where: _Where, source: Path, dest: str, *, pinned: bool = True) -> dict:
    """MediaPipe Hands on ``source``, each ``max_num_hands``, timed: ``{hands: SpeedRun}``."""
    side, runs = where.mediapipe, {}
    for hands in side.hands if side else ():
        record = where.runs / f"{dest}.mediapipe-{hands}.json"
        argv = [side.python, MEDIAPIPE_SCRIPT, source, "--hands", hands, "--record", record]
        runs[hands] = run_command(argv, record=record, pinned=pinned, core=where.core)
    return runs


def _sequence(cache: SequenceCache, scenario: str, size: tuple, frames: int, focal=None):
    """The side-lit synthetic sequence and its folder (drawn once, :class:`SequenceCache`)."""
    return cache.get(SynthConfig(scenario=scenario, light="side", frames=frames,
                                 width=size[0], height=size[1], focal=focal))


def _clicks_args(folder: Path, overlay: bool) -> list:
    """``handtrack track``'s options of a from-clicks run on a synthetic sequence folder."""
    return ["--strategy", "image", "--init", folder / "init.json", "--camera",
            folder / "camera.json", *([] if overlay else ["--no-overlay"])]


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
            beside = _mediapipe(where, folder / "frames", f"clicks-{scenario}-{overlay}")
            rows.append(_row("clicks", scenario, len(s), run, starts[overlay], det,
                             beside=beside, size=list(plan.size)))
            log(progress_line(rows[-1]))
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
        diagonal = np.linalg.norm(np.ptp(s.groundtruth.joints2d, axis=1), axis=1)
        rows.append(_row("size", f"{plan.size_scenario} {w}x{h}", len(s), run, start, None,
                         size=[w, h], focal_px=float(s.camera.fx),
                         hand_px=float(np.median(diagonal))))  # the hand's box, over frames
        log(progress_line(rows[-1]))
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
        log(progress_line(rows[-1]))
    return rows


def _detector_rows(clips: list, where: _Where, log) -> tuple[list[dict], list[dict]]:
    """The built-in detector on the clips (not empty): every clip's rows, each setting's sum."""
    per_clip, summed = [], []
    for pinned, overlay in ((True, True), (True, False), (False, True)):
        rows = []
        for clip in clips:
            extra = [] if overlay else ["--no-overlay"]
            tag = f"{clip.name.replace('/', '-')}-{overlay}-{'pin' if pinned else 'all'}"
            start = _track(where, clip.video, f"start-{tag}", extra, pinned=pinned, max_frames=1)
            det = _detect(where, clip.video, f"detect-{tag}", pinned=pinned)
            run = _track(where, clip.video, f"detector-{tag}", extra, pinned=pinned)
            rows.append(_row("detector", clip.name, len(clip.labels_px), run, start, det,
                             beside=_mediapipe(where, clip.video, tag, pinned=pinned)))
        per_clip += rows
        summed.append(_sum_rows("detector", rows))
        log(progress_line(summed[-1]))
    return per_clip, summed


def run_speed(plan: SpeedPlan, out: Path, cache: SequenceCache, *, clips: list | None = None,
              core: int = 0, mediapipe: MediaPipeSide | None = None,
              log: Callable[[str], None] | None = None) -> dict:
    """Run every part of ``handtrack bench --speed`` and return its rows.

    Parameters
    ----------
    plan : SpeedPlan
    out : Path
        Folder for the runs' outputs (``out/runs``) and the long inputs (``out/long``).
    cache : SequenceCache
    clips : list of Ti1kClip or None
        The TI1K clips of the detector part; None or empty: the part is skipped.
    core : int
        The core of the pinned runs.
    mediapipe : MediaPipeSide, optional
        Run after each from-clicks and detector run, on its input and cores (the rows'
        ``mediapipe``); None: no MediaPipe runs.
    log : callable, optional
        Given a line per row as it is measured.

    Returns
    -------
    dict
        ``clicks``, ``detector`` (summed rows), ``detector_clips``, ``sizes``, ``lengths``:
        lists of rows (:func:`_row`); ``load_start``, ``load_end``; ``mediapipe`` or None.
    """
    log = log or (lambda msg: None)
    script = Path(sys.executable).with_name("handtrack")  # the command as a user runs it
    command = (str(script),) if script.exists() else (sys.executable, "-m", "handtrack.cli")
    where = _Where(command, out / "runs", core, mediapipe)
    result = {"load_start": os.getloadavg(), "mediapipe": mediapipe and asdict(mediapipe)}
    result["clicks"] = _clicks_rows(plan, where, cache, log) if "clicks" in plan.parts else []
    result["sizes"] = _size_rows(plan, where, cache, log) if "sizes" in plan.parts else []
    result["lengths"] = (_length_rows(plan, where, cache, out / "long", log)
                         if "lengths" in plan.parts and plan.lengths else [])
    result["detector_clips"], result["detector"] = (
        _detector_rows(clips, where, log) if "detector" in plan.parts and clips else ([], []))
    result["load_end"] = os.getloadavg()
    return result
