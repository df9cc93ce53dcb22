"""From 2-D image forces to rows on the pose (Lu et al. 2003, Sec. 3.3).

An image force is a 2-D vector ``f_2d`` (pixels) applied at a model point
``(link, u)`` (unit local coordinates, see :mod:`handtrack.kinematics`). With ``J`` the
Jacobian of the point (:func:`~handtrack.kinematics.point_jacobian`) and ``J_p``
the projection Jacobian (:meth:`~handtrack.camera.Camera.J_p`, Eq. 4), its generalized
force is ``f_q = (J_p J)^T f_2d`` (Sec. 3.3). The tracker uses each force as the linear
row ``J_p J dq = f_2d`` (an edge force only along its contour normal) with the weight of
its cue (:func:`cue_rows`): the normal equations of those rows have ``f_q`` on their
right side and the rows' stiffness ``(J_p J)^T W (J_p J)`` on their left, which the
dynamics integrates as springs (:meth:`handtrack.dynamics.HandDynamics.implicit_step`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..kinematics import LinkFrames, cross, left_jacobian_so3, points_world
from ..model import N_DOF, N_GLOBAL, N_LINKS, HandModel
from .config import CueConfig

__all__ = [
    "EdgeForces",
    "FlowForces",
    "KeypointForces",
    "PointForces",
    "Rows",
    "ancestor_table",
    "cue_rows",
    "huber_weights",
    "projected_jacobian",
    "projected_rows",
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
