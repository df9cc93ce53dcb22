"""One cue iteration: the edge and flow forces and the rows of Eq. (9).

This is the unit the tracker calls once per frame pair (and the benchmark times):
from frame ``k`` (which the model's current pose fits) to frame ``k + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..kinematics import LinkFrames
from ..model import HandModel
from ._image import as_u8, bbox, smoothed, stopwatch
from .config import CueConfig, CueStage
from .edges import (
    _checked_points,
    _Contours,
    _predicted_where,
    contour_polarity,
    contrast_mask,
    edge_forces,
    edge_map,
    occluding_mask,
)
from .flow import flow_forces, interior_mask, interior_points
from .forces import EdgeForces, FlowForces
from .shading import ShadingRows, shading_rows

__all__ = ["CueResult", "cue_iteration", "hand_roi"]


@dataclass(frozen=True)
class CueResult:
    """Everything one cue iteration produced.

    Attributes
    ----------
    edge : EdgeForces
        Eq. (1).
    flow : FlowForces
        Eq. (2).
    rows : ShadingRows or None
        Eq. (9) (or Eq. 7 without the shading term); None if not requested.
    stage : CueStage
        Wall time of each stage, ms.
    """

    edge: EdgeForces
    flow: FlowForces
    rows: ShadingRows | None
    stage: CueStage


@dataclass(frozen=True)
class _RenderView:
    """The buffers of a rendering the cues read, cropped to a region."""

    part: np.ndarray
    depth: np.ndarray
    local: np.ndarray
    normal: np.ndarray


def hand_roi(render, contours, config: CueConfig) -> tuple[int, int, int, int]:
    """Pixel box ``(x0, y0, x1, y1)`` holding every pixel a cue iteration reads.

    The silhouette's bounding box (from the renderer's per-primitive windows when
    available) and the contour points, grown by the edge search window and the reach
    of the LK pyramid.
    """
    part = np.asarray(render.part)
    h, w = part.shape
    boxes = getattr(render, "bboxes", None)
    if boxes is not None and len(boxes):
        b = np.asarray(boxes)
        ok = (b[:, 1] > b[:, 0]) & (b[:, 3] > b[:, 2])
        b = b[ok]
        lo = np.array([b[:, 2].min(), b[:, 0].min()], float) if len(b) else np.zeros(2)
        hi = np.array([b[:, 3].max() - 1, b[:, 1].max() - 1], float) if len(b) else np.zeros(2)
    else:
        ys, xs = np.nonzero(part >= 0)
        lo = np.array([xs.min(), ys.min()], float) if len(xs) else np.zeros(2)
        hi = np.array([xs.max(), ys.max()], float) if len(xs) else np.zeros(2)
    uv = np.zeros((0, 2)) if contours is None else np.asarray(contours.uv, float).reshape(-1, 2)
    pts = np.vstack([lo, hi, uv]) if len(uv) else np.vstack([lo, hi])
    reach = (config.flow_window // 2 + 4) * 2**config.flow_levels
    pad = max(config.edge_window + config.edge_roi_pad + 2, reach) + 2
    return bbox(pts, pad, (h, w))


def cue_iteration(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    render,
    contours,
    prev_gray: np.ndarray,
    gray: np.ndarray,
    *,
    config: CueConfig | None = None,
    light=None,
    albedo=1.0,
    use_shading: bool = True,
    with_rows: bool = True,
    with_edges: bool = True,
    with_forces: bool = False,
    flow_guess: np.ndarray | None = None,
) -> CueResult:
    """Run the edge, flow and shading cues once.

    All image work happens in :func:`hand_roi` (the frames are cropped once); the
    returned pixel positions are in the full frame.

    Parameters
    ----------
    model, frames, camera
        The model at its current pose (fitted to ``prev_gray``).
    render
        ``handtrack.render.RenderResult`` of the model at that pose.
    contours
        ``handtrack.render.ContourPoints`` of that rendering; may be None without
        ``with_edges``.
    prev_gray, gray : ndarray, shape (H, W), uint8 or float in [0, 1]
        Frames ``k`` and ``k + 1``.
    config : CueConfig, optional
    light : handtrack.render.Light, optional
        The fixed lighting ``l_p``; required if ``with_rows`` and ``use_shading``.
    albedo : float or ndarray, shape (16,)
    use_shading : bool
        Include ``dL/dq`` and the Baumgarte term (Eq. 9) or not (Eq. 7); the intensity
        monitor decides (Sec. 1).
    with_rows : bool
        Build the intensity rows at all.
    with_edges : bool
        Search the edges (else ``edge`` is empty): the tracker needs them here only when
        its first iteration starts at this very pose.
    flow_guess : ndarray, shape (2,), px, optional
        The hand's displacement from frame ``k`` to ``k + 1`` found by a coarse search
        (a jump beyond the flow pyramid's reach): the flow starts there and the region
        read in frame ``k + 1`` covers it.
    with_forces : bool
        False only. The forces are not summed into a generalized force here: the
        tracker turns them into rows (:func:`~handtrack.cues.forces.cue_rows`). Kept
        while callers still pass ``with_forces=False``.

    Returns
    -------
    CueResult
    """
    if with_forces:
        raise ValueError("with_forces=True is gone: build rows with cues.forces.cue_rows")
    config = config or CueConfig()
    st = CueStage()
    with stopwatch(st, "canny"):
        x0, y0, x1, y1 = hand_roi(render, contours, config)
        if flow_guess is not None:  # the box and its displaced copy
            dx, dy = np.round(np.asarray(flow_guess, float)).astype(int)
            h, w = np.asarray(render.part).shape
            x0, x1 = max(min(x0, x0 + dx), 0), min(max(x1, x1 + dx), w)
            y0, y1 = max(min(y0, y0 + dy), 0), min(max(y1, y1 + dy), h)
        off = np.array([x0, y0], float)
        win = (slice(y0, y1), slice(x0, x1))
        prev_u8, gray_u8 = as_u8(prev_gray)[win], as_u8(gray)[win]
        view = _RenderView(part=np.asarray(render.part)[win], depth=np.asarray(render.depth)[win],
                           local=render.local[win], normal=render.normal[win])
        emap = None
        if with_edges:
            keep, inner = occluding_mask(contours, render, config, with_inner=True)
            emap = edge_map(gray_u8, config)
    with stopwatch(st, "edge_search"):
        g0 = smoothed(prev_u8, config.smooth_sigma)
        if with_edges:
            uv = np.asarray(contours.uv, float).reshape(-1, 2) - off
            nrm = np.asarray(contours.normal2d, float).reshape(-1, 2)
            pol = contour_polarity(g0, uv, nrm, config, presmoothed=True)
            pred, part = None, getattr(contours, "part", None)
            if light is not None and config.inner_edge_contrast in ("model", "either"):
                pred = _predicted_where(_checked_points(inner, config, part), render, uv + off,
                                        nrm, light, albedo, config)  # fmt: skip
            keep &= contrast_mask(inner, pol, config, pred, part)
            pol = pol[keep]
            c = _Contours(link=np.asarray(contours.link)[keep],
                          local=np.asarray(contours.local)[keep],
                          uv=uv[keep], normal2d=nrm[keep])  # fmt: skip
            parts = None
            if getattr(contours, "part", None) is not None:
                parts = (view.part, np.asarray(contours.part)[keep])
            fe = edge_forces(emap, c, config, polarity=pol, parts=parts)
            fe.uv[:] += off  # a fresh array: back to full-frame pixels
        else:
            fe = EdgeForces(link=np.zeros(0, int), local=np.zeros((0, 3)), uv=np.zeros((0, 2)),
                            f2d=np.zeros((0, 2)), weight=np.zeros(0))  # fmt: skip
    with stopwatch(st, "flow_select"):
        mask = interior_mask(view.part, view.depth, config.flow_margin, config.depth_jump_mm)
        pts = interior_points(view, model, step=config.flow_step, margin=config.flow_margin,
                              depth_jump_mm=config.depth_jump_mm, gray=g0,
                              grad_min=config.flow_grad_min, max_points=config.flow_max_points,
                              mask=mask)
    with stopwatch(st, "flow_lk"):
        ff = flow_forces(prev_u8, gray_u8, pts, config, flow_guess)
        ff.uv[:] += off
    rows = None
    if with_rows:
        with stopwatch(st, "shading_rows"):
            sp = interior_points(view, model, step=config.shading_step,
                                 margin=config.flow_margin, depth_jump_mm=config.depth_jump_mm,
                                 max_points=config.shading_max_points, mask=mask)
            g1 = smoothed(gray_u8, config.smooth_sigma)
            rows = shading_rows(g0, g1, sp, model, frames, camera, light, albedo, config,
                                use_shading=use_shading, presmoothed=True)
            rows.uv[:] += off
    return CueResult(edge=fe, flow=ff, rows=rows, stage=st)
