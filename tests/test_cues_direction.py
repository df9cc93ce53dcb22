"""Each cue alone pulls a displaced model toward the truth (Sec. 3.2-4).

Rendered frames of the tracking model (textured Lambertian surface, light from above,
sensor noise) at a true pose; the model sits at a known small displacement from it.
For every cue on its own, the generalized force must reduce the error:
``f_q . (q_true - q) > 0``, for several seeds and for each kind of displacement
(global translation, global rotation, one finger joint's flexion).
"""

from functools import cache

import numpy as np
import pytest

from handtrack.cues import (
    EdgeCue,
    FlowCue,
    ShadingCue,
    contour_edge_forces,
    flow_forces,
    force_rows,
    interior_points,
    shading_points,
    shading_rows,
    smoothed,
)
from handtrack.cues._image import DEPTH_JUMP_MM, SMOOTH_SIGMA
from handtrack.cues.flow import GRAD_MIN, MARGIN_PX, MAX_POINTS, STEP_PX
from handtrack.kinematics import forward_kinematics
from handtrack.model import N_DOF, HandModel
from handtrack.render import occluding_contours
from handtrack.tracking.frame import Appearance, FrameContext
from handtrack.tracking.hand import Hand
from scenes import LIGHTS, SCENE_CAMERA, base_pose, textured_frame

SEEDS = range(4)
KINDS = ("translation", "rotation", "flexion")
#: flexion DOF (index into q) of the fingers' three flexion joints, thumb to little
FLEX = [6 + 4 * f + k for f in range(5) for k in (1, 2, 3)]


def displacement(kind: str, rng) -> np.ndarray:
    dq = np.zeros(N_DOF)
    if kind == "translation":  # 2-5 mm in a random direction
        d = rng.normal(size=3)
        dq[:3] = d / np.linalg.norm(d) * rng.uniform(2.0, 5.0)
    elif kind == "rotation":  # 0.02-0.05 rad about a random axis
        d = rng.normal(size=3)
        dq[3:6] = d / np.linalg.norm(d) * rng.uniform(0.02, 0.05)
    else:  # one joint, 0.08-0.15 rad either way
        dq[rng.choice(FLEX)] = rng.choice([-1.0, 1.0]) * rng.uniform(0.08, 0.15)
    return dq


@cache
def scene(kind: str, seed: int):
    """Frames k (the model's pose q fits it) and k+1 (the truth), and the model's rendering."""
    model = HandModel.default()
    camera = SCENE_CAMERA()
    light = LIGHTS["top"]
    rng = np.random.default_rng(seed)
    q_true = base_pose(model)
    dq = displacement(kind, rng)
    q = q_true - dq
    truth, _ = textured_frame(model, q_true, camera, light, noise=0.01, rng=rng)
    fitted, rr = textured_frame(model, q, camera, light, noise=0.01, rng=rng)
    plain, _ = textured_frame(model, q_true, camera, light, texture=0.0, noise=0.01, rng=rng)
    frames = forward_kinematics(model, q)
    contours = occluding_contours(model, frames, camera, rr, spacing_px=3.0)
    return model, camera, light, frames, rr, contours, fitted, truth, plain, dq


def generalized_force(model, frames, camera, forces, weight) -> np.ndarray:
    """``f_q = sum_i w_i (J_p J)_i^T f_2d,i`` (Sec. 3.3): ``A^T W b`` of the force rows."""
    A, b, w = force_rows(model, frames, camera, forces, weight)
    return A.T @ (w * b)


def rows_force(rows) -> np.ndarray:
    """Generalized force of rows at ``qdot = 0``: ``A^T W b`` (where they pull the model)."""
    return rows.A.T @ (rows.weight * rows.b)


def _check(f_q, dq):
    assert np.all(np.isfinite(f_q))
    assert f_q @ dq > 0, "the generalized force points away from the truth"


@pytest.mark.parametrize("kind", KINDS)
def test_edge_forces_pull_toward_the_truth(kind):
    cue = EdgeCue()
    for seed in SEEDS:
        model, camera, _, frames, rr, cont, fitted, truth, _, dq = scene(kind, seed)
        fe = contour_edge_forces(truth, cont, rr, cue, prev_gray=fitted)  # Eq. (1)
        assert len(fe) > 200
        _check(generalized_force(model, frames, camera, fe, cue.weight), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_flow_forces_pull_toward_the_truth(kind):
    cue = FlowCue()
    for seed in SEEDS:
        model, camera, _, frames, rr, _, fitted, truth, _, dq = scene(kind, seed)
        pts = interior_points(rr, model, step=STEP_PX, margin=MARGIN_PX,
                              depth_jump_mm=DEPTH_JUMP_MM, gray=smoothed(fitted, SMOOTH_SIGMA),
                              grad_min=GRAD_MIN, max_points=MAX_POINTS)
        ff = flow_forces(fitted, truth, pts, cue)  # Eq. (2)
        assert len(ff) > 0.6 * len(pts)
        _check(generalized_force(model, frames, camera, ff, cue.weight), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_shading_constraint_pulls_toward_the_truth(kind):
    # The static shading constraint (Eq. 9 with dI/dt = 0, alpha = 1) on an
    # untextured frame of the truth, with the true light and albedo.
    cue = ShadingCue(alpha=1.0)
    for seed in SEEDS:
        model, camera, light, frames, rr, _, _, _, plain, dq = scene(kind, seed)
        rows = shading_rows(plain, plain, shading_points(rr, model), model, frames, camera,
                            light, 0.75, cue)
        _check(rows_force(rows), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_generalized_flow_constraint_pulls_toward_the_truth(kind):
    # Eq. (9) between the fitted frame and the true one (textured, alpha = 0: the
    # model fits frame k).
    cue = ShadingCue(alpha=0.0)
    for seed in SEEDS:
        model, camera, light, frames, rr, _, fitted, truth, _, dq = scene(kind, seed)
        rows = shading_rows(fitted, truth, shading_points(rr, model), model, frames,
                            camera, light, 0.75, cue)
        _check(rows_force(rows), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_the_cues_measured_on_the_frame_together_pull_toward_the_truth(kind):
    # What the tracker reads at the pose of frame k, in the hand's region of interest,
    # with the weights these scenes were measured with (edges 0.5, flow 11, Eq. 9 3200).
    edge, flow = EdgeCue(weight=0.5), FlowCue(weight=11.0)
    shading = ShadingCue(weight=3200.0)
    for seed in SEEDS:
        model, camera, light, frames, rr, cont, fitted, truth, _, dq = scene(kind, seed)
        ctx = FrameContext(
            index=1, hand=Hand(model, np.ones((16, 3))), camera=camera, gray=truth,
            color=None, prev_gray=fitted, q_k=base_pose(model) - dq, frames_k=frames,
            render_k=rr, contours_k=cont, detections=None, flow_guess=None, use_shading=True,
            appearance=Appearance(light=light, albedo=0.75),
            roi_pad=max(edge.reach_px, flow.reach_px) + 2)
        fe, ff, rows = edge.measure(ctx), flow.measure(ctx), shading.measure(ctx)
        assert len(fe) and len(ff) and len(rows)
        f_q = (generalized_force(model, frames, camera, fe, edge.weight)
               + generalized_force(model, frames, camera, ff, flow.weight) + rows_force(rows))
        _check(f_q, dq)
        # pixel positions come back in the full frame
        assert np.all(fe.uv[:, 0] > 100) and np.all(ff.uv[:, 0] > 100)
        assert np.all(rows.uv[:, 0] > 100)
