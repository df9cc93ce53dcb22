"""Fit the hand model to user-given 2D joint locations (Lu et al. 2003, Sec. 2 and 3.1).

"The user specifies approximately the joint locations in the image to initialize the model."
From the 21 keypoints of the first frame we recover all 26 DOF, depth included: the wrist
and the four finger MCPs lie on the rigid palm, so their image fixes the palm's pose up to the
two-fold ambiguity of a planar target (solved by IPPE, ``cv2.SOLVEPNP_IPPE``); the model's
default palm size then fixes the depth. A bounded robust least-squares fit
(``scipy.optimize.least_squares``, trust-region reflective, soft-L1 loss so that a few pixels
of click error, or one wrong click, do not pull the pose) refines all 26 DOF within the joint
limits, with the analytic Jacobian ``d(u, v)/dq = J_p J`` of Sec. 3.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from .camera import Camera
from .kinematics import forward_kinematics, keypoints3d, point_jacobian, points_world
from .model import N_DOF, N_GLOBAL, HandModel

__all__ = ["FitError", "FitResult", "PALM_KEYPOINTS", "fit_keypoints"]

#: Keypoints fixed to the palm whatever the joint angles: wrist and the four finger MCPs.
PALM_KEYPOINTS = (0, 5, 9, 13, 17)


class FitError(ValueError):
    """The keypoints are not the image of any hand the model can take."""


@dataclass(frozen=True)
class FitResult:
    """The fitted initial pose.

    Attributes
    ----------
    q : ndarray, shape (26,)
        Pose in the world frame (docs/conventions.md).
    residual_px : ndarray, shape (21,)
        Reprojection error of each keypoint, pixels.
    rms_px : float
        Root-mean-square of ``residual_px``.
    candidates : int
        How many starting poses were tried.
    """

    q: np.ndarray
    residual_px: np.ndarray
    rms_px: float
    candidates: int

    @property
    def median_px(self) -> float:
        """Median keypoint error, pixels (robust to one bad click)."""
        return float(np.median(self.residual_px))


def _palm_pose_candidates(model: HandModel, camera: Camera, uv: np.ndarray, shape):
    """Global poses (t, rotvec) of the palm from its five keypoints (planar, IPPE)."""
    local = keypoints3d(model, np.zeros(N_DOF), shape)[list(PALM_KEYPOINTS)]
    # the five palm keypoints are coplanar (z = 0 in the palm frame) by construction
    obj = np.ascontiguousarray(local, dtype=np.float64)
    img = np.ascontiguousarray(uv[list(PALM_KEYPOINTS)], dtype=np.float64)
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, camera.K, None, flags=cv2.SOLVEPNP_IPPE)
    out = []
    for r, t in zip(rvecs[:n], tvecs[:n], strict=True):
        Rc = cv2.Rodrigues(r)[0]
        # x_c = Rc X + t  and  x_c = R x_w + t_cam  ->  world pose of the palm frame
        Rw = camera.R.T @ Rc
        tw = camera.R.T @ (t.ravel() - camera.t)
        if (Rc @ local.T + t).T[:, 2].min() <= 0:
            continue  # behind the camera
        out.append((tw, cv2.Rodrigues(Rw)[0].ravel()))
    return out


def fit_keypoints(
    model: HandModel,
    camera: Camera,
    keypoints2d: np.ndarray,
    shape: np.ndarray | None = None,
    *,
    click_sigma_px: float = 3.0,
    prior_weight: float = 6.0,
    max_error: float = 0.12,
) -> FitResult:
    """Fit all 26 DOF of the model to 21 image keypoints.

    Parameters
    ----------
    model : HandModel
    camera : Camera
    keypoints2d : ndarray, shape (21, 2), pixels
        The user's joint locations, MediaPipe order, in the (possibly distorted) image.
    shape : ndarray, shape (16, 3), optional
        Part scales; default the average hand (Sec. 2).
    click_sigma_px : float
        Expected click error; the soft-L1 loss is quadratic below it, linear above.
    prior_weight : float
        Pull of the joint angles toward the relaxed hand, in pixels per radian: the
        click error over the spread of poses one expects (3 px / 0.5 rad). It decides
        what the image cannot: a finger flexed toward the camera shortens its image only
        to second order, so without it the fit bends fingers to absorb click noise and
        shape error (on rotate-flex with 3 px clicks and a 10 % shape error the first
        frame's 3D error fell from 56 to 31 mm when the weight went from 0.3 to 10).
    max_error : float
        Largest acceptable median keypoint error, as a fraction of the hand's image size
        (wrist to middle MCP); beyond it no hand fits the clicks and :class:`FitError` is
        raised rather than starting the tracker from a bad pose.

    Returns
    -------
    FitResult

    Raises
    ------
    FitError
        When the keypoints are degenerate or no pose within the joint limits explains them.
    """
    uv = camera.undistort_points(np.asarray(keypoints2d, float).reshape(21, 2))
    if not np.all(np.isfinite(uv)):
        raise FitError("keypoints contain NaN or infinite values")
    palm_px = float(np.linalg.norm(uv[9] - uv[0]))
    if palm_px < 5.0:
        raise FitError(f"wrist and middle MCP are {palm_px:.1f} px apart: no hand that small")
    lo = np.full(N_DOF, -np.inf)
    hi = np.full(N_DOF, np.inf)
    lo[N_GLOBAL:], hi[N_GLOBAL:] = model.dof_limits.T
    lo[2] = 1.0 if np.allclose(camera.R, np.eye(3)) and not np.any(camera.t) else -np.inf
    relaxed = np.clip(np.full(model.dof_limits.shape[0], 0.15), *model.dof_limits.T)
    links, local = model.keypoint_link, model.keypoint_local

    def residuals(q):
        x = keypoints3d(model, q, shape)
        r = (camera.project(x) - uv).ravel()
        return np.concatenate([r, prior_weight * (q[N_GLOBAL:] - relaxed)])

    def jacobian(q):
        frames = forward_kinematics(model, q, shape)
        x = points_world(frames, links, local)
        J = np.einsum("nij,njk->nik", camera.J_p(x), point_jacobian(model, frames, links, local))
        prior = np.zeros((N_DOF - N_GLOBAL, N_DOF))
        prior[:, N_GLOBAL:] = prior_weight * np.eye(N_DOF - N_GLOBAL)
        return np.vstack([J.reshape(-1, N_DOF), prior])

    starts = []
    for t, r in _palm_pose_candidates(model, camera, uv, shape):
        for flex in (0.15, 0.8):  # relaxed, and curled fingers
            q0 = np.zeros(N_DOF)
            q0[:3], q0[3:6] = t, r
            q0[N_GLOBAL:] = flex
            starts.append(np.clip(q0, np.maximum(lo, -1e9), np.minimum(hi, 1e9)))
    if not starts:
        starts.append(model.rest_pose())

    best = None
    for q0 in starts:
        sol = least_squares(
            residuals, q0, jac=jacobian, bounds=(lo, hi), loss="soft_l1",
            f_scale=click_sigma_px, method="trf", x_scale="jac", max_nfev=200,
        )  # fmt: skip
        if best is None or sol.cost < best.cost:
            best = sol
    q = model.clip(best.x)
    err = np.linalg.norm(camera.project(keypoints3d(model, q, shape)) - uv, axis=1)
    if np.median(err) > max_error * palm_px:
        raise FitError(
            f"no hand within the joint limits fits these keypoints (median error "
            f"{np.median(err):.1f} px for a {palm_px:.0f} px palm)"
        )
    return FitResult(q=q, residual_px=err, rms_px=float(np.sqrt(np.mean(err**2))),
                     candidates=len(starts))  # fmt: skip
