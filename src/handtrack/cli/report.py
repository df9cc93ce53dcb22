"""``handtrack report RUN_DIR``: a run's self-contained HTML report (:mod:`handtrack.report`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack report``."""
    parser.add_argument("run_dir", metavar="RUN_DIR",
                        help="a folder handtrack track wrote (poses.json, overlay.mp4)")
    parser.add_argument("--out", default=None, metavar="FILE.html",
                        help="the page to write (default RUN_DIR/report.html)")
    parser.add_argument("--force", action="store_true", help="overwrite an earlier report")


def run(args: argparse.Namespace) -> int:
    """Check the inputs, then write the page."""
    from ..report import write_report

    out = Path(args.out) if args.out is not None else Path(args.run_dir) / "report.html"
    if out.is_dir():
        raise InputError(out, "is a folder, expected a file name")
    if out.exists() and not args.force:
        raise InputError(out, "exists; use --force to overwrite")
    path = write_report(args.run_dir, out=out)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB, self-contained)")
    return 0
