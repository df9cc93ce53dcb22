"""Lambertian shading of a rendering (the reflectance model of Sec. 4, after [12])."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .raycast import RenderResult

__all__ = ["Light", "lambertian", "lambertian_intensity", "lambertian_jacobian"]


@dataclass(frozen=True)
class Light:
    """A light source at infinity plus an ambient term: the lighting parameters ``l_p``.

    Attributes
    ----------
    direction : ndarray, shape (3,)
        Unit vector in the camera frame pointing *toward* the light (normalised on
        construction). ``(0, 0, -1)`` is a light behind the camera, along its axis.
    ambient : float
        Ambient term.
    intensity : float
        Strength of the directional term.
    """

    direction: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    ambient: float = 0.2
    intensity: float = 0.8

    def __post_init__(self):
        d = np.asarray(self.direction, float).reshape(-1)
        nrm = np.linalg.norm(d) if d.shape == (3,) else 0.0
        if not nrm > 0:
            raise ValueError("Light.direction must be a non-zero 3-vector")
        object.__setattr__(self, "direction", d / nrm)


def lambertian_intensity(normals: np.ndarray, albedo, light: Light) -> np.ndarray:
    """Lambertian reflectance, the ``L(l_p, q)`` of Eq. (5)-(9).

    ``I = rho * (ambient + intensity * max(0, n . l))`` for a Lambertian surface of
    albedo ``rho`` under a light at infinity in direction ``l`` (Sec. 4, [12]).

    Parameters
    ----------
    normals : ndarray, shape (..., 3)
        Unit outward normals, camera frame.
    albedo : float or ndarray broadcastable to shape (...)
        Albedo ``rho``.
    light : Light

    Returns
    -------
    I : ndarray, shape (...)
        Not clipped.
    """
    ndotl = np.asarray(normals, float) @ light.direction
    return albedo * (light.ambient + light.intensity * np.maximum(ndotl, 0.0))


def lambertian_jacobian(normals: np.ndarray, albedo, light: Light) -> np.ndarray:
    """Derivative of :func:`lambertian_intensity` with respect to the normal ``n``.

    ``dI/dn = rho * intensity * l`` where ``n . l > 0`` and zero where the surface faces
    away from the light; the shading cue chains it with ``dn/dq`` for ``dL/dq`` (Eq. 9).

    Parameters
    ----------
    normals : ndarray, shape (..., 3)
    albedo : float or ndarray broadcastable to shape (...)
    light : Light

    Returns
    -------
    dI_dn : ndarray, shape (..., 3)
    """
    normals = np.asarray(normals, float)
    lit = (normals @ light.direction) > 0
    gain = np.broadcast_to(albedo * light.intensity * lit, normals.shape[:-1])
    return gain[..., None] * light.direction


def lambertian(
    result: RenderResult, albedo, light: Light, background: float = 0.0
) -> np.ndarray:
    """Shade a rendering with :func:`lambertian_intensity`.

    Parameters
    ----------
    result : RenderResult
        Rendered with ``need_normals=True``.
    albedo : float, or ndarray shape (n_parts,) indexed by part id, or shape (H, W)
    light : Light
    background : float
        Intensity of background pixels.

    Returns
    -------
    image : ndarray, shape (H, W), float32
        Intensities, clipped to [0, 1] (saturation; the formula holds where unclipped).
    """
    if result.normal is None:
        raise ValueError("lambertian needs a RenderResult rendered with need_normals=True")
    albedo = np.asarray(albedo, float)
    fg = result.silhouette
    if albedo.ndim == 0:
        rho = albedo
    elif albedo.ndim == 1:
        if result.part.max(initial=-1) >= len(albedo):
            raise ValueError(f"per-part albedo has {len(albedo)} entries, "
                             f"part ids reach {result.part.max()}")
        rho = albedo[np.maximum(result.part, 0)]
    elif albedo.shape == fg.shape:
        rho = albedo
    else:
        raise ValueError(f"albedo must be a scalar, (n_parts,) or {fg.shape}, "
                         f"got shape {albedo.shape}")
    img = np.where(fg, lambertian_intensity(result.normal, rho, light), background)
    return np.clip(img, 0.0, 1.0).astype(np.float32)
