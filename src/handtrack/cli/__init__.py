"""The ``handtrack`` command: one sub-command per job.

Each sub-command is a module of this package exposing ``configure(parser)`` and
``run(args) -> int``; this module only wires them. An :class:`~handtrack.errors.InputError`
becomes one line on stderr and exit status 2, never a traceback.

A sub-command's module is imported, and its options added, only when that sub-command
is parsed: ``handtrack --help`` lists the commands without importing any of them. A
module imports at its top only what its options need; the tracker and the heavy
libraries (numba, pinocchio, LiteRT, rerun, Dask, matplotlib) load inside its ``run``
(``tests/test_startup.py`` checks it).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .. import __version__
from ..errors import InputError, OptionError, OutputExists

__all__ = ["COMMANDS", "build_parser", "main"]

#: sub-command -> (its module in this package, one-line help), in the order ``--help``
#: lists them.
COMMANDS = {
    "synth": ("synth", "render a synthetic sequence with ground truth"),
    "demo": ("demo", "the main job on the embedded synthetic default"),
    "detect": ("detect", "find the hand's 21 landmarks in a video (MediaPipe Hands' networks)"),
    "track": ("track", "track a hand through a video or a folder of images"),
    "batch": ("batch", "track many videos into one folder, resumably, on local cores or a cluster"),
    "eval": ("evaluate", "compare tracked poses with ground truth"),
    "overlay": ("overlay", "draw the model wire frame of poses over frames (mp4)"),
    "export": ("export", "write poses as BVH (animation), CSV or flat JSON"),
    "report": ("report", "write a run's self-contained HTML report"),
    "bench": ("bench", "accuracy and speed: synthetic suite, scaling, real video"),
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message: str):  # noqa: D102 - argparse's own contract
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


class _Commands(argparse._SubParsersAction):
    """The sub-commands, each configured by its module when it is the one parsed."""

    def __call__(self, parser, namespace, values, option_string=None):
        name = values[0]
        sub = self._name_parser_map.get(name)
        if sub is not None and sub.get_default("_run") is None:
            _configure(sub, name)
        super().__call__(parser, namespace, values, option_string)


def _configure(parser: argparse.ArgumentParser, name: str) -> None:
    """Add the options of sub-command ``name`` to its ``parser``, and its ``run``."""
    module = importlib.import_module(f".{COMMANDS[name][0]}", __name__)
    module.configure(parser)
    parser.set_defaults(_run=module.run)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command, whose options are added when it is parsed."""
    parser = _Parser(
        prog="handtrack",
        description="Model-based 3D hand tracking from one calibrated camera "
        "(Lu, Metaxas, Samaras, Oliensis, CVPR 2003).",
    )
    parser.add_argument("--version", action="version", version=f"handtrack {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=_Parser, action=_Commands
    )
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, description=help_text)
    return parser


def worded(err: InputError) -> str:
    """An error as the command line says it: a library option named by its flag."""
    if isinstance(err, OptionError):
        return f"--{err.option.replace('_', '-')}: {err.problem}"
    if isinstance(err, OutputExists):
        return f"{err.source}: {err.problem}; use --force to overwrite"
    return str(err)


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
        sys.stderr.write(f"handtrack {args.command}: error: {worded(err)}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("handtrack: interrupted\n")
        return 130
    except BrokenPipeError:
        # the reader went away (``handtrack eval ... | head``): no traceback, and none
        # either when Python flushes stdout at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
