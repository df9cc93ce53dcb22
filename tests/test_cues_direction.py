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
    CueConfig,
    contour_edge_forces,
    cue_iteration,
    flow_forces,
    generalized_forces,
    interior_points,
    rows_force,
    shading_points,
    shading_rows,
    smoothed,
)
from handtrack.cues._scene import LIGHTS, SCENE_CAMERA, base_pose, textured_frame
from handtrack.kinematics import forward_kinematics
from handtrack.model import N_DOF, HandModel
from handtrack.render import occluding_contours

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


def _check(f_q, dq):
    assert np.all(np.isfinite(f_q))
    assert f_q @ dq > 0, "the generalized force points away from the truth"


@pytest.mark.parametrize("kind", KINDS)
def test_edge_forces_pull_toward_the_truth(kind):
    cfg = CueConfig()
    for seed in SEEDS:
        model, camera, _, frames, rr, cont, fitted, truth, _, dq = scene(kind, seed)
        fe = contour_edge_forces(truth, cont, rr, cfg, prev_gray=fitted)  # Eq. (1)
        assert len(fe) > 200
        _check(generalized_forces(model, frames, camera, fe, config=cfg), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_flow_forces_pull_toward_the_truth(kind):
    cfg = CueConfig()
    for seed in SEEDS:
        model, camera, _, frames, rr, _, fitted, truth, _, dq = scene(kind, seed)
        pts = interior_points(rr, model, step=cfg.flow_step, margin=cfg.flow_margin,
                              depth_jump_mm=cfg.depth_jump_mm,
                              gray=smoothed(fitted, cfg.smooth_sigma),
                              grad_min=cfg.flow_grad_min, max_points=cfg.flow_max_points)
        ff = flow_forces(fitted, truth, pts, cfg)  # Eq. (2)
        assert len(ff) > 0.6 * len(pts)
        _check(generalized_forces(model, frames, camera, ff, config=cfg), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_shading_constraint_pulls_toward_the_truth(kind):
    # The static shading constraint (Eq. 9 with dI/dt = 0, alpha = 1) on an
    # untextured frame of the truth, with the true light and albedo.
    cfg = CueConfig()
    for seed in SEEDS:
        model, camera, light, frames, rr, _, _, _, plain, dq = scene(kind, seed)
        rows = shading_rows(plain, plain, shading_points(rr, model, cfg), model, frames, camera,
                            light, 0.75, cfg, alpha=1.0)
        _check(rows_force(rows), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_generalized_flow_constraint_pulls_toward_the_truth(kind):
    # Eq. (9) between the fitted frame and the true one (textured, alpha = 0: the
    # model fits frame k).
    cfg = CueConfig()
    for seed in SEEDS:
        model, camera, light, frames, rr, _, fitted, truth, _, dq = scene(kind, seed)
        rows = shading_rows(fitted, truth, shading_points(rr, model, cfg), model, frames,
                            camera, light, 0.75, cfg, alpha=0.0)
        _check(rows_force(rows), dq)


@pytest.mark.parametrize("kind", KINDS)
def test_one_cue_iteration_pulls_toward_the_truth(kind):
    cfg = CueConfig()
    for seed in SEEDS:
        model, camera, light, frames, rr, cont, fitted, truth, _, dq = scene(kind, seed)
        res = cue_iteration(model, frames, camera, rr, cont, fitted, truth, config=cfg,
                            light=light, albedo=0.75)
        _check(res.f_q, dq)
        assert res.stage.total > 0
        # pixel positions come back in the full frame
        assert np.all(res.edge.uv[:, 0] > 100) and np.all(res.flow.uv[:, 0] > 100)
