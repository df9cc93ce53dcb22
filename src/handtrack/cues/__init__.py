"""Image cues and generalized forces (Lu et al. 2003, Sec. 3.2-4).

One cue iteration of the tracker, from frame ``k`` (which the model's pose ``q``
fits) to frame ``k + 1``::

    cfg = CueConfig()
    frames = forward_kinematics(model, q, shape)
    rr = render_model(model, q, shape, camera)                     # handtrack.render
    cont = occluding_contours(model, frames, camera, rr, spacing_px=3)

    emap = edge_map(gray, cfg, around=cont.uv)                      # Canny, Sec. 3.2
    f_edge = edge_forces(emap, cont, cfg)                           # Eq. (1)

    g0 = smoothed(prev_gray, cfg.smooth_sigma)
    pts = interior_points(rr, model, step=cfg.flow_step, margin=cfg.flow_margin,
                          depth_jump_mm=cfg.depth_jump_mm, gray=g0,
                          grad_min=cfg.flow_grad_min, max_points=cfg.flow_max_points)
    f_flow = flow_forces(prev_gray, gray, pts, cfg)                 # Eq. (2)

    f_q = generalized_forces(model, frames, camera, f_edge, f_flow, config=cfg)  # Sec. 3.3
    wrench = segment_wrenches(model, frames, camera, f_edge, f_flow, config=cfg)

    light = estimate_light(...)          # once, on the initial frame (Sec. 4)
    if monitor.update(gray, frames, camera).use_shading:            # Sec. 1
        rows = shading_rows(prev_gray, gray, spts, model, frames, camera, light, cfg)  # Eq. (9)
    sol = solve_qdot(model, frames, camera, [f_edge, f_flow], rows, config=cfg)  # Eq. (10-11)

:func:`cue_iteration` runs exactly this (minus rendering) and fills a
:class:`CueStage` timing record.

Conventions: pixels ``(u, v)`` OpenCV; intensities in [0, 1]; camera frame x right,
y down, z forward; the pose ``q`` (26,) of ``docs/conventions.md``; velocities per
frame. A model point is ``(link, unit local coordinates)``.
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
    PointForces,
    QdotSolution,
    Rows,
    SegmentWrenches,
    ancestor_table,
    generalized_forces,
    projected_jacobian,
    projected_rows,
    rows_force,
    segment_wrenches,
    solve_qdot,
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

__all__ = [
    "CueConfig",
    "CueResult",
    "CueStage",
    "EdgeForces",
    "EdgeMap",
    "FingerSegmentation",
    "FlowForces",
    "IntensityMonitor",
    "InteriorPoints",
    "LightEstimate",
    "MonitorReading",
    "OutlineForces",
    "PointForces",
    "QdotSolution",
    "Rows",
    "SegmentWrenches",
    "ShadingRows",
    "ancestor_table",
    "choose_patches",
    "contour_edge_forces",
    "contour_polarity",
    "cue_iteration",
    "edge_forces",
    "edge_map",
    "estimate_light",
    "flow_forces",
    "generalized_forces",
    "hand_mask",
    "hand_outline",
    "hand_roi",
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
    "rows_force",
    "segment_fingers",
    "segment_wrenches",
    "shading_points",
    "shading_rows",
    "smoothed",
    "solve_qdot",
]
