"""Configuration and timing records of the image cues (Lu et al. 2003, Sec. 3.2-4)."""

from __future__ import annotations

from dataclasses import dataclass, fields

__all__ = ["CueConfig", "CueStage"]


#: What decides whether a contour inside the hand's outline is matched
#: (:func:`handtrack.cues.edges.contrast_mask`).
INNER_EDGE_CONTRAST = ("off", "image", "model", "either")
#: Whose inner contours that check applies to: every part's, or the thumb's only.
INNER_EDGE_SCOPE = ("hand", "thumb")
_CHOICES = {"inner_edge_contrast": INNER_EDGE_CONTRAST, "inner_edge_scope": INNER_EDGE_SCOPE}


@dataclass(frozen=True)
class CueConfig:
    """Every tunable of the edge, optical-flow and shading cues.

    Intensities are in the unit range ``[0, 1]`` (uint8 images are divided by 255);
    distances are in pixels.

    Attributes
    ----------
    canny_low, canny_high : float
        Hysteresis thresholds of ``cv2.Canny`` on the 3x3 Sobel gradient of the uint8
        frame (L2 norm), gray levels per pixel.
    edge_window : int, px
        Half length of the search along the projected contour normal (Sec. 3.2).
    edge_min_cos : float
        An image edge is a candidate only if ``|cos|`` of the angle between its
        gradient and the contour normal is at least this (orientation agreement).
    edge_probe_px : float, px
        Distance along the normal of the probes that read a contour's polarity and
        what lies outside it.
    edge_polarity_min : float, intensity
        Contrast across a contour below which its polarity is not trusted.
    inner_edge_contrast : {"off", "image", "model", "either"}
        Which contours inside the hand's silhouette (a finger over the palm or another
        finger) search for an edge (:func:`handtrack.cues.edges.contrast_mask`): "off",
        all, as on the background; "image", only where frame ``k`` has at least
        ``edge_polarity_min`` of contrast across them; "model", only where the model's
        Lambertian shading under the fitted light predicts that much
        (:func:`handtrack.cues.edges.predicted_contrast`); "either", where one of the two
        does. On rotate-flex (side light, 12 % shape error) a check keeps the thumb off
        the palm's skin texture: 2D error 2.69 px off, 2.03 image, 2.12 model, 2.10
        either. But "image" also drops the contours of a curled finger the model has not
        yet reached, whose probes both fall on the palm, and "model" those its light and
        normals call flat: on the synthetic suite (20 sequences) 11.2 mm and 2.62 px
        off, 11.5 mm / 2.7 px image, 11.3 / 2.70 model (median 10.8 -> 9.7 mm; side light
        better, top light worse: random top seed 1 3.2 -> 4.2 px), 11.2 / 2.60 either
        (flex-occlude 8 % 12.0 -> 12.2 mm); on 16 other hands off 9.07 mm / 2.72 px,
        model 9.21 / 2.74. Off by default (here and in the tracker).
    inner_edge_scope : {"hand", "thumb"}
        Whose inner contours that check applies to: every part's, or only the thumb's,
        the finger that crosses the palm (a curled finger's keep their search). With
        "thumb" the synthetic regressions above vanish: suite 11.22 mm / 2.62 px off,
        11.27 / 2.57 either (median 10.85 -> 10.53 mm), 11.33 / 2.57 model, 11.47 / 2.62
        image; 16 other hands 9.09 / 2.73 off, 9.09 / 2.76 either; rotate-flex 12 % 2.71
        -> 2.11 px (either), 2.06 (image). But on the 12 real TI1K clips, where the model
        often lags the hand, it loses frames: 400 of 582 lost off, 428 either, 425 image,
        435 model (rotation/1 9 -> 21-29, scale/4 35 -> 48).
    edge_roi_pad : int, px
        Extra margin of the region of interest around the contour points in which
        Canny runs (the search window is always included).
    flow_window : int, px
        Side of the Lucas-Kanade integration window (odd).
    flow_levels : int
        Pyramid levels above the base image (``maxLevel`` of ``calcOpticalFlowPyrLK``).
    flow_iters : int
        Lucas-Kanade iterations per pyramid level at most.
    flow_eps : float, px
        Lucas-Kanade stops when the update is below this.
    flow_fb_max : float, px
        Forward-backward consistency: a flow vector is kept only if tracking its end
        back lands within this distance of its start.
    flow_margin : float, px
        Flow points lie at least this far from the projected silhouette and from any
        depth discontinuity of the model's projection (Sec. 3.2: flow near edges is
        unreliable).
    flow_grad_min : float, intensity per px
        "Significant gradient magnitude" of Sec. 3.2, on the smoothed frame.
    flow_step : int, px
        Grid step of the candidate flow points.
    flow_max_points : int
        At most this many flow points, shared out over the segments round-robin
        (within a segment the largest gradients first).
    depth_jump_mm : float, mm
        A jump of the model's depth between neighbouring pixels larger than this is a
        depth discontinuity (self-occlusion edge).
    shading_step : int, px
        Grid step of the shading sample points (interior, same margin as the flow).
    shading_max_points : int
    shading_min_ndotl : float
        Points with ``|n . l|`` below this (at the terminator, the kink of
        ``max(0, n . l)``) are left out of the rows of Eq. (9).
    smooth_sigma : float, px
        Gaussian pre-smoothing of the frames for the gradients of Eq. (7) and (9).
    alpha : float, 1/frame
        Baumgarte gain, alpha in Eq. (5) and (9): the fraction of the intensity
        residual ``L - I`` corrected per frame. Kept small because ``L`` models one
        albedo per part: on a textured hand at rest (25 % albedo texture, all cues
        solved together) 0.5 gave a spurious depth velocity of 0.39 mm/frame, 0.2 of
        0.18 mm/frame, 0 of 0.05 mm/frame.
    w_edge, w_flow, w_shading : float
        Cue weights: inverse variances ``1 / sigma^2`` of each cue's residual at the
        true velocity (px^-2 for edges and flow, intensity^-2 for Eq. 9). Defaults
        from the robust spreads (1.4826 MAD) measured on rendered frame pairs of
        random motion, two lights, sensor noise 0.01 (``benchmarks/bench_cues.py
        --weights``): edge normal residual 0.75 px, flow 0.30 px, Eq. (9) 0.018
        (with ``alpha = 0.2``), i.e. 1.8, 11 and 3200. The edge weight is then
        divided by about 4: contour samples 3 px apart have correlated errors, and on
        the same frames a sweep of the weights (edges x1/4/1/8, Eq. 9 x0.5..4) gave
        a mean keypoint error after one solve of 0.49 (edges x1/4) against 0.62 at
        the plain inverse variance.
    w_keypoint : float
        Weight of per-frame keypoint detections (``Tracker.step(..., keypoints2d=)``,
        ``handtrack track --keypoints``), px^-2, against the edges' 2 and the flow's 1 a
        point. On the 12 TI1K clips with MediaPipe's landmarks (10 fps, one thread, at
        ``a3dfb43``, before the re-fit's warm start, which then gave 63 lost at 2), 0.5,
        1, 2 and 4 lost 74, 83, 72 and 74 of 582 frames, fingertip medians 15.1/10.9,
        15.2/9.9, 13.1/8.5 and 12.3/7.8 px: a heavier weight follows the detector closer,
        also where it is wrong (``scale/3``, MediaPipe's tip over 50 px off in 16 frames).
        The lost counts move by about 10 frames with rounding alone (two BLAS threads
        instead of one), so only the medians' trend is read from them.
    keypoint_huber_px : float, px
        A detected keypoint farther than this from the model's counts linearly (Huber).
        Not in sigmas like ``huber_k``: after a fast motion every keypoint is tens of
        pixels off, and they are what should move the hand.
    damping : float
        Levenberg-Marquardt damping of :func:`~handtrack.cues.forces.solve_qdot`,
        relative to the diagonal of the normal matrix.
    irls_iters : int
        Huber reweightings of the least-squares solve (0: plain least squares).
    huber_k : float
        Huber threshold, in units of each cue's sigma (``1 / sqrt(w)``).
    prior_sigma_t, prior_sigma_r, prior_sigma_joint : float
        Zero-mean prior on the per-frame velocity of the solve (mm, rad, rad per
        frame): it keeps the DOF the cues barely see (depth, hidden fingers) from
        running away. ``inf`` switches it off.
    monitor_threshold : float, intensity per frame
        The shading term is switched on when the median absolute per-frame change of
        the monitored patch means exceeds this (Sec. 1). Measured on rendered frames
        with sensor noise 0.01 and 5 x 5 patches: 0.002 median (0.005 at most) for
        translations, flexions and rotations under a top light; 0.018-0.022 for a
        0.03 rad/frame turn under a side light (``tests/test_cues_monitor.py``).
    monitor_patches : int
        Number of small smooth hand areas watched by the intensity monitor.
    monitor_radius : int, px
        Half side of each monitored patch.
    """

    canny_low: float = 5.0
    canny_high: float = 20.0
    edge_window: int = 12
    edge_min_cos: float = 0.8
    edge_probe_px: float = 2.0
    edge_polarity_min: float = 0.03
    inner_edge_contrast: str = "off"
    inner_edge_scope: str = "hand"
    silhouette_window: int = 40
    silhouette_min_iou: float = 0.6
    w_silhouette: float = 1.0
    edge_roi_pad: int = 4
    flow_window: int = 11
    flow_levels: int = 2
    flow_iters: int = 10
    flow_eps: float = 0.03
    flow_fb_max: float = 0.5
    flow_margin: float = 3.0
    flow_grad_min: float = 0.01
    flow_step: int = 4
    flow_max_points: int = 200
    depth_jump_mm: float = 4.0
    shading_step: int = 5
    shading_max_points: int = 600
    shading_min_ndotl: float = 0.05
    smooth_sigma: float = 1.0
    alpha: float = 0.2
    w_edge: float = 0.5
    w_flow: float = 11.0
    w_shading: float = 3200.0
    w_keypoint: float = 2.0
    keypoint_huber_px: float = 30.0
    damping: float = 1e-3
    irls_iters: int = 3
    huber_k: float = 2.0
    prior_sigma_t: float = 20.0
    prior_sigma_r: float = 0.2
    prior_sigma_joint: float = 0.3
    monitor_threshold: float = 0.006
    monitor_patches: int = 6
    monitor_radius: int = 2

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _CHOICES:
                allowed = _CHOICES[f.name]
                if v not in allowed:
                    raise ValueError(f"CueConfig.{f.name} must be one of "
                                     f"{', '.join(allowed)}, got {v!r}")
            elif v < 0:
                raise ValueError(f"CueConfig.{f.name} must be >= 0, got {v}")
        if self.flow_window % 2 != 1:
            raise ValueError(f"CueConfig.flow_window must be odd, got {self.flow_window}")
        if self.edge_window < 1 or self.flow_step < 1 or self.shading_step < 1:
            raise ValueError("edge_window, flow_step and shading_step must be >= 1")


@dataclass
class CueStage:
    """Wall time of each stage of one cue iteration, milliseconds.

    Attributes
    ----------
    canny, edge_search, flow_select, flow_lk, shading_rows, forces : float, ms
    """

    canny: float = 0.0
    edge_search: float = 0.0
    flow_select: float = 0.0
    flow_lk: float = 0.0
    shading_rows: float = 0.0
    forces: float = 0.0

    @property
    def total(self) -> float:
        """Sum of all stages, ms."""
        return sum(getattr(self, f.name) for f in fields(self))

    def as_dict(self) -> dict[str, float]:
        """The stages and the total as a plain dict, ms."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["total"] = self.total
        return out
