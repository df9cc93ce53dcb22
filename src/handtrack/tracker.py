"""The tracker: the system of Lu et al. (2003) put together (Sec. 3.1, 5 and 6).

At the first frame the model is fitted to the user's 21 clicks (Sec. 3.1). When they show
an open hand facing the camera, the fit also measures the hand's proportions (the palm's
width and length, every phalanx's length: :func:`handtrack.fit.fit_open_hand`, beyond the
paper); otherwise it starts from the average hand (Sec. 2).

Per frame ``k -> k + 1``:

1. *Temporal cues at the pose of frame k* (the model fits frame ``k``): Lucas-Kanade flow
   at interior model points gives 2D targets in frame ``k + 1`` (Eq. 2), and the
   generalized optical-flow constraint gives linear rows on the frame's motion
   ``dq = q_{k+1} - q_k`` (Eq. 9, or Eq. 7 when the intensity monitor of Sec. 1 finds no
   significant shading change).
2. *Prediction*: the second-order dynamics carries the velocity over (Sec. 1: "we use it
   to predict finger motion from one frame to the next"); the first-order law does not.
3. *Iterations* (at most ``iterations``): render the model at the current pose (visibility,
   Sec. 3.1), search the Canny edges of frame ``k + 1`` along the visible occluding
   contours (Eq. 1), re-linearise the flow targets, stack every cue's rows, and take one
   step of the dynamics with the cue forces ``f_q = (J_p J)^T W f_2d`` (Sec. 3.3) treated
   implicitly (their stiffness ``(J_p J)^T W (J_p J)``), under the joint-limit procedure of
   Sec. 5 and finger non-penetration; with the ``silhouette`` cue (beyond the paper,
   :mod:`handtrack.cues.silhouette`) the outline is also pulled to the boundary of the
   hand's colour mask; Huber reweighting makes mismatched edges and
   failed flow vectors count linearly. Stop when the keypoints move less than
   ``converge_px``.
4. *Shape refinement* (Sec. 6), during the first ``refine_frames`` frames after the initial
   one: the residuals of the edges and of the flow targets at the estimated motion become
   rows on the non-isotropic scale factors (through ``dx/ds``), solved together with a small
   pose correction. (The paper also uses the residual of Eq. 9; its shape derivative, through
   the normals, is not implemented: the intensity rows drive the motion only.) Monocular
   images do not fix the hand's overall size (a larger hand
   farther away projects the same), so a weak prior toward the average hand fixes that
   gauge.

A frame whose solve jumps implausibly far (:meth:`Tracker._plausible`) keeps the last pose.
Occluded fingers get no rows; their joint angles keep their values, so they follow the
palm's rigid motion and pick their edges up again when they reappear (Sec. 3.1).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .camera import Camera
from .cues import (
    CueConfig,
    IntensityMonitor,
    KeypointForces,
    SkinModel,
    choose_patches,
    contour_edge_forces,
    cue_iteration,
    cue_rows,
    estimate_light,
    hand_mask,
    hand_outline,
    huber_weights,
    outline_forces,
    segment_fingers,
    silhouette_forces,
    snap_fingertips,
)
from .dynamics import DynamicsConfig, DynState, HandDynamics
from .fit import FitError, FitResult, fit_keypoints, fit_open_hand
from .kinematics import (
    forward_kinematics,
    hand_length,
    keypoints3d,
    points_world,
    shape_jacobian,
)
from .model import N_DOF, N_GLOBAL, N_PARTS, HandModel, default_shape
from .render import occluding_contours, render_model

__all__ = ["CUE_NAMES", "DEFAULT_CUES", "PAPER_CUES", "FrameResult", "Tracker", "TrackerConfig"]

log = logging.getLogger("handtrack.tracker")

#: Factor on the detections' weight in :meth:`Tracker._keypoint_jump`: stiff enough that
#: the hand's inertia and damping do not hold the step back. On an 80 px jump (320x240,
#: detections with 2 px noise) the prediction moved 55 px at 1, 81 px at 100.
_JUMP_STIFFNESS = 100.0
#: Huber threshold of the detections in that solve, px: nearly an L1 fit, which a wrong
#: landmark or two does not drag (TI1K with detections: 63 of 582 frames lost, fingertip
#: medians 12.2 / 8.5 px; the cue's own 30 px there: 67 lost, 13.5 / 9.4 px).
_JUMP_HUBER_PX = 3.0

CUE_NAMES = ("edges", "flow", "shading", "silhouette")
#: The cues of the paper (Sec. 3.2-4): ``--cues edges,flow,shading`` runs its system.
PAPER_CUES = ("edges", "flow", "shading")
#: The default: the paper's cues and the colour silhouette (:mod:`handtrack.cues.silhouette`),
#: which lowered the error on 10 synthetic sequences (seed 1: 35.7 -> 31.7 mm, 9.3 -> 6.5 px,
#: 58 -> 33 of 740 frames lost; the seed-0 suite of docs/benchmarks.md: 21.9 -> 20.1 mm,
#: 6.8 -> 5.3 px). It needs colour frames; on grey ones it is off.
DEFAULT_CUES = CUE_NAMES

#: Cue settings of the tracker. The cues' own defaults weight each cue by the inverse
#: variance of its one-frame residual; over a sequence, though, flow and the intensity
#: rows are temporal (frame k to k+1) and their errors accumulate as drift, which only
#: the edges of each frame correct. On a sequence rendered with the model itself
#: (rotate-flex, 30 frames, top light) the 2D error falls from 3.6 px at the per-frame
#: weights (w_flow 11) to 0.87 px at w_flow 1, and w_shading 300 (from 3200) keeps the
#: rows from pulling the same way (2.7 px -> 1.0 px); under a side light the shading
#: term then lowers the error (5.6 -> 5.0 px). Every inner contour is matched
#: (``inner_edge_contrast="off"``): checking the thumb's against the contrast across them
#: (``"either"``, ``inner_edge_scope="thumb"``) helps the synthetic hands (rotate-flex
#: under a side light, 12 % shape error, 2.71 -> 2.11 px; the 20-sequence suite 2.62 ->
#: 2.57 px, 11.22 -> 11.27 mm) but loses real video, where the model lags the hand and
#: the check then drops the thumb's contours: TI1K 400 -> 428 of 582 frames lost
#: (docs/benchmarks.md).
TRACKING_CUES = CueConfig(w_edge=2.0, w_flow=1.0, w_shading=300.0)


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`Tracker`.

    Attributes
    ----------
    cues : tuple of str
        Any of ``"edges"``, ``"flow"``, ``"shading"`` (the paper's, :data:`PAPER_CUES`)
        and ``"silhouette"`` (the hand's colour mask, beyond the paper).
    refine_frames : int
        Frames of shape refinement after the first (Sec. 6: "10-20 frames"); 0 for none.
    dynamics : {"second", "first"}
        Second-order model (mass, damping; predicts the next frame) or the first-order
        deformable-model law of Eq. (10).
    iterations : int
        Budget of cue/dynamics iterations per frame. 3: on the synthetic suite (10
        sequences) 4 gave no lower error (31.8 vs 31.1 mm, 6.7 vs 6.1 px) at a fifth
        more time.
    converge_px : float
        Stop iterating when no keypoint moved more than this, pixels.
    fps : float
        Frame rate: the dynamics' time step is ``1 / fps``.
    contour_spacing_px : float
        Sampling of the model's occluding contours, pixels.
    irls_iters : int
        Huber reweightings of each iteration's solve.
    refine_axes : tuple of str
        Which of each part's ``"width"``, ``"length"``, ``"thickness"`` Sec. 6 refines.
        Widths only by default. Thickness, seen mostly from the front, is barely observed
        (refining it made its error grow, 0.076 -> 0.117, on a sequence rendered with the
        model and a known 10 % shape error). Lengths are observed where the fingers end
        and bend; refining them helped on that sequence (MPJPE 18.5 -> 12.3 mm) but on the
        rounded synthetic hand the tips' edges and the scale-depth ambiguity shrank the
        hand and sent it away (12 -> 40 mm), so they are left to the user to enable.
    refine_palm_length : bool
        Also refine the palm's length (beyond the paper's widths; the finger lengths stay
        as ``refine_axes`` says). The palm, rigid and flat, is what sets the hand's depth
        (a finger too long or short for the image bends or straightens instead), so its
        length is the largest lever on the absolute error. Its edges where the fingers
        start are left out of the shape rows (the model's square box end against the
        hand's rounded webs: at the true pose they lie 0.8-1.1 px inside), so are the
        thumb's rows (it hangs on the palm at a point the length moves: a thumb posed a
        little wrong read as a palm too short), and it is refined only until a finger
        bends (``palm_flex_rad``). On 20 synthetic sequences (10 % shape error, seeds 0
        and 1; at 6d20976, before ``snap_tips``): MPJPE 12.0 mm (median 10.6) instead of
        16.8 (17.7), root-relative 8.4 instead of 10.4, 2D 2.8 px instead of 3.1, no frame
        of 1480 lost either way.
    rounded_tips : bool
        Render the fingertips rounded (:attr:`HandModel.rounded_tips`; the tracker's
        model is set to this). Off: the paper's flat-ended cylinders, whose ends the
        outline cues find 2-4 px short of a real, rounded tip; the tracker then bends
        the DIPs to shorten the fingers. On the synthetic suite (20 sequences, 10 %
        shape error) rounding took the 2D error from 4.6 to 3.3 px and MPJPE from 15.0
        to 13.3 mm; on the ideal sequence (exact clicks, true proportions) from 3.3 to
        1.2 px and 10.6 to 3.1 mm.
    palm_flex_rad : float
        The palm's length is refined until some finger's flexion (MCP, PIP or DIP of the
        four fingers) has changed by more than this from the first refined frame's (frame
        1), radians; then it is held. A finger bending toward or away from the camera
        shortens in the image as it would if the palm were shorter and the finger's base
        nearer the wrist. Without the hold the synthetic suite gives 14.3 mm and 11 lost
        frames instead of 12.5 mm and none (measured before the joints' motion prior).
    motion_sigma : tuple of 3 floats
        Spread of one frame's motion about the prediction (mm, rad for the palm's turn,
        rad for a joint): a Tikhonov term on the step in the units of the cue rows
        (a pixel); a zero leaves that group to the dynamics' inertia and damping alone.
        Default: the joints only, 0.05 rad. A finger the cues see through a handful of
        rows (coming out from behind the palm) otherwise swings by 40-60 deg an
        iteration: flex-occlude with a 30-frame hold lost its little finger behind the
        palm and kept it straight (2D error of its tip over frames 60-89: 100 px without
        the term, 4.5 px with it; MCP, PIP, DIP 3.4, 2.5, 2.2 px; with ``snap_tips`` too,
        7.7 px and 2.8, 5.1, 6.3 px). On the synthetic suite MPJPE 12.5 -> 12.0 mm (median
        11.2 -> 10.6); 0.03 rad: 12.2 mm (11.7).
    init_prior_weight : float
        ``prior_weight`` of the initial fit (:func:`handtrack.fit.fit_keypoints`).
    init_shape : {"auto", "open", "average"}
        The starting proportions. "auto": measured from the clicks when the first frame
        shows an open hand facing the camera (:func:`handtrack.fit.fit_open_hand`), else
        the average hand; "open": that measurement or an error; "average": the average
        hand, the paper's start. On 20 synthetic sequences (10 % shape error, seeds 0 and
        1; the 12 that start open) "auto" gave 21.1 mm, root-relative 14.9 mm, 2D 5.2 px
        against 25.6, 18.4 and 5.7 for "average"; a single view cannot tell a part's size
        from a tilt or a bend, and the refinement sees the same ambiguity.
    click_sigma_px : float
        The user's click error, pixels: weighs the clicks against the priors of the open-hand
        fit.
    snap_tips, snap_reach_px : bool, float
        After the open-hand fit (colour frames, silhouette cue on), move each clicked
        fingertip along its finger to the end of the skin mask, within ``snap_reach_px``
        pixels, and fit again (:meth:`_fit_snapped_tips`): the fingers' lengths then come
        from tips good to about a pixel instead of 3 px clicks. On the synthetic suite
        MPJPE 12.0 -> 11.2 mm, root-relative 8.4 -> 7.5, 2D 2.8 -> 2.6 px (median 10.6 ->
        10.8 mm); flex-occlude (8 % shape error) 15.5 -> 12.0 mm.
    hidden_px : int
        A finger with fewer visible pixels than this in the model's rendering, and no row
        of any cue, is hidden: it keeps its angles and loses its speed (Sec. 3.1).
    coarse_search, coarse_gate_px, coarse_min_score : bool, float, float
        Look for the hand in the new frame by template matching before the local cues
        (:meth:`Tracker._hand_jump`); a shift that differs from the prediction's by more
        than ``coarse_gate_px`` pixels, found with a normalised correlation of at least
        ``coarse_min_score``, moves the prediction parallel to the image and starts the
        flow there, and the frame goes without Eq. (9). A 45 px jump at 320x240: 2.2 px
        mean keypoint error with the search, 46.9 px without. On the synthetic suite the
        gate is not passed (the same figures); on the 12 TI1K clips (10 fps) lost frames
        411 -> 400 of 582.
    max_depth_step, max_image_step : float
        The run-away guard (:meth:`Tracker._plausible`): a frame whose wrist depth
        changes by more than this fraction of itself, or whose keypoints move on average
        by more than this many hand sizes in the image, is rejected.
    reacquire_miss : float
        With per-frame keypoint detections of all 21 keypoints: a frame in which a
        finger's tracked keypoints miss its detections by more than this fraction of the
        detections' extent (the larger side of their box; the finger's mean) is fitted to
        them afresh, and keeps that fit if it fits better (:meth:`Tracker._reacquire`); 0
        switches it off.
    hand_length_mm : float or None
        The hand's length measured by the user (wrist crease to the tip of the middle
        finger, the hand flat: :func:`handtrack.kinematics.hand_length`), mm. One camera
        sees the hand's proportions, not its size, which otherwise comes from the average
        hand's (the prior of ``shape_sigma``): a hand 5 % longer than the model takes is
        seen 5 % too near, about 20 mm at 400 mm. Given, the start and every refinement
        step scale the whole hand and its distance to this length (the image does not
        change), so that the refinement moves the proportions only. None: the prior.
    fixed_size : bool
        Hold the mean of the refined factors fixed (the scale gauge exactly): only the
        proportions change. On the sequence rendered with the model and a known 10 %
        shape error this is best (width and length: 18.2 -> 11.7 mm, 2D 3.1 -> 2.4 px);
        on the rounded synthetic hand the geometry's own bias is learnt instead
        (rotate-flex side 0.12: 30 -> 63 mm), hence off by default.
    shape_sigma : float
        Prior spread of each scale factor about the average hand (the gauge that fixes
        the overall size, which one camera cannot see).
    shape_bounds : tuple of float
        Scale factors are kept in this range.
    force_gain : float
        Converts the cue rows' weighted pixel residuals into forces on the dynamic
        model (mN per unit of ``(J_p J)^T W f_2d``); larger makes the image stiffer
        against the hand's inertia and damping.
    damping_time : float, s
        Time scale on which an unobserved DOF's speed decays (joint damping).
    joint_stiffness : float
        Passive stiffness of the finger joints toward a relaxed hand (every flexion
        0.15 rad), in the units of the cue rows (px^2 per rad^2 of weighted residual):
        it acts only where the image is silent. Off by default: it helps where the hand
        is near relaxed (rotate-flex, 13.5 -> 11.3 mm at 1000) and hurts where it is not
        (grasp 36 -> 52 mm, count 11 -> 25 mm).
    segmentation : bool
        Add the finger segmentation of Sec. 3.2 to the edge cue: the hand's outline in
        the frame (a plain background is needed) and the model's are cut into fingers at
        the base points found by curvature, and matched along each finger by arc length,
        which pulls along a finger as well as across it. Skipped in a frame whose hand
        mask disagrees with the model's silhouette by more than half its area. Off by
        default: on the synthetic rotate-flex sequences it made tracking worse (top light,
        13.3 -> 27.5 mm; side light, 14.5 -> 123 mm), the outline matches being thrown by
        the forearm and the thumb's base; see the tracker issue's notes.
    cue : CueConfig
    dyn : DynamicsConfig or None
        Default: built from ``dynamics`` and ``fps``.
    """

    cues: tuple = DEFAULT_CUES
    refine_frames: int = 15
    dynamics: str = "second"
    iterations: int = 3
    converge_px: float = 0.3
    fps: float = 30.0
    contour_spacing_px: float = 3.0
    irls_iters: int = 2
    refine_axes: tuple = ("width",)
    refine_palm_length: bool = True
    rounded_tips: bool = True
    palm_flex_rad: float = 0.1
    hand_length_mm: float | None = None
    fixed_size: bool = False
    shape_sigma: float = 0.1
    shape_bounds: tuple = (0.7, 1.4)
    force_gain: float = 100.0
    damping_time: float = 1.0
    segmentation: bool = False
    joint_stiffness: float = 0.0
    motion_sigma: tuple = (0.0, 0.0, 0.05)
    init_prior_weight: float = 6.0
    init_shape: str = "auto"
    click_sigma_px: float = 3.0
    snap_tips: bool = True
    snap_reach_px: float = 10.0
    hidden_px: int = 30
    coarse_search: bool = True
    coarse_gate_px: float = 12.0
    coarse_min_score: float = 0.5
    max_depth_step: float = 0.3
    max_image_step: float = 1.0
    reacquire_miss: float = 0.25
    cue: CueConfig = field(default_factory=lambda: TRACKING_CUES)
    dyn: DynamicsConfig | None = None

    def __post_init__(self):
        unknown = set(self.cues) - set(CUE_NAMES)
        if unknown or not self.cues:
            raise ValueError(f"cues must be a non-empty subset of {CUE_NAMES}, got {self.cues}")
        if self.dynamics not in ("first", "second"):
            raise ValueError(f"dynamics must be 'first' or 'second', not {self.dynamics!r}")
        if self.refine_frames < 0 or self.iterations < 1 or self.fps <= 0:
            raise ValueError("refine_frames >= 0, iterations >= 1 and fps > 0 are required")
        if len(self.motion_sigma) != 3 or min(self.motion_sigma) < 0:
            raise ValueError(f"motion_sigma must be 3 values >= 0, got {self.motion_sigma}")
        if self.init_shape not in ("auto", "open", "average"):
            raise ValueError(
                f"init_shape must be 'auto', 'open' or 'average', not {self.init_shape!r}")
        if not 0.0 < self.snap_reach_px <= 50.0:
            raise ValueError(f"snap_reach_px must be in (0, 50], got {self.snap_reach_px}")
        if self.coarse_gate_px <= 0:
            raise ValueError(f"coarse_gate_px must be > 0, got {self.coarse_gate_px}")
        if not -1.0 <= self.coarse_min_score <= 1.0:
            raise ValueError(f"coarse_min_score must be in [-1, 1], got {self.coarse_min_score}")
        if self.hidden_px < 0:
            raise ValueError(f"hidden_px must be >= 0, got {self.hidden_px}")
        if self.hand_length_mm is not None and not 100.0 <= self.hand_length_mm <= 300.0:
            raise ValueError(f"hand_length_mm must be in [100, 300] mm, got {self.hand_length_mm}")
        if self.click_sigma_px <= 0:
            raise ValueError(f"click_sigma_px must be > 0, got {self.click_sigma_px}")
        if not self.refine_axes or set(self.refine_axes) - {"width", "length", "thickness"}:
            raise ValueError(f"refine_axes must name 'width', 'length' or 'thickness', "
                             f"got {self.refine_axes}")
        if self.palm_flex_rad < 0:
            raise ValueError(f"palm_flex_rad must be >= 0, got {self.palm_flex_rad}")
        if self.max_depth_step <= 0 or self.max_image_step <= 0 or self.init_prior_weight < 0:
            raise ValueError("max_depth_step, max_image_step > 0 and init_prior_weight >= 0")

    def dynamics_config(self) -> DynamicsConfig:
        """The dynamics settings in force."""
        if self.dyn is not None:
            return self.dyn
        return DynamicsConfig(mode=self.dynamics, dt=1.0 / self.fps, force_gain=self.force_gain,
                              damping_time=self.damping_time)  # fmt: skip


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
        RMS of each cue's rows (``edge``, ``silhouette``, ``flow``, ``shading``) at the
        pose of the last iteration, before its step: pixels, intensity for shading;
        ``init`` on the first frame (the fit's reprojection error).
    n_rows : dict
        Rows of each cue in the last iteration.
    locked : ndarray, shape (20,), bool
        Joints held at a limit in the last step (Sec. 5).
    timings : dict
        Milliseconds per stage: ``render``, ``cues``, ``solve``, ``refine``.
    diverged : bool
        The dynamics step failed numerically (the pose is then the prediction), or the
        frame's motion was implausible (:attr:`TrackerConfig.max_depth_step`,
        :attr:`TrackerConfig.max_image_step`; the pose is then the last frame's, at rest).
    restarted : bool
        The pose did not follow from the last one by the frame's local cues: a coarse
        search moved the hand (:meth:`Tracker._hand_jump`), the detections did
        (:meth:`Tracker._keypoint_jump`) or it was fitted to them afresh
        (:meth:`Tracker._reacquire`), or the step was rejected (``diverged``). Smoothing
        over time (:mod:`handtrack.smoothing`) does not reach across such a frame.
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


def _subset(forces, keep):
    """The forces (a PointForces dataclass) selected by a boolean mask."""
    from dataclasses import fields

    return replace(forces, **{f.name: getattr(forces, f.name)[keep] for f in fields(forces)
                              if isinstance(getattr(forces, f.name), np.ndarray)})  # fmt: skip


class _Clock:
    def __init__(self):
        self.ms: dict[str, float] = {}

    def __call__(self, name):
        clock = self

        class _T:
            def __enter__(self):
                self.t = time.perf_counter()

            def __exit__(self, *exc):
                clock.ms[name] = clock.ms.get(name, 0.0) + 1e3 * (time.perf_counter() - self.t)

        return _T()


class Tracker:
    """Track one hand through a sequence (Lu et al. 2003).

    Parameters
    ----------
    model : HandModel
    camera : Camera
    config : TrackerConfig, optional
    shape : ndarray, shape (16, 3), optional
        Starting shape, known in advance (say from an earlier session); default: measured
        from an open hand's clicks, else the average hand (Sec. 2; ``init_shape``).

    Examples
    --------
    >>> tracker = Tracker(HandModel.default("right"), camera)    # doctest: +SKIP
    >>> fit = tracker.initialise(first_image, clicks)             # doctest: +SKIP
    >>> results = [tracker.step(image) for image in rest]         # doctest: +SKIP
    """

    def __init__(
        self,
        model: HandModel,
        camera: Camera,
        config: TrackerConfig | None = None,
        shape: np.ndarray | None = None,
    ):
        self.config = config or TrackerConfig()
        if model.rounded_tips != self.config.rounded_tips:
            model = replace(model, rounded_tips=self.config.rounded_tips)
        self.model = model
        self.camera = camera
        self.shape = default_shape() if shape is None else np.asarray(shape, float).copy()
        self.dyn = HandDynamics(model, self.shape, self.config.dynamics_config())
        self.state: DynState | None = None
        self.frame = -1
        self._index = -1  # the frame being stepped, for log lines
        self._gray: np.ndarray | None = None
        self._render = None
        self.light = None
        self.albedo = 1.0
        self.monitor: IntensityMonitor | None = None
        self.skin: SkinModel | None = None
        self._color: np.ndarray | None = None
        self._initial_shape = self.shape.copy()
        self._shape_given = shape is not None
        self._start = 0
        #: Where the starting proportions came from, after :meth:`initialise`.
        self.init_shape_source = ""
        self._reset_shape()

    # ------------------------------------------------------------------ images
    def _to_gray(self, image: np.ndarray) -> np.ndarray:
        image = self.camera.undistort_image(np.asarray(image))
        self._color = image if image.ndim == 3 else None
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return image

    def _skin_mask(self) -> np.ndarray | None:
        """The hand's mask in the frame just read (None without a colour model)."""
        if self.skin is None or self._color is None:
            return None
        pad = self.config.cue.silhouette_window + 20
        sil = np.asarray(self._render.part) >= 0
        mask = self.skin.mask(self._color, sil, pad=pad)
        # A mask that disagrees with the model of the last frame is the background's
        # colour leaking in (clutter, a skin-coloured surface, a change of light) or a
        # model already lost; either way its pull would be wrong, so the frame goes
        # without the cue.
        iou = np.count_nonzero(mask & sil) / max(np.count_nonzero(mask | sil), 1)
        return mask if iou >= self.config.cue.silhouette_min_iou else None

    def keypoints(self, q: np.ndarray, shape: np.ndarray | None = None):
        """The 21 keypoints of pose ``q``: camera frame (mm) and pixels (distorted).

        ``shape`` defaults to the current one.
        """
        xw = keypoints3d(self.model, q, self.shape if shape is None else shape)
        xc = self.camera.world_to_camera(xw)
        return xc, self.camera.project_camera(xc, distort=True)

    def result(self, index: int, q: np.ndarray, **kw) -> FrameResult:
        """A :class:`FrameResult` of pose ``q`` with the current shape."""
        xc, uv = self.keypoints(q)
        return FrameResult(index=index, q=q.copy(), joints3d=xc, joints2d=uv,
                           shape=self.shape.copy(), **kw)  # fmt: skip

    def _reset_shape(self) -> None:
        self.shape = self._initial_shape.copy()
        self.dyn.set_shape(self.shape)
        self._diverged = False
        self._shape_info: np.ndarray | None = None  # Sec. 6: information about the shape
        self._shape_mean = self.shape.ravel().copy()

    # ------------------------------------------------------------------ start
    def initialise(self, image: np.ndarray, keypoints2d: np.ndarray, index: int = 0) -> FitResult:
        """Fit the model to the user's 21 keypoints on the first frame (Sec. 3.1).

        With ``init_shape`` "auto" or "open" and no shape given to the tracker, the hand's
        proportions are measured from the clicks when they show an open hand facing the
        camera (:func:`handtrack.fit.fit_open_hand`); otherwise the average hand is fitted
        (:func:`handtrack.fit.fit_keypoints`, the paper's start). Also estimates the light
        ``l_p`` once from this frame and the fitted model (Sec. 4) and chooses the
        intensity monitor's patches (Sec. 1).

        Raises
        ------
        handtrack.fit.FitError
            When no hand within the joint limits fits the keypoints, or (``init_shape``
            "open") when they are not those of an open hand.
        """
        self._reset_shape()  # a new sequence starts from the initial shape
        self._start = int(index)
        fit = None
        self.init_shape_source = "the average hand's proportions (--init-shape average)"
        if self._shape_given:
            self.init_shape_source = "the proportions given to the tracker"
        elif self.config.init_shape != "average":
            try:
                fit = fit_open_hand(self.model, self.camera, keypoints2d,
                                    click_sigma_px=self.config.click_sigma_px,
                                    shape_sigma=self.config.shape_sigma,
                                    bounds=self.config.shape_bounds)  # fmt: skip
            except FitError as err:
                if self.config.init_shape == "open":
                    raise
                log.info("%s: starting from the average hand", err)
                self.init_shape_source = f"the average hand's proportions ({err})"
        if fit is not None and self.config.snap_tips:
            fit = self._fit_snapped_tips(image, fit, keypoints2d)
        if fit is None:
            fit = fit_keypoints(self.model, self.camera, keypoints2d, self.shape,
                                prior_weight=self.config.init_prior_weight)  # fmt: skip
        else:
            # The refinement of Sec. 6 starts from the measured proportions: its prior is
            # centred on them, as firm as the fit's posterior where the clicks measured a
            # factor, the average hand's spread elsewhere; the axes it does not refine stay.
            self.shape = fit.shape.copy()
            self.dyn.set_shape(self.shape)
            self.init_shape_source = "proportions measured from the open hand's clicks"
            sigma = np.minimum(fit.shape_sigma.ravel(), self.config.shape_sigma)
            self._shape_info = np.diag(np.where(self._refined(), 1.0 / sigma**2, 1e12))
            self._shape_mean = self.shape.ravel().copy()
        if self.config.hand_length_mm is not None:
            c = self.config.hand_length_mm / hand_length(self.model, self.shape)
            sigma = None if fit.shape_sigma is None else fit.shape_sigma * c
            fit = replace(fit, q=self._to_hand_length(fit.q), shape=self.shape.copy(),
                          shape_sigma=sigma)  # fmt: skip
        self._q_start = None  # the pose of the first refined frame (palm_flex_rad)
        gray = self._to_gray(image)
        self._learn_skin(fit.q)
        rr = render_model(self.model, fit.q, self.shape, self.camera)
        cfg = self.config.cue
        if "shading" in self.config.cues:
            est = estimate_light(gray, rr, self.model, 1.0, cfg)
            self.light, self.albedo = est.light, est.albedo
            self.monitor = IntensityMonitor(*choose_patches(rr, self.model, gray, cfg), cfg)
            self.monitor.update(gray, forward_kinematics(self.model, fit.q, self.shape),
                                self.camera)  # fmt: skip
        self.state = DynState.at_rest(fit.q)
        self._gray, self._render, self.frame = gray, rr, index
        return fit

    def _fit_snapped_tips(self, image, fit: FitResult, keypoints2d) -> FitResult:
        """The open-hand fit again, its fingertip clicks moved to the end of the mask.

        The fingers' lengths come from the clicks (:func:`handtrack.fit.fit_open_hand`),
        and a 3 px click on a 20-30 px phalanx is a 10-15 % error; the tips, where the
        extended fingers end, the skin mask locates to about a pixel
        (:func:`handtrack.cues.snap_fingertips`). The colour model is learnt from the
        first fit, as the silhouette cue's is. Without colour, or when the refit fails,
        the first fit stands.
        """
        img = np.asarray(image)
        if img.ndim != 3 or "silhouette" not in self.config.cues:
            return fit
        color = self.camera.undistort_image(img)
        skin, sil = self._skin_from(color, fit.q, fit.shape)
        if skin is None:
            return fit
        mask = skin.mask(color, sil, pad=self.config.cue.silhouette_window + 20)
        snapped, moved = snap_fingertips(mask, keypoints2d, self.config.snap_reach_px)
        if not np.isfinite(moved).any():
            return fit
        log.info("fingertips moved to the hand's outline by %s px", np.round(moved, 1))
        try:
            return fit_open_hand(self.model, self.camera, snapped,
                                 click_sigma_px=self.config.click_sigma_px,
                                 shape_sigma=self.config.shape_sigma,
                                 bounds=self.config.shape_bounds)  # fmt: skip
        except FitError:
            return fit

    def _learn_skin(self, q: np.ndarray) -> None:
        """The silhouette cue's colour model, from the frame just read and the model at ``q``."""
        self.skin = None
        if "silhouette" not in self.config.cues:
            return
        if self._color is None:
            log.info("grey frames: the silhouette cue (colour) is off")
            return
        self.skin, _ = self._skin_from(self._color, q, self.shape, warn=True)

    def _skin_from(self, color, q, shape, warn=False) -> tuple[SkinModel | None, np.ndarray]:
        """A colour model learnt on ``color`` inside the model's silhouette at ``(q, shape)``."""
        sil = np.asarray(render_model(self.model, q, shape, self.camera,
                                      need_normals=False, need_local=False).part) >= 0  # fmt: skip
        try:
            return SkinModel.learn(color, sil), sil
        except ValueError as err:  # the fitted hand covers too few pixels
            if warn:
                log.warning("silhouette cue off: %s", err)
            return None, sil

    # ------------------------------------------------------------------ per frame
    def step(
        self, image: np.ndarray, index: int | None = None, keypoints2d: np.ndarray | None = None
    ) -> FrameResult:
        """Track the next frame.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3) BGR or (H, W), uint8
        index : int, optional
            Its frame index (default: one after the last).
        keypoints2d : ndarray, shape (21, 2), px, optional
            A detector's keypoints in this frame (MediaPipe order; rows of nan where a
            keypoint was not found): an extra cue (:class:`~handtrack.cues.KeypointForces`,
            weight ``CueConfig.w_keypoint``), beyond the paper.
        """
        if self.state is None:
            raise RuntimeError("call initialise() first")
        detected = None
        if keypoints2d is not None:
            kp2 = np.asarray(keypoints2d, float)
            if kp2.shape != (21, 2):
                raise ValueError(f"keypoints2d must have shape (21, 2), got {kp2.shape}")
            ok = np.isfinite(kp2).all(1)
            if ok.any():  # the cues work in the ideal pinhole image: undistort them
                detected = (np.flatnonzero(ok), self.camera.undistort_points(kp2[ok]), kp2[ok])
        cfg, cc = self.config, self.config.cue
        clock = _Clock()
        index = self.frame + 1 if index is None else int(index)
        self._index = index
        gray = self._to_gray(image)
        model, cam, shape = self.model, self.camera, self.shape
        q_k = self.state.q
        frames_k = forward_kinematics(model, q_k, shape)
        state_pred = self._predict()
        jump = None
        if cfg.coarse_search:
            with clock("cues"):
                jump = self._hand_jump(gray, state_pred.q, q_k)
            if jump is not None:
                state_pred = replace(state_pred, q=self._moved_by(state_pred.q, jump[1]))
        if detected is not None:
            with clock("solve"):
                moved = self._keypoint_jump(state_pred, q_k, detected)
            if moved is not None:
                state_pred, jump = moved
        use_shading = False
        if self.monitor is not None:
            frames_pred = forward_kinematics(model, state_pred.q, shape)
            use_shading = self.monitor.update(gray, frames_pred, cam).use_shading
        if jump is not None:
            use_shading = False  # Eq. (9) linearises a small motion

        # The last pose's contours serve only a first iteration that starts there (a hand
        # at rest); a prediction that moves renders its own, so they are not traced then.
        still = np.array_equal(state_pred.q, q_k)
        cont_k = None
        if still:
            with clock("render"):
                cont_k = occluding_contours(model, frames_k, cam, self._render,
                                            spacing_px=cfg.contour_spacing_px)  # fmt: skip
        with clock("cues"):
            temporal = cue_iteration(
                model, frames_k, cam, self._render, cont_k, self._gray, gray, config=cc,
                light=self.light, albedo=self.albedo, use_shading=use_shading,
                with_rows="shading" in cfg.cues, with_edges="edges" in cfg.cues and still,
                with_forces=False, flow_guess=None if jump is None else jump[0],
            )  # fmt: skip
        flow = temporal.flow if "flow" in cfg.cues else None
        flow_target = None if flow is None else flow.uv + flow.f2d  # Eq. (2): p_{k+1}
        rows = temporal.rows

        with clock("cues"):
            mask = self._skin_mask() if "silhouette" in cfg.cues else None
        q = state_pred.q.copy()
        new_state = state_pred
        self._diverged = False
        it = 0
        blocks = {}
        frames_i = forward_kinematics(model, q, shape)
        rr, converged = None, False
        for it in range(1, cfg.iterations + 1):
            forces = []
            if "edges" in cfg.cues or mask is not None:
                if it == 1 and still:
                    rr, cont = self._render, cont_k
                    if "edges" in cfg.cues:
                        forces.append(temporal.edge)
                else:
                    with clock("render"):
                        rr = render_model(model, q, shape, cam)  # normals, local: lazy
                        cont = occluding_contours(model, frames_i, cam, rr,
                                                  spacing_px=cfg.contour_spacing_px)  # fmt: skip
                    if "edges" in cfg.cues:
                        with clock("cues"):
                            forces.append(contour_edge_forces(gray, cont, rr, cc,
                                                              prev_gray=self._gray,
                                                              light=self.light,
                                                              albedo=self.albedo))  # fmt: skip
                with clock("cues"):
                    if "edges" in cfg.cues and cfg.segmentation:
                        forces.append(self._outline(gray, rr, frames_i))
                    if mask is not None:
                        forces.append(silhouette_forces(mask, cont, rr, cc))
            if flow is not None and len(flow):
                uv_now = cam.project(points_world(frames_i, flow.link, flow.local))
                forces.append(replace(flow, uv=uv_now, f2d=flow_target - uv_now))
            if detected is not None:
                forces.append(self._keypoint_forces(frames_i, *detected[:2]))
            with clock("solve"):
                blocks = cue_rows(model, frames_i, cam, forces, None, cc)
                if rows is not None and len(rows):
                    # Eq. (9) is linear in the frame's motion dq = q - q_k
                    blocks["shading"] = (rows.A, rows.b - rows.A @ (q - q_k), rows.weight)
                new_state = self._solve(blocks, q, state_pred)
            q_new = new_state.q
            frames_new = forward_kinematics(model, q_new, shape)
            kl, kp = model.keypoint_link, model.keypoint_local
            moved = np.abs(cam.project(points_world(frames_new, kl, kp))
                           - cam.project(points_world(frames_i, kl, kp))).max()  # fmt: skip
            q, frames_i = q_new, frames_new
            if moved < cfg.converge_px:
                converged = True
                break

        # Sec. 3.1: a finger no cue sees follows the palm's rigid motion. Its joint angles
        # keep frame k's values and lose their speed; without this, the speed it had when
        # it disappeared carried it on behind the palm (flex-occlude: the hidden little
        # finger's DIP ran to its limit and the finger turned 30 deg sideways).
        hidden = self._unobserved_fingers(blocks)
        if hidden.any():
            # ... and that the model shows hidden: a finger in view whose cues failed
            # this frame (fast motion, a missed edge) keeps its momentum
            seen = rr if rr is not None else render_model(model, q, shape, cam,
                                                          need_normals=False, need_local=False)
            hidden &= self._finger_pixels(seen) < cfg.hidden_px
        if hidden.any():
            cols = N_GLOBAL + np.flatnonzero(np.repeat(hidden, 4))
            q = q.copy()
            q[cols] = q_k[cols]
            qd = np.array(new_state.qd, float)
            qd[cols] = 0.0
            new_state = replace(new_state, q=q, qd=qd)
        # a jump the coarse search found is judged from where it put the hand
        if not self._plausible(q, q_k if jump is None else state_pred.q):
            log.warning("frame %d: an implausible jump; keeping the last pose", index)
            self._diverged = True
            q, new_state = q_k.copy(), DynState.at_rest(q_k)
        refit = None
        if detected is not None and cfg.reacquire_miss > 0:
            refit = self._reacquire(q, detected)
        if refit is not None:  # the detections' fresh fit: the dynamics restart there
            q, new_state = refit, DynState.at_rest(refit)
        refine = bool(cfg.refine_frames) and index - self._start <= cfg.refine_frames
        if refine:
            with clock("refine"):
                q = self._refine_shape(gray, q, flow, flow_target, mask, detected)
                new_state = replace(new_state, q=q)
        self.state = new_state
        with clock("render"):
            if (converged and rr is not None and refit is None
                    and not (refine or self._diverged)):
                # the last step moved no keypoint by converge_px: the rendering it was
                # linearised at stands for the final pose in the next frame's cues
                self._render = rr
            else:
                self._render = render_model(model, q, self.shape, cam)
        self._gray, self.frame = gray, index
        residual = {k: float(np.sqrt(np.mean(b**2))) for k, (_, b, _) in blocks.items()}
        return self.result(
            index, q, shading=use_shading, iterations=it, residual_px=residual,
            n_rows={k: len(b) for k, (_, b, _) in blocks.items()},
            locked=np.asarray(new_state.locked, bool).copy(), timings=clock.ms,
            diverged=self._diverged,
            restarted=bool(self._diverged or jump is not None or refit is not None),
        )  # fmt: skip

    def _keypoint_forces(self, frames, which, uv) -> KeypointForces:
        """Forces toward detected keypoints ``uv`` (N, 2) of keypoints ``which`` (N,)."""
        link, local = self.model.keypoint_link[which], self.model.keypoint_local[which]
        uv_now = self.camera.project(points_world(frames, link, local))
        return KeypointForces(link=link, local=local, uv=uv_now, f2d=uv - uv_now,
                              weight=np.ones(len(which)))  # fmt: skip

    def _reacquire(self, q: np.ndarray, detected) -> np.ndarray | None:
        """A pose fitted afresh to the detections when the tracked one has lost them.

        Tracking by detection's recovery, beyond the paper: when the tracked keypoints of
        a finger miss its detections by more than ``reacquire_miss`` of the detections'
        extent (their mean; all 21 detected), the pose is fitted to them as the first frame
        is (:func:`~handtrack.fit.fit_keypoints`, the current shape), and returned if it
        fits them better (mean error); else None. The caller restarts the dynamics at rest.
        """
        which, uv, raw = detected  # ideal pinhole pixels, and the image's own for the fit
        if len(which) < 21:
            return None
        d = np.linalg.norm(self.camera.project(keypoints3d(self.model, q, self.shape)) - uv,
                           axis=1)  # fmt: skip
        worst = d[1:].reshape(5, 4).mean(axis=1).max()  # a finger lost on its own counts
        if worst <= self.config.reacquire_miss * np.ptp(uv, axis=0).max():
            return None
        miss = d.mean()
        kw = dict(click_sigma_px=self.config.click_sigma_px,
                  prior_weight=self.config.init_prior_weight)  # fmt: skip
        # first from where the hand is, its fingers relaxed (one descent); if a finger is
        # still off, from the palm's own candidates as at the start (four)
        relaxed = q.copy()
        relaxed[N_GLOBAL:] = np.clip(0.15, *self.model.dof_limits.T)
        fit = None
        for starts in ([relaxed], None):
            try:
                fit = fit_keypoints(self.model, self.camera, raw, self.shape, starts=starts, **kw)
            except FitError:
                continue
            off = fit.residual_px[1:].reshape(5, 4).mean(axis=1).max()
            if off <= self.config.reacquire_miss * np.ptp(uv, axis=0).max():
                break
        if fit is None or fit.residual_px.mean() >= miss:
            return None
        log.info("frame %d: lost the detections (a finger by %.0f px); fitted to them again",
                 self._index, worst)  # fmt: skip
        return fit.q

    def _keypoint_jump(self, state_pred: DynState, q_k: np.ndarray, detected):
        """Move the prediction onto detected keypoints that it misses (beyond the paper).

        The keypoint analogue of :meth:`_hand_jump`: when the predicted keypoints miss the
        detections by more than ``coarse_gate_px`` (median), the edge and flow searches
        would start too far from the hand, so the prediction is first solved to the
        detections alone (up to ``iterations`` Gauss-Newton steps). Returns
        ``(state, (shift, missed))`` as :meth:`_hand_jump` does (the mean keypoint shift
        from frame ``k``, for the flow's start), or None.
        """
        which, uv, _ = detected
        model, cam, shape = self.model, self.camera, self.shape
        kl, kp = model.keypoint_link[which], model.keypoint_local[which]
        frames = forward_kinematics(model, state_pred.q, shape)
        uv_p = cam.project(points_world(frames, kl, kp))
        miss = np.median(np.linalg.norm(uv - uv_p, axis=1))
        if miss <= self.config.coarse_gate_px:
            return None
        state, best = state_pred, (state_pred, frames)
        for _ in range(self.config.iterations):
            blocks = cue_rows(model, frames, cam, [self._keypoint_forces(frames, which, uv)],
                              None, self.config.cue)  # fmt: skip
            # stiff enough that the implicit step is the Gauss-Newton step of the rows
            A, b, w = blocks["keypoint"]
            state = self._solve({"keypoint-jump": (A, b, _JUMP_STIFFNESS * w)}, state.q,
                                state_pred)  # fmt: skip
            frames = forward_kinematics(model, state.q, shape)
            # a step of a linearisation far from the solution can overshoot (a large turn):
            # keep the best pose so far and stop when a step makes the fit worse
            m = np.median(np.linalg.norm(uv - cam.project(points_world(frames, kl, kp)), axis=1))
            if not np.isfinite(m) or m >= miss:
                break
            miss, best = m, (state, frames)
        state, frames = best
        if state is state_pred:
            return None
        uv_k = cam.project(points_world(forward_kinematics(model, q_k, shape), kl, kp))
        uv_j = cam.project(points_world(frames, kl, kp))
        shift = (uv_j - uv_k).mean(axis=0)
        log.info("frame %d: the keypoints moved the prediction %s px", self._index,
                 np.round((uv_j - uv_p).mean(axis=0), 1))  # fmt: skip
        return state, (shift, (uv_j - uv_p).mean(axis=0))

    def _hand_jump(self, gray, q_pred, q_k):
        """A jump of the hand too large for the local cues, found by template matching.

        At 10 fps a hand can move 60-270 px between frames (the TI1K clips), beyond the
        reach of the edge search (``edge_window``) and of the flow pyramid, and the
        prediction does not know it. The model's silhouette in frame ``k`` is a masked
        template of the hand; ``cv2.matchTemplate`` (normalised correlation) finds it in
        frame ``k + 1`` within two hand sizes at a coarse scale (the template some 24 px
        across), then, if that is not where the prediction put it, to the pixel. When
        the shift found differs from the prediction's by more than ``coarse_gate_px``
        and the match scores at least ``coarse_min_score``,
        returns ``(shift, residual)``: the hand's displacement from frame ``k`` (for the
        flow's start) and what the prediction misses (px); else None.
        """
        cfg = self.config
        part = np.asarray(self._render.part)
        h, w = part.shape
        b = getattr(self._render, "bboxes", None)  # per primitive (y0, y1, x0, x1)
        if b is not None and len(b):
            b = np.asarray(b)
            b = b[(b[:, 1] > b[:, 0]) & (b[:, 3] > b[:, 2])]
        if b is None or not len(b):
            return None
        y0, y1 = max(int(b[:, 0].min()), 0), min(int(b[:, 1].max()), h)
        x0, x1 = max(int(b[:, 2].min()), 0), min(int(b[:, 3].max()), w)
        size = max(x1 - x0, y1 - y0)
        if size < 10:
            return None
        sil = (part[y0:y1, x0:x1] >= 0).astype(np.uint8)  # the template's mask
        kl, kp = self.model.keypoint_link, self.model.keypoint_local
        cam, shape = self.camera, self.shape
        uv_k = cam.project(points_world(forward_kinematics(self.model, q_k, shape), kl, kp))
        uv_p = cam.project(points_world(forward_kinematics(self.model, q_pred, shape), kl, kp))
        predicted = (uv_p - uv_k).mean(axis=0)
        # coarse: the template about 24 px across, the search two hand sizes around it
        k = int(np.clip(size // 24, 2, 16))
        rx0, ry0 = max(x0 - 2 * size, 0), max(y0 - 2 * size, 0)
        rx1, ry1 = min(x1 + 2 * size, w), min(y1 + 2 * size, h)
        tw, th = (x1 - x0) // k, (y1 - y0) // k
        sw, sh = (rx1 - rx0) // k, (ry1 - ry0) // k
        if min(tw, th) < 4 or sw < tw or sh < th:
            return None
        area = cv2.INTER_AREA
        tmpl = cv2.resize(self._gray[y0:y1, x0:x1], (tw, th), interpolation=area)
        mask = cv2.resize(sil, (tw, th), interpolation=cv2.INTER_NEAREST)
        region = cv2.resize(gray[ry0:ry1, rx0:rx1], (sw, sh), interpolation=area)
        res = cv2.matchTemplate(region, tmpl, cv2.TM_CCOEFF_NORMED, mask=mask)
        res = np.nan_to_num(res, nan=-1.0, posinf=-1.0, neginf=-1.0)
        _, _, _, (mx, my) = cv2.minMaxLoc(res)
        coarse = np.array([rx0 + mx * (rx1 - rx0) / sw - x0, ry0 + my * (ry1 - ry0) / sh - y0])
        if np.linalg.norm(coarse - predicted) <= cfg.coarse_gate_px:
            return None  # where the prediction put it (to the coarse step, k px)
        # to the pixel: the full-resolution template within +-(k + 1) px of the coarse shift
        r = k + 1
        c = np.round(coarse).astype(int)
        cx0, cy0, cx1, cy1 = x0 + c[0] - r, y0 + c[1] - r, x1 + c[0] + r, y1 + c[1] + r
        if cx0 < 0 or cy0 < 0 or cx1 > w or cy1 > h:
            return None  # the hand would leave the frame
        res = cv2.matchTemplate(gray[cy0:cy1, cx0:cx1], self._gray[y0:y1, x0:x1],
                                cv2.TM_CCOEFF_NORMED, mask=sil)
        res = np.nan_to_num(res, nan=-1.0, posinf=-1.0, neginf=-1.0)
        _, score, _, (mx, my) = cv2.minMaxLoc(res)
        shift = c + np.array([mx - r, my - r], float)
        missed = shift - predicted
        if np.linalg.norm(missed) <= cfg.coarse_gate_px or score < cfg.coarse_min_score:
            return None
        log.info("frame %d: the hand jumped %s px (match %.2f)", self._index,
                 np.round(shift, 1), score)  # fmt: skip
        return shift, missed

    def _moved_by(self, q: np.ndarray, duv: np.ndarray) -> np.ndarray:
        """Pose ``q`` translated parallel to the image so the hand moves ``duv`` px."""
        cam = self.camera
        xw = keypoints3d(self.model, q, self.shape)
        xc = cam.world_to_camera(xw).mean(axis=0)
        d_cam = np.array([duv[0] * xc[2] / cam.fx, duv[1] * xc[2] / cam.fy, 0.0])
        q = q.copy()
        q[:3] += cam.R_c @ d_cam
        return q

    @staticmethod
    def _finger_pixels(render) -> np.ndarray:
        """Visible pixels of each of the five fingers in a rendering, shape (5,)."""
        part = np.asarray(render.part).ravel()
        counts = np.bincount(part[part > 0], minlength=16)[1:16]
        return counts.reshape(5, 3).sum(axis=1)

    @staticmethod
    def _unobserved_fingers(blocks: dict) -> np.ndarray:
        """Which of the five fingers no row of any cue constrains, shape (5,), bool."""
        seen = np.zeros(5, bool)
        for A, _, _ in blocks.values():
            if len(A):
                cols = np.abs(np.asarray(A)[:, N_GLOBAL:]).reshape(len(A), 5, 4)
                seen |= (cols > 0).any(axis=(0, 2))
        return ~seen

    def _outline(self, gray, rr, frames):
        """Edge forces of the Sec. 3.2 finger segmentation (None-safe: may be empty)."""
        from .cues.segmentation import OutlineForces

        empty = OutlineForces(link=np.zeros(0, int), local=np.zeros((0, 3)),
                              uv=np.zeros((0, 2)), f2d=np.zeros((0, 2)), weight=np.zeros(0),
                              finger=np.zeros(0, int))  # fmt: skip
        sil = np.asarray(rr.part) >= 0
        mask = hand_mask(gray)
        area = sil.sum()
        if area == 0 or abs(int(mask.sum()) - int(area)) > 0.5 * area:
            return empty
        tip = [4, 8, 12, 16, 20]
        km = self.model
        tips = self.camera.project(points_world(frames, km.keypoint_link[tip],
                                                km.keypoint_local[tip]))  # fmt: skip
        try:
            seg_img = segment_fingers(hand_outline(mask), tips)
            seg_mod = segment_fingers(hand_outline(sil), tips)
            return outline_forces(rr, self.model, seg_mod, seg_img)
        except (ValueError, IndexError):
            return empty

    def _plausible(self, q: np.ndarray, q_k: np.ndarray) -> bool:
        """Whether one frame's motion is one a hand can make (the guard against a run-away).

        A cue that fails wholesale (the flow of a fast motion at a low frame rate, every
        edge on clutter) can send the solve far off in one frame, and the tracker would
        then chase the background. Rejected: a non-finite pose, the wrist's depth leaving
        ``[50 mm, 5 m]`` or changing by more than ``max_depth_step`` of itself, or the
        keypoints moving on average by more than ``max_image_step`` times the hand's size
        in the image.
        """
        if not np.isfinite(q).all():
            return False
        cam, kl, kp = self.camera, self.model.keypoint_link, self.model.keypoint_local
        x = cam.world_to_camera(points_world(forward_kinematics(self.model, q, self.shape), kl, kp))
        x_k = cam.world_to_camera(
            points_world(forward_kinematics(self.model, q_k, self.shape), kl, kp))  # fmt: skip
        z, z_k = x[0, 2], x_k[0, 2]
        if not 50.0 <= z <= 5000.0 or abs(z - z_k) > self.config.max_depth_step * z_k:
            return False
        uv, uv_k = cam.project_camera(x), cam.project_camera(x_k)
        size = np.ptp(uv_k, axis=0).max()
        return bool(np.linalg.norm(uv - uv_k, axis=1).mean() <= self.config.max_image_step * size)

    def _predict(self) -> DynState:
        """The dynamics' prediction of this frame (Sec. 1); at rest if it failed."""
        if self.config.dynamics != "second":
            return self.state
        try:
            pred = self.dyn.predict(self.state)
        except ValueError:  # a non-finite state inside pinocchio's conversions
            pred = None
        if pred is None or not (np.all(np.isfinite(pred.q)) and np.all(np.isfinite(pred.qd))):
            log.warning("frame %d: the prediction failed; starting from rest", self._index)
            return DynState.at_rest(self.state.q)
        return pred

    # ------------------------------------------------------------------ the solve
    def _solve(self, blocks, q, state_pred):
        """One implicit dynamics step with the cue rows as springs (Sec. 3.3, 5): the state."""
        if not blocks:
            return state_pred
        A = np.vstack([a for a, _, _ in blocks.values()])
        b = np.concatenate([bb for _, bb, _ in blocks.values()])
        w = np.concatenate([ww for _, _, ww in blocks.values()])
        rw = np.ones(len(b))
        state = state_pred
        k = self.config.joint_stiffness
        neutral = np.clip(0.15, *self.model.dof_limits.T)
        sigma = np.repeat(np.asarray(self.config.motion_sigma, float), [3, 3, N_DOF - N_GLOBAL])
        prec = None
        if sigma.any():  # per group; a zero sigma: no term
            prec = np.divide(1.0, sigma**2, out=np.zeros(N_DOF), where=sigma > 0)
        k_rows = np.concatenate([np.full(len(bb), self._huber_k(name))
                                 for name, (_, bb, _) in blocks.items()])  # fmt: skip
        for r in range(self.config.irls_iters + 1):
            ww = w * rw
            H = A.T @ (ww[:, None] * A)
            g = A.T @ (ww * b)  # f_q = (J_p J)^T W f_2d, Sec. 3.3
            if k > 0:  # passive joint stiffness toward a relaxed hand
                H[N_GLOBAL:, N_GLOBAL:] += k * np.eye(N_DOF - N_GLOBAL)
                g[N_GLOBAL:] -= k * (q[N_GLOBAL:] - neutral)
            if prec is not None:
                H[np.diag_indices(N_DOF)] += prec
                g += prec * (state_pred.q - q)
            try:  # a step that diverges is caught below: numpy need not warn of it
                with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                    state = self.dyn.implicit_step(self.state, q, H, g)
            except ValueError:  # non-finite rows reach pinocchio's conversions
                state = None
            if state is None or not (np.isfinite(state.q).all() and np.isfinite(state.qd).all()):
                log.warning("frame %d: the step diverged; keeping the prediction", self._index)
                self._diverged = True
                return state_pred
            if r < self.config.irls_iters:
                rw = huber_weights(A @ (state.q - q) - b, w, k_rows)
        return state

    def _to_hand_length(self, q: np.ndarray) -> np.ndarray:
        """Scale the shape to ``hand_length_mm`` and the pose ``q`` with it, about the camera.

        The hand ``c`` times as large and ``c`` times as far projects to the same image;
        the refinement's prior scales with it. Returns the scaled pose.
        """
        c = self.config.hand_length_mm / hand_length(self.model, self.shape)
        self.shape = self.shape * c
        self.dyn.set_shape(self.shape)
        self._shape_mean = self._shape_mean * c
        if self._shape_info is None:  # the average hand's spread, in the scaled units
            self._shape_info = self._average_shape_info()
        held = np.diag(self._shape_info) >= 1e12
        self._shape_info = self._shape_info / c**2
        self._shape_info[held, held] = 1e12
        centre = self.camera.T_c  # the camera centre, world frame
        q = np.array(q, float)
        q[:3] = centre + c * (q[:3] - centre)
        return q

    # ------------------------------------------------------------------ Sec. 6
    def _average_shape_info(self) -> np.ndarray:
        """The refinement's prior from the average hand (the precision of the 48 factors).

        ``shape_sigma`` on every refined factor, the others frozen (1e12: no step).
        """
        return np.diag(np.where(self._refined(), 1.0 / self.config.shape_sigma**2, 1e12))

    def _refined(self) -> np.ndarray:
        """Which of the 48 shape factors (part-major, width/length/thickness) Sec. 6 refines."""
        axes = ("width", "length", "thickness")
        free = np.tile([a in self.config.refine_axes for a in axes], N_PARTS)
        free[1] |= self.config.refine_palm_length  # the palm's length
        return free

    def _shape_rows(self, gray, q, flow=None, flow_target=None, mask=None, prev_gray=None,
                    detected=None):
        """Rows ``[A_q A_s] (dq, ds) = b`` (weights ``w``) of the cue residuals at pose ``q``.

        The edge and silhouette residuals of the model's occluding contours and the flow
        targets' residuals, differentiated with respect to the pose (``J_p J``) and to the
        48 shape factors (``J_p dx/ds``, Sec. 6), and each row's Huber threshold: ``(A, b,
        w, k)``. Detected keypoints (``detected``) add rows on the pose only: a detector's
        landmarks sit where it learnt joints to be, not where this model's joint centres
        are, and the shape would learn that difference. None when no cue gives a row.
        """
        model, cam, cfg, cc = self.model, self.camera, self.config, self.config.cue
        frames = forward_kinematics(model, q, self.shape)
        shaded = cc.inner_edge_contrast in ("model", "either")  # normals are lazy: cheap
        rr = render_model(model, q, self.shape, cam, need_normals=shaded, need_local=False)
        cont = occluding_contours(model, frames, cam, rr, spacing_px=cfg.contour_spacing_px)
        forces = []
        if "edges" in cfg.cues:
            fe = contour_edge_forces(gray, cont, rr, cc, prev_gray=prev_gray,
                                     light=self.light if shaded else None, albedo=self.albedo)
            # The flat end of a fingertip cylinder is wider than a real, rounded tip: the
            # image edge found from its rim lies inside and would shorten the finger. The
            # pose step can live with that bias; the shape step would learn it.
            part = model.link_part[fe.link]
            cap = (fe.local[:, 1] > 0.98) & (part > 0) & (part % 3 == 0)
            if cfg.refine_palm_length:
                # likewise the palm's end where the fingers start (refine_palm_length)
                cap |= (part == 0) & (fe.local[:, 1] > 0.8)
            forces.append(_subset(fe, ~cap))
        if mask is not None:
            forces.append(silhouette_forces(mask, cont, rr, cc))
        if flow is not None and len(flow):
            uv_now = cam.project(points_world(frames, flow.link, flow.local))
            forces.append(replace(flow, uv=uv_now, f2d=flow_target - uv_now))
        if detected is not None:
            forces.append(self._keypoint_forces(frames, *detected[:2]))
        Aq, As, b, w, k = [], [], [], [], []
        for fs in forces:
            if not len(fs):
                continue
            ((Aq_i, b_i, w_i),) = cue_rows(model, frames, cam, [fs], None, cc).values()
            x = points_world(frames, fs.link, fs.local)
            JpJs = cam.J_p(x) @ shape_jacobian(model, frames, fs.link, fs.local)
            if hasattr(fs, "normal"):
                As_i = np.einsum("ni,nij->nj", fs.normal, JpJs)  # n^T J_p dx/ds
            else:
                As_i = JpJs.reshape(-1, N_PARTS * 3)
            if cfg.refine_palm_length:
                # The thumb hangs on the palm at a point its length moves, so a thumb
                # whose pose is off (its base the least-known joint) reads as a palm too
                # short or long; the palm's length is taken from the rest of the hand.
                part = model.link_part[fs.link]
                if not hasattr(fs, "normal"):
                    part = np.repeat(part, 2)  # flow: two rows (u, v) per point
                As_i[(part >= 1) & (part <= 3), 1] = 0.0
            if fs.cue == "keypoint":
                As_i[:] = 0.0
            Aq.append(Aq_i)
            As.append(As_i)
            b.append(b_i)
            w.append(w_i)
            k.append(np.full(len(b_i), self._huber_k(fs.cue)))
        if not b:
            return None
        return (np.hstack([np.vstack(Aq), np.vstack(As)]), np.concatenate(b), np.concatenate(w),
                np.concatenate(k))

    def _huber_k(self, cue: str) -> float:
        """Huber threshold of a cue's rows, in the rows' sigmas (``CueConfig.huber_k``)."""
        cc = self.config.cue
        if cue == "keypoint":  # set in pixels: a fast motion puts every keypoint far off
            return cc.keypoint_huber_px * np.sqrt(cc.w_keypoint)
        if cue == "keypoint-jump":  # a robust alignment: a few landmarks may be wrong
            return _JUMP_HUBER_PX * np.sqrt(cc.w_keypoint * _JUMP_STIFFNESS)
        return cc.huber_k

    def _pose_prior(self) -> np.ndarray:
        """Precision of the small pose correction solved with the shape."""
        cc = self.config.cue
        return np.diag(1.0 / np.r_[
            np.full(3, cc.prior_sigma_t), np.full(3, cc.prior_sigma_r),
            np.full(N_DOF - N_GLOBAL, cc.prior_sigma_joint)] ** 2)  # fmt: skip

    def _refine_shape(self, gray, q, flow, flow_target, mask=None, detected=None) -> np.ndarray:
        """One shape-correction step from the cue residuals at the estimated motion (Sec. 6).

        Returns the pose after the joint small pose correction; updates ``self.shape``.
        """
        cfg = self.config
        rows = self._shape_rows(gray, q, flow, flow_target, mask, prev_gray=self._gray,
                                detected=detected)  # fmt: skip
        if rows is None:
            return q
        A, b, w, k_rows = rows
        # Sec. 6 step 3: the residuals become a constraint on the shape. The shape is one
        # fixed unknown over the refinement frames, so each frame adds its information to
        # a recursive least-squares estimate (Gauss-Newton in information form): steps
        # shrink as evidence accumulates and a factor the views do not observe (say a
        # finger's thickness seen only from the front) stays at the average hand, the
        # gauge that fixes the overall size. The pose gets a small correction in the same
        # solve, so that a residual the pose explains is not blamed on the shape.
        n_s = N_PARTS * 3
        s = self.shape.ravel()
        if self._shape_info is None:
            self._shape_info = self._average_shape_info()
        if self._q_start is None:
            # the reference of the fingers' bending: not the clicks' fit, whose flexions
            # the first frame's image corrects by more than a tenth of a radian
            self._q_start = q.copy()
        if cfg.refine_palm_length and self._shape_info[1, 1] < 1e12:
            bend = (q - self._q_start)[N_GLOBAL:].reshape(5, 4)[1:, 1:]  # the 4 fingers' flexions
            if np.abs(bend).max() > cfg.palm_flex_rad:  # a finger bends: hold the palm's length
                self._shape_info[1, :] = self._shape_info[:, 1] = 0.0
                self._shape_info[1, 1] = 1e12
        prior = np.zeros((N_DOF + n_s, N_DOF + n_s))
        prior[:N_DOF, :N_DOF] = self._pose_prior()
        prior[N_DOF:, N_DOF:] = self._shape_info
        rhs_prior = np.zeros(N_DOF + n_s)
        rhs_prior[N_DOF:] = self._shape_info @ (self._shape_mean - s)
        rw = np.ones(len(b))
        for r in range(cfg.irls_iters + 1):
            ww = w * rw
            H = A.T @ (ww[:, None] * A) + prior
            x = np.linalg.solve(H, A.T @ (ww * b) + rhs_prior)
            if r < cfg.irls_iters:
                rw = huber_weights(A @ x - b, w, k_rows)
        lo, hi = cfg.shape_bounds
        if cfg.hand_length_mm is not None:  # the bounds are on proportions: in scaled units
            lo, hi = np.array([lo, hi]) * cfg.hand_length_mm / hand_length(self.model)
        ds = x[N_DOF:]
        if cfg.fixed_size:
            # the gauge exactly: proportions change, the mean refined factor does not
            free = self._refined() & (np.diag(self._shape_info) < 1e12)
            ds = np.where(free, ds - ds[free].mean(), 0.0)
        new_s = np.clip(s + ds, lo, hi)
        # The information now held about the shape, and the estimate it is centred on: the
        # shape block of the joint system less what the pose correction explains (its
        # Schur complement), so that what the pose could absorb is not counted twice.
        Hqq, Hqs = H[:N_DOF, :N_DOF], H[:N_DOF, N_DOF:]
        self._shape_info = H[N_DOF:, N_DOF:] - Hqs.T @ np.linalg.solve(Hqq, Hqs)
        self._shape_mean = new_s
        self.shape = new_s.reshape(N_PARTS, 3)
        q_new = self.model.clip(q + x[:N_DOF])
        if cfg.hand_length_mm is not None:  # a longer palm: the same length, the hand nearer
            return self._to_hand_length(q_new)
        self.dyn.set_shape(self.shape)
        return q_new

    # ------------------------------------------------------------------ a sequence
    def track(
        self, frames: Iterable[tuple[int, np.ndarray]], keypoints2d: np.ndarray, start: int = 0,
        max_frames: int | None = None, detections=None,
    ) -> Iterator[FrameResult]:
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
            Per-frame keypoints of a detector, a cue of every frame they cover
            (:meth:`step`).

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
                fit = self.initialise(image, keypoints2d, index)
                ms = 1e3 * (time.perf_counter() - t0)
                log.info("initial fit: median %.2f px, rms %.2f px", fit.median_px, fit.rms_px)
                yield self.result(index, fit.q, residual_px={"init": fit.rms_px},
                                  timings={"init": ms})  # fmt: skip
            else:
                kp = None if detections is None else detections.at(index)
                yield self.step(image, index, kp)
            n += 1
