"""Synthetic hand sequences with ground truth (after the experiments of Sec. 7).

The images are rendered from a "true" hand that is *not* the tracking model (a different
shape and geometry, :mod:`handtrack.synth.truehand`), with skin-like shading and texture,
a background and sensor noise (:mod:`handtrack.synth.images`), moving through one of the
scenarios of :mod:`handtrack.synth.scenarios`. ``handtrack synth`` is
:mod:`handtrack.cli.synth`; the files are described in ``docs/formats.md``.
"""

from .scenarios import DEFAULT_FRAMES, SCENARIOS, trajectory
from .sequence import SynthConfig, SyntheticSequence, synthesize, write_sequence
from .truehand import FOREARM_PART, true_hand_primitives, true_shape

__all__ = [
    "DEFAULT_FRAMES",
    "FOREARM_PART",
    "SCENARIOS",
    "SynthConfig",
    "SyntheticSequence",
    "synthesize",
    "trajectory",
    "true_hand_primitives",
    "true_shape",
    "write_sequence",
]
