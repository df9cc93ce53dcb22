"""``handtrack synth SCENARIO OUT``: render a synthetic sequence with ground truth."""

from __future__ import annotations

import argparse
import re
import sys
import time

from ..errors import InputError, OptionError

__all__ = ["configure", "parse_size", "run"]


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; an ``argparse`` type (one-line error otherwise)."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``handtrack synth``."""
    from ..synth.images import BACKGROUNDS, LIGHTS
    from ..synth.scenarios import DEFAULT_FRAMES, SCENARIOS

    frames = ", ".join(f"{k} {v}" for k, v in DEFAULT_FRAMES.items())
    parser.add_argument(
        "scenario", choices=SCENARIOS, metavar="SCENARIO", help=f"one of: {', '.join(SCENARIOS)}"
    )
    parser.add_argument("out", metavar="OUT", help="output folder (must be missing or empty)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        help=f"number of frames (default per scenario: {frames})",
    )
    parser.add_argument(
        "--size",
        type=parse_size,
        default=(640, 480),
        metavar="WxH",
        help="image size (default 640x480; 60 degree horizontal field of view)",
    )
    parser.add_argument(
        "--focal",
        type=float,
        default=None,
        metavar="PX",
        help="focal length in pixels instead of the 60 degree field of view: the hand keeps "
        "its size in pixels at any --size (554.3 is 640x480's)",
    )
    parser.add_argument(
        "--hold",
        type=int,
        default=0,
        metavar="N",
        help="hold the last pose for N more frames (default 0)",
    )
    parser.add_argument(
        "--light",
        choices=tuple(LIGHTS),
        default="top",
        help="top: from above the camera; side: strong shading change",
    )
    parser.add_argument(
        "--shape-error",
        type=float,
        default=0.1,
        metavar="F",
        help="fraction in [0, 0.5] by which each part of the true hand "
        "differs from the default model (default 0.1)",
    )
    parser.add_argument(
        "--init-noise",
        type=float,
        default=3.0,
        metavar="PX",
        help="std of the simulated clicks in init.json, px (default 3)",
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=2.0,
        metavar="SIGMA",
        help="sensor noise, grey levels (default 2)",
    )
    parser.add_argument("--background", choices=BACKGROUNDS, default="plain")
    parser.add_argument(
        "--hand", choices=("right", "left"), default="right", help="handedness (default right)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite a sequence already in OUT")
    parser.add_argument("--quiet", action="store_true", help="no progress output")


def run(args: argparse.Namespace) -> int:
    """Synthesise and write the sequence; errors are :class:`~handtrack.errors.InputError`."""
    from ..kinematics import hand_length
    from ..synth.sequence import SynthConfig, synthesize, write_sequence

    width, height = args.size
    config = SynthConfig(
        scenario=args.scenario,
        seed=args.seed,
        frames=args.frames,
        hold=args.hold,
        width=width,
        height=height,
        light=args.light,
        shape_error=args.shape_error,
        init_noise=args.init_noise,
        noise=args.noise,
        background=args.background,
        handedness=args.hand,
        focal=args.focal,
    )
    try:
        config.validate()
    except OptionError as err:  # the fields the command's flags name otherwise
        flag = {"scenario": "SCENARIO", "handedness": "--hand"}.get(err.option)
        if flag is None:
            raise
        raise InputError(flag, err.problem) from None
    seq = synthesize(config)
    progress = None
    if not args.quiet and sys.stderr.isatty():

        def progress(done: int, total: int) -> None:
            sys.stderr.write(f"\rrendering {done}/{total}")
            if done == total:
                sys.stderr.write("\n")

    start = time.perf_counter()
    out = write_sequence(seq, args.out, force=args.force, progress=progress)
    elapsed = time.perf_counter() - start
    if not args.quiet:
        print(
            f"wrote {len(seq)} frames of {config.scenario} ({width}x{height}, seed {config.seed}, "
            f"shape error {config.shape_error:g}) to {out} in {elapsed:.1f} s "
            f"({1000 * elapsed / len(seq):.0f} ms/frame); the hand's length is "
            f"{hand_length(seq.model, seq.true_shape):.1f} mm (handtrack track --hand-length)"
        )
    return 0
