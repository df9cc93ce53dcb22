"""The benchmark suite behind ``handtrack bench``: accuracy and speed side by side.

* :mod:`~handtrack.bench.specs`: the runs of the synthetic suite (sequences x cue sets,
  shape refinement, dynamics order) and the matrices that list them.
* :mod:`~handtrack.bench.suite`: running them against ground truth, per-stage timing.
* :mod:`~handtrack.bench.scaling`: cost per frame against image size and sequence length.
* :mod:`~handtrack.bench.speed`: the whole ``handtrack track`` command timed as a process
  on one core, beside the detector alone (``handtrack bench --speed``);
  :mod:`~handtrack.bench.speed_report` its tables and plot; :mod:`~handtrack.bench.mediapipe_run`
  MediaPipe Hands timed by its own interpreter on the same frames.
* :mod:`~handtrack.bench.real`: the TI1K real videos, fingertips against their labels
  (from clicks, with MediaPipe's landmarks, with the built-in detector).
* :mod:`~handtrack.bench.plots`, :mod:`~handtrack.bench.report`: figures, Markdown, JSON.
* :mod:`~handtrack.bench.machine`: one thread, the machine, the code version, memory.
* :mod:`handtrack.cli.bench`: the command (``handtrack bench``).

The results of a full run and how to read them are in ``docs/benchmarks.md``.
"""

from .real import LOST_PX, RealClipResult, real_overall, run_clip, run_real
from .real_detector import (
    DetectorClipResult,
    detector_overall,
    run_detector_clip,
    run_real_detector,
)
from .scaling import LoopedFrames, length_scaling, pingpong_index, resolution_scaling
from .specs import CUE_SETS, BenchRun, full_matrix, quick_matrix, short_matrix
from .suite import STAGES, RunResult, SequenceCache, run_one, run_suite, summarise

__all__ = [
    "CUE_SETS",
    "LOST_PX",
    "DetectorClipResult",
    "STAGES",
    "LoopedFrames",
    "RealClipResult",
    "RunResult",
    "BenchRun",
    "SequenceCache",
    "detector_overall",
    "full_matrix",
    "length_scaling",
    "pingpong_index",
    "quick_matrix",
    "short_matrix",
    "real_overall",
    "resolution_scaling",
    "run_clip",
    "run_detector_clip",
    "run_one",
    "run_real",
    "run_real_detector",
    "run_suite",
    "summarise",
]
