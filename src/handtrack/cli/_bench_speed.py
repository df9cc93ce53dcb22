"""``handtrack bench --speed``: its options, its checks and its run (:mod:`handtrack.bench.speed`).

Apart from :mod:`handtrack.cli.bench`, whose helpers it shares, so that each module stays
one part of the command.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import asdict, replace
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from ..errors import InputError

if TYPE_CHECKING:
    from ..bench.speed import MediaPipeSide, SpeedPlan

__all__ = ["add_speed_options", "run_speed_command"]


def add_speed_options(parser: argparse.ArgumentParser) -> None:
    """``--speed`` and the options of its runs (:class:`~handtrack.bench.speed.SpeedPlan`)."""
    from ..bench.speed import SpeedPlan
    from .bench import _ints, _sizes

    speed = SpeedPlan()
    parser.add_argument("--speed", action="store_true",
                        help="instead of the suite: time the whole handtrack track command as "
                             "a process on one core, from clicks (--scenarios, --frames, "
                             "--size; default every scenario, "
                             f"{speed.frames} frames, {speed.size[0]}x{speed.size[1]}) and with "
                             "the built-in detector on TI1K, beside the detector alone "
                             "(handtrack.bench.speed); default out folder out/bench-speed")
    parser.add_argument("--speed-sizes", type=_sizes, default=speed.sizes, metavar="WxH,WxH",
                        help="--speed: image sizes of the size curve, the hand the same size in "
                             "pixels as at 640x480 (smaller sizes: the 60 degree camera) (default "
                             f"{','.join(f'{w}x{h}' for w, h in speed.sizes)})")
    parser.add_argument("--speed-frames", type=_ints, default=speed.lengths, metavar="N,N",
                        help="--speed: input lengths of the length runs, frames (default "
                             f"{','.join(map(str, speed.lengths))}; 10000 takes about 20 min)")
    parser.add_argument("--speed-clips", default=None, metavar="KIND/N,KIND/N",
                        help="--speed: TI1K clips of the detector runs (default all)")
    parser.add_argument("--speed-parts", default=",".join(speed.parts), metavar="A,B",
                        help="--speed: which of clicks, sizes, lengths, detector to run "
                             f"(default {','.join(speed.parts)})")
    parser.add_argument("--speed-core", type=int, default=0, metavar="N",
                        help="--speed: the core of the one-core runs (default 0)")
    parser.add_argument("--against-mediapipe", default=None, metavar="PYTHON",
                        help="--speed: run MediaPipe Hands (0.10.21, legacy solutions API) "
                             "from this interpreter, a virtual environment of its own "
                             "(it needs numpy<2), on the same frames and cores right after "
                             "each from-clicks and detector run, and give each row's fps "
                             "ratio (handtrack.bench.mediapipe_run); checked before any run")
    parser.add_argument("--mediapipe-hands", type=_ints, default=None, metavar="N,N",
                        help="--against-mediapipe: MediaPipe's max_num_hands, a run each "
                             "beside every row (default 1; 1,2 adds the runs that look for a "
                             "second hand; handtrack tracks one)")


def _speed_plan(args: argparse.Namespace) -> SpeedPlan:
    """The :class:`~handtrack.bench.speed.SpeedPlan` of the options, each checked."""
    from ..bench.speed import PARTS, SpeedPlan
    from ..synth import SCENARIOS

    default = SpeedPlan()
    names = tuple(args.scenarios.split(",")) if args.scenarios else default.scenarios
    for n in names:
        if n not in SCENARIOS:
            raise InputError("--scenarios", f"{n!r} is not one of {', '.join(SCENARIOS)}")
    frames = args.frames if args.frames is not None else default.frames
    if frames < 2:
        raise InputError("--frames", f"must be at least 2 for --speed, got {frames}")
    if min(args.speed_frames) < 2:
        raise InputError("--speed-frames", f"must be at least 2, got {min(args.speed_frames)}")
    parts = tuple(p.strip() for p in args.speed_parts.split(",") if p.strip())
    for p in parts:
        if p not in PARTS:
            raise InputError("--speed-parts", f"{p!r} is not one of {', '.join(PARTS)}")
    return replace(default, scenarios=names, parts=parts, frames=frames,
                   size=args.size or default.size, sizes=args.speed_sizes,
                   lengths=args.speed_frames,
                   clips=tuple(args.speed_clips.split(",")) if args.speed_clips else None)


def _speed_clips(clips: list, names: tuple | None) -> list:
    """The TI1K clips named by ``--speed-clips`` (None: all), each checked."""
    known = {c.name for c in clips}
    for name in names or ():
        if name not in known:
            raise InputError("--speed-clips", f"{name!r} is not a TI1K clip")
    return [c for c in clips if names is None or c.name in names]


def run_speed_command(args: argparse.Namespace) -> int:
    """``handtrack bench --speed``: time the commands as processes, write the report."""
    from ..bench.machine import code_version, machine_info
    from ..bench.speed import run_speed
    from ..bench.speed_report import plot_speed, speed_markdown, write_speed_report
    from ..bench.suite import SequenceCache
    from .bench import _command, _log, _out_folder, _ti1k

    t_start = time.perf_counter()
    plan = _speed_plan(args)
    mediapipe = _mediapipe_side(args, plan)
    out = _out_folder(args.out, "out/bench-speed")
    clips, skipped = _ti1k(args.no_real)
    clips = _speed_clips(clips, plan.clips) if clips else []
    _log(f"handtrack bench --speed -> {out}")
    if skipped:
        _log(f"detector runs skipped: {skipped}")
    cache = SequenceCache(args.cache or out / "sequences", _log)
    if args.speed_core not in os.sched_getaffinity(0):
        raise InputError("--speed-core", f"core {args.speed_core} is not one this process may use")
    result = run_speed(plan, out, cache, clips=clips, core=args.speed_core,
                       mediapipe=mediapipe, log=_log)
    result["detector_skipped"] = skipped
    figures = [] if args.no_plots else [plot_speed(result, out / "plots" / "speed.png")]
    meta = {"command": _command(args) + _speed_options(args), "plan": asdict(plan),
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "code": code_version(), "machine": machine_info(), "node": platform.node(),
            "wall_seconds": time.perf_counter() - t_start}
    json_path, md_path = write_speed_report(out, meta, result, figures)
    print()
    print(speed_markdown(result))
    _log(f"report: {md_path} and {json_path} ({meta['wall_seconds']:.0f} s wall)")
    rows = result["clicks"] + result["sizes"] + result["lengths"] + result["detector_clips"]
    failed = [(r, r["error"]) for r in rows if r["error"] is not None]
    failed += [(r, f"MediaPipe (max_num_hands {c['hands']}): {c['error']}")
               for r in rows for c in r.get("mediapipe", []) if c["error"] is not None]
    for r, error in failed:
        _log(f"failed: {r['mode']} {r['input']} ({r['cores']}): {error}")
    return 1 if failed else 0


def _mediapipe_side(args: argparse.Namespace, plan: SpeedPlan) -> MediaPipeSide | None:
    """``--against-mediapipe``'s interpreter, asked once before any run (None without it)."""
    from ..bench.speed import MediaPipeSide

    hands = args.mediapipe_hands
    if args.against_mediapipe is None:
        if hands is not None:
            raise InputError("--mediapipe-hands", "needs --against-mediapipe PYTHON")
        return None
    if hands is not None and min(hands) < 1:
        raise InputError("--mediapipe-hands", f"must be at least 1, got {min(hands)}")
    if not {"clicks", "detector"} & set(plan.parts):
        raise InputError("--against-mediapipe", "runs beside the clicks and detector parts; "
                         f"--speed-parts has neither ({','.join(plan.parts)})")
    try:
        return MediaPipeSide.from_python(args.against_mediapipe,
                                         tuple(dict.fromkeys(hands or (1,))))
    except InputError as err:
        raise InputError("--against-mediapipe", str(err)) from None


def _speed_options(args: argparse.Namespace) -> str:
    from ..bench.speed import SpeedPlan

    default = SpeedPlan()
    parts = ""
    if args.speed_sizes != default.sizes:
        parts += " --speed-sizes " + ",".join(f"{w}x{h}" for w, h in args.speed_sizes)
    if args.speed_frames != default.lengths:
        parts += " --speed-frames " + ",".join(map(str, args.speed_frames))
    if args.speed_parts != ",".join(default.parts):
        parts += f" --speed-parts {args.speed_parts}"
    if args.speed_core:
        parts += f" --speed-core {args.speed_core}"
    if args.speed_clips:
        parts += f" --speed-clips {args.speed_clips}"
    if args.against_mediapipe:
        parts += f" --against-mediapipe {args.against_mediapipe}"
    if args.mediapipe_hands:
        parts += " --mediapipe-hands " + ",".join(map(str, args.mediapipe_hands))
    return parts
