"""How the cost per frame grows with image size and with sequence length.

* :func:`resolution_scaling` tracks the same synthetic sequence drawn at several image
  sizes (the camera keeps its 60 degree field of view, so the hand covers the same
  fraction of the image and ``(w/640)^2`` times the pixels).
* :func:`length_scaling` tracks one long sequence made by playing a short synthetic
  sequence forwards and backwards (:class:`LoopedFrames`; the motion stays smooth at the
  turns and the ground truth is known throughout) and reads, at checkpoints such as
  100, 1,000 and 10,000 frames, the time per frame of the last block of frames, the
  resident memory, and the error over the block. A tracker whose per-frame cost or
  memory grew with the sequence, or that drifted, would show it here.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator

import numpy as np

from ..io import FrameSource, open_frames
from ..pipeline import execute
from ..run import plan
from ..tracking import TrackerConfig
from .machine import rss_mb
from .specs import BenchRun
from .suite import SequenceCache, run_one

__all__ = ["LoopedFrames", "length_scaling", "pingpong_index", "resolution_scaling"]


def resolution_scaling(
    cache: SequenceCache,
    sizes: tuple = ((320, 240), (640, 480), (1280, 720)),
    frames: int = 60,
    scenario: str = "rotate-flex",
    light: str = "side",
    base: TrackerConfig | None = None,
    log: Callable[[str], None] | None = None,
) -> list[dict]:
    """Cost per frame (by stage) and accuracy of one sequence at several image sizes.

    Every cue, shape refinement and second-order dynamics (the tracker's defaults).

    Returns
    -------
    list of dict
        Per size: ``width``, ``height``, ``frames``, ``fps``, ``stage_ms``, ``mpjpe_mm``,
        ``err2d_px`` (and ``error`` when the run failed).
    """
    log = log or (lambda msg: None)
    rows = []
    for w, h in sizes:
        spec = BenchRun(scenario, light, frames=frames, size=(int(w), int(h)))
        r = run_one(spec, cache, base)
        row = {"width": int(w), "height": int(h), "frames": frames, "fps": r.fps,
               "stage_ms": r.stage_ms, "error": r.error,
               "mpjpe_mm": r.evaluation.mpjpe_mm if r.evaluation else float("nan"),
               "err2d_px": r.evaluation.err2d_px if r.evaluation else float("nan")}
        rows.append(row)
        total = r.stage_ms.get("total", float("nan"))
        log(f"  {w}x{h}: {total:6.1f} ms/frame ({r.fps:.1f} fps), MPJPE {row['mpjpe_mm']:.1f} mm")
    return rows


def pingpong_index(k: int, n: int) -> int:
    """Source frame of frame ``k`` when ``n`` frames play forwards, backwards, forwards...

    ``0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...`` (period ``2 (n - 1)``).
    """
    if n < 2:
        return 0
    p = k % (2 * (n - 1))
    return p if p < n else 2 * (n - 1) - p


class LoopedFrames(FrameSource):
    """``total`` frames of a folder played forwards and backwards (each frame re-read).

    Parameters
    ----------
    src : FrameSource
        A folder of frames.
    total : int
    """

    def __init__(self, src: FrameSource, total: int):
        if src.kind != "folder":
            raise ValueError("LoopedFrames needs a folder of frames")
        super().__init__(src.path, "loop", src.files, src._first, src.fps)
        self._src = src
        self.total = int(total)

    def __len__(self) -> int:
        return self.total

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        n = len(self._src)
        for k in range(self.total):
            yield k, self._src.read(pingpong_index(k, n))


def _kept_bytes(result) -> int:
    """Approximate bytes a run keeps per frame (one FrameResult)."""
    arrays = (result.q, result.joints3d, result.joints2d, result.shape, result.locked)
    dicts = (result.residual_px, result.n_rows, result.timings)
    return int(sum(a.nbytes + 112 for a in arrays)
               + sum(sys.getsizeof(d) + 100 * len(d) for d in dicts) + 200)


def length_scaling(
    cache: SequenceCache,
    lengths: tuple = (100, 1000, 10000),
    block: int = 100,
    size: tuple = (640, 480),
    base_frames: int = 60,
    scenario: str = "rotate-flex",
    light: str = "side",
    base: TrackerConfig | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Time per frame, memory and error along one long looped sequence.

    One run of ``max(lengths)`` frames (every cue, refinement, second order) of a
    ``base_frames``-frame sequence played forwards and backwards; figures are read at
    each checkpoint of ``lengths`` (multiples of ``block``).

    Returns
    -------
    dict
        ``points``: per checkpoint ``frames``, ``block_ms`` (mean time per frame over the
        last ``block`` frames), ``mean_ms`` (over all frames so far), ``rss_mb`` and
        ``peak_rss_mb``, ``block_mpjpe_mm`` and ``block_err2d_px`` (error over the last
        block); ``blocks``: the same per block for the plot; ``kept_bytes_per_frame``
        (what the pipeline keeps per tracked frame for ``poses.json``), ``seconds`` and the
        run's settings.
    """
    log = log or (lambda msg: None)
    lengths = tuple(sorted(int(n) for n in lengths))
    if any(n % block for n in lengths):
        raise ValueError(f"every length must be a multiple of the block ({block})")
    spec = BenchRun(scenario, light, frames=base_frames, size=tuple(size))
    seq, folder = cache.get(spec.synth_config())
    total = lengths[-1]
    frames = LoopedFrames(open_frames(folder / "frames"), total + 1)
    marks: list[tuple[int, float, float, float]] = []  # (tracked frames, time, rss, peak)
    t0 = time.perf_counter()
    run = execute(plan(frames, seq.camera, init=seq.init, config=spec.tracker_config(base),
                       max_frames=total + 1), progress=_checkpoints(marks, block, total, log))
    seconds = time.perf_counter() - t0
    blocks = _blocks(marks, *_frame_errors(run.poses, seq))
    points = _points(blocks, marks, lengths)
    for p in points:
        log(f"  {p['frames']:6d} frames: {p['block_ms']:6.1f} ms/frame (last {block}), "
            f"{p['mean_ms']:6.1f} mean, RSS {p['rss_mb']:.0f} MB, "
            f"error {p['block_mpjpe_mm']:.1f} mm")
    return {
        "points": points,
        "blocks": blocks,
        "block": block,
        "size": list(size),
        "scenario": scenario,
        "light": light,
        "base_frames": base_frames,
        "seconds": seconds,
        "rss_at_start_mb": marks[0][2],
        "kept_bytes_per_frame": _kept_bytes(run.results[-1]),
    }


def _checkpoints(marks: list, block: int, total: int,
                 log: Callable[[str], None]) -> Callable[[int, float], None]:
    """A run's progress callback that appends to ``marks`` every ``block`` frames.

    Each mark is (frames tracked after the initial fit, time, RSS, peak RSS); a line goes to
    ``log`` every 1,000 frames, at most every 30 s.
    """
    t_report = [time.perf_counter()]

    def progress(done: int, fps: float) -> None:
        n = done - 1  # frames tracked after the initial fit
        if n == 0 or n % block == 0:
            marks.append((n, time.perf_counter(), *rss_mb()))
        if n and n % 1000 == 0 and time.perf_counter() - t_report[0] > 30:
            t_report[0] = time.perf_counter()
            log(f"  {n} / {total} frames, {fps:.1f} fps, RSS {marks[-1][2]:.0f} MB")

    return progress


def _frame_errors(poses, seq) -> tuple[np.ndarray, np.ndarray]:
    """Mean 3D (mm) and 2D (px) joint error of every tracked frame of the looped sequence."""
    gt_idx = np.array([pingpong_index(int(k), len(seq)) for k in poses.index])
    gt = seq.groundtruth
    err3d = np.linalg.norm(poses.joints3d - gt.joints3d[gt_idx], axis=-1).mean(axis=1)
    err2d = np.linalg.norm(poses.joints2d - gt.joints2d[gt_idx], axis=-1).mean(axis=1)
    return err3d, err2d


def _blocks(marks: list, err3d: np.ndarray, err2d: np.ndarray) -> list[dict]:
    """Per block between consecutive marks: time per frame, memory and error over the block."""
    blocks = []
    for (n0, t_a, _, _), (n1, t_b, rss, peak) in zip(marks[:-1], marks[1:], strict=True):
        sl = slice(n0 + 1, n1 + 1)  # results[0] is the initial fit
        blocks.append({"frames": n1, "block_ms": 1e3 * (t_b - t_a) / (n1 - n0),
                       "rss_mb": rss, "peak_rss_mb": peak,
                       "block_mpjpe_mm": float(err3d[sl].mean()),
                       "block_err2d_px": float(err2d[sl].mean())})
    return blocks


def _points(blocks: list[dict], marks: list, lengths: tuple) -> list[dict]:
    """The blocks that end at a checkpoint of ``lengths``, with ``mean_ms`` over all so far."""
    t_first = marks[0][1]
    points = []
    for b in blocks:
        if b["frames"] in lengths:
            t_at = next(t for n, t, _, _ in marks if n == b["frames"])
            points.append(b | {"mean_ms": 1e3 * (t_at - t_first) / b["frames"]})
    return points
