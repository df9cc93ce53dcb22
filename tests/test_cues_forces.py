"""Rows of the image forces, and the explicit route they are checked with (Sec. 3.3, 5).

The generalized forces, segment wrenches and the qdot solve are the tests' reference
(tests/reference_dynamics.py); the rows and projected Jacobians are what the tracker uses.
"""

import numpy as np
import pytest

from handtrack.camera import Camera
from handtrack.cues import (
    EdgeForces,
    FlowCue,
    FlowForces,
    Rows,
    ShadingCue,
    huber_weights,
    projected_jacobian,
    projected_rows,
)
from handtrack.kinematics import forward_kinematics, points_world, rotvec_to_matrix
from handtrack.model import N_DOF, HandModel
from reference_dynamics import (
    CueConfig,
    cue_rows,
    generalized_forces,
    rows_force,
    segment_wrenches,
    solve_qdot,
)


def _pose(model, rng):
    q = model.rest_pose(translation=(10.0, 20.0, 420.0), rotvec=(np.pi, 0.0, 0.0))
    q[3:6] += rng.normal(0, 0.2, 3)
    lo, hi = model.dof_limits.T
    q[6:] = rng.uniform(lo * 0.3, hi * 0.3)
    return q


def _camera():
    # A camera with non-trivial extrinsics so world and camera frames differ.
    cam = Camera.from_fov(640, 480, 60)
    R = rotvec_to_matrix(np.array([0.05, -0.1, 0.2]))
    return Camera(cam.width, cam.height, cam.K, R=R, t=np.array([5.0, -8.0, 30.0]))


def _points(model, rng, n):
    parts = rng.integers(0, 16, n)
    links = model.part_link[parts]
    u = rng.uniform(-0.5, 0.5, (n, 3))
    u[:, 1] = rng.uniform(0, 1, n)
    return links, u


NO_PRIOR = dict(prior_sigma_t=np.inf, prior_sigma_r=np.inf, prior_sigma_joint=np.inf)


def _forces(cls, model, frames, camera, rng, n=60, **kw):
    links, u = _points(model, rng, n)
    uv = camera.project(points_world(frames, links, u))
    return cls(link=links, local=u, uv=uv, f2d=rng.normal(0, 2, (n, 2)),
               weight=rng.uniform(0.5, 1, n), **kw)


def test_generalized_force_is_the_virtual_work_of_the_image_forces():
    # f_q . dq = sum w f . d(uv) for a small pose change: FD of the projection.
    rng = np.random.default_rng(0)
    model, camera = HandModel.default(), _camera()
    q = _pose(model, rng)
    frames = forward_kinematics(model, q)
    fs = _forces(FlowForces, model, frames, camera, rng)
    cfg = CueConfig(w_flow=3.0)
    f_q = generalized_forces(model, frames, camera, fs, config=cfg)
    eps = 1e-6
    fd = np.zeros(N_DOF)
    for j in range(N_DOF):
        dq = np.zeros(N_DOF)
        dq[j] = eps
        up = camera.project(points_world(forward_kinematics(model, q + dq), fs.link, fs.local))
        dn = camera.project(points_world(forward_kinematics(model, q - dq), fs.link, fs.local))
        fd[j] = np.sum(3.0 * fs.weight[:, None] * fs.f2d * (up - dn) / (2 * eps))
    np.testing.assert_allclose(f_q, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_generalized_force_through_wrenches_equals_the_per_point_sum():
    rng = np.random.default_rng(7)
    model, camera = HandModel.default("left"), _camera()
    frames = forward_kinematics(model, _pose(model, rng))
    fe = _forces(EdgeForces, model, frames, camera, rng, n=80)
    ff = _forces(FlowForces, model, frames, camera, rng, n=80)
    cfg = CueConfig(w_edge=2.0, w_flow=0.5)
    f_q = generalized_forces(model, frames, camera, fe, ff, config=cfg)
    ref = sum(
        projected_rows(model, frames, camera, fs.link, fs.local,
                       fs.f2d * (w * fs.weight)[:, None]).sum(0)
        for fs, w in ((fe, 2.0), (ff, 0.5))
    )
    np.testing.assert_allclose(f_q, ref, rtol=1e-9, atol=1e-9)


def test_segment_wrenches_reproduce_the_generalized_force():
    rng = np.random.default_rng(1)
    model, camera = HandModel.default(), _camera()
    q = _pose(model, rng)
    frames = forward_kinematics(model, q)
    fe = _forces(EdgeForces, model, frames, camera, rng, n=50)
    ff = _forces(FlowForces, model, frames, camera, rng, n=50)
    cfg = CueConfig(w_edge=2.0, w_flow=0.5)
    f_q = generalized_forces(model, frames, camera, fe, ff, config=cfg)
    w = segment_wrenches(model, frames, camera, fe, ff, config=cfg)
    assert w.count.sum() == 100
    # Translation: sum of all forces, rotated into the world frame.
    np.testing.assert_allclose(f_q[:3], camera.R.T @ w.F.sum(0), rtol=1e-9, atol=1e-9)
    axis_c = frames.joint_axis @ camera.R.T
    orig_c = camera.world_to_camera(frames.joint_origin)
    anc = model.ancestors
    for j in range(20):
        links = np.flatnonzero(anc[:, j])
        m = np.sum(w.tau[links] + np.cross(w.origin[links] - orig_c[j], w.F[links]), 0)
        np.testing.assert_allclose(f_q[6 + j], axis_c[j] @ m, rtol=1e-8, atol=1e-8)
    # Global rotation: the moment about the wrist, through the left Jacobian.
    from handtrack.kinematics import left_jacobian_so3

    wrist = camera.world_to_camera(q[:3][None])[0]
    m = np.sum(w.tau + np.cross(w.origin - wrist, w.F), 0)
    np.testing.assert_allclose(f_q[3:6], left_jacobian_so3(q[3:6]).T @ (camera.R.T @ m),
                               rtol=1e-8, atol=1e-8)


def test_solve_recovers_a_known_velocity_from_consistent_forces():
    rng = np.random.default_rng(2)
    model, camera = HandModel.default(), Camera.from_fov(640, 480, 60)
    q = _pose(model, rng)
    frames = forward_kinematics(model, q)
    dq = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 0.02, 3), rng.normal(0, 0.05, 20)])
    links, u = _points(model, rng, 800)
    _, JpJ = projected_jacobian(model, frames, camera, links, u)
    uv = camera.project(points_world(frames, links, u))
    flow = FlowForces(link=links, local=u, uv=uv, f2d=JpJ @ dq, weight=np.ones(800))
    cfg = CueConfig(damping=1e-9, **NO_PRIOR)
    sol = solve_qdot(model, frames, camera, [flow], config=cfg)
    np.testing.assert_allclose(sol.qdot, dq, rtol=1e-4, atol=1e-6)
    # Edge forces constrain only their normal component.
    nrm = rng.normal(size=(800, 2))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    fn = np.einsum("ni,nij,j->n", nrm, JpJ, dq)[:, None] * nrm
    edge = EdgeForces(link=links, local=u, uv=uv, f2d=fn, weight=np.ones(800), normal=nrm,
                      cos=np.ones(800))
    sol = solve_qdot(model, frames, camera, [edge], config=cfg)
    np.testing.assert_allclose(sol.qdot, dq, rtol=1e-4, atol=1e-6)
    assert sol.n_rows == {"EdgeForces": 800}
    # A locked DOF stays put.
    free = np.ones(N_DOF, bool)
    free[10] = False
    sol = solve_qdot(model, frames, camera, [edge], config=cfg, free=free)
    assert sol.qdot[10] == 0.0


def test_lagrange_enforces_the_constraint_rows_and_the_forces_fill_the_null_space():
    rng = np.random.default_rng(3)
    model, camera = HandModel.default(), Camera.from_fov(640, 480, 60)
    q = _pose(model, rng)
    frames = forward_kinematics(model, q)
    dq = rng.normal(0, 0.05, N_DOF)
    # Constraint rows that see only the first 10 DOF, consistent with dq.
    A = np.zeros((40, N_DOF))
    A[:, :10] = rng.normal(size=(40, 10))
    rows = Rows(A=A, b=A @ dq, weight=np.ones(40))
    links, u = _points(model, rng, 500)
    _, JpJ = projected_jacobian(model, frames, camera, links, u)
    dq_forces = dq.copy()
    dq_forces[:10] += 0.3  # forces that disagree on the constrained DOF
    uv = camera.project(points_world(frames, links, u))
    flow = FlowForces(link=links, local=u, uv=uv, f2d=JpJ @ dq_forces, weight=np.ones(500))
    cfg = CueConfig(damping=1e-10, **NO_PRIOR)
    sol = solve_qdot(model, frames, camera, [flow], rows, config=cfg, method="lagrange")
    np.testing.assert_allclose(A @ sol.qdot, rows.b, atol=1e-8)  # the constraint holds
    # The rest is the least-squares fit of the forces with the first 10 DOF fixed.
    M = JpJ.reshape(-1, N_DOF)
    rhs = (JpJ @ dq_forces).reshape(-1) - M[:, :10] @ dq[:10]
    rest, *_ = np.linalg.lstsq(M[:, 10:], rhs, rcond=None)
    np.testing.assert_allclose(sol.qdot[10:], rest, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError):
        solve_qdot(model, frames, camera, [flow], rows, method="newton")


def test_the_prior_holds_unseen_dof_at_zero_velocity():
    rng = np.random.default_rng(5)
    model, camera = HandModel.default(), Camera.from_fov(640, 480, 60)
    frames = forward_kinematics(model, _pose(model, rng))
    links = np.zeros(200, int)  # forces on the palm only: the fingers are unseen
    u = rng.uniform(-0.5, 0.5, (200, 3))
    uv = camera.project(points_world(frames, links, u))
    flow = FlowForces(link=links, local=u, uv=uv, f2d=rng.normal(0, 1, (200, 2)),
                      weight=np.ones(200))
    sol = solve_qdot(model, frames, camera, [flow])
    assert np.all(np.isfinite(sol.qdot))
    assert np.all(sol.qdot[6:] == 0)


def test_rows_force_is_minus_the_gradient_at_rest():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(30, N_DOF))
    b = rng.normal(size=30)
    w = rng.uniform(0.5, 2, 30)
    rows = Rows(A, b, w)
    eps = 1e-6
    cost = lambda x: 0.5 * np.sum(w * (A @ x - b) ** 2)  # noqa: E731
    grad = np.array([(cost(eps * e) - cost(-eps * e)) / (2 * eps) for e in np.eye(N_DOF)])
    np.testing.assert_allclose(rows_force(rows), -grad, rtol=1e-6)


def test_cue_settings_are_validated():
    with pytest.raises(ValueError):
        FlowCue(window=14)
    with pytest.raises(ValueError):
        ShadingCue(alpha=-1)


def test_projected_jacobian_is_J_p_times_the_point_jacobian():
    from handtrack.kinematics import point_jacobian

    rng = np.random.default_rng(6)
    for hand in ("right", "left"):
        model, camera = HandModel.default(hand), _camera()
        frames = forward_kinematics(model, _pose(model, rng))
        links, u = _points(model, rng, 300)
        x, JpJ = projected_jacobian(model, frames, camera, links, u)
        ref = camera.J_p(x) @ point_jacobian(model, frames, links, u)
        np.testing.assert_allclose(JpJ, ref, rtol=1e-12, atol=1e-12)
        v = rng.normal(size=(300, 2))
        rows = projected_rows(model, frames, camera, links, u, v)
        np.testing.assert_allclose(rows, np.einsum("ni,nij->nj", v, ref), rtol=1e-10, atol=1e-10)


def test_cue_rows_carry_the_generalized_force_and_the_cue_weights():
    """Normal equations of the rows: right side A^T W b = f_q of Sec. 3.3 (edge forces
    along their normal), weights = cue weight x per-point weight."""
    rng = np.random.default_rng(8)
    model, camera = HandModel.default(), _camera()
    frames = forward_kinematics(model, _pose(model, rng))
    links, u = _points(model, rng, 40)
    nrm = rng.normal(size=(40, 2))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    fe = EdgeForces(link=links, local=u, uv=camera.project(points_world(frames, links, u)),
                    f2d=rng.normal(0, 2, (40, 1)) * nrm, weight=rng.uniform(0.5, 1, 40),
                    normal=nrm, cos=np.ones(40))
    ff = _forces(FlowForces, model, frames, camera, rng, n=30)
    shade = Rows(A=rng.normal(size=(5, N_DOF)), b=rng.normal(size=5), weight=np.ones(5))
    cfg = CueConfig(w_edge=2.0, w_flow=0.5)
    blocks = cue_rows(model, frames, camera, [fe, ff], shade, cfg)
    assert {k: len(b) for k, (_, b, _) in blocks.items()} == {"EdgeForces": 40, "FlowForces": 60,
                                                              "shading": 5}
    np.testing.assert_allclose(blocks["EdgeForces"][2], 2.0 * fe.weight)
    np.testing.assert_allclose(blocks["FlowForces"][2], 0.5 * np.repeat(ff.weight, 2))
    assert blocks["shading"][0] is shade.A
    for fs in (fe, ff):
        A, b, w = blocks[type(fs).__name__]
        ref = generalized_forces(model, frames, camera, fs, config=cfg)
        np.testing.assert_allclose(A.T @ (w * b), ref, rtol=1e-9, atol=1e-9)


def test_huber_weights_keep_inliers_and_count_outliers_linearly():
    w = np.array([4.0, 4.0, 1.0, 1.0])  # sigmas 0.5, 0.5, 1, 1
    r = np.array([0.5, -3.0, 1.0, 6.0])  # 1, 6, 1 and 6 sigmas
    f = huber_weights(r, w, 2.0)
    np.testing.assert_allclose(f, [1.0, 2.0 / 6.0, 1.0, 2.0 / 6.0])
    # the reweighted cost grows linearly beyond k: f z^2 = k |z|
    np.testing.assert_allclose(f[[1, 3]] * 36.0, 2.0 * 6.0)
