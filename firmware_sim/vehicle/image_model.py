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

import cv2
import numpy as np

Array = np.ndarray


#: Seed of the sensor-noise bank (a constant of the model, like a quantile table: the
#: session's seeded generator chooses where in the bank each frame reads).
_BANK_SEED = 0x5E_2502
#: Distinct frame starts in the bank, per sample of one image.
_BANK_FRAMES = 4


@dataclass(frozen=True)
class RenderOptions:
    """How far the rendered frames depart from ideal pinhole images.

    pixel_noise_px: σ (px) of i.i.d. Gaussian displacements of each projected target vertex
        before drawing — the sweepable "pixel noise" of the vision benchmark.
    image_noise: σ (grey levels) of additive per-pixel, per-channel sensor noise.
    blur_sigma_px: σ (px) of a Gaussian lens blur (0: none).
    brightness_gain, brightness_offset: exposure, out = gain·in + offset (grey levels).
    image_noise_exact: draw every frame's sensor noise afresh with rng.standard_normal
        (~4 ms per image) instead of reading it from the noise bank (`NoiseBank`: rounded
        N(0, σ²) samples drawn once, each frame a window of it at a start the generator
        draws; ~0.05 ms). Either way the noise is rounded to whole grey levels and added to
        the 8-bit image with saturation.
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


class NoiseBank:
    """Rounded N(0, σ²) sensor noise for `size`-sample images, drawn once, read per frame.

    The bank holds `_BANK_FRAMES` + 1 images' worth of i.i.d. samples (drawn with a fixed
    seed, `_BANK_SEED`) split into its positive and negative parts as two uint8 arrays, so a
    frame's noise is a contiguous window of both at one start drawn from the session's
    generator and costs two saturating 8-bit passes (cv2.add, cv2.subtract): one of the two
    parts is zero at every sample, so this is exactly the saturating addition of the signed
    noise. Within a frame the samples are i.i.d. N(0, σ²) rounded (true Gaussian tails, not
    the 256-quantile table this replaces); two frames share samples only at shifted pixels,
    which no per-frame measurement sees.
    """

    def __init__(self, sigma: float, size: int) -> None:
        n = size * (_BANK_FRAMES + 1)
        z = np.random.default_rng(_BANK_SEED).standard_normal(n, dtype=np.float32)
        q = np.rint(np.clip(z * np.float32(sigma), -255.0, 255.0)).astype(np.int16)
        self.size = size
        self.positive = np.maximum(q, 0).astype(np.uint8)
        self.negative = np.maximum(-q, 0).astype(np.uint8)

    def add_to(self, img: Array, rng: np.random.Generator) -> Array:
        """`img` (uint8, `size` samples) plus one frame of noise, saturating at 0 and 255."""
        start = int(rng.integers(0, _BANK_FRAMES * self.size + 1))
        shape = img.shape
        pos = self.positive[start:start + self.size].reshape(shape)
        neg = self.negative[start:start + self.size].reshape(shape)
        return cv2.subtract(cv2.add(img, pos), neg)


_BANKS: dict[tuple[float, int], NoiseBank] = {}


def noise_bank(sigma: float, size: int) -> NoiseBank:
    """The (cached) noise bank for σ grey levels and `size`-sample images."""
    key = (float(sigma), int(size))
    bank = _BANKS.get(key)
    if bank is None:
        if len(_BANKS) > 8:
            _BANKS.clear()
        bank = _BANKS[key] = NoiseBank(sigma, size)
    return bank


def finish(image: Array, opt: RenderOptions, rng: np.random.Generator) -> Array:
    """Blur, exposure and sensor noise on the 8-bit rendering, saturating at 0 and 255.

    All in uint8 with OpenCV's rounding, saturating arithmetic: the image is integer, so
    adding rounded noise equals rounding the noisy value; the extra roundings after blur
    and exposure (≤ ½ grey level) are far below what the detector can see. Sensor noise
    takes one draw of `rng` per image (its start in the bank), or, with
    `image_noise_exact`, one standard normal per sample.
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
            img = cv2.add(img, noise, dtype=cv2.CV_8U)
        else:
            img = noise_bank(opt.image_noise, img.size).add_to(img, rng)
    return img
