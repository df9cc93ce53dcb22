"""A whole batch: which inputs are done, the tasks of the rest, the index as they end.

:func:`run_batch` is what ``handtrack batch`` runs: it skips the inputs whose
``DIR/<name>/.done.json`` holds this run's options hash, removes what killed runs left in
``DIR/.partial/``, runs the rest on the engine (:func:`~handtrack.batch.engine.run_tasks`)
and rewrites the index each time one ends.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError
from .engine import run_tasks
from .index import write_index
from .inputs import BatchInput, file_digest
from .task import PARTIAL, VideoResult, VideoTask, read_marker

__all__ = ["BatchSummary", "options_hash", "plan", "run_batch"]


def options_hash(options: dict, files: dict) -> str:
    """SHA-256 of the tracking options and the bytes of the per-input files, hex.

    The input's own path is left out, so that a moved data folder still resumes.
    """
    text = json.dumps({"options": options,
                       "files": {k: file_digest(Path(v)) for k, v in sorted(files.items())}},
                      sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()


def _skipped(marker: dict, reason: str) -> VideoResult:
    keys = ("frames", "lost", "video_fps", "fps", "wall_s", "cpu_s", "rss_mb", "rss_peak_mb",
            "attempt", "worker", "finished")
    keep = {k: marker.get(k) for k in keys}
    return VideoResult(marker.get("name", ""), marker.get("input", ""), "skipped", reason,
                       outputs=list(marker.get("outputs", [])), **keep)


def plan(inputs: list[BatchInput], out: Path, *, options: dict, camera: str | None,
         force: bool) -> tuple[list[VideoResult], list[VideoTask]]:
    """The index's first rows (every input, the done ones skipped) and the tasks to run."""
    rows, tasks = [], []
    for item in inputs:
        files = {k: str(v) for k, v in item.files.items()}
        if camera is not None and "camera" not in files:
            files["camera"] = camera
        try:
            digest = options_hash(options, files)
        except OSError as err:
            rows.append(VideoResult(item.name, str(item.path), "failed",
                                    f"{err.filename}: cannot read ({err.strerror})"))
            continue
        marker = None if force else read_marker(out / item.name)
        if marker is not None and marker.get("options_hash") == digest:
            rows.append(_skipped(marker, f"done earlier ({item.name}/.done.json)"))
            continue
        if marker is not None:
            rows.append(_skipped(marker, "done earlier with other options; --force redoes it"))
            continue
        rows.append(VideoResult(item.name, str(item.path), "pending"))
        tasks.append(VideoTask(item.name, str(item.path), str(out), options, files, digest))
    return rows, tasks


class BatchSummary:
    """What :func:`run_batch` returns: the rows, the engine, the wall time (seconds)."""

    def __init__(self, rows: list[VideoResult], engine: str, seconds: float):
        self.rows = rows
        self.engine = engine
        self.seconds = seconds

    def count(self, status: str) -> int:
        """How many inputs ended with ``status``."""
        return sum(r.status == status for r in self.rows)


def _progress(total: int, quiet: bool) -> tuple[Callable[[VideoResult], None], Callable[[], None]]:
    """A tqdm bar of the batch on stderr (an interactive terminal only): videos, frames, rate."""
    if quiet or not sys.stderr.isatty() or total == 0:
        return (lambda r: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=total, unit="video", file=sys.stderr, dynamic_ncols=True)
    frames = [0]

    def update(result: VideoResult) -> None:
        frames[0] += result.frames or 0
        rate = frames[0] / bar.format_dict["elapsed"] if bar.format_dict["elapsed"] else 0.0
        bar.set_postfix_str(f"{frames[0]} frames, {rate:.1f} frames/s", refresh=False)
        bar.update(1)

    return update, bar.close


def run_batch(inputs: list[BatchInput], out: str | Path, *, options: dict,
              camera: str | None = None, force: bool = False, workers: int = 0,
              address: str | None = None, retries: int = 2, quiet: bool = True) -> BatchSummary:
    """Track every input into ``out/<name>/``, skipping the done ones, the index kept current.

    Parameters
    ----------
    inputs : list of BatchInput
        From :func:`~handtrack.batch.inputs.expand_inputs`.
    out : path
        The batch's ``DIR``; made if missing.
    options : dict
        ``handtrack track``'s parsed options without the per-input ones (:class:`VideoTask`).
    camera : str, optional
        ``--camera``, for the inputs with no camera file beside them.
    force : bool
        Redo the inputs already done.
    workers, address, retries
        The engine's (:func:`~handtrack.batch.engine.run_tasks`).
    quiet : bool
        No progress bar.

    Raises
    ------
    InputError
        ``out`` is not a folder that can be written.
    """
    t0 = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(out, f"cannot make the folder: {err.strerror or err}") from None
    shutil.rmtree(out / PARTIAL, ignore_errors=True)  # what killed runs left: never complete
    rows, tasks = plan(inputs, out, options=options, camera=camera, force=force)
    where = {r.name: i for i, r in enumerate(rows)}
    engine = "none: every input done" if not tasks else "starting"
    write_index(out, rows, engine=engine)
    update, close = _progress(len(tasks), quiet)

    def on_result(result: VideoResult) -> None:
        rows[where[result.name]] = result
        write_index(out, rows, engine=engine)
        update(result)

    try:
        if tasks:
            engine = "in this process" if workers == 0 and address is None else "Dask"
            engine = run_tasks(tasks, on_result, workers=workers, address=address,
                               retries=retries)
            write_index(out, rows, engine=engine)
    finally:
        close()
    shutil.rmtree(out / PARTIAL, ignore_errors=True)
    return BatchSummary(rows, engine, time.perf_counter() - t0)
