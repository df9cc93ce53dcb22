"""Shading and the generalized optical-flow constraint, Eq. (5)-(9) (Sec. 4)."""

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.cues import (
    FlowCue,
    ShadingCue,
    force_rows,
    interior_points,
    projected_jacobian,
    smoothed,
)
from handtrack.cues._image import DEPTH_JUMP_MM, SMOOTH_SIGMA
from handtrack.cues.flow import GRAD_MIN, MARGIN_PX, MAX_POINTS, STEP_PX
from handtrack.cues.shading import (
    estimate_light,
    image_gradient,
    normal_jacobian,
    reflectance_jacobian,
    shading_points,
    shading_rows,
)
from handtrack.kinematics import forward_kinematics, left_jacobian_so3, rotvec_to_matrix
from handtrack.model import N_DOF, HandModel
from handtrack.render import Light, lambertian_intensity, lambertian_jacobian
from handtrack.tracking.solve import Block, robust_solve
from scenes import LIGHTS, SCENE_CAMERA, base_pose, textured_frame

#: The weights and the velocity solve these tests' figures were measured with: flow 11 px^-2
#: and Eq. (9) 3200 intensity^-2, one damped (1e-3 of the diagonal) least-squares problem
#: with three Huber reweightings at 2 sigmas and a zero-velocity prior of 20 mm, 0.2 rad
#: and 0.3 rad per frame.
FLOW = FlowCue(weight=11.0)
SHADING = ShadingCue(weight=3200.0)
DAMPING, IRLS_ITERS, HUBER_K = 1e-3, 3, 2.0
PRIOR_SIGMA = np.repeat([20.0, 0.2, 0.3], [3, 3, N_DOF - 6])


def solve_qdot(model, frames, camera, forces=(), rows=None, *, free=None):
    """The pose velocity of weighted force sets ``(forces, weight)`` and rows of Eq. (9)."""
    idx = np.flatnonzero(np.ones(N_DOF, bool) if free is None else free)
    blocks = []
    for fs, weight in forces:
        if len(fs):
            A, b, w = force_rows(model, frames, camera, fs, weight)
            blocks.append(Block(A[:, idx], b, w, HUBER_K))
    if rows is not None and len(rows):
        blocks.append(Block(rows.A[:, idx], rows.b, rows.weight, HUBER_K))

    def step(H, g):
        d = np.diag(H).copy()
        scale = d.max() if d.size and d.max() > 0 else 1.0
        x = np.linalg.solve(H + np.diag(DAMPING * d + 1e-12 * scale), g)
        return x, x

    prior = (np.diag(PRIOR_SIGMA[idx] ** -2.0), np.zeros(len(idx)))
    x, _ = robust_solve(blocks, step, irls_iters=IRLS_ITERS, prior=prior)
    qdot = np.zeros(N_DOF)
    qdot[idx] = x
    return qdot


def rows_force(rows) -> np.ndarray:
    """Generalized force of rows at ``qdot = 0``: ``A^T W b`` (where they pull the model)."""
    return rows.A.T @ (rows.weight * rows.b)


@pytest.fixture(scope="module")
def model():
    return HandModel.default()


def _normals_cam(model, q, camera, link, n_local):
    fr = forward_kinematics(model, q)
    return np.einsum("ij,njk,nk->ni", camera.R, fr.R[link], n_local)


def test_normal_and_reflectance_jacobians_match_finite_differences(model):
    rng = np.random.default_rng(0)
    R = rotvec_to_matrix(np.array([0.1, -0.2, 0.05]))
    camera = Camera(640, 480, SCENE_CAMERA().K, R=R, t=np.array([3.0, 1.0, 20.0]))
    q = base_pose(model)
    q[3:6] += rng.normal(0, 0.3, 3)
    q[6:] = rng.uniform(*(model.dof_limits.T * 0.5))
    link = model.part_link[rng.integers(0, 16, 50)]
    n_local = rng.normal(size=(50, 3))
    n_local /= np.linalg.norm(n_local, axis=1, keepdims=True)
    fr = forward_kinematics(model, q)
    n = _normals_cam(model, q, camera, link, n_local)
    D = normal_jacobian(model, fr, camera, link, n)
    light = Light(direction=(0.5, -0.3, -0.8), ambient=0.2, intensity=0.8)
    dL = np.einsum("ni,nij->nj", lambertian_jacobian(n, 0.7, light), D)  # dL/dq of Eq. (9)
    fast = reflectance_jacobian(model, fr, camera, link, n, lambertian_jacobian(n, 0.7, light))
    np.testing.assert_allclose(fast, dL, rtol=1e-10, atol=1e-12)
    eps = 1e-6
    for j in range(N_DOF):
        e = np.zeros(N_DOF)
        e[j] = eps
        up = _normals_cam(model, q + e, camera, link, n_local)
        dn = _normals_cam(model, q - e, camera, link, n_local)
        np.testing.assert_allclose(D[:, :, j], (up - dn) / (2 * eps), atol=1e-7)
        fd = (lambertian_intensity(up, 0.7, light) - lambertian_intensity(dn, 0.7, light)) / (
            2 * eps
        )
        lit = np.abs(n @ light.direction) > 1e-4  # away from the kink of max(0, n.l)
        np.testing.assert_allclose(dL[lit, j], fd[lit], atol=1e-7)
    assert np.all(D[:, :, :3] == 0)  # translation does not turn normals


def test_light_is_recovered_from_the_fitted_model(model):
    camera = SCENE_CAMERA()
    q = base_pose(model)
    for name, light in LIGHTS.items():
        img, rr = textured_frame(model, q, camera, light, texture=0.0, noise=0.005,
                                 rng=np.random.default_rng(1))
        est = estimate_light(img, rr, model, albedo=0.75)
        ang = np.degrees(np.arccos(np.clip(est.light.direction @ light.direction, -1, 1)))
        assert ang < 2.0, name  # degrees
        assert est.light.ambient == pytest.approx(light.ambient, abs=0.02)
        assert est.light.intensity == pytest.approx(light.intensity, rel=0.03)
        assert est.rms < 0.01  # the noise level, plus uint8-free rendering


def _frames_pair(model, q0, dq, light, texture, seed):
    camera = SCENE_CAMERA()
    rng = np.random.default_rng(seed)
    I0, rr = textured_frame(model, q0, camera, light, texture=texture, noise=0.005, rng=rng)
    I1, _ = textured_frame(model, q0 + dq, camera, light, texture=texture, noise=0.005, rng=rng)
    return camera, I0, I1, rr


def test_constant_reflectance_gives_the_model_based_optical_flow_constraint(model):
    # Ambient light only: L is constant, dL/dq = 0 and (alpha = 0) Eq. (9) is Eq. (7).
    light = Light(direction=(0, 0, -1), ambient=1.0, intensity=0.0)
    q0 = base_pose(model)
    dq = np.zeros(N_DOF)
    dq[:3] = [1.2, -0.8, 0.0]
    camera, I0, I1, rr = _frames_pair(model, q0, dq, light, texture=0.3, seed=2)
    fr = forward_kinematics(model, q0)
    cue = ShadingCue(weight=SHADING.weight, alpha=0.0)
    pts = shading_points(rr, model)
    rows = shading_rows(I0, I1, pts, model, fr, camera, light, 0.75, cue)
    assert np.all(rows.dLdq == 0)
    # Eq. (7) built independently: grad I . J_p J qdot + dI/dt = 0
    g0, g1 = smoothed(I0, SMOOTH_SIGMA), smoothed(I1, SMOOTH_SIGMA)
    _, JpJ = projected_jacobian(model, fr, camera, pts.link, pts.local)
    grad = 0.5 * (image_gradient(g0, rows.uv) + image_gradient(g1, rows.uv))
    np.testing.assert_allclose(rows.A, np.einsum("mi,mij->mj", grad, JpJ), atol=1e-9)
    np.testing.assert_allclose(rows.b, -rows.It, atol=1e-12)
    # ... and is the same as the plain flow rows the monitor selects
    plain = shading_rows(I0, I1, pts, model, fr, camera, light, 0.75, cue, use_shading=False)
    np.testing.assert_allclose(plain.A, rows.A)
    # With constant brightness it recovers the translation (model-based optical flow).
    qdot = solve_qdot(model, fr, camera, [], rows)
    assert np.linalg.norm(qdot[:2] - dq[:2]) < 0.15 * np.linalg.norm(dq[:2])


def test_without_motion_it_is_the_shading_constraint(model):
    # A static frame (I_t = 0): (dI/dq - dL/dq) qdot = alpha (L - I), the shading
    # constraint of static fitting. (Shading alone barely sees the depth, so the step is
    # taken in the displaced DOF; the direction test of all DOF is test_cues_direction.)
    light = LIGHTS["side"]
    cue = ShadingCue(weight=SHADING.weight, alpha=1.0)
    camera = SCENE_CAMERA()
    for seed, (j, step) in enumerate([(4, 0.04), (3, -0.04), (6 + 5, 0.12), (6 + 9, -0.12)]):
        q_true = base_pose(model)
        img, _ = textured_frame(model, q_true, camera, light, texture=0.0, noise=0.005,
                                rng=np.random.default_rng(seed))
        dq = np.zeros(N_DOF)
        dq[j] = step
        q = q_true - dq
        fr = forward_kinematics(model, q)
        _, rr = textured_frame(model, q, camera, light, texture=0.0)
        pts = shading_points(rr, model)
        rows = shading_rows(img, img, pts, model, fr, camera, light, 0.75, cue)
        assert np.all(rows.It == 0)
        np.testing.assert_allclose(rows.b, rows.L - rows.I)
        assert rows_force(rows) @ dq > 0  # the generalized force points to the truth
        free = np.zeros(N_DOF, bool)
        free[j] = True
        qdot = solve_qdot(model, fr, camera, [], rows, free=free)
        assert abs(qdot[j] - step) < 0.35 * abs(step)  # one step gets close to the truth


# Measured with this test's set-up (side light from +x, 10 % albedo texture, noise 0.005;
# the model fits frame k; the hand turns 0.02-0.04 rad per frame about the camera's y axis,
# toward or away from the light; 6 seeds; l_p estimated on frame k), solving the 6
# global DOF: relative error of the rotation rate | gain qdot.dq/|dq|^2 (1 = unbiased)
#   plain model-based flow, Eq. (7):     0.168 | 1.120
#   Lucas-Kanade flow forces, Eq. (2):   0.127 |   -
#   generalized constraint, Eq. (9):     0.057 | 1.005
# and with all 26 DOF free (the fingers absorb part of the motion): Eq. (7) 0.459,
# Eq. (9) 0.184. (With the paper's flat fingertips, HandModel.rounded_tips=False:
# 0.163, 0.113, 0.053, 0.395, 0.094: the rounded tips' shading moves with the DIPs,
# which then take more of the turn when they are free.)
FIGURES = {"eq7": 0.168, "lk": 0.127, "eq9": 0.057, "eq7_all": 0.459, "eq9_all": 0.184}


def test_side_light_shading_aware_constraint_reduces_the_flow_bias(model):
    from handtrack.cues import flow_forces

    light = LIGHTS["side"]
    eq9_cue = ShadingCue(weight=SHADING.weight, alpha=0.0)
    glob = np.zeros(N_DOF, bool)
    glob[:6] = True
    err = {"eq7": [], "lk": [], "eq9": [], "eq7_all": [], "eq9_all": []}
    gain = {"eq7": [], "eq9": []}
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        q0 = base_pose(model)
        q0[3:6] += rng.normal(0, 0.05, 3)
        w = np.array([0.0, 1.0, 0.0]) * rng.choice([-1, 1]) * rng.uniform(0.02, 0.04)
        dq = np.zeros(N_DOF)
        dq[3:6] = np.linalg.solve(left_jacobian_so3(q0[3:6]), w)  # camera-frame rotation w
        camera, I0, I1, rr = _frames_pair(model, q0, dq, light, texture=0.1, seed=seed)
        fr = forward_kinematics(model, q0)
        est = estimate_light(I0, rr, model, albedo=0.75).light  # fixed l_p
        pts = shading_points(rr, model)
        eq7 = shading_rows(I0, I1, pts, model, fr, camera, est, 0.75, SHADING,
                           use_shading=False)
        eq9 = shading_rows(I0, I1, pts, model, fr, camera, est, 0.75, eq9_cue)
        fp = interior_points(rr, model, step=STEP_PX, margin=MARGIN_PX,
                             depth_jump_mm=DEPTH_JUMP_MM, gray=smoothed(I0, SMOOTH_SIGMA),
                             grad_min=GRAD_MIN, max_points=MAX_POINTS)
        lk = flow_forces(I0, I1, fp, FLOW)
        sols = {
            "eq7": solve_qdot(model, fr, camera, [], eq7, free=glob),
            "eq9": solve_qdot(model, fr, camera, [], eq9, free=glob),
            "lk": solve_qdot(model, fr, camera, [(lk, FLOW.weight)], free=glob),
            "eq7_all": solve_qdot(model, fr, camera, [], eq7),
            "eq9_all": solve_qdot(model, fr, camera, [], eq9),
        }
        d = dq[3:6]
        for k, qd in sols.items():
            err[k].append(np.linalg.norm(qd[3:6] - d) / np.linalg.norm(d))
            if k in gain:
                gain[k].append(qd[3:6] @ d / (d @ d))
    e = {k: round(float(np.mean(v)), 3) for k, v in err.items()}
    g = {k: round(float(np.mean(v)), 3) for k, v in gain.items()}
    print("side light, rotation-rate relative error:", e, "gain:", g)
    assert e["eq9"] < 0.5 * e["eq7"] and e["eq9"] < 0.6 * e["lk"]
    assert abs(g["eq9"] - 1) < 0.5 * abs(g["eq7"] - 1)  # Eq. (7) over-reads the rotation
    assert e["eq9_all"] < 0.8 * e["eq7_all"]
    for k, v in FIGURES.items():  # the figures stated above, loosely (OpenCV versions)
        assert e[k] == pytest.approx(v, abs=0.03)


def test_light_estimate_on_the_true_hand_of_the_synthetic_sequences():
    # A different hand (capsules, rounded palm, skin texture) than the model whose
    # normals the fit uses: the trimmed fit keeps the direction within ~15 degrees
    # under the grazing side light (34 degrees without trimming), ~3 from the top.
    import cv2

    from handtrack.render import render_model
    from handtrack.synth.sequence import SynthConfig, synthesize

    for light, max_deg in (("top", 6.0), ("side", 18.0)):
        seq = synthesize(SynthConfig(scenario="rotate-flex", frames=2, light=light))
        gray = cv2.cvtColor(seq.frame(0), cv2.COLOR_BGR2GRAY)
        rr = render_model(seq.model, seq.q[0], None, seq.camera)  # the default shape
        est = estimate_light(gray, rr, seq.model, albedo=1.0)
        ang = np.degrees(np.arccos(np.clip(est.light.direction @ seq.light.direction, -1, 1)))
        assert ang < max_deg, (light, ang)
