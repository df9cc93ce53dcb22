"""From 2-D image forces to the model (Lu et al. 2003, Sec. 3.3 and 5).

An image force is a 2-D vector ``f_2d`` (pixels) applied at a model point
``(link, u)`` (unit local coordinates, see :mod:`handtrack.kinematics`). With ``J`` the
Jacobian of the point (:func:`~handtrack.kinematics.point_jacobian`) and ``J_p``
the projection Jacobian (:meth:`~handtrack.camera.Camera.J_p`, Eq. 4),

* the generalized force is ``f_q = (J_p J)^T f_2d`` (Sec. 3.3),
* the 3-D force at the point is ``f_3d = J_p^T f_2d`` (so that ``f_q = J^T f_3d``),
  and per segment the recursive dynamics takes ``F = sum f_i``,
  ``tau = sum r_i x f_i`` (Sec. 3.3), here in the camera frame with ``r_i`` taken
  from the link frame's origin (the joint that starts the link).

:func:`solve_qdot` solves ``qdot`` from the edge and flow forces together with the
rows of the generalized optical-flow constraint, Eq. (9) (Sec. 5, Eq. 10-11).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..kinematics import LinkFrames, cross, left_jacobian_so3, points_world
from ..model import N_DOF, N_GLOBAL, N_LINKS, HandModel
from .config import CueConfig

__all__ = [
    "ancestor_table",
    "EdgeForces",
    "FlowForces",
    "KeypointForces",
    "PointForces",
    "QdotSolution",
    "Rows",
    "SegmentWrenches",
    "cue_rows",
    "generalized_forces",
    "huber_weights",
    "projected_jacobian",
    "projected_rows",
    "rows_force",
    "segment_wrenches",
    "solve_qdot",
    "wrench_generalized_forces",
]


@dataclass(frozen=True)
class PointForces:
    """2-D forces applied at model points (one cue).

    Attributes
    ----------
    link : ndarray, shape (N,), int
        Link of each model point.
    local : ndarray, shape (N, 3)
        Unit local coordinates of each model point.
    uv : ndarray, shape (N, 2), px
        Projection of the model point: where the force applies.
    f2d : ndarray, shape (N, 2), px
        Image-plane force (a displacement, Eq. 1 or 2).
    weight : ndarray, shape (N,)
        Per-point confidence in [0, 1] (the cue weight of :class:`CueConfig` is
        applied on top).
    """

    link: np.ndarray
    local: np.ndarray
    uv: np.ndarray
    f2d: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.link)

    @property
    def cue(self) -> str:
        """Name of the cue; selects its weight in :class:`CueConfig`."""
        return "point"

    def cue_weight(self, config: CueConfig) -> float:
        """The cue weight of this kind of force in ``config``."""
        weights = {"edge": config.w_edge, "flow": config.w_flow, "keypoint": config.w_keypoint}
        return weights.get(self.cue, 1.0)


@dataclass(frozen=True)
class EdgeForces(PointForces):
    """Edge forces ``f_edge = p_{k+1} - p_k`` of Eq. (1), along the contour normal.

    Attributes
    ----------
    normal : ndarray, shape (N, 2)
        Unit projected contour normal; ``f2d`` is parallel to it, so only the
        normal component constrains the model (aperture).
    cos : ndarray, shape (N,)
        ``|cos|`` of the angle between the image gradient at the matched edge and the
        contour normal (orientation agreement).
    """

    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cos: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def cue(self) -> str:  # noqa: D102
        return "edge"


@dataclass(frozen=True)
class FlowForces(PointForces):
    """Optical-flow forces of Eq. (2): the Lucas-Kanade flow at interior model points.

    Attributes
    ----------
    fb_error : ndarray, shape (N,), px
        Forward-backward error of each kept vector.
    """

    fb_error: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def cue(self) -> str:  # noqa: D102
        return "flow"


@dataclass(frozen=True)
class KeypointForces(PointForces):
    """Forces toward per-frame 2-D keypoint detections (beyond the paper).

    A detector's landmark (e.g. MediaPipe Hands') pulls the model's keypoint toward it:
    ``f2d = detection - projection``, two rows per keypoint like a flow vector, weighted
    by ``CueConfig.w_keypoint``. Unlike the local cues it reaches as far as the hand
    moved, which is what a fast motion at a low frame rate needs.
    """

    @property
    def cue(self) -> str:  # noqa: D102
        return "keypoint"


@dataclass(frozen=True)
class Rows:
    """Linear rows ``A qdot = b`` on the pose velocity, with per-row weights.

    Attributes
    ----------
    A : ndarray, shape (m, 26)
    b : ndarray, shape (m,)
    weight : ndarray, shape (m,)
        Inverse variances of the rows (the cue weight already applied).
    """

    A: np.ndarray
    b: np.ndarray
    weight: np.ndarray

    def __len__(self) -> int:
        return len(self.b)


@dataclass(frozen=True)
class SegmentWrenches:
    """Total force and torque per link (Sec. 3.3), camera frame.

    Attributes
    ----------
    F : ndarray, shape (21, 3)
        ``sum f_3d`` over the link's points, ``f_3d = J_p^T f_2d`` (px^2 / mm per px
        of image force; the dynamics scales it by its own gain).
    tau : ndarray, shape (21, 3)
        ``sum r_i x f_3d`` with ``r_i = x_i - origin``, mm times force.
    origin : ndarray, shape (21, 3), mm
        Reference point of the torque: the link frame's origin in the camera frame.
    count : ndarray, shape (21,), int
        Number of forces on each link.
    """

    F: np.ndarray
    tau: np.ndarray
    origin: np.ndarray
    count: np.ndarray


@dataclass(frozen=True)
class QdotSolution:
    """The pose velocity solved from the cues (Eq. 10-11).

    Attributes
    ----------
    qdot : ndarray, shape (26,), per frame
    cost : dict
        Weighted squared residual per cue at the solution.
    n_rows : dict
        Number of scalar rows per cue.
    """

    qdot: np.ndarray
    cost: dict
    n_rows: dict


_TABLES: dict[int, tuple[HandModel, np.ndarray]] = {}


def ancestor_table(model: HandModel) -> np.ndarray:
    """The revolute joints that move each link, padded: shape (21, 4), int, -1 = none.

    A link of the hand model has at most four ancestor joints (its finger's chain),
    so Jacobian columns are built for those only instead of all twenty. Cached per
    model object.
    """
    hit = _TABLES.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    anc = model.ancestors
    width = max(1, int(anc.sum(1).max()))
    table = np.full((N_LINKS, width), -1, int)
    for link in range(N_LINKS):
        js = np.flatnonzero(anc[link])
        table[link, : len(js)] = js
    _TABLES[id(model)] = (model, table)
    return table


def projected_jacobian(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    link: np.ndarray,
    local: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World points and their projected Jacobians ``J_p J`` (Sec. 3.3).

    Equal to ``camera.J_p(x) @ kinematics.point_jacobian(...)`` (tested), built
    directly in image space and only for the joints that move each point:
    ``J_p`` for the translation, the rows ``(x - t) x r_i`` times ``J_l(r)`` for the
    rotation vector (``r_i`` the rows of ``J_p``), and ``r_i . (a_j x (x - o_j))``
    for the ancestor joints ``j``.

    Returns
    -------
    x : ndarray, shape (N, 3), mm
        World positions of the points.
    JpJ : ndarray, shape (N, 2, 26), px per unit of each DOF
    """
    link = np.asarray(link, int)
    local = np.asarray(local, float)
    n = len(link)
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 2, N_DOF))
    x = points_world(frames, link, local)
    Jp = camera.J_p(x)  # (N, 2, 3), Eq. (4) with R_c^-1
    out = np.zeros((n, 2, N_DOF + 1))  # a spare last column absorbs the padding
    out[:, :, :3] = Jp
    v = x - frames.translation
    out[:, :, 3:6] = cross(v[:, None, :], Jp) @ left_jacobian_so3(frames.rotvec)
    table = ancestor_table(model)[link]  # (N, 4)
    valid = table >= 0
    ti = np.where(valid, table, 0)
    cols = cross(frames.joint_axis[ti], x[:, None, :] - frames.joint_origin[ti])  # a x (x - o)
    val = Jp @ cols.transpose(0, 2, 1)  # (N, 2, 4)
    dest = np.where(valid, N_GLOBAL + ti, N_DOF)
    rows = np.arange(n)
    for k in range(table.shape[1]):
        out[rows, :, dest[:, k]] = val[:, :, k]
    return x, out[:, :, :N_DOF]


def projected_rows(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    link: np.ndarray,
    local: np.ndarray,
    vec2: np.ndarray,
) -> np.ndarray:
    """Rows ``v_i^T (J_p J)_i`` for one image-plane vector per point, shape (N, 26).

    The same numbers as ``einsum("ni,nij->nj", vec2, projected_jacobian(...)[1])``
    without forming the (N, 2, 26) stack: with the world vector ``r = J_p^T v``,
    the row is ``[r, ((x - t) x r)^T J_l(r), a_j . ((x - o_j) x r)]``. Used for
    the generalized force (``v = f_2d``, Sec. 3.3), edge rows (``v = n``) and
    ``dI/dq = grad I . J_p J`` (``v = grad I``, Eq. 7).

    Parameters
    ----------
    model, frames, camera
    link : ndarray, shape (N,), int
    local : ndarray, shape (N, 3)
    vec2 : ndarray, shape (N, 2)

    Returns
    -------
    rows : ndarray, shape (N, 26)
    """
    link = np.asarray(link, int)
    n = len(link)
    if n == 0:
        return np.zeros((0, N_DOF))
    x = points_world(frames, link, np.asarray(local, float))
    vec2 = np.asarray(vec2, float)
    Hm = camera.H(camera.world_to_camera(x))  # (N, 2, 3), Eq. (4)
    r = (vec2[:, 0, None] * Hm[:, 0] + vec2[:, 1, None] * Hm[:, 1]) @ camera.R  # J_p^T v
    out = np.zeros((n, N_DOF + 1))  # a spare last column absorbs the padding
    out[:, :3] = r
    out[:, 3:6] = cross(x - frames.translation, r) @ left_jacobian_so3(frames.rotvec)
    table = ancestor_table(model)[link]
    valid = table >= 0
    ti = np.where(valid, table, 0)
    m = cross(x[:, None, :] - frames.joint_origin[ti], r[:, None, :])  # (x - o) x r
    val = np.sum(frames.joint_axis[ti] * m, axis=-1)  # a . ((x - o) x r)
    dest = np.where(valid, N_GLOBAL + ti, N_DOF)
    rows = np.arange(n)
    for k in range(table.shape[1]):
        out[rows, dest[:, k]] = val[:, k]
    return out[:, :N_DOF]


def _weights(forces: PointForces, config: CueConfig) -> np.ndarray:
    return forces.cue_weight(config) * np.asarray(forces.weight, float)


def generalized_forces(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    *forces: PointForces,
    config: CueConfig | None = None,
) -> np.ndarray:
    """Generalized force of image forces, ``f_q = sum_i w_i (J_p J)_i^T f_2d,i`` (Sec. 3.3).

    Computed through the per-segment wrenches (:func:`segment_wrenches`,
    :func:`wrench_generalized_forces`): the same sum, tested against the per-point
    rows of :func:`projected_rows` and against finite differences of the projection.

    Parameters
    ----------
    model, frames, camera
        The model at its current pose (``frames``) and the camera.
    *forces : PointForces
        Any number of cue force sets; each is scaled by its cue weight and per-point
        weights.
    config : CueConfig, optional

    Returns
    -------
    f_q : ndarray, shape (26,)
    """
    wr = segment_wrenches(model, frames, camera, *forces, config=config)
    return wrench_generalized_forces(model, frames, camera, wr)


def wrench_generalized_forces(
    model: HandModel, frames: LinkFrames, camera: Camera, wrenches: SegmentWrenches
) -> np.ndarray:
    """Generalized force of per-segment forces and torques (Sec. 3.3).

    Translation: ``R^T sum_l F_l`` (world frame). Rotation vector:
    ``J_l(r)^T R^T sum_l (tau_l + (origin_l - wrist) x F_l)``. Revolute joint ``j``
    with camera-frame axis ``a_j`` at ``o_j``: ``a_j . sum_l (tau_l + (origin_l - o_j)
    x F_l)`` over the links ``l`` it moves.

    Returns
    -------
    f_q : ndarray, shape (26,)
    """
    F, tau, org = wrenches.F, wrenches.tau, wrenches.origin
    f_q = np.zeros(N_DOF)
    f_q[:3] = camera.R.T @ F.sum(0)
    wrist = camera.world_to_camera(frames.translation[None])[0]
    moment = tau.sum(0) + cross(org - wrist, F).sum(0)
    f_q[3:6] = left_jacobian_so3(frames.rotvec).T @ (camera.R.T @ moment)
    # Moments about each joint of the links it moves: M_j = sum_l tau_l + org_l x F_l - o_j x F_l.
    anc = model.ancestors.astype(float)  # (21 links, 20 joints)
    m0 = anc.T @ (tau + cross(org, F))  # (20, 3)
    Fj = anc.T @ F  # (20, 3)
    o = camera.world_to_camera(frames.joint_origin)
    a = frames.joint_axis @ camera.R.T
    f_q[N_GLOBAL:] = np.sum(a * (m0 - cross(o, Fj)), axis=1)
    return f_q


def rows_force(rows: Rows) -> np.ndarray:
    """Generalized force of linear rows at ``qdot = 0``: ``A^T W b``, shape (26,).

    It is minus the gradient of ``0.5 sum w (A qdot - b)^2`` at zero velocity, so it
    points where the rows pull the model.
    """
    return rows.A.T @ (rows.weight * rows.b)


def segment_wrenches(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    *forces: PointForces,
    config: CueConfig | None = None,
) -> SegmentWrenches:
    """Total force and torque of the image forces on each segment (Sec. 3.3).

    Each 2-D force becomes the camera-frame 3-D force ``f_3d = H^T f_2d`` (Eq. 4;
    the world-frame one is ``J_p^T f_2d = R_c H^T f_2d``), so that for a revolute
    joint with camera-frame axis ``a`` at ``o``, the generalized force is
    ``a . sum_l (tau_l + (origin_l - o) x F_l)`` over the links it moves.

    Returns
    -------
    SegmentWrenches
        Per link, camera frame, torques about the link frame's origin.
    """
    config = config or CueConfig()
    F = np.zeros((N_LINKS, 3))
    tau = np.zeros((N_LINKS, 3))
    count = np.zeros(N_LINKS, int)
    origin = camera.world_to_camera(frames.p)
    for fs in forces:
        if len(fs) == 0:
            continue
        link = np.asarray(fs.link, int)
        xc = camera.world_to_camera(points_world(frames, link, fs.local))
        w = _weights(fs, config)
        fw = fs.f2d * w[:, None]
        Hm = camera.H(xc)
        f3 = fw[:, 0, None] * Hm[:, 0] + fw[:, 1, None] * Hm[:, 1]  # H^T f_2d
        r = xc - origin[link]
        tq = cross(r, f3)
        for k in range(3):
            F[:, k] += np.bincount(link, f3[:, k], N_LINKS)  # F = sum f_i
            tau[:, k] += np.bincount(link, tq[:, k], N_LINKS)  # tau = sum r_i x f_i
        count += np.bincount(link, minlength=N_LINKS)
    return SegmentWrenches(F=F, tau=tau, origin=origin, count=count)


def _force_rows(model, frames, camera, fs: PointForces, config: CueConfig):
    """Rows ``J_p J qdot = f`` of one force set: one normal row per edge point, two per flow."""
    w = _weights(fs, config)
    if isinstance(fs, EdgeForces):
        n = fs.normal
        A = projected_rows(model, frames, camera, fs.link, fs.local, n)  # n^T J_p J qdot
        b = np.einsum("ni,ni->n", n, fs.f2d)  # = n^T f_edge
        return A, b, w
    _, JpJ = projected_jacobian(model, frames, camera, fs.link, fs.local)
    return JpJ.reshape(-1, N_DOF), fs.f2d.reshape(-1), np.repeat(w, 2)


def cue_rows(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    forces: tuple[PointForces, ...] | list[PointForces] = (),
    rows: Rows | None = None,
    config: CueConfig | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Linear rows ``A qdot = b`` with weights ``w`` of each cue, keyed by cue name.

    An edge force gives one row along its contour normal, ``n^T J_p J qdot = n^T f_edge``;
    a flow force two, ``J_p J qdot = f_flow``; ``rows`` (Eq. 9) are passed through as
    ``"shading"``. Weights include the cue weight of ``config``.
    """
    config = config or CueConfig()
    blocks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for fs in forces:
        if len(fs):
            A, b, w = _force_rows(model, frames, camera, fs, config)
            if fs.cue in blocks:
                A0, b0, w0 = blocks[fs.cue]
                A, b, w = np.vstack([A0, A]), np.concatenate([b0, b]), np.concatenate([w0, w])
            blocks[fs.cue] = (A, b, w)
    if rows is not None and len(rows):
        blocks["shading"] = (rows.A, rows.b, rows.weight)
    return blocks


def huber_weights(residual: np.ndarray, weight: np.ndarray, k: float) -> np.ndarray:
    """IRLS factors of the Huber loss for residuals in units of each row's sigma ``1/sqrt(w)``.

    Rows within ``k`` sigmas keep their weight (factor 1); beyond, the factor is
    ``k / |z|``, so that a mismatched edge or a failed flow vector counts linearly.
    """
    z = np.abs(residual) * np.sqrt(weight)
    return np.where(z <= k, 1.0, k / np.maximum(z, 1e-12))


def solve_qdot(
    model: HandModel,
    frames: LinkFrames,
    camera: Camera,
    forces: tuple[PointForces, ...] | list[PointForces] = (),
    rows: Rows | None = None,
    *,
    config: CueConfig | None = None,
    method: str = "lstsq",
    free: np.ndarray | None = None,
) -> QdotSolution:
    """Pose velocity from image forces and the rows of Eq. (9) (Sec. 5, Eq. 10-11).

    Every force becomes rows ``J_p J qdot = f_2d`` (an edge force only its normal
    component ``n^T J_p J qdot = n^T f_edge``); their normal equations' right side is
    the generalized force ``f_q = (J_p J)^T f_2d`` of Sec. 3.3.

    Parameters
    ----------
    model, frames, camera
    forces : sequence of PointForces
        Edge and flow forces.
    rows : Rows, optional
        Constraint rows of Eq. (9) from :func:`~handtrack.cues.shading.shading_rows`.
    config : CueConfig, optional
        Cue weights, ``damping`` (relative to the normal matrix's diagonal) and the
        zero-velocity prior ``prior_sigma_*``.
    method : {"lstsq", "lagrange"}
        ``"lstsq"``: one weighted, damped least-squares problem of all rows, made
        robust by ``config.irls_iters`` Huber reweightings (threshold
        ``config.huber_k`` of each cue's sigma ``1 / sqrt(w)``): mismatched edges and
        failed flow vectors are outliers, not noise.
        ``"lagrange"``: Eq. (9) as a constraint (Sec. 5): ``qdot`` is restricted to
        the least-squares solutions of the weighted Eq. (9) rows (``qdot = A^+ b + N z``
        with ``N`` the null space of ``A``, the Lagrange-multiplier solution of the
        consistent part of the constraint) and the forces choose ``z``.
    free : ndarray, shape (26,), bool, optional
        DOF allowed to move (e.g. not locked at a joint limit); default all.

    Returns
    -------
    QdotSolution
    """
    config = config or CueConfig()
    if method not in ("lstsq", "lagrange"):
        raise ValueError(f"method must be 'lstsq' or 'lagrange', not {method!r}")
    free = np.ones(N_DOF, bool) if free is None else np.asarray(free, bool)
    blocks = cue_rows(model, frames, camera, forces, rows, config)

    idx = np.flatnonzero(free)
    qdot = np.zeros(N_DOF)
    if method == "lagrange" and "shading" in blocks:
        A, b, w = blocks["shading"]
        sw = np.sqrt(w)
        As, bs = A[:, idx] * sw[:, None], b * sw
        U, s, Vt = np.linalg.svd(As, full_matrices=True)
        tol = max(As.shape) * np.finfo(float).eps * (s[0] if len(s) else 0.0) * 1e6
        r = int(np.sum(s > tol))
        x0 = Vt[:r].T @ ((U[:, :r].T @ bs) / s[:r])  # A^+ b: least squares of Eq. (9)
        N = Vt[r:].T  # null space of A: the forces act only there
        others = [v for k, v in blocks.items() if k != "shading"]
        if others and N.shape[1]:
            Ao = np.vstack([a[:, idx] for a, _, _ in others])
            bo = np.concatenate([bb for _, bb, _ in others])
            wo = np.concatenate([ww for _, _, ww in others])
            M = Ao @ N
            H = M.T @ (wo[:, None] * M) + N.T @ (_prior_precision(config)[idx, None] * N)
            g = M.T @ (wo * (bo - Ao @ x0))
            z = _damped_solve(H, g, config.damping)
            x0 = x0 + N @ z
        qdot[idx] = x0
    elif blocks:
        A = np.vstack([a[:, idx] for a, _, _ in blocks.values()])
        b = np.concatenate([bb for _, bb, _ in blocks.values()])
        w = np.concatenate([ww for _, _, ww in blocks.values()])
        prior = np.diag(_prior_precision(config)[idx])
        rw = np.ones(len(b))  # robust (Huber) reweighting, IRLS
        for it in range(config.irls_iters + 1):
            ww = w * rw
            x = _damped_solve(prior + A.T @ (ww[:, None] * A), A.T @ (ww * b), config.damping)
            if it < config.irls_iters:
                rw = huber_weights(A @ x - b, w, config.huber_k)
        qdot[idx] = x
    cost = {k: float(np.sum(w * (A @ qdot - b) ** 2)) for k, (A, b, w) in blocks.items()}
    n_rows = {k: len(b) for k, (_, b, _) in blocks.items()}
    return QdotSolution(qdot=qdot, cost=cost, n_rows=n_rows)


def _prior_precision(config: CueConfig) -> np.ndarray:
    """Diagonal precision ``1 / sigma^2`` of the zero-velocity prior, shape (26,)."""
    sig = np.r_[np.full(3, config.prior_sigma_t), np.full(3, config.prior_sigma_r),
                np.full(N_DOF - 6, config.prior_sigma_joint)]
    return 1.0 / sig**2


def _damped_solve(H: np.ndarray, g: np.ndarray, damping: float) -> np.ndarray:
    """Solve ``(H + damping diag(H) + eps) x = g``; unobserved DOF get zero."""
    d = np.diag(H).copy()
    scale = d.max() if d.size and d.max() > 0 else 1.0
    Hd = H + np.diag(damping * d + 1e-12 * scale)
    return np.linalg.solve(Hd, g)
