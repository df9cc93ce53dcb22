"""What a cue is to the tracker: what it reads of a frame and what it gives (Sec. 3.2-4).

The tracker (:mod:`handtrack.tracking.stages`) steps every cue the same way:

1. ``measure(ctx)`` once a frame, at the pose of frame ``k``: whatever the cue reads of
   frame ``k + 1`` (the flow from frame ``k``, the rows of Eq. 9, the hand's mask, the
   detections). ``ctx`` is the frame's :class:`~handtrack.tracking.frame.FrameContext`.
2. In each iteration, at the model's pose ``view`` (a
   :class:`~handtrack.tracking.frame.ModelView`), either

   * ``forces(ctx, view, measured)`` (:class:`ForceCue`): image forces
     (:class:`~handtrack.cues.PointForces`) that :func:`~handtrack.cues.force_rows`
     turns into rows on the pose (``f_q = (J_p J)^T f_2d``, Sec. 3.3), weighted by
     ``weight``; or
   * ``rows(ctx, view, measured)`` (:class:`RowCue`): rows ``(A, b, w)`` linear in the
     pose already (the generalized optical-flow constraint of Eq. 9, the 3D landmarks).

3. In the Sec. 6 refinement, ``shape_forces(ctx, view, measured, palm_length=...)``
   (:class:`ShapeCue`): the forces whose residuals are rows on the shape as well, unless
   ``informs_shape`` is False (they then move the pose only).

Each cue's rows are robust with a Huber threshold in their sigmas: the tracker's, or the
cue's own (:class:`RobustCue`).

The protocols are ``runtime_checkable``: ``isinstance(cue, RowCue)`` says how a cue gives
its rows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ..tracking.frame import FrameContext, ModelView
    from .forces import PointForces

__all__ = ["Cue", "ForceCue", "RobustCue", "RowCue", "ShapeCue"]


@runtime_checkable
class Cue(Protocol):
    """A cue: its name, its weight and what it reads of a frame.

    Attributes
    ----------
    name : str
        The cue's name in the results (``FrameResult.n_rows``, ``residual_px``).
    informs_shape : bool
        Whether its residuals inform the shape refinement of Sec. 6.
    weight : float
        Weight of its rows, ``1 / sigma^2`` in its unit (px^-2, intensity^-2, mm^-2).
    """

    name: ClassVar[str]
    informs_shape: ClassVar[bool]

    @property
    def weight(self) -> float:
        """Weight of the cue's rows."""

    def measure(self, ctx: FrameContext) -> Any:
        """What the cue reads of frame ``k + 1``, once, at frame ``k``'s pose (or None)."""


@runtime_checkable
class ForceCue(Cue, Protocol):
    """A cue that gives image forces at a pose (the edges, flow, silhouette, keypoints)."""

    def forces(self, ctx: FrameContext, view: ModelView, measured: Any) -> PointForces | None:
        """Its forces at the model's pose ``view``, or None for none this iteration."""


@runtime_checkable
class RowCue(Cue, Protocol):
    """A cue that gives rows linear in the pose (the shading of Eq. 9, the 3D landmarks)."""

    def rows(self, ctx: FrameContext, view: ModelView,
             measured: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Rows ``(A (m, 26), b (m,), w (m,))`` at the model's pose ``view``, or None."""


@runtime_checkable
class ShapeCue(ForceCue, Protocol):
    """A force cue the shape refinement of Sec. 6 reads."""

    def shape_forces(self, ctx: FrameContext, view: ModelView, measured: Any, *,
                     palm_length: bool = False) -> PointForces | None:
        """The forces whose residuals the refinement takes (``palm_length``: it is refined)."""


@runtime_checkable
class RobustCue(Cue, Protocol):
    """A cue with its own Huber threshold."""

    def huber_k(self, huber_k: float) -> float:
        """Its Huber threshold in its rows' sigmas (``huber_k``: the image cues' one)."""
