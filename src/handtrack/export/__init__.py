"""Exports of a pose sequence for other tools: BVH, CSV and a flat JSON (``docs/formats.md``).

Free functions over a :class:`~handtrack.io.PoseSequence` (what ``poses.json`` holds):
:func:`write_bvh` (the skeleton and its motion, :mod:`handtrack.export.bvh`),
:func:`write_csv` and :func:`write_table_json` (a row a frame,
:mod:`handtrack.export.table`), and :func:`write_export`, which picks one by name (bvhio
writes the BVH, pandas the tables; each is imported where it is used).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import PoseSequence
from ..outputs import EXPORTS as SUFFIXES
from ._files import DEFAULT_FPS
from .bvh import CAMERA_TO_BVH, BvhMotion, bvh_motion, write_bvh
from .table import pose_table, table_columns, write_csv, write_table_json

__all__ = [
    "CAMERA_TO_BVH",
    "DEFAULT_FPS",
    "FORMATS",
    "SUFFIXES",
    "BvhMotion",
    "bvh_motion",
    "export_path",
    "pose_table",
    "table_columns",
    "write_bvh",
    "write_csv",
    "write_export",
    "write_table_json",
]

#: The export formats (:data:`SUFFIXES`: the suffix of each one's file beside the poses
#: file, ``poses.bvh``, ...; the flat JSON is ``poses.table.json``, so that it never takes
#: ``poses.json``'s place).
FORMATS = tuple(SUFFIXES)


def export_path(poses_path: str | Path, fmt: str) -> Path:
    """The export's default file beside a poses file.

    ``DIR/poses.json`` -> ``DIR/poses.bvh``, ``DIR/poses.csv``, ``DIR/poses.table.json``.
    """
    poses_path = Path(poses_path)
    return poses_path.with_name(poses_path.name.split(".")[0] + SUFFIXES[fmt])


def write_export(fmt: str, path: str | Path, poses: PoseSequence, *, fps: float | None = None,
                 camera_rotation: np.ndarray | None = None) -> Path:
    """Write ``poses`` in format ``fmt`` (a key of :data:`FORMATS`) to ``path``, atomically.

    ``fps`` (default ``poses.fps``, else 30) sets the BVH's frame time and the tables'
    ``time_s``; ``camera_rotation`` is for the BVH (:func:`bvh_motion`).
    """
    if fmt == "bvh":
        return write_bvh(path, poses, fps=fps, camera_rotation=camera_rotation)
    if fmt == "csv":
        return write_csv(path, poses, fps=fps)
    if fmt == "json":
        return write_table_json(path, poses, fps=fps)
    raise ValueError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
