"""The start: the model fitted to the user's clicks on the first frame (Sec. 3.1).

When the clicks show an open hand facing the camera, the fit also measures the hand's
proportions (:func:`handtrack.fit.fit_open_hand`, beyond the paper), its fingertips
first moved to where the skin mask ends; otherwise the average hand is fitted
(:func:`handtrack.fit.fit_keypoints`, the paper's start, Sec. 2). The first frame also
gives what the cues keep of the hand's look: the light ``l_p`` (Sec. 4), the intensity
monitor's patches (Sec. 1) and the skin-colour model.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from ..camera import Camera
from ..cues import (
    IntensityMonitor,
    ShadingCue,
    SilhouetteCue,
    SkinModel,
    choose_patches,
    estimate_light,
    snap_fingertips,
)
from ..dynamics import DynState
from ..fit import FitError, FitResult, fit_keypoints, fit_open_hand, pose_from_world_landmarks
from ..kinematics import hand_length
from .config import TrackerConfig
from .frame import Appearance, Frame
from .hand import Hand
from .shape import SHAPE_BOUNDS, SHAPE_SIGMA, initial_shape, scaled_to_length
from .state import HandState

__all__ = ["CLICK_SIGMA_PX", "PRIOR_WEIGHT", "Start", "learn_appearance", "start"]

log = logging.getLogger("handtrack.tracker")

#: px. The user's click error: weighs the clicks against the fits' priors (and a
#: detector's landmarks in the re-fit to them, :func:`handtrack.tracking.recovery.reacquire`).
CLICK_SIGMA_PX = 3.0
#: ``prior_weight`` of :func:`handtrack.fit.fit_keypoints` (the average hand's fit and the
#: re-fit to detections), px per radian of the fingers' bend.
PRIOR_WEIGHT = 6.0


@dataclass(frozen=True)
class Start:
    """What the first frame gives.

    Attributes
    ----------
    fit : FitResult
        The fit to the clicks (its ``shape`` the proportions in use).
    state : HandState
        The hand at the fit, at rest, on the first frame: the shape estimate the
        refinement starts from, the appearance and the model's rendering at the fit.
    source : str
        Where the starting proportions came from, for the user.
    """

    fit: FitResult
    state: HandState
    source: str


def _skin_from(color, q, hand: Hand, camera, warn=False):
    """A colour model learnt on ``color`` inside the hand's silhouette at pose ``q``."""
    sil = np.asarray(hand.render(q, camera, need_normals=False, need_local=False).part) >= 0
    try:
        return SkinModel.learn(color, sil), sil
    except ValueError as err:  # the fitted hand covers too few pixels
        if warn:
            log.warning("silhouette cue off: %s", err)
        return None, sil


def _snapped_fit(color, fit: FitResult, clicks, model, camera, config: TrackerConfig):
    """The open-hand fit again, its fingertip clicks moved to the end of the skin mask.

    A 3 px click on a 20-30 px phalanx is a 10-15 % error in the finger's length; where
    the extended fingers end the skin mask locates the tip to about a pixel
    (:func:`handtrack.cues.snap_fingertips`). Without colour, or when the refit fails,
    the first fit stands.
    """
    cue = config.cue(SilhouetteCue)
    if color is None or cue is None or config.start.snap_reach_px <= 0:
        return fit
    skin, sil = _skin_from(color, fit.q, Hand(model, fit.shape), camera)
    if skin is None:
        return fit
    mask = skin.mask(color, sil, pad=cue.window + 20)
    snapped, moved = snap_fingertips(mask, clicks, config.start.snap_reach_px)
    if not np.isfinite(moved).any():
        return fit
    log.info("fingertips moved to the hand's outline by %s px", np.round(moved, 1))
    try:
        return _open_hand(model, camera, snapped)
    except FitError:
        return fit


def _open_hand(model, camera, clicks) -> FitResult:
    return fit_open_hand(model, camera, clicks, click_sigma_px=CLICK_SIGMA_PX,
                         shape_sigma=SHAPE_SIGMA, bounds=SHAPE_BOUNDS)


def learn_appearance(hand: Hand, camera: Camera, frame: Frame, q: np.ndarray,
                     config: TrackerConfig) -> tuple:
    """The appearance the cues keep, learnt on the first frame with the hand at ``q``.

    Returns
    -------
    appearance : Appearance
    render
        The model's rendering at ``q``.
    """
    skin, model, gray, color = None, hand.model, frame.gray, frame.color
    if config.cue(SilhouetteCue) is not None:
        if color is None:
            log.info("grey frames: the silhouette cue (colour) is off")
        else:
            skin, _ = _skin_from(color, q, hand, camera, warn=True)
    rr = hand.render(q, camera)
    shading = config.cue(ShadingCue)
    if shading is None:
        return Appearance(skin=skin), rr
    est = estimate_light(gray, rr, model, 1.0)
    monitor = IntensityMonitor(*choose_patches(rr, model, gray))
    monitor.update(gray, hand.frames(q), camera)
    return Appearance(light=est.light, albedo=est.albedo, skin=skin, monitor=monitor), rr


def start(hand: Hand, camera: Camera, frame: Frame, clicks, config: TrackerConfig, *,
          shape_given: bool, world3d: np.ndarray | None = None) -> Start:
    """Fit the model to the user's 21 clicks on the first frame (Sec. 3.1).

    Parameters
    ----------
    hand : Hand
        The model at the starting proportions, used when they are not measured.
    frame : Frame
        The first frame.
    clicks : ndarray, shape (21, 2), px
        In the recorded image, MediaPipe order.
    shape_given : bool
        ``hand.shape`` is known in advance: it is not measured from the clicks.
    world3d : ndarray, shape (21, 3), mm, optional
        A detector's 3D landmarks of this frame: one more start for the fit
        (:func:`handtrack.fit.pose_from_world_landmarks`), which knows the fingers' bend
        in depth.

    Raises
    ------
    handtrack.fit.FitError
        When no hand within the joint limits fits the clicks, or (start shape "open")
        when they are not those of an open hand.
    """
    model, shape, color = hand.model, hand.shape, frame.color
    settings = config.refine
    fit = None
    source = "the average hand's proportions (start shape 'average')"
    if shape_given:
        source = "the proportions given to the tracker"
    elif config.start.shape != "average":
        try:
            fit = _open_hand(model, camera, clicks)
        except FitError as err:
            if config.start.shape == "open":
                raise
            log.info("%s: starting from the average hand", err)
            source = f"the average hand's proportions ({err})"
    if fit is not None:
        fit = _snapped_fit(color, fit, clicks, model, camera, config)
        # The refinement starts from the measured proportions: its prior is centred on
        # them, as firm as the fit's posterior where the clicks measured a factor.
        state = initial_shape(fit.shape, settings, fit.shape_sigma)
        source = "proportions measured from the open hand's keypoints"
    else:
        also = []
        if world3d is not None and np.isfinite(world3d).all():
            also.append(pose_from_world_landmarks(model, camera, clicks, world3d, shape))
        fit = fit_keypoints(model, camera, clicks, shape, prior_weight=PRIOR_WEIGHT, also=also)
        state = initial_shape(shape, settings)
    if settings.hand_length_mm is not None:
        c = settings.hand_length_mm / hand_length(model, state.shape)
        state, q = scaled_to_length(state, fit.q, settings.hand_length_mm, model, camera,
                                    settings)
        sigma = None if fit.shape_sigma is None else fit.shape_sigma * c
        fit = replace(fit, q=q, shape_sigma=sigma)
    fit = replace(fit, shape=state.shape.copy())
    hand = hand.with_shape(state.shape)
    appearance, rr = learn_appearance(hand, camera, frame, fit.q, config)
    return Start(fit=fit, source=source, state=HandState(
        dyn=DynState.at_rest(fit.q), hand=hand, shape_estimate=state, appearance=appearance,
        frame=frame, render=rr, start=frame.index))
