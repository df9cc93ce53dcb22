"""The runs of the synthetic suite: what is tracked, with which tracker setting.

A :class:`BenchRun` names one synthetic sequence (scenario, light, seed, frame count,
image size, shape error) and one tracker setting (cue set, shape refinement on or off,
first- or second-order dynamics, the true hand's length given or not). The tracker
setting is built from the tracker's own defaults, so the suite measures whatever the
tracker currently is. The matrices list the runs of ``handtrack bench``: every sequence
with all 17 settings (:func:`full_matrix`), with 7 of them (:func:`short_matrix`), and
the ``--quick`` subset (:func:`quick_matrix`). Running them is :mod:`handtrack.bench.suite`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace

from ..synth import SCENARIOS, SynthConfig
from ..tracking import TrackerConfig, cues_named

__all__ = [
    "CUE_SETS",
    "LIGHTS",
    "SHORT_SETTINGS",
    "BenchRun",
    "full_matrix",
    "quick_matrix",
    "short_matrix",
]

#: Cue sets of the matrix: edges alone, with flow, the paper's three, and the tracker's
#: default (the paper's and the colour silhouette).
CUE_SETS = (
    ("edges",),
    ("edges", "flow"),
    ("edges", "flow", "shading"),
    ("edges", "flow", "shading", "silhouette"),
)
LIGHTS = ("top", "side")
#: The settings of :func:`short_matrix`, as changes to the default :class:`BenchRun`: each
#: cue set, then the default cues without refinement, with first-order dynamics, and
#: given the true hand's length.
SHORT_SETTINGS = tuple({"cues": c} for c in CUE_SETS) + (
    {"refine": False}, {"dynamics": "first"}, {"hand_length": True},
)


@dataclass(frozen=True)
class BenchRun:
    """One run of the suite: a synthetic sequence and a tracker setting.

    Attributes
    ----------
    scenario : str
        One of :data:`handtrack.synth.SCENARIOS`.
    light : {"top", "side"}
    cues : tuple of str
    refine : bool
        Shape refinement over the tracker's default ``refine_frames``, or none.
    dynamics : {"second", "first"}
    seed : int
    frames : int or None
        None for the scenario's default length.
    size : tuple of int
        Image (width, height), px.
    shape_error : float
        Fraction by which the true hand differs from the model (SynthConfig).
    hand_length : bool
        Give the tracker the true hand's length (``--hand-length``: what a user measures
        with a ruler), which fixes the size one camera cannot see.
    """

    scenario: str
    light: str
    cues: tuple = CUE_SETS[-1]
    refine: bool = True
    dynamics: str = "second"
    seed: int = 0
    frames: int | None = None
    size: tuple = (640, 480)
    shape_error: float = 0.1
    hand_length: bool = False

    def synth_config(self) -> SynthConfig:
        """The sequence's :class:`SynthConfig` (every other option at its default)."""
        w, h = self.size
        return SynthConfig(scenario=self.scenario, seed=self.seed, frames=self.frames,
                           width=int(w), height=int(h), light=self.light,
                           shape_error=self.shape_error)

    def tracker_config(self, base: TrackerConfig | None = None) -> TrackerConfig:
        """The tracker defaults (or ``base``) with this run's cues, refinement, dynamics."""
        base = base or TrackerConfig.for_strategy("image")
        return replace(base, cues=cues_named(self.cues),
                       dynamics=replace(base.dynamics, mode=self.dynamics),
                       refine=base.refine if self.refine else replace(base.refine, frames=0))

    @property
    def setting(self) -> str:
        """The tracker setting, e.g. ``"edges+flow+shading, refine, 2nd"``."""
        order = "2nd" if self.dynamics == "second" else "1st"
        length = ", hand length" if self.hand_length else ""
        return f"{'+'.join(self.cues)}, {'refine' if self.refine else 'no refine'}, {order}{length}"

    @property
    def sequence(self) -> str:
        """The sequence, e.g. ``"rotate-flex/side/s0"``."""
        return f"{self.scenario}/{self.light}/s{self.seed}"

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        d = asdict(self)
        d["cues"], d["size"] = list(self.cues), list(self.size)
        d["setting"], d["sequence"] = self.setting, self.sequence
        return d


def _sequences(scenarios, lights, seeds, frames, size) -> list[BenchRun]:
    """The default setting on every scenario x light x seed, in matrix order."""
    return [BenchRun(sc, li, seed=seed, frames=frames, size=tuple(size))
            for sc in scenarios for li in lights for seed in seeds]


def full_matrix(scenarios: Iterable[str] = SCENARIOS, lights: Iterable[str] = LIGHTS,
                seeds: Iterable[int] = (0,), frames: int | None = None,
                size: tuple = (640, 480)) -> list[BenchRun]:
    """Every scenario x light x seed x cue set x refinement x dynamics order (16 settings).

    And a seventeenth: the default given the true hand's length (:attr:`BenchRun.hand_length`),
    listed after the 16 settings of every sequence.

    Parameters
    ----------
    scenarios : iterable of str
        Names in :data:`handtrack.synth.SCENARIOS`.
    lights : iterable of {"top", "side"}
    seeds : iterable of int
    frames : int or None
        Frames per sequence; None for each scenario's default length.
    size : tuple of int
        Image (width, height), px.
    """
    bases = _sequences(scenarios, lights, seeds, frames, size)
    return [
        replace(base, cues=cues, refine=refine, dynamics=dyn)
        for base in bases for cues in CUE_SETS
        for refine in (True, False) for dyn in ("second", "first")
    ] + [replace(base, hand_length=True) for base in bases]


def short_matrix(scenarios: Iterable[str] = SCENARIOS, lights: Iterable[str] = LIGHTS,
                 seeds: Iterable[int] = (0,), frames: int | None = None,
                 size: tuple = (640, 480)) -> list[BenchRun]:
    """Every sequence of the full matrix with the 7 :data:`SHORT_SETTINGS` (``--matrix short``).

    What the cues, the refinement, the dynamics order and the size prior each change;
    the arguments are :func:`full_matrix`'s.
    """
    bases = _sequences(scenarios, lights, seeds, frames, size)
    return [replace(base, **change) for base in bases for change in SHORT_SETTINGS]


def quick_matrix(frames: int = 24, size: tuple = (320, 240)) -> list[BenchRun]:
    """The ``--quick`` subset: :func:`short_matrix` of rotate-flex and flex-occlude, side light.

    Parameters
    ----------
    frames : int
        Frames per sequence.
    size : tuple of int
        Image (width, height), px.
    """
    return short_matrix(("rotate-flex", "flex-occlude"), ("side",), (0,), frames, size)
