"""The aircraft's stereo rig: two webcams on the body, rendering the target scene.

Seed 000 (section IV): two Logitech Pro5000 webcams, 320×240, frames sent to the ground PC
over USB. The paper gives no mount geometry; `StereoRig.paper_default()` uses the project's
scenario conventions — both cameras look along body −y (at the board when the aircraft hovers
at (0, 1.40, 0.60) m with ψ = θ = φ = 0), camera axes x_C = −x_B, y_C = −z_B, z_C = −y_B, left
camera at body (0.06, −0.05, 0) m, right at (−0.06, −0.05, 0) m: a 12 cm baseline, so in
OpenCV stereo terms R = I, T = (−0.12, 0, 0) m.

Image formation: exact-area rendering of the scene to 8 bits (`scene.render_target_view`, with
the optional vertex "pixel noise"), then, in the order a camera applies them, lens blur,
exposure gain/offset and additive sensor noise, in saturating 8-bit arithmetic. Every random
draw comes from the generator passed in, in a fixed order, so a seed reproduces the frames bit
for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import Any

import cv2
import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.scene import TargetScene, render_target_view
from protocol.stereo_calibration import StereoCalibration

Array = np.ndarray

# Camera axes in body coordinates (columns): x_C = −x_B, y_C = −z_B, z_C = −y_B.
R_BODY_CAMERA_DEFAULT = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])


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
                raise ValueError(f"RenderOptions.{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.brightness_gain) and self.brightness_gain > 0.0):
            raise ValueError("RenderOptions.brightness_gain must be finite and > 0")
        if not math.isfinite(self.brightness_offset):
            raise ValueError("RenderOptions.brightness_offset must be finite")

    @property
    def needs_post(self) -> bool:
        """True if any image-level effect (blur, exposure, sensor noise) is switched on."""
        return (self.image_noise > 0.0 or self.blur_sigma_px > 0.0
                or self.brightness_gain != 1.0 or self.brightness_offset != 0.0)


@dataclass(frozen=True)
class StereoRender:
    """A rendered stereo pair with the renderer's truth, for benchmarks and tests.

    `*_true_px`: the 8 target vertices projected by OpenCV (contract order, distortion
    included); `*_drawn_px`: where they were drawn (true + pixel noise). NaN if behind a lens.
    """

    left: Array
    right: Array
    left_true_px: Array
    right_true_px: Array
    left_drawn_px: Array
    right_drawn_px: Array


@dataclass(frozen=True, eq=False)
class StereoRig:
    """Two cameras on the body, the scene they see and how frames are degraded."""

    left: PinholeCamera
    right: PinholeCamera
    options: RenderOptions = field(default_factory=RenderOptions)
    scene: TargetScene = field(default_factory=TargetScene)

    def __post_init__(self) -> None:
        if self.left.size != self.right.size:
            raise ValueError("the two cameras of a stereo rig must have the same image size")

    @staticmethod
    def paper_default(options: RenderOptions | None = None,
                      scene: TargetScene | None = None) -> StereoRig:
        """The project's default rig: 320×240, f = 300 px, 12 cm baseline (module docstring)."""
        def cam(x: float) -> PinholeCamera:
            return PinholeCamera(width=320, height=240, fx=300.0, fy=300.0, cx=160.0, cy=120.0,
                                 dist=np.zeros(5), R_BC=R_BODY_CAMERA_DEFAULT,
                                 t_BC=np.array([x, -0.05, 0.0]))

        return StereoRig(left=cam(0.06), right=cam(-0.06),
                         options=options if options is not None else RenderOptions(),
                         scene=scene if scene is not None else TargetScene())

    def calibration_parameters(self) -> dict[str, Any]:
        """The rig's exact calibration as plain arrays (StereoCalibration's fields).

        OpenCV's stereo layout: X_R = R·X_L + T; and the left camera's mount on the body,
        X_B = R_BL·X_L + T_BL.
        """
        R_BL, t_L = self.left.R_BC, self.left.t_BC
        R_BR, t_R = self.right.R_BC, self.right.t_BC
        return {
            "K1": self.left.K, "D1": np.array(self.left.dist, dtype=float),
            "K2": self.right.K, "D2": np.array(self.right.dist, dtype=float),
            "R": R_BR.T @ R_BL, "T": R_BR.T @ (t_L - t_R), "image_size": self.left.size,
            "R_BL": np.array(R_BL, dtype=float), "T_BL": np.array(t_L, dtype=float),
        }

    def calibration(self) -> StereoCalibration:
        """The rig's exact calibration, as the ground station should receive it (a YAML file
        written by groundstation.vision.calibration.save_calibration)."""
        return StereoCalibration(**self.calibration_parameters())

    def render_pair(
        self, R_world_body: Array, p_world_body: Array, rng: np.random.Generator
    ) -> tuple[Array, Array]:
        """(left, right) BGR uint8 frames for the body pose given (eq. 24 rotation)."""
        r = self.render_pair_with_truth(R_world_body, p_world_body, rng)
        return r.left, r.right

    def render_pair_with_truth(
        self, R_world_body: Array, p_world_body: Array, rng: np.random.Generator
    ) -> StereoRender:
        """The frames and the vertices' true and drawn pixel positions.

        Random draws, in order: 16 standard normals for the left camera's vertex noise, 16 for
        the right's (always, so runs that differ only in σ share their random numbers), then
        the left and right sensor noise (only when image_noise > 0).
        """
        opt = self.options
        noise_l = rng.standard_normal((8, 2)) * opt.pixel_noise_px
        noise_r = rng.standard_normal((8, 2)) * opt.pixel_noise_px
        vl = render_target_view(self.left, self.scene, R_world_body, p_world_body, noise_l)
        vr = render_target_view(self.right, self.scene, R_world_body, p_world_body, noise_r)
        left = self._finish(vl.image, rng) if opt.needs_post else vl.image
        right = self._finish(vr.image, rng) if opt.needs_post else vr.image
        return StereoRender(left=left, right=right, left_true_px=vl.vertices_true_px,
                            right_true_px=vr.vertices_true_px,
                            left_drawn_px=vl.vertices_drawn_px,
                            right_drawn_px=vr.vertices_drawn_px)

    def _finish(self, image: Array, rng: np.random.Generator) -> Array:
        """Blur, exposure and sensor noise on the 8-bit rendering, saturating at 0 and 255.

        All in uint8 with OpenCV's rounding, saturating arithmetic: the image is integer, so
        adding rounded noise equals rounding the noisy value; the extra roundings after blur
        and exposure (≤ ½ grey level) are far below what the detector can see.
        """
        opt = self.options
        img = image
        if opt.blur_sigma_px > 0.0:
            img = cv2.GaussianBlur(img, (0, 0), opt.blur_sigma_px,
                                   borderType=cv2.BORDER_REPLICATE)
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
