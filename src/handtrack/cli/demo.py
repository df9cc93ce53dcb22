"""``handtrack demo --out DIR``: the main job on the embedded synthetic default.

Synthesises the ``rotate-flex`` sequence of the paper's Fig. 3 (the hand turns, the
fingers bend toward the thumb and back) with a 10 % shape error and a side light into
``DIR/sequence``, tracks it from its noisy initial clicks with every cue and shape
refinement, writes ``DIR/poses.json`` and ``DIR/overlay.mp4`` (the projected wireframe,
as in Fig. 3), evaluates the poses against the ground truth and prints the table. The
demo rewrites its own outputs on every run; other files in ``DIR`` are left alone.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import InputError

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``handtrack demo``."""
    parser.add_argument(
        "--out", default="out/demo", metavar="DIR", help="output folder (default out/demo)"
    )
    parser.add_argument("--frames", type=int, default=None,
                        help="frames (default: the scenario's, 60)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--png", action="store_true", help="also write DIR/overlay/*.png")


def run(args: argparse.Namespace) -> int:
    """Synthesise, track, evaluate."""
    from ..io import read_poses
    from ..metrics import evaluate
    from ..pipeline import execute
    from ..run import plan
    from ..synth import SynthConfig, synthesize, write_sequence
    from ._progress import stderr_progress

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    if args.frames is not None and args.frames < 2:
        raise InputError("--frames", f"must be at least 2, got {args.frames}")
    config = SynthConfig(scenario="rotate-flex", seed=args.seed, frames=args.frames,
                         light="side", shape_error=0.1)
    start = time.perf_counter()
    seq = synthesize(config.validate())
    seq_dir = write_sequence(seq, out / "sequence", force=True)
    t_synth = time.perf_counter() - start
    print(f"sequence: {seq_dir} ({len(seq)} frames of rotate-flex, side light, 10 % shape "
          f"error; {1000 * t_synth / len(seq):.0f} ms/frame to synthesise)")
    update, close = stderr_progress(len(seq))
    try:
        result = execute(plan(seq_dir / "frames", seq.camera, init=seq.init, strategy="image",
                              out=out, png=args.png, force=True), progress=update)
    finally:
        close()
    gt = read_poses(seq_dir / "groundtruth.json")
    idx = result.poses.index
    ev = evaluate(result.poses.joints3d, gt.joints3d[idx], result.poses.joints2d,
                  gt.joints2d[idx])
    print(f"tracked:  {len(result.results)} frames at {result.fps:.1f} fps "
          f"(initial fit {result.init_rms_px:.2f} px rms)")
    print(f"poses:    {out / 'poses.json'}")
    pngs = f" and {out / 'overlay'}/*.png" if args.png else ""
    print(f"overlay:  {out / 'overlay.mp4'}{pngs}")
    print()
    print(ev.table())
    return 0
