"""Appearance of the synthetic images: skin, light, background, sensor noise.

The skin is Lambertian (the reflectance model of Sec. 4, ``I = rho (ambient +
intensity max(0, n . l))``, :func:`handtrack.render.lambertian_intensity`) with a
skin-like RGB albedo modulated by a mild, low-frequency, seeded 3D texture attached to
each link (it moves with the surface, so optical flow has something to follow and
brightness constancy holds up to the shading change that Sec. 4 models). ``side``
light gives the strong shading change of Fig. 2(d) as the hand turns.

Images are float BGR in [0, 1] until :func:`finish` blurs them slightly (a camera's
point-spread function, it also softens the ray caster's aliased edges), adds Gaussian
sensor noise and quantises to 8 bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..render import Light, RenderResult, lambertian_intensity

__all__ = [
    "BACKGROUNDS",
    "LIGHTS",
    "SKIN_RGB",
    "SkinTexture",
    "compose",
    "finish",
    "make_background",
    "make_skin_texture",
]

#: Mean skin albedo, RGB.
SKIN_RGB = np.array([0.80, 0.60, 0.50])
_SKIN_BGR = SKIN_RGB[::-1]

#: The two lights of ``--light``: directions point toward the light, camera frame.
LIGHTS = {
    # above the camera, mostly frontal: mild shading, as in the paper's Fig. 2 "top"
    "top": Light(direction=np.array([0.0, -0.45, -1.0]), ambient=0.3, intensity=0.7),
    # from the image's left, grazing: shading changes strongly as the hand turns
    "side": Light(direction=np.array([-1.0, -0.25, -0.3]), ambient=0.12, intensity=0.88),
}
BACKGROUNDS = ("plain", "texture", "clutter")


@dataclass(frozen=True)
class SkinTexture:
    """A smooth random albedo field on the skin: sums of 3D cosines per link.

    Attributes
    ----------
    freq : ndarray, shape (K, 3), radians per mm
        Spatial frequencies (wavelengths 8-40 mm, :func:`make_skin_texture`).
    phase : ndarray, shape (L, K), radians
        Phase of each cosine on each link (the fields of two links are unrelated).
    weight : ndarray, shape (K, 3)
        Amplitude of each cosine in each BGR channel (luminance plus a little tint).
    """

    freq: np.ndarray
    phase: np.ndarray
    weight: np.ndarray

    def albedo(self, link: np.ndarray, x_link: np.ndarray) -> np.ndarray:
        """BGR albedo of skin points.

        Parameters
        ----------
        link : ndarray, shape (N,), int
            Link of each point.
        x_link : ndarray, shape (N, 3), mm
            Position in the link frame.

        Returns
        -------
        rho : ndarray, shape (N, 3)
        """
        arg = (x_link @ self.freq.T + self.phase[link]).astype(np.float32)  # (N, K)
        return _SKIN_BGR * (1.0 + np.cos(arg) @ self.weight)


def make_skin_texture(
    rng: np.random.Generator, n_links: int = 21, n_waves: int = 16
) -> SkinTexture:
    """A seeded :class:`SkinTexture`: about 8 % rms luminance variation, 2 % tint.

    Wavelengths are log-uniform in 8-40 mm and amplitudes grow with the wavelength
    (a red-ish spectrum), so the field looks blotchy rather than like a plaid.
    """
    wavelength = np.exp(rng.uniform(np.log(8.0), np.log(40.0), n_waves))
    direction = rng.normal(size=(n_waves, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    freq = direction * (2 * np.pi / wavelength)[:, None]
    phase = rng.uniform(0, 2 * np.pi, (n_links, n_waves))
    amp = np.sqrt(wavelength)
    amp *= np.sqrt(2.0 / np.sum(amp**2))  # unit rms of the sum of cosines
    lum = 0.08 * amp
    tint = 0.02 * amp[:, None] * rng.normal(size=(n_waves, 3))
    return SkinTexture(freq, phase, lum[:, None] + tint)


def make_background(kind: str, width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A static background, float BGR in [0, 1], shape (H, W, 3).

    Parameters
    ----------
    kind : {"plain", "texture", "clutter"}
        ``plain``: a uniform dark grey-blue; ``texture``: smooth random blotches with
        fine grain; ``clutter``: random rectangles, ellipses and lines in many colours,
        some of them skin-like (the cluttered backgrounds the paper's conclusion names as
        future work).
    width, height : int
    rng : numpy.random.Generator
    """
    if kind not in BACKGROUNDS:
        raise ValueError(f"background must be one of {BACKGROUNDS}, not {kind!r}")
    base = np.array([0.30, 0.27, 0.25])  # BGR: a dark bluish grey, darker than skin
    img = np.empty((height, width, 3), np.float32)
    img[:] = base
    if kind == "plain":
        return img
    scale = max(width, height)
    if kind == "texture":
        # mostly luminance (blotches at two scales and a fine grain), a little colour
        layers = ((scale / 12, 0.10, 0.3), (scale / 40, 0.06, 0.3), (1.0, 0.03, 0.0))
        for sigma, amp, chroma in layers:
            lum = rng.normal(size=(height, width, 1)).astype(np.float32)
            col = rng.normal(size=(height, width, 3)).astype(np.float32)
            field = cv2.GaussianBlur(lum + chroma * col, (0, 0), sigma)
            field /= field.std() + 1e-12
            img += amp * field
        return np.clip(img, 0.0, 1.0)
    # clutter
    for _ in range(int(rng.integers(25, 40))):
        if rng.uniform() < 0.2:
            color = _SKIN_BGR * rng.uniform(0.6, 1.1)  # skin-coloured distractors
        else:
            color = rng.uniform(0.05, 0.9, 3)
        color = tuple(float(c) for c in color)
        cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        size = rng.uniform(0.03, 0.25) * scale
        shape = rng.integers(3)
        if shape == 0:
            p0 = (int(cx - size / 2), int(cy - size / 3))
            p1 = (int(cx + size / 2), int(cy + size / 3))
            cv2.rectangle(img, p0, p1, color, -1, cv2.LINE_AA)
        elif shape == 1:
            axes = (int(size / 2), int(size / 2 * rng.uniform(0.3, 1.0)))
            angle = float(rng.uniform(0, 180))
            cv2.ellipse(img, (int(cx), int(cy)), axes, angle, 0, 360, color, -1, cv2.LINE_AA)
        else:
            ang = rng.uniform(0, np.pi)
            d = np.array([np.cos(ang), np.sin(ang)]) * size
            p0 = (int(cx - d[0]), int(cy - d[1]))
            p1 = (int(cx + d[0]), int(cy + d[1]))
            cv2.line(img, p0, p1, color, int(rng.integers(1, 6)), cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def compose(
    result: RenderResult,
    texture: SkinTexture,
    light: Light,
    background: np.ndarray,
) -> np.ndarray:
    """Shade a rendering of the true hand over a background.

    Parameters
    ----------
    result : RenderResult
        With normals and ``local`` in link-frame mm (primitives with ``unit`` 1).
    texture : SkinTexture
    light : Light
    background : ndarray, shape (H, W, 3)
        Float BGR.

    Returns
    -------
    image : ndarray, shape (H, W, 3), float32, BGR in [0, 1]
    """
    img = background.astype(np.float32, copy=True)
    fg = result.silhouette
    if not fg.any():
        return img
    link = result.link[fg].astype(int)
    rho = texture.albedo(link, result.local[fg].astype(float))  # (N, 3)
    shade = lambertian_intensity(result.normal[fg].astype(float), 1.0, light)  # Sec. 4
    img[fg] = np.clip(rho * shade[:, None], 0.0, 1.0)
    return img


def finish(image: np.ndarray, rng: np.random.Generator, noise: float, blur: float = 0.6):
    """Camera blur, Gaussian sensor noise and 8-bit quantisation.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), float BGR in [0, 1]
    rng : numpy.random.Generator
    noise : float
        Standard deviation of the sensor noise, grey levels (of 255).
    blur : float
        Standard deviation of the Gaussian point-spread function, px (0: none).

    Returns
    -------
    image : ndarray, shape (H, W, 3), uint8
    """
    img = image.astype(np.float32) * 255.0
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        img += np.float32(noise) * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
