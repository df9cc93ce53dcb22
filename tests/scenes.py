"""Rendered test scenes for the cue tests and the cue benchmark (``benchmarks/bench_cues.py``).

The tracking model itself, rendered with a Lambertian light and a procedural albedo
texture attached to the surface (so that it moves with the model), plus optional
sensor noise. The synthetic sequences of :mod:`handtrack.synth` (a different true
hand geometry) are for the tracker's accuracy figures; these frames only check
that each cue pulls the model the right way.
"""

from __future__ import annotations

import numpy as np

from handtrack.camera import Camera
from handtrack.kinematics import forward_kinematics
from handtrack.model import HandModel
from handtrack.render import Light, lambertian, render_model

__all__ = ["LIGHTS", "SCENE_CAMERA", "base_pose", "surface_texture", "textured_frame"]

#: ``top``: from above and in front (brightness nearly constant under small motion);
#: ``side``: grazing from the side (strong shading change under rotation, Fig. 2d).
LIGHTS = {
    "top": Light(direction=(0.0, -0.6, -0.8), ambient=0.3, intensity=0.7),
    "side": Light(direction=(0.95, 0.0, -0.31), ambient=0.1, intensity=0.9),
}


def SCENE_CAMERA() -> Camera:  # noqa: N802 - a constant-like factory
    """The 640 x 480, 60 degree camera of the scenes."""
    return Camera.from_fov(640, 480, 60.0)


def base_pose(model: HandModel) -> np.ndarray:
    """An open hand, palm to the camera at 450 mm, fingers slightly flexed."""
    q = model.rest_pose(translation=(0.0, 60.0, 450.0), rotvec=(np.pi, 0.0, 0.0))
    q[6:] = np.clip(0.15, *model.dof_limits.T) * (np.arange(20) % 4 != 0)
    return q


def surface_texture(render, frames, scale_mm: float = 6.0) -> np.ndarray:
    """Procedural texture in [-1, 1] of the hit points, fixed to each link.

    Returns
    -------
    tex : ndarray, shape (H, W), zero on the background
    """
    part = np.asarray(render.part)
    fg = part >= 0
    link = np.asarray(render.link)[fg].astype(int)
    x = np.asarray(render.local, float)[fg] * frames.dims[link]  # link-frame mm
    rng = np.random.default_rng(12345)  # fixed: the texture is part of the surface
    k = rng.normal(size=(3, 3))
    k *= (2 * np.pi / scale_mm) / np.linalg.norm(k, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, (21, 3))
    tex = np.zeros(part.shape)
    tex[fg] = np.mean(np.sin(x @ k.T + phase[link]), axis=1)
    return tex


def textured_frame(
    model: HandModel,
    q: np.ndarray,
    camera: Camera,
    light: Light,
    *,
    shape: np.ndarray | None = None,
    albedo: float = 0.75,
    texture: float = 0.25,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    background: float = 0.08,
):
    """Render the model at ``q`` with a textured Lambertian surface.

    Parameters
    ----------
    model, q, camera, light
    shape : ndarray, shape (16, 3), optional
    albedo : float
        Mean albedo ``rho``.
    texture : float
        Relative amplitude of the albedo texture.
    noise : float
        Standard deviation of additive Gaussian noise, intensity.
    rng : numpy.random.Generator, optional
        For the noise.
    background : float

    Returns
    -------
    gray : ndarray, shape (H, W), float32 in [0, 1]
    render : handtrack.render.RenderResult
    """
    rr = render_model(model, q, shape, camera)
    frames = forward_kinematics(model, q, shape)
    rho = albedo * (1.0 + texture * surface_texture(rr, frames))
    img = lambertian(rr, rho, light, background=background)
    if noise > 0:
        rng = rng or np.random.default_rng(0)
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 1).astype(np.float32)
    return img, rr
