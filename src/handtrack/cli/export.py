"""``handtrack export POSES --format bvh|csv|json``: poses for animation tools and tables.

The formats are in ``docs/formats.md``; the writers in :mod:`handtrack.export`.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import InputError

__all__ = ["check_fps", "configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack export``."""
    from ..export import FORMATS

    parser.add_argument("poses", metavar="POSES", help="poses.json (or groundtruth.json)")
    parser.add_argument("--format", required=True, choices=tuple(FORMATS),
                        help="bvh: the skeleton and its motion (Blender, Unity, ...); csv: a "
                             "row a frame (joints in mm and px, angles in degrees); json: "
                             "the same table as a list of objects")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="the file to write (default beside POSES: poses.bvh, poses.csv, "
                             "poses.table.json)")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate, for the BVH's frame time and the tables' time_s "
                             "(default: the poses file's, else 30)")
    parser.add_argument("--camera", default=None, metavar="CAMERA",
                        help="camera.json, for a camera with extrinsics (R): the BVH's "
                             "rotations are then turned into the camera frame (default: the "
                             "poses' world frame is the camera frame)")
    parser.add_argument("--force", action="store_true", help="overwrite FILE")


def check_fps(fps: float | None) -> None:
    """Refuse a frame rate outside 1 to 1000 fps (None: the default is taken)."""
    if fps is not None and not (math.isfinite(fps) and 1.0 <= fps <= 1000.0):
        raise InputError("--fps", f"must be a frame rate in [1, 1000], got {fps}")


def run(args: argparse.Namespace) -> int:
    """Check the inputs, then write one export of the poses file."""
    from ..export import export_path, write_export
    from ..io import read_camera, read_poses

    source = Path(args.poses)
    out = Path(args.out) if args.out is not None else export_path(source, args.format)
    if out.resolve() == source.resolve():
        raise InputError(out, "is the poses file itself; give another --out")
    if out.is_dir():
        raise InputError(out, "is a folder, expected a file name")
    if out.exists() and not args.force:
        raise InputError(out, "exists; use --force to overwrite")
    check_fps(args.fps)
    poses = read_poses(source)
    rotation = read_camera(args.camera).R if args.camera is not None else None
    write_export(args.format, out, poses, fps=args.fps, camera_rotation=rotation)
    print(f"wrote {out} ({len(poses)} frames, {args.format})")
    return 0
