"""Image cues and generalized forces (Lu et al. 2003, Sec. 3.2-4).

One cue iteration of the tracker runs from frame ``k`` (which the model's pose ``q``
fits) to frame ``k + 1``. :func:`cue_iteration` does all of it in the hand's region of
interest and times each stage (:class:`CueStage`)::

    cfg = CueConfig()
    frames = forward_kinematics(model, q, shape)
    rr = render_model(model, q, shape, camera)                       # handtrack.render
    cont = occluding_contours(model, frames, camera, rr, spacing_px=3.0)
    est = estimate_light(first_gray, rr0, model, albedo)              # once (Sec. 4)
    mon = IntensityMonitor(*choose_patches(rr0, model, first_gray))   # once (Sec. 1)
    ...
    use = mon.update(gray, frames, camera).use_shading
    res = cue_iteration(model, frames, camera, rr, cont, prev_gray, gray, config=cfg,
                        light=est.light, albedo=est.albedo, use_shading=use)
    res.f_q, res.wrenches                   # generalized force (26,); per-link F, tau
    sol = solve_qdot(model, frames, camera, [res.edge, res.flow], res.rows, config=cfg)

The pieces, each usable alone:

* Edges (Sec. 3.2, Eq. 1): :func:`edge_map` (Canny near the contours),
  :func:`occluding_mask` (contour samples with an image edge behind them),
  :func:`contour_polarity`, :func:`edge_forces` (search along the projected normal,
  orientation and polarity agreement) -> :class:`EdgeForces`;
  :func:`contour_edge_forces` chains them.
* Finger segmentation (Sec. 3.2, Fig. 1d): :func:`hand_mask`, :func:`hand_outline`,
  :func:`k_curvature`, :func:`segment_fingers` (curvature base points, symmetry at
  the end fingers), :func:`match_fingers` (arc-length normalisation) and
  :func:`outline_forces` -> :class:`OutlineForces`.
* Optical flow (Sec. 3.2, Eq. 2): :func:`interior_mask`, :func:`interior_points`
  (significant gradient, a margin from silhouette and depth jumps, shared out over
  the segments), :func:`lk_flow` (pyramidal LK, forward-backward check),
  :func:`flow_forces` -> :class:`FlowForces`.
* Forces (Sec. 3.3): :func:`projected_jacobian` (``J_p J``, (N, 2, 26)),
  :func:`projected_rows` (``v^T J_p J``), :func:`generalized_forces`
  (``f_q = (J_p J)^T f_2d``), :func:`segment_wrenches` (per link ``F = sum f_i``,
  ``tau = sum r_i x f_i``, camera frame, about the link frame's origin),
  :func:`wrench_generalized_forces`.
* Shading (Sec. 4, Eq. 5-9): :func:`estimate_light` -> :class:`LightEstimate`,
  :func:`normal_jacobian` (``dn/dq``), :func:`reflectance_jacobian` (``dL/dq``),
  :func:`shading_points`, :func:`shading_rows` -> :class:`ShadingRows` (``A qdot = b``
  of Eq. 9, or Eq. 7 with ``use_shading=False``), :func:`rows_force`.
* The solve (Sec. 5, Eq. 10-11): :func:`solve_qdot` -> :class:`QdotSolution`
  (weighted robust least squares, or Eq. 9 as a constraint with ``method="lagrange"``).
* The intensity monitor (Sec. 1, Fig. 2d): :func:`choose_patches`,
  :func:`patch_means`, :class:`IntensityMonitor` -> :class:`MonitorReading`.

Conventions: pixels ``(u, v)`` OpenCV; intensities in [0, 1] (uint8 frames are
divided by 255); camera frame x right, y down, z forward; the pose ``q`` (26,) of
``docs/conventions.md``; velocities and forces per frame. A model point is
``(link, unit local coordinates)`` as in :mod:`handtrack.kinematics`.
"""

from ._image import smoothed
from .config import CueConfig, CueStage
from .edges import (
    EdgeMap,
    contour_edge_forces,
    contour_polarity,
    edge_forces,
    edge_map,
    occluding_mask,
)
from .flow import InteriorPoints, flow_forces, interior_mask, interior_points, lk_flow
from .forces import (
    EdgeForces,
    FlowForces,
    KeypointForces,
    PointForces,
    Rows,
    ancestor_table,
    cue_rows,
    huber_weights,
    projected_jacobian,
    projected_rows,
)
from .iteration import CueResult, cue_iteration, hand_roi
from .monitor import IntensityMonitor, MonitorReading, choose_patches, patch_means
from .segmentation import (
    FingerSegmentation,
    OutlineForces,
    hand_mask,
    hand_outline,
    k_curvature,
    match_fingers,
    outline_forces,
    segment_fingers,
)
from .shading import (
    LightEstimate,
    ShadingRows,
    estimate_light,
    image_gradient,
    normal_jacobian,
    reflectance_jacobian,
    shading_points,
    shading_rows,
)
from .silhouette import SilhouetteForces, SkinModel, silhouette_forces, snap_fingertips

__all__ = [
    "SilhouetteForces",
    "SkinModel",
    "silhouette_forces",
    "snap_fingertips",
    "CueConfig",
    "CueResult",
    "CueStage",
    "EdgeForces",
    "EdgeMap",
    "FingerSegmentation",
    "FlowForces",
    "KeypointForces",
    "IntensityMonitor",
    "InteriorPoints",
    "LightEstimate",
    "MonitorReading",
    "OutlineForces",
    "PointForces",
    "Rows",
    "ShadingRows",
    "ancestor_table",
    "choose_patches",
    "contour_edge_forces",
    "contour_polarity",
    "cue_iteration",
    "cue_rows",
    "edge_forces",
    "edge_map",
    "estimate_light",
    "flow_forces",
    "hand_mask",
    "hand_outline",
    "hand_roi",
    "huber_weights",
    "image_gradient",
    "interior_mask",
    "interior_points",
    "k_curvature",
    "lk_flow",
    "match_fingers",
    "normal_jacobian",
    "occluding_mask",
    "outline_forces",
    "patch_means",
    "projected_jacobian",
    "projected_rows",
    "reflectance_jacobian",
    "segment_fingers",
    "shading_points",
    "shading_rows",
    "smoothed",
]
