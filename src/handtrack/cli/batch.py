"""``handtrack batch``: track many videos, resumably, on this machine's cores or a cluster.

The tracking options are ``handtrack track``'s own (:func:`handtrack.cli.track.configure`),
and each input runs through the library's run (:func:`handtrack.run.plan`); only what
differs for many inputs is changed here: ``INPUTS...`` for ``input``, ``--out`` required,
``--init`` and ``--keypoints`` taken per input from beside it, ``--force`` redoing the
done inputs.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from . import track

__all__ = ["DEFAULT_RETRIES", "configure", "run"]

#: How often a task is run again after its worker died (or it raised something other
#: than bad input).
DEFAULT_RETRIES = 2
#: ``handtrack track``'s options that are the batch's own or per input, not a task's.
_NOT_TASK = ("input", "out", "init", "keypoints", "camera", "force", "quiet", "workers",
             "cluster", "retries", "command", "_run")

_CHANGED_HELP = {
    "input": "videos, folders of frames, globs, or a .txt/.list file of them (one a line); "
             "each is tracked into DIR/NAME",
    "out": "the batch's folder DIR: DIR/NAME/ per input, DIR/index.csv and index.json",
    "init": "not an option here: each input's VIDEO.init.json (or init.json in its "
            "frames folder) is its --init",
    "keypoints": "not an option here: each input's VIDEO.keypoints.json (or "
                 "keypoints.json in its frames folder) is its --keypoints",
    "camera": "camera.json for the inputs without their own VIDEO.camera.json (or "
              "camera.json in the frames folder); default: a pinhole camera of --fov",
    "force": "redo every input, also those already done (their old outputs stay until "
             "the new ones are complete)",
    "quiet": "no progress bar, no summary",
}


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack batch``: ``handtrack track``'s adapted, the engine's."""
    track.configure(parser)
    # argparse has no public way to change an action once added; these few attributes
    # (nargs, required, metavar, help) are read only when parsing and printing help.
    for action in parser._actions:
        if action.dest == "input":
            action.nargs, action.metavar = "+", "INPUTS"
        elif action.dest == "out":
            action.required, action.metavar = True, "DIR"
        if action.dest in _CHANGED_HELP:
            action.help = _CHANGED_HELP[action.dest]
    parser.add_argument("--workers", type=track.whole_number(0), default=None, metavar="N",
                        help="worker processes of the local Dask cluster, one thread each "
                             "(default: this machine's cores); 0: one input after another "
                             "in this process")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run on an existing Dask cluster, its scheduler's address "
                             "(tcp://host:8786); DIR and the inputs must be on a file "
                             "system every worker sees (docs/batch.md)")
    parser.add_argument("--retries", type=track.whole_number(0), default=DEFAULT_RETRIES,
                        metavar="N",
                        help="run a task again up to N times after its worker died "
                             f"(default {DEFAULT_RETRIES})")


def _summary(summary, out) -> str:
    counts = ", ".join(f"{summary.count(s)} {s}" for s in ("done", "failed", "skipped"))
    return (f"batch: {counts} of {len(summary.rows)} inputs in {summary.seconds:.1f} s "
            f"({summary.engine}); {out}/index.csv")


def run(args: argparse.Namespace) -> int:
    """Track every input; exit status 1 when any input failed (the index says why)."""
    from ..batch import default_workers, expand_inputs, have_dask, run_batch

    for option in ("init", "keypoints"):
        if getattr(args, option) is not None:
            raise InputError(f"--{option}", f"is per input in a batch: put VIDEO.{option}.json "
                             "beside each video (docs/batch.md)")
    dask = have_dask()
    if args.cluster is not None and not dask:
        raise InputError("--cluster", "needs Dask: pip install distributed (the cluster extra)")
    workers = args.workers if args.workers is not None else default_workers()
    if not dask and workers > 0:
        sys.stderr.write("handtrack batch: Dask (the cluster extra) is not installed: "
                         "running the inputs one after another in this process\n")
        workers = 0
    inputs = expand_inputs(args.input)
    options = {k: v for k, v in track.plan_options(args).items() if k not in _NOT_TASK}
    summary = run_batch(inputs, args.out, options=options, camera=args.camera,
                        force=args.force, workers=workers, address=args.cluster,
                        retries=args.retries, quiet=args.quiet)
    if not args.quiet:
        for r in summary.rows:
            if r.status == "failed":
                print(f"failed: {r.name}: {r.reason}")
        print(_summary(summary, args.out))
    return 1 if summary.count("failed") else 0
