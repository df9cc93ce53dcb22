"""``DIR/index.csv`` and ``DIR/index.json``: every input of a batch and what became of it.

Both are rewritten whole, atomically (a temporary file, then a rename), each time an
input finishes, so a reader never sees half a file (``docs/formats.md``).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ..io import write_json
from ..io._atomic import write_atomically
from .task import VideoResult

__all__ = ["COLUMNS", "write_index"]

#: The columns of ``index.csv``, in order (``outputs`` joined with ``;``).
COLUMNS = ("name", "status", "reason", "frames", "lost", "video_fps", "fps", "wall_s",
           "cpu_s", "rss_mb", "rss_peak_mb", "attempt", "worker", "input", "outputs", "finished")


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return ";".join(map(str, value))
    return str(value)


def write_index(out: Path, rows: list[VideoResult], *, engine: str) -> None:
    """Write ``out/index.json`` and ``out/index.csv`` of ``rows`` (in the inputs' order).

    Parameters
    ----------
    out : Path
        The batch's ``DIR``.
    rows : list of VideoResult
    engine : str
        How the batch runs (``"dask LocalCluster, 2 workers"``, ``"in this process"``).
    """
    counts: dict[str, int] = {}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    write_json(out / "index.json", {
        "format": "handtrack/batch-index/1", "engine": engine,
        "counts": {k: counts.get(k, 0) for k in ("done", "failed", "skipped", "pending")},
        "inputs": [r.row() for r in rows],
    })
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for r in rows:
        row = r.row()
        writer.writerow([_cell(row[c]) for c in COLUMNS])
    text = buf.getvalue()
    write_atomically(out / "index.csv", lambda tmp: tmp.write_text(text, encoding="utf-8"))
