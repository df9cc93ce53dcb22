"""``handtrack demo --out DIR``: the main job on the embedded synthetic default.

Until the tracker exists this synthesises the ``rotate-flex`` sequence (Fig. 3) with a
10 % shape error into ``DIR/sequence`` and writes its ground truth in the poses format
(``DIR/poses.json``) and as a wire-frame overlay (``DIR/overlay.mp4``). The demo
rewrites its own outputs on every run; other files in ``DIR`` are left alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from .errors import InputError
from .io import open_frames, write_poses
from .overlay import write_overlay_video
from .synth import SynthConfig, synthesize, write_sequence

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``handtrack demo``."""
    parser.add_argument(
        "--out", default="out/demo", metavar="DIR", help="output folder (default out/demo)"
    )
    parser.add_argument("--frames", type=int, default=None, help="frames (default 60)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--png", action="store_true", help="also write DIR/overlay/*.png")


def run(args: argparse.Namespace) -> int:
    """Synthesise, then write the ground truth as poses and as an overlay video."""
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    config = SynthConfig(scenario="rotate-flex", seed=args.seed, frames=args.frames)
    seq = synthesize(config.validate())
    start = time.perf_counter()
    seq_dir = write_sequence(seq, out / "sequence", force=True)
    t_synth = time.perf_counter() - start
    poses = dataclasses.replace(seq.groundtruth, kind="poses")
    write_poses(out / "poses.json", poses)
    video = write_overlay_video(
        open_frames(seq_dir / "frames"),
        poses,
        seq.model,
        seq.camera,
        out / "overlay.mp4",
        png_dir=out / "overlay" if args.png else None,
    )
    print(f"sequence: {seq_dir} ({len(seq)} frames, {1000 * t_synth / len(seq):.0f} ms/frame)")
    print(f"poses:    {out / 'poses.json'} (ground truth until the tracker exists)")
    print(f"overlay:  {video}" + (f" and {out / 'overlay'}/*.png" if args.png else ""))
    return 0
