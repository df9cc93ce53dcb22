"""The ``handtrack`` command: one sub-command per job.

Each sub-command lives in its own module exposing ``configure(parser)`` and
``run(args) -> int``; this file only wires them. An :class:`~handtrack.errors.InputError`
becomes one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from . import __version__
from .errors import InputError

__all__ = ["main"]

#: sub-command -> (module, one-line help)
COMMANDS = {
    "synth": ("handtrack.synth.cli", "render a synthetic sequence with ground truth"),
    "demo": ("handtrack.demo", "the main job on the embedded synthetic default"),
    "track": ("handtrack.track_cli", "track a hand through a video or a folder of images"),
    "eval": ("handtrack.evaluate", "compare tracked poses with ground truth"),
    "overlay": ("handtrack.overlay", "draw the model wire frame of poses over frames (mp4)"),
    "bench": ("handtrack.bench.cli", "accuracy and speed: synthetic suite, scaling, real video"),
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message: str):  # noqa: D102 - argparse's own contract
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every sub-command."""
    parser = _Parser(
        prog="handtrack",
        description="Model-based 3D hand tracking from one calibrated camera "
        "(Lu, Metaxas, Samaras, Oliensis, CVPR 2003).",
    )
    parser.add_argument("--version", action="version", version=f"handtrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_text) in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod.configure(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except InputError as err:
        sys.stderr.write(f"handtrack {args.command}: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("handtrack: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader went away (``handtrack eval ... | head``): no traceback, and none
        # either when Python flushes stdout at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
