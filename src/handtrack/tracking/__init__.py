"""The tracker (Lu et al. 2003, Sec. 3.1, 5 and 6), as data and free functions.

* :mod:`~handtrack.tracking.config`: the settings, in small sections;
* :mod:`~handtrack.tracking.frame`: what one frame reads (:class:`FrameContext`);
* :mod:`~handtrack.tracking.solve`: the one robust solve and the implicit dynamics step;
* :mod:`~handtrack.tracking.shape`: the Sec. 6 shape estimate and the size gauge;
* :mod:`~handtrack.tracking.recovery`: finding a lost hand again, the run-away guard;
* :mod:`~handtrack.tracking.start`: the fit to the clicks on the first frame;
* :mod:`~handtrack.tracking.tracker`: :class:`Tracker`, the per-frame loop.

See ``docs/architecture.md`` for the data flow of one frame.
"""

from .config import (
    CUE_TYPES,
    PAPER_CUES,
    STRATEGIES,
    RecoverySettings,
    RefineSettings,
    SolveSettings,
    StartSettings,
    TrackerConfig,
    cues_named,
)
from .frame import Appearance, FrameContext, ModelView
from .shape import ShapeState
from .solve import Block, robust_solve
from .tracker import FrameResult, Tracker

__all__ = [
    "CUE_TYPES",
    "PAPER_CUES",
    "STRATEGIES",
    "Appearance",
    "Block",
    "FrameContext",
    "FrameResult",
    "ModelView",
    "RecoverySettings",
    "RefineSettings",
    "ShapeState",
    "SolveSettings",
    "StartSettings",
    "Tracker",
    "TrackerConfig",
    "cues_named",
    "robust_solve",
]
