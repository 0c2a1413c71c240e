"""How a camera's frames depart from ideal pinhole images: vertex noise, blur, exposure, noise.

`RenderOptions` is the one declaration of these settings: the `[camera]` section
(`firmware_sim.config.CameraParams`) extends it with the exposure schedule, so the config and
the renderer never declare or validate them twice. `finish` applies the image-level effects in
the order a camera does — lens blur, exposure gain/offset, additive sensor noise — in
saturating 8-bit arithmetic, drawing from the generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import cv2
import numpy as np

Array = np.ndarray


def _gaussian_byte_table() -> Array:
    """N(0, 1) quantiles at (i + ½)/256, rescaled to unit variance: byte → noise sample."""
    inv = NormalDist().inv_cdf
    q = np.array([inv((i + 0.5) / 256.0) for i in range(256)])
    q = q / np.sqrt(np.mean(q * q))
    return q.astype(np.float32).reshape(1, 256)


_NOISE_TABLE = _gaussian_byte_table()


@dataclass(frozen=True)
class RenderOptions:
    """How far the rendered frames depart from ideal pinhole images.

    pixel_noise_px: σ (px) of i.i.d. Gaussian displacements of each projected target vertex
        before drawing — the sweepable "pixel noise" of the vision benchmark.
    image_noise: σ (grey levels) of additive per-pixel, per-channel sensor noise.
    blur_sigma_px: σ (px) of a Gaussian lens blur (0: none).
    brightness_gain, brightness_offset: exposure, out = gain·in + offset (grey levels).
    image_noise_exact: draw sensor noise with rng.standard_normal (true Gaussian, ~4 ms per
        image on the development machine) instead of one random byte per sample mapped
        through the 256 quantiles of N(0, 1) (unit variance, tails cut at ±2.9σ, ~10× faster).
        Either way the noise is rounded to whole grey levels and added to the 8-bit image.
    """

    pixel_noise_px: float = 0.0
    image_noise: float = 0.0
    blur_sigma_px: float = 0.0
    brightness_gain: float = 1.0
    brightness_offset: float = 0.0
    image_noise_exact: bool = False

    def __post_init__(self) -> None:
        for name in ("pixel_noise_px", "image_noise", "blur_sigma_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and ≥ 0, not {v!r}")
        if not (math.isfinite(self.brightness_gain) and self.brightness_gain > 0.0):
            raise ValueError("brightness_gain must be finite and > 0")
        if not math.isfinite(self.brightness_offset):
            raise ValueError("brightness_offset must be finite")

    @property
    def needs_post(self) -> bool:
        """True if any image-level effect (blur, exposure, sensor noise) is switched on."""
        return (self.image_noise > 0.0 or self.blur_sigma_px > 0.0
                or self.brightness_gain != 1.0 or self.brightness_offset != 0.0)


def finish(image: Array, opt: RenderOptions, rng: np.random.Generator) -> Array:
    """Blur, exposure and sensor noise on the 8-bit rendering, saturating at 0 and 255.

    All in uint8 with OpenCV's rounding, saturating arithmetic: the image is integer, so
    adding rounded noise equals rounding the noisy value; the extra roundings after blur
    and exposure (≤ ½ grey level) are far below what the detector can see.
    """
    img = image
    if opt.blur_sigma_px > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), opt.blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    if opt.brightness_gain != 1.0 or opt.brightness_offset != 0.0:
        img = cv2.addWeighted(img, opt.brightness_gain, img, 0.0, opt.brightness_offset)
    if opt.image_noise > 0.0:
        if opt.image_noise_exact:
            z = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(opt.image_noise)
            noise = np.rint(np.clip(z, -255.0, 255.0)).astype(np.int16)
        else:
            raw = np.frombuffer(rng.bytes(img.size), dtype=np.uint8)
            noise = cv2.LUT(raw.reshape(img.shape[0], -1), _noise_table(opt.image_noise))
            noise = noise.reshape(img.shape)
        img = cv2.add(img, noise, dtype=cv2.CV_8U)
    return img


_NOISE_TABLES: dict[float, Array] = {}


def _noise_table(sigma: float) -> Array:
    """(1, 256) int16: the byte → noise table for σ grey levels (rounded), cached."""
    t = _NOISE_TABLES.get(sigma)
    if t is None:
        if len(_NOISE_TABLES) > 16:
            _NOISE_TABLES.clear()
        t = np.rint(np.clip(_NOISE_TABLE * sigma, -255, 255)).astype(np.int16)
        _NOISE_TABLES[sigma] = t
    return t
