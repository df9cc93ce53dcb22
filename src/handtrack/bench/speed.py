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
* the command's own summary line (``speed: X fps after the initial fit (ms per frame on the
  tracking thread: ...)``) gives its stages, and the ``overlay:`` line the overlay thread's
  CPU per frame;
* **the detector alone** is ``handtrack detect`` on the same frames and cores (MediaPipe
  Hands' two networks in MediaPipe's own tracking pipeline, decode included; its own
  ms-a-frame line, start-up excluded). It stands in for MediaPipe Hands' rate, which cannot
  be installed beside this project's NumPy; the ratio of the whole command's fps to it is
  the tracker's cost beside the detector.

The machine is shared, so :func:`run_speed` records ``os.getloadavg()`` before and after
every process; the tables print it beside the figures.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..synth import SCENARIOS, SynthConfig
from .report import markdown_table
from .suite import SequenceCache

__all__ = [
    "MEDIAPIPE_FPS",
    "PARTS",
    "REFERENCE_FOCAL",
    "SpeedPlan",
    "SpeedRun",
    "parse_summary",
    "pingpong_folder",
    "plot_speed",
    "run_command",
    "run_speed",
    "speed_markdown",
]

#: Focal length, px, of 640x480 at a 60 degree horizontal field of view: the image sizes
#: of the size curve keep it, so the hand keeps its size in pixels.
REFERENCE_FOCAL = 0.5 * 640 / math.tan(math.radians(30.0))
#: MediaPipe Hands 0.10.21 measured on the synthetic frames, one core (issue 20).
MEDIAPIPE_FPS = 26.0
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS", "MKL_NUM_THREADS")
_SPEED = re.compile(r"speed: (\S+) fps after the initial fit \(ms per frame on the tracking "
                    r"thread: (.*)\)")
_OVERLAY = re.compile(r"overlay: drawn and encoded in its own thread, (\S+) ms")
_DETECT = re.compile(r"(\S+) ms a frame")
_TRACKED = re.compile(r"tracked (\d+) frames")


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
    """One process: its command, what it measured and what it printed.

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
    stage_ms : dict
        The summary's ms per frame on the tracking thread (empty when absent).
    thread_fps : float
        The summary's fps after the initial fit (NaN when absent).
    overlay_ms : float
        The overlay thread's CPU, ms a frame (NaN without the overlay).
    detect_ms : float
        ``handtrack detect``'s own ms a frame (NaN for other commands).
    tracked : int
        Frames the summary says were tracked (0 for other commands).
    load : tuple of float
        ``os.getloadavg()`` (1, 5, 15 min) before the process started.
    load_after : tuple of float
        ``os.getloadavg()`` after it exited.
    stderr_tail : str
        The last 600 characters of what it printed (stdout and stderr).
    """

    argv: list
    cores: str
    wall_s: float
    cpu_s: float
    peak_rss_mb: float
    returncode: int
    stage_ms: dict = field(default_factory=dict)
    thread_fps: float = float("nan")
    overlay_ms: float = float("nan")
    detect_ms: float = float("nan")
    tracked: int = 0
    load: tuple = ()
    load_after: tuple = ()
    stderr_tail: str = ""


def parse_summary(text: str) -> dict:
    """The figures of a ``handtrack track`` or ``handtrack detect`` summary.

    Returns
    -------
    dict
        ``tracked`` (frames; 0 when absent), ``thread_fps``, ``stage_ms`` (stage -> ms per
        frame), ``overlay_ms``, ``detect_ms`` (NaN or empty when the line is absent).
    """
    out = {"tracked": 0, "thread_fps": float("nan"), "stage_ms": {},
           "overlay_ms": float("nan"), "detect_ms": float("nan")}
    if m := _TRACKED.search(text):
        out["tracked"] = int(m.group(1))
    if m := _SPEED.search(text):
        out["thread_fps"] = float(m.group(1))
        for part in m.group(2).split(","):
            name, _, value = part.strip().rpartition(" ")
            if name:
                out["stage_ms"][name] = float(value)
    if m := _OVERLAY.search(text):
        out["overlay_ms"] = float(m.group(1))
    if "wrote" in text and (m := _DETECT.search(text)):
        out["detect_ms"] = float(m.group(1))
    return out


def _pin(cores: tuple[int, ...]) -> Callable[[], None]:
    def preexec() -> None:
        os.sched_setaffinity(0, cores)
    return preexec


def run_command(argv: list, *, pinned: bool = True, core: int = 0) -> SpeedRun:
    """Run ``argv`` as a child process, pinned to ``core`` or not, and measure it.

    Parameters
    ----------
    argv : list of str
    pinned : bool
        One core and one thread per pool (module docstring); False: the machine's defaults.
    core : int
        The core of a pinned run.
    """
    env = dict(os.environ)
    if pinned:
        env.update({var: "1" for var in _ONE_THREAD})
    load = os.getloadavg()
    err_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"handtrack-speed-{os.getpid()}.txt"
    with open(err_path, "w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(a) for a in argv], stdout=err, stderr=subprocess.STDOUT,
                                env=env, preexec_fn=_pin((core,)) if pinned else None)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read()
    err_path.unlink(missing_ok=True)
    parsed = parse_summary(text)
    return SpeedRun([str(a) for a in argv], f"1 (core {core})" if pinned else "all", wall,
                    usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, proc.returncode,
                    parsed["stage_ms"], parsed["thread_fps"], parsed["overlay_ms"],
                    parsed["detect_ms"], parsed["tracked"], tuple(round(v, 2) for v in load),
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


def _row(kind: str, name: str, frames: int, run: SpeedRun, start: SpeedRun | None,
         detect: SpeedRun | None, **extra) -> dict:
    """One table row: the run, its start-up, and the detector alone on the same frames."""
    n = max(frames - 1, 1)
    start_wall = start.wall_s if start is not None and start.returncode == 0 else float("nan")
    start_cpu = start.cpu_s if start is not None and start.returncode == 0 else float("nan")
    whole_ms = 1e3 * (run.wall_s - start_wall) / n
    det_ms = detect.detect_ms if detect is not None else float("nan")
    whole_fps = 1e3 / whole_ms if whole_ms > 0 else float("nan")
    return {
        "mode": kind, "input": name, "frames": frames, "cores": run.cores,
        "overlay": "--no-overlay" not in run.argv, **extra,
        "startup_s": start_wall, "wall_s": run.wall_s,
        "whole_ms": whole_ms, "whole_fps": whole_fps,
        "cpu_ms": 1e3 * (run.cpu_s - start_cpu) / n,
        "thread_fps": run.thread_fps, "stage_ms": run.stage_ms, "overlay_ms": run.overlay_ms,
        "detector_ms": det_ms, "detector_fps": 1e3 / det_ms if det_ms > 0 else float("nan"),
        "ratio": whole_fps * det_ms / 1e3 if det_ms > 0 else float("nan"),
        "peak_rss_mb": run.peak_rss_mb, "returncode": run.returncode,
        "load": run.load, "load_after": run.load_after,
        "error": None if run.returncode == 0 else run.stderr_tail.strip().splitlines()[-1:],
        "runs": {"track": asdict(run), "startup": None if start is None else asdict(start),
                 "detect": None if detect is None else asdict(detect)},
    }


def _hand_px(seq) -> float:
    """Median over frames of the hand's bounding-box diagonal, px (ground-truth joints)."""
    j = seq.groundtruth.joints2d
    return float(np.median(np.linalg.norm(j.max(axis=1) - j.min(axis=1), axis=1)))


def _sum_rows(kind: str, rows: list[dict]) -> dict:
    """Clips summed: frames and times add, figures per frame are frame-weighted."""
    ok = [r for r in rows if r["returncode"] == 0]
    n = sum(r["frames"] - 1 for r in ok) or 1

    def mean(key, src=None):
        vals = [(r["frames"] - 1) * (src(r) if src else r[key]) for r in ok]
        return float(np.sum(vals) / n) if vals else float("nan")

    stages = list(dict.fromkeys(k for r in ok for k in r["stage_ms"]))
    whole_ms = mean("whole_ms")
    det_ms = mean("detector_ms")
    first = rows[0]
    return {
        **{k: first[k] for k in ("mode", "cores", "overlay")},
        "input": f"TI1K, {len(ok)} of {len(rows)} clips", "frames": sum(r["frames"] for r in ok),
        "startup_s": float(np.mean([r["startup_s"] for r in ok])) if ok else float("nan"),
        "wall_s": sum(r["wall_s"] for r in ok), "whole_ms": whole_ms,
        "whole_fps": 1e3 / whole_ms, "cpu_ms": mean("cpu_ms"),
        "thread_fps": 1e3 / mean(None, lambda r: 1e3 / r["thread_fps"]),
        "stage_ms": {s: mean(None, lambda r, s=s: r["stage_ms"].get(s, 0.0)) for s in stages},
        "overlay_ms": mean("overlay_ms"), "detector_ms": det_ms,
        "detector_fps": 1e3 / det_ms, "ratio": det_ms / whole_ms,
        "peak_rss_mb": max((r["peak_rss_mb"] for r in ok), default=float("nan")),
        "returncode": max(r["returncode"] for r in rows),
        "load": first["load"], "load_after": rows[-1]["load_after"],
        "error": next((r["error"] for r in rows if r["error"]), None),
    }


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

    Returns
    -------
    dict
        ``clicks``, ``detector`` (summed rows), ``detector_clips``, ``sizes``, ``lengths``:
        lists of rows (:func:`_row`); ``load_start``, ``load_end``.
    """
    log = log or (lambda msg: None)
    ht = _handtrack()
    runs = out / "runs"
    result = {"load_start": os.getloadavg(), "clicks": [], "detector": [],
              "detector_clips": [], "sizes": [], "lengths": []}

    def track(frames: Path, dest: str, extra: list, *, pinned=True, max_frames=None):
        argv = [*ht, "track", frames, "--out", runs / dest, "--force", *extra]
        if max_frames is not None:
            argv += ["--max-frames", str(max_frames)]
        return run_command(argv, pinned=pinned, core=core)

    def detect(frames: Path, dest: str, *, pinned=True):
        return run_command([*ht, "detect", frames, "--out", runs / f"{dest}.json", "--force"],
                           pinned=pinned, core=core)

    def seq(scenario: str, size: tuple, frames: int, focal: float | None = None):
        cfg = SynthConfig(scenario=scenario, light="side", frames=frames, width=size[0],
                          height=size[1], focal=focal)
        return cache.get(cfg)

    def clicks_args(folder: Path, overlay: bool) -> list:
        return ["--strategy", "image", "--init", folder / "init.json", "--camera",
                folder / "camera.json", *([] if overlay else ["--no-overlay"])]

    def say(row: dict) -> None:
        log(f"  {row['mode']:<9} {row['input']:<28} {row['cores']:<10} "
            f"overlay {'on ' if row['overlay'] else 'off'} {row['whole_ms']:7.1f} ms/frame "
            f"({row['whole_fps']:5.1f} fps, thread {row['thread_fps']:5.1f}), detector alone "
            f"{row['detector_fps']:5.1f} fps, load {row['load'][0]:.1f}")

    # from clicks: every scenario, overlay on and off, one core
    starts: dict = {}
    for scenario in plan.scenarios if "clicks" in plan.parts else ():
        s, folder = seq(scenario, plan.size, plan.frames)
        det = detect(folder / "frames", f"clicks-{scenario}")
        for overlay in (True, False):
            extra = clicks_args(folder, overlay)
            if overlay not in starts:
                starts[overlay] = track(folder / "frames", f"start-{overlay}", extra, max_frames=1)
            run = track(folder / "frames", f"clicks-{scenario}-{overlay}", extra)
            row = _row("clicks", scenario, run.tracked or len(s), run, starts[overlay], det,
                       size=list(plan.size))
            result["clicks"].append(row)
            say(row)

    # image sizes, the hand the same size in pixels (where it fits)
    for w, h in plan.sizes if "sizes" in plan.parts else ():
        focal = None if (w, h) == (640, 480) else REFERENCE_FOCAL
        if h < 480 or w < 640:  # the hand would not fit: the 60 degree camera, hand smaller
            focal = None
        s, folder = seq(plan.size_scenario, (w, h), plan.frames, focal)
        extra = clicks_args(folder, True)
        start = track(folder / "frames", f"start-{w}x{h}", extra, max_frames=1)
        run = track(folder / "frames", f"size-{w}x{h}", extra)
        row = _row("size", f"{plan.size_scenario} {w}x{h}", run.tracked or len(s), run, start, None,
                   size=[w, h], focal_px=float(s.camera.fx), hand_px=_hand_px(s))
        result["sizes"].append(row)
        say(row)
    ref = next((r for r in result["sizes"] if r["size"] == [640, 480]), None)
    for r in result["sizes"]:
        r["vs_640x480"] = r["whole_ms"] / ref["whole_ms"] if ref else float("nan")

    # length: one sequence played forwards and backwards
    lengths = plan.lengths if "lengths" in plan.parts else ()
    if lengths:
        s, folder = seq(plan.size_scenario, plan.size, plan.frames)
        extra = clicks_args(folder, True)
        start = track(folder / "frames", "start-length", extra, max_frames=1)
    for n in lengths:
        frames = pingpong_folder(folder / "frames", n, out / "long" / f"{n}")
        run = track(frames, f"length-{n}", extra)
        row = _row("length", f"{plan.size_scenario} looped", run.tracked or n, run, start, None,
                   size=list(plan.size))
        result["lengths"].append(row)
        say(row)

    # the built-in detector on the real clips: one core with and without the overlay, and
    # two cores
    for pinned, overlay in ((True, True), (True, False), (False, True)):
        rows = []
        for clip in clips if "detector" in plan.parts else ():
            extra = [] if overlay else ["--no-overlay"]
            name = clip.name.replace("/", "-")
            tag = f"{name}-{overlay}-{'pin' if pinned else 'all'}"
            start = track(clip.video, f"start-{tag}", extra, pinned=pinned, max_frames=1)
            det = detect(clip.video, f"detect-{tag}", pinned=pinned)
            run = track(clip.video, f"detector-{tag}", extra, pinned=pinned)
            frames = run.tracked or len(clip.labels_px)
            rows.append(_row("detector", clip.name, frames, run, start, det))
        if rows:
            result["detector_clips"] += rows
            result["detector"].append(_sum_rows("detector", rows))
            say(result["detector"][-1])
    result["load_end"] = os.getloadavg()
    return result


def _f(v: float, digits: int = 1) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def speed_markdown(result: dict) -> str:
    """The speed tables (Markdown) with the load average beside them."""
    main = result["clicks"] + result["detector"]
    stages = list(dict.fromkeys(k for r in main + result["sizes"] + result["lengths"]
                                for k in r["stage_ms"]))
    header = ["mode", "input", "frames", "cores", "overlay", "start-up s",
              "whole command ms/frame", "fps", "CPU ms/frame", "tracking thread fps",
              *[f"{s} ms" for s in stages], "overlay thread ms", "detector alone fps",
              "fps / detector alone", "peak RSS MB", "load avg 1 min"]

    def cells(r):
        return [r["mode"], r["input"], str(r["frames"]), r["cores"],
                "on" if r["overlay"] else "off", _f(r["startup_s"], 2), _f(r["whole_ms"]),
                _f(r["whole_fps"]), _f(r["cpu_ms"]), _f(r["thread_fps"]),
                *[_f(r["stage_ms"].get(s, float("nan"))) for s in stages],
                _f(r["overlay_ms"]), _f(r["detector_fps"]), _f(r["ratio"], 2),
                _f(r["peak_rss_mb"], 0),
                f"{r['load'][0]:.1f}-{r['load_after'][0]:.1f}" if r["load"] else "-"]

    la, lb = result["load_start"], result["load_end"]
    parts = [f"Load average (1, 5, 15 min): {la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f} at the start, "
             f"{lb[0]:.2f}, {lb[1]:.2f}, {lb[2]:.2f} at the end; the last column is each "
             "run's 1-minute load before -> after it (a shared machine: noisy figures).", "",
             "The detector alone (`handtrack detect`: MediaPipe Hands' two networks in its "
             "tracking pipeline, decode included) stands in for MediaPipe Hands' own rate; "
             f"MediaPipe Hands 0.10.21 itself measured {MEDIAPIPE_FPS:g} fps on the synthetic "
             "frames, one core, model_complexity=1, PNG decode included (issue 20).", ""]
    if main:
        parts += ["### Whole command, per frame after start-up", "",
                  markdown_table(header, [cells(r) for r in main], "lllll" + "r" * (
                      len(header) - 5)), ""]
    if result["sizes"]:
        h2 = ["image size", "focal px", "hand px (diagonal)", "frames", "whole command ms/frame",
              "vs 640x480", "CPU ms/frame", "tracking thread fps",
              *[f"{s} ms" for s in stages], "overlay thread ms", "load avg 1 min"]
        body = [[f"{r['size'][0]}x{r['size'][1]}", _f(r["focal_px"]), _f(r["hand_px"], 0),
                 str(r["frames"]), _f(r["whole_ms"]), _f(r["vs_640x480"], 2), _f(r["cpu_ms"]),
                 _f(r["thread_fps"]), *[_f(r["stage_ms"].get(s, float("nan"))) for s in stages],
                 _f(r["overlay_ms"]), f"{r['load'][0]:.1f}-{r['load_after'][0]:.1f}"]
                for r in result["sizes"]]
        parts += ["### Image size (one core, overlay on)", "", markdown_table(h2, body), ""]
    if result["lengths"]:
        h3 = ["frames", "whole command ms/frame", "CPU ms/frame", "tracking thread fps",
              "peak RSS MB", "load avg 1 min"]
        body = [[str(r["frames"]), _f(r["whole_ms"]), _f(r["cpu_ms"]), _f(r["thread_fps"]),
                 _f(r["peak_rss_mb"], 0), f"{r['load'][0]:.1f}-{r['load_after'][0]:.1f}"]
                for r in result["lengths"]]
        parts += ["### Length (one core, overlay on, a sequence played forwards and backwards)",
                  "", markdown_table(h3, body), ""]
    if result.get("detector_skipped"):
        parts += [f"Detector runs skipped: {result['detector_skipped']}.", ""]
    return "\n".join(parts)


def plot_speed(result: dict, path: Path) -> Path:
    """Time per frame against image size and against length (with peak memory)."""
    from .plots import _plt, _save

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    sz = [r for r in result["sizes"] if r["returncode"] == 0]
    if sz:
        mp = [r["size"][0] * r["size"][1] / 1e6 for r in sz]
        axes[0].plot(mp, [r["whole_ms"] for r in sz], "C0o-", label="whole command")
        axes[0].plot(mp, [1e3 / r["thread_fps"] for r in sz], "C1s--",
                     label="tracking thread")
        axes[0].plot(mp, [r["cpu_ms"] for r in sz], "C2d:", label="CPU, every thread")
        for x, r in zip(mp, sz, strict=True):
            axes[0].annotate(f"{r['size'][0]}x{r['size'][1]}\n{r['vs_640x480']:.2f}x",
                             (x, r["whole_ms"]), fontsize=7, textcoords="offset points",
                             xytext=(4, 4))
        axes[0].set_xlabel("image size (megapixels), hand the same size in pixels")
        axes[0].legend(fontsize=8)
    axes[0].set_ylabel("ms per frame, one core")
    ln = [r for r in result["lengths"] if r["returncode"] == 0]
    if ln:
        n = [r["frames"] for r in ln]
        axes[1].semilogx(n, [r["whole_ms"] for r in ln], "C0o-", label="whole command")
        axes[1].semilogx(n, [r["cpu_ms"] for r in ln], "C2d:", label="CPU, every thread")
        axes[1].legend(fontsize=8, loc="lower left")
        axes[1].set_ylabel("ms per frame, one core")
        twin = axes[1].twinx()
        twin.semilogx(n, [r["peak_rss_mb"] for r in ln], "C3^:", label="peak RSS")
        twin.set_ylabel("peak resident memory (MB)")
        twin.set_ylim(bottom=0.0)
        axes[1].set_xlabel("frames in the input")
    for ax in axes:
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    la = result["load_start"]
    fig.suptitle(f"handtrack track as a process, from clicks (load average {la[0]:.1f} at the "
                 "start)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
