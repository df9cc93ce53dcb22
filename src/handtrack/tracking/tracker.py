"""The tracker: the system of Lu et al. (2003) put together (Sec. 3.1, 5 and 6).

Per frame ``k -> k + 1`` (:meth:`Tracker.step`):

1. *Prediction*: the second-order dynamics carries the velocity over (Sec. 1); a jump
   too large for the local cues moves it (:mod:`handtrack.tracking.recovery`).
2. *Measurements at pose k*: each cue reads the new frame once (the flow of Eq. 2 from
   frame ``k``, the rows of Eq. 9 switched by the intensity monitor, the hand's mask).
3. *Iterations*: render the model at the current pose (visibility, Sec. 3.1), take each
   cue's forces there (the edges of Eq. 1 along the visible occluding contours), and
   take one implicit step of the dynamics with them as springs, under the joint limits
   of Sec. 5 (:func:`handtrack.tracking.solve.dynamics_step`); stop when the keypoints
   move less than ``converge_px``.
4. A finger no cue sees keeps its angles (Sec. 3.1); a motion no hand can make is
   rejected; a hand the detections show elsewhere is fitted to them again.
5. *Shape refinement* (Sec. 6) over the first frames (:mod:`handtrack.tracking.shape`).

The tracker's own state between frames is the pose and velocity (``state``), the shape
estimate (``shape_state``), the last frame and the model's rendering of it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from ..camera import Camera
from ..cues import (
    EdgeCue,
    FlowCue,
    KeypointCue,
    ShadingCue,
    SilhouetteCue,
    WorldLandmarkCue,
    detections_in,
)
from ..dynamics import DynState, HandDynamics
from ..fit import FitResult
from ..kinematics import forward_kinematics, keypoints3d, points_world
from ..model import HandModel, default_shape
from ..render import occluding_contours, render_model
from . import recovery
from .config import TrackerConfig
from .frame import Appearance, FrameContext, ModelView, Stopwatch, to_gray
from .shape import refine_step, shape_blocks
from .solve import dynamics_step
from .start import start
from .steps import cue_blocks, detections_at, frame_confidence, hold_hidden, huber_k_of

__all__ = ["FrameResult", "Tracker"]

log = logging.getLogger("handtrack.tracker")

#: The order the cues' rows are stacked in.
_ORDER = (EdgeCue, SilhouetteCue, FlowCue, KeypointCue, WorldLandmarkCue, ShadingCue)
#: Sampling of the model's occluding contours, px.
CONTOUR_SPACING_PX = 3.0
@dataclass(frozen=True)
class FrameResult:
    """The tracker's output for one frame.

    Attributes
    ----------
    index : int
        Frame index in the input.
    q : ndarray, shape (26,)
        Pose (docs/conventions.md), world frame of the camera's extrinsics.
    joints3d : ndarray, shape (21, 3), mm, camera frame
    joints2d : ndarray, shape (21, 2), pixels (with the camera's distortion)
    shape : ndarray, shape (16, 3)
        Part scales in use for this frame.
    shading : bool
        Whether the shading term of Eq. (9) was used (intensity monitor, Sec. 1).
    iterations : int
    residual_px : dict
        RMS of each cue's rows (by cue name: ``edges``, ``silhouette``, ``flow``,
        ``keypoints``, ``shading``) at the pose of the last iteration, before its step:
        pixels, intensity for shading; ``init`` on the first frame (the fit's error).
    n_rows : dict
        Rows of each cue in the last iteration.
    locked : ndarray, shape (20,), bool
        Joints held at a limit in the last step (Sec. 5).
    timings : dict
        Milliseconds per stage: ``render``, ``cues``, ``solve``, ``refine``.
    diverged : bool
        The dynamics step failed numerically (the pose is then the prediction), or the
        frame's motion was implausible (the pose is then the last frame's, at rest).
    restarted : bool
        The pose did not follow from the last one by the frame's local cues: a search
        or the detections moved the hand, it was fitted to them afresh, or the step was
        rejected. Smoothing over time (:mod:`handtrack.smoothing`) does not cross it.
    confidence : float
        How far the pose can be trusted, in [0, 1]: with a detector, its score times the
        fit to its landmarks (1 on them, 0 at ``LOST_MISS`` of the hand's size); NaN when
        no detector ran.
    lost : bool
        The tracker cannot trust the pose: the step was rejected, the detector found no
        hand, or the model misses its landmarks by more than ``LOST_MISS``.
    """

    index: int
    q: np.ndarray
    joints3d: np.ndarray
    joints2d: np.ndarray
    shape: np.ndarray
    shading: bool = False
    iterations: int = 0
    residual_px: dict = field(default_factory=dict)
    n_rows: dict = field(default_factory=dict)
    locked: np.ndarray = field(default_factory=lambda: np.zeros(20, bool))
    timings: dict = field(default_factory=dict)
    diverged: bool = False
    restarted: bool = False
    confidence: float = float("nan")
    lost: bool = False


class Tracker:
    """Track one hand through a sequence (Lu et al. 2003).

    Parameters
    ----------
    model : HandModel
    camera : Camera
    config : TrackerConfig, optional
    shape : ndarray, shape (16, 3), optional
        Starting shape, known in advance; default: measured from an open hand's clicks,
        else the average hand (Sec. 2; ``config.start.shape``).
    fps : float
        The frame rate: the dynamics' time step is ``1 / fps``.

    Examples
    --------
    >>> tracker = Tracker(HandModel.default("right"), camera)    # doctest: +SKIP
    >>> fit = tracker.initialise(first_image, clicks)             # doctest: +SKIP
    >>> results = [tracker.step(image) for image in rest]         # doctest: +SKIP
    """

    def __init__(self, model: HandModel, camera: Camera, config: TrackerConfig | None = None,
                 shape: np.ndarray | None = None, *, fps: float = 30.0):
        self.config = config or TrackerConfig()
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if model.rounded_tips != self.config.rounded_tips:
            model = replace(model, rounded_tips=self.config.rounded_tips)
        self.model, self.camera, self.fps = model, camera, float(fps)
        self._initial_shape = default_shape() if shape is None else np.asarray(shape, float)
        self._shape_given = shape is not None
        self.dyn = HandDynamics(model, self._initial_shape,
                                replace(self.config.dynamics, dt=1.0 / self.fps))
        self.state: DynState | None = None
        self.shape_state = None
        self.appearance = Appearance()
        self.frame = -1
        self._start = 0
        self._gray = self._render = None
        #: Where the starting proportions came from, after :meth:`initialise`.
        self.init_shape_source = ""

    @property
    def shape(self) -> np.ndarray:
        """The part scale factors in use, shape (16, 3)."""
        return self._initial_shape if self.shape_state is None else self.shape_state.shape

    def keypoints(self, q: np.ndarray, shape: np.ndarray | None = None):
        """The 21 keypoints of pose ``q``: camera frame (mm) and pixels (distorted)."""
        xc = self.camera.world_to_camera(keypoints3d(self.model, q,
                                                     self.shape if shape is None else shape))
        return xc, self.camera.project_camera(xc, distort=True)

    def result(self, index: int, q: np.ndarray, **kw) -> FrameResult:
        """A :class:`FrameResult` of pose ``q`` with the current shape."""
        xc, uv = self.keypoints(q)
        return FrameResult(index=index, q=q.copy(), joints3d=xc, joints2d=uv,
                           shape=self.shape.copy(), **kw)

    def initialise(self, image: np.ndarray, keypoints2d: np.ndarray, index: int = 0, *,
                   world3d: np.ndarray | None = None) -> FitResult:
        """Fit the model to the user's 21 keypoints on the first frame (Sec. 3.1).

        See :func:`handtrack.tracking.start.start`.

        Raises
        ------
        handtrack.fit.FitError
            When no hand within the joint limits fits the keypoints, or (start shape
            "open") when they are not those of an open hand.
        """
        s = start(self.model, self.camera, image, keypoints2d, self.config,
                  self._initial_shape.copy(), shape_given=self._shape_given, world3d=world3d)
        self.shape_state, self.appearance = s.shape, s.appearance
        self.dyn.set_shape(s.shape.shape)
        self.init_shape_source = s.source
        self.state = DynState.at_rest(s.fit.q)
        self._gray, self._render, self.frame, self._start = s.gray, s.render, index, int(index)
        return s.fit

    def _predict(self, index: int) -> DynState:
        """The dynamics' prediction of this frame (Sec. 1); at rest if it failed."""
        if self.config.dynamics.mode != "second":
            return self.state
        try:
            pred = self.dyn.predict(self.state)
        except ValueError:  # a non-finite state inside pinocchio's conversions
            pred = None
        if pred is None or not (np.all(np.isfinite(pred.q)) and np.all(np.isfinite(pred.qd))):
            log.warning("frame %d: the prediction failed; starting from rest", index)
            return DynState.at_rest(self.state.q)
        return pred

    def _active(self, detections) -> list:
        cues = list(self.config.cues)
        if detections is not None:
            cues.append(self.config.keypoints)
            if detections.world is not None and self.config.landmarks3d is not None:
                cues.append(self.config.landmarks3d)
        return sorted(cues, key=lambda c: _ORDER.index(type(c)))

    def step(self, image: np.ndarray, index: int | None = None,
             keypoints2d: np.ndarray | None = None, *, world3d: np.ndarray | None = None,
             score: float = 1.0) -> FrameResult:
        """Track the next frame.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3) BGR or (H, W), uint8
        index : int, optional
            Its frame index (default: one after the last).
        keypoints2d : ndarray, shape (21, 2), px, optional
            A detector's keypoints in this frame (MediaPipe order; rows of nan where a
            keypoint was not found): the keypoint cue (:class:`handtrack.cues.KeypointCue`).
            All NaN: a detector ran and found no hand (the frame is lost).
        world3d : ndarray, shape (21, 3), mm, optional
            The detector's world landmarks of this frame: the 3D landmark cue
            (:class:`handtrack.cues.WorldLandmarkCue`).
        score : float
            The detector's confidence in [0, 1], scaling both cues.
        """
        if self.state is None:
            raise RuntimeError("call initialise() first")
        cam = self.camera
        det = None if keypoints2d is None else detections_in(keypoints2d, cam, world3d, score)
        cfg, clock = self.config, Stopwatch()
        index = self.frame + 1 if index is None else int(index)
        gray, color = to_gray(image, cam)
        model, shape, state_k = self.model, self.shape, self.state
        q_k = state_k.q
        frames_k = forward_kinematics(model, q_k, shape)
        pred = self._predict(index)
        jump = None
        if cfg.recovery.coarse_search:
            with clock("cues"):
                jump = recovery.hand_jump(self._gray, gray, self._render, model, cam, shape,
                                          pred.q, q_k, gate_px=cfg.recovery.gate_px,
                                          index=index)
            if jump is not None:
                pred = replace(pred, q=recovery.moved_by(pred.q, jump.missed, model, cam, shape))
        if det is not None:
            with clock("solve"):
                moved = recovery.keypoint_jump(
                    self.dyn, state_k, pred, det, model, cam, shape, cfg.keypoints,
                    gate_px=cfg.recovery.gate_px, iterations=cfg.solve.iterations,
                    irls_iters=cfg.solve.irls_iters, motion_sigma=cfg.solve.motion_sigma,
                    index=index)
            if moved is not None:
                pred, jump = moved
        use_shading = False
        monitor = self.appearance.monitor
        if monitor is not None:
            use_shading = monitor.update(gray, forward_kinematics(model, pred.q, shape),
                                         cam).use_shading
        if jump is not None:
            use_shading = False  # Eq. (9) linearises a small motion
        # The last pose's contours serve only a first iteration that starts there (a hand
        # at rest); a prediction that moves renders its own. Only the edge and silhouette
        # cues read contours.
        still = np.array_equal(pred.q, q_k)
        cont_k = None
        if still and (cfg.cue(EdgeCue) is not None or cfg.cue(SilhouetteCue) is not None):
            with clock("render"):
                cont_k = occluding_contours(model, frames_k, cam, self._render,
                                            spacing_px=CONTOUR_SPACING_PX)
        edge, flow = cfg.cue(EdgeCue) or EdgeCue(), cfg.cue(FlowCue) or FlowCue()
        ctx = FrameContext(
            index=index, model=model, camera=cam, shape=shape, gray=gray, color=color,
            prev_gray=self._gray, q_k=q_k, frames_k=frames_k, render_k=self._render,
            contours_k=cont_k, detections=det,
            flow_guess=None if jump is None else jump.shift, use_shading=use_shading,
            appearance=self.appearance, roi_pad=max(edge.reach_px, flow.reach_px) + 2)
        cues = self._active(det)
        with clock("cues"):
            measured = {cue.name: cue.measure(ctx) for cue in cues}
        contours_needed = cfg.cue(EdgeCue) is not None or measured.get("silhouette") is not None

        q, new_state, ok, it, blocks = pred.q.copy(), pred, True, 0, {}
        frames_i = forward_kinematics(model, q, shape)
        rr, converged = None, False
        kl, kp = model.keypoint_link, model.keypoint_local
        for it in range(1, cfg.solve.iterations + 1):
            view = ModelView(q, frames_i)
            if contours_needed:
                if it == 1 and still:
                    rr = self._render
                    view = ModelView(q, frames_i, rr, cont_k, at_k=True)
                else:
                    with clock("render"):
                        rr = render_model(model, q, shape, cam)  # normals, local: lazy
                        view = ModelView(q, frames_i, rr, occluding_contours(
                            model, frames_i, cam, rr, spacing_px=CONTOUR_SPACING_PX))
            with clock("cues"):
                blocks = cue_blocks(cues, ctx, view, measured, huber_k=cfg.solve.huber_k)
            with clock("solve"):
                new_state, ok = dynamics_step(self.dyn, state_k, q, pred, blocks,
                                              irls_iters=cfg.solve.irls_iters,
                                              motion_sigma=cfg.solve.motion_sigma,
                                              index=index)
            frames_new = forward_kinematics(model, new_state.q, shape)
            moved = np.abs(cam.project(points_world(frames_new, kl, kp))
                           - cam.project(points_world(frames_i, kl, kp))).max()
            q, frames_i = new_state.q, frames_new
            if moved < cfg.solve.converge_px:
                converged = True
                break
        diverged = not ok
        q, new_state = hold_hidden(q, q_k, new_state, blocks, rr, model, shape, cam)
        # a jump a search found is judged from where it put the hand
        if not recovery.plausible(q, q_k if jump is None else pred.q, model, cam, shape):
            log.warning("frame %d: an implausible jump; keeping the last pose", index)
            diverged = True
            q, new_state = q_k.copy(), DynState.at_rest(q_k)
        refit = None
        if det is not None and cfg.recovery.reacquire_miss > 0:
            refit = recovery.reacquire(q, det, model, cam, shape, cfg.start,
                                       miss_fraction=cfg.recovery.reacquire_miss, index=index)
        if refit is not None:  # the detections' fresh fit: the dynamics restart there
            q, new_state = refit, DynState.at_rest(refit)
        refine = bool(cfg.refine.frames) and index - self._start <= cfg.refine.frames
        if refine:
            with clock("refine"):
                q = self._refine(ctx, cues, measured, q)
                new_state = replace(new_state, q=q)
        self.state = new_state
        if not cfg.reads_render:
            self._render = None
        else:
            with clock("render"):
                if converged and rr is not None and refit is None and not (refine or diverged):
                    # the last step moved no keypoint by converge_px: the rendering it was
                    # linearised at stands for the final pose in the next frame's cues
                    self._render = rr
                else:
                    self._render = render_model(model, q, self.shape, cam)
        self._gray, self.frame = gray, index
        confidence, lost = frame_confidence(self.keypoints(q)[1], keypoints2d, score, diverged)
        if not cues:  # no image cue and no detection: nothing saw this frame
            confidence, lost = 0.0, True
        return self.result(
            index, q, shading=use_shading, iterations=it,
            residual_px={k: bl.rms for k, bl in blocks.items()},
            n_rows={k: len(bl) for k, bl in blocks.items()},
            locked=np.asarray(new_state.locked, bool).copy(), timings=clock.ms,
            diverged=diverged, restarted=bool(diverged or jump is not None or refit is not None),
            confidence=confidence, lost=lost)

    def _refine(self, ctx: FrameContext, cues, measured, q: np.ndarray) -> np.ndarray:
        """One step of the Sec. 6 refinement at pose ``q``; updates the shape estimate."""
        cfg, model, cam = self.config, self.model, self.camera
        frames = forward_kinematics(model, q, self.shape)
        rr = render_model(model, q, self.shape, cam, need_normals=False, need_local=False)
        view = ModelView(q, frames, rr, occluding_contours(model, frames, cam, rr,
                                                           spacing_px=CONTOUR_SPACING_PX))
        palm = cfg.refine.palm_length
        forces = [(cue, cue.shape_forces(ctx, view, measured[cue.name], palm_length=palm),
                   huber_k_of(cue, cfg.solve.huber_k))
                  for cue in cues if hasattr(cue, "shape_forces")]
        blocks = shape_blocks(model, cam, frames, forces, cfg.refine)
        self.shape_state, q = refine_step(self.shape_state, q, blocks, model, cam, cfg.refine,
                                          irls_iters=cfg.solve.irls_iters)
        self.dyn.set_shape(self.shape_state.shape)
        return q

    def track(self, frames: Iterable[tuple[int, np.ndarray]], keypoints2d: np.ndarray,
              start: int = 0, max_frames: int | None = None,
              detections=None) -> Iterator[FrameResult]:
        """Initialise on frame ``start`` and track the frames after it.

        Parameters
        ----------
        frames : iterable of (index, image)
            What :class:`handtrack.io.FrameSource` yields; frames before ``start`` are
            skipped.
        keypoints2d : ndarray, shape (21, 2)
            The user's joint locations in frame ``start``.
        max_frames : int, optional
            Stop after this many frames (the initial one included).
        detections : handtrack.io.KeypointDetections, optional
            Per-frame keypoints of a detector, a cue of every frame they cover.

        Yields
        ------
        FrameResult
            One per frame, the initial frame first (its pose is the fit).
        """
        n = 0
        for index, image in frames:
            if index < start:
                continue
            if max_frames is not None and n >= max_frames:
                return
            if n == 0:
                t0 = time.perf_counter()
                kp, world, score = detections_at(detections, index)
                fit = self.initialise(image, keypoints2d, index, world3d=world)
                ms = 1e3 * (time.perf_counter() - t0)
                log.info("initial fit: median %.2f px, rms %.2f px", fit.median_px, fit.rms_px)
                confidence, lost = frame_confidence(self.keypoints(fit.q)[1], kp, score, False)
                yield self.result(index, fit.q, residual_px={"init": fit.rms_px},
                                  timings={"init": ms}, confidence=confidence, lost=lost)
            else:
                kp, world, score = detections_at(detections, index)
                yield self.step(image, index, kp, world3d=world, score=score)
            n += 1
