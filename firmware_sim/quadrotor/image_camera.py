"""The downward camera as images: the patch rendered, its centroid, size and heading measured
with OpenCV on board (`quadrotor.camera_images = true`).

The same interface as the pure pixel model (`firmware_sim.vehicle.quadrotor_sensors.
DownCamera.sample`), but the measurement comes from a picture: the patch (dark, `side_m`) with
a lighter square marker on its front half, on a light ground, drawn by the exact-area
renderer of the camera rig (`firmware_sim.vehicle.scene.render_convex_layers`) through a
pinhole camera mounted as the seed's (`protocol.frames.down_camera_to_body`), plus Gaussian
image noise; then thresholds and `cv2.moments`: ε_x, ε_y the patch's centroid from the
principal point (55)–(56), ε_s = √(its area) for (72), and the heading (57) from the
direction patch centroid → marker centroid, y₄ = −atan2(Δε_y, Δε_x) as in the pixel model.
Each edge is thresholded half-way between its two sides, so the area and the centroids are
unbiased to the renderer's exactness.
A frame in which the patch is not wholly inside the image yields nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.quadrotor_sensors import DownCameraParams, TargetPatch, VisionMeasurement
from firmware_sim.vehicle.scene import render_convex_layers
from protocol.frames import down_camera_to_body, euler_zyx_to_R, wrap_pi

# Grey levels. Each edge is thresholded half-way between its two sides (an edge pixel counts
# when the patch covers half of it: the area is unbiased), so the marker is darker than that
# half-way level of the patch's outline and lighter than the patch.
GROUND, PATCH, MARKER = 200.0, 40.0, 90.0
MARKER_SHARE = 0.3  # the marker's side, of the patch's; centred half-way to the front edge


@dataclass(frozen=True)
class ImageNoise:
    """Per-pixel Gaussian noise of the rendered image (grey levels, 0–255)."""

    sigma: float = 2.0


def down_camera(p: DownCameraParams) -> PinholeCamera:
    """The seed's camera as a pinhole on the body: optical axis along z_b, image x toward the
    right rotor, image y toward the back; principal point at the image centre."""
    cols = [down_camera_to_body(e) for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    R_BC = np.array(cols, dtype=float).T  # columns: the camera's axes in the body
    return PinholeCamera(p.width_px, p.height_px, p.f_px, p.f_px, (p.width_px - 1) / 2,
                         (p.height_px - 1) / 2, R_BC=R_BC)


def _square(n: float, e: float, half: float, c: float, s: float) -> np.ndarray:
    """A square's corners on the ground (NED, d = 0) centred at (n, e), sides along ψ."""
    return np.array([(n + half * (a * c - b * s), e + half * (a * s + b * c), 0.0)
                     for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))])


class ImageDownCamera:
    """Renders the patch and measures it in the image (module docstring)."""

    def __init__(self, params: DownCameraParams, patch: TargetPatch, rng: np.random.Generator,
                 noise: ImageNoise | None = None) -> None:
        self.p = params
        self.patch = patch
        self.rng = rng
        self.noise = noise or ImageNoise()
        self.camera = down_camera(params)
        self.f_px = params.f_px
        self.last_image: np.ndarray | None = None

    def render(self, camera_ned: tuple[float, float, float], euler: tuple[float, float, float],
               target_ne: tuple[float, float], heading_rad: float) -> np.ndarray | None:
        """The grey image (float32, H×W), or None when the patch is not wholly in view."""
        phi, theta, psi = euler
        R_WB = euler_zyx_to_R(psi, theta, phi)
        half = 0.5 * self.patch.side_m
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        n0, e0 = target_ne
        polys = []
        for corners in (_square(n0, e0, half, c, s),
                        _square(n0 + 0.5 * half * c, e0 + 0.5 * half * s, MARKER_SHARE * half,
                                c, s)):
            Pc = self.camera.points_in_camera(corners, R_WB, np.asarray(camera_ned, float))
            if float(Pc[:, 2].min()) <= 0.0:
                return None
            polys.append(self.camera.project_ideal(Pc))
        uv = polys[0]
        if (uv.min() < 0.0 or uv[:, 0].max() > self.p.width_px - 1
                or uv[:, 1].max() > self.p.height_px - 1):
            return None
        img = render_convex_layers(self.p.width_px, self.p.height_px, (0, 0), (GROUND,), polys,
                                   [(PATCH,), (MARKER,)])[:, :, 0]
        if self.noise.sigma > 0:
            img = img + self.rng.normal(0.0, self.noise.sigma, img.shape).astype(np.float32)
        return img

    def measure(self, t_us: int, img: np.ndarray) -> VisionMeasurement | None:
        """The patch's centroid, size and heading in the image (OpenCV moments)."""
        whole = (img < 0.5 * (GROUND + PATCH)).astype(np.uint8)
        dark = (img < 0.5 * (MARKER + PATCH)).astype(np.uint8)
        m = cv2.moments(whole, binaryImage=True)
        # The marker: lighter than the patch, inside it — the outline's partly covered pixels
        # (as light as the marker) are peeled off first by one erosion.
        inner = cv2.erode(whole, np.ones((3, 3), np.uint8))
        mk = cv2.moments(inner & (1 - dark), binaryImage=True)
        if m["m00"] <= 0 or mk["m00"] <= 0:
            return None
        cam = self.camera
        u, v = m["m10"] / m["m00"], m["m01"] / m["m00"]
        du, dv = mk["m10"] / mk["m00"] - u, mk["m01"] / mk["m00"] - v
        return VisionMeasurement(t_us, u - cam.cx, v - cam.cy, math.sqrt(m["m00"]),
                                 wrap_pi(-math.atan2(dv, du)))

    def sample(self, t_us: int, camera_ned: tuple[float, float, float],
               euler: tuple[float, float, float], target_ne: tuple[float, float],
               target_heading_rad: float) -> VisionMeasurement | None:
        """Render, then measure (None when the patch is not wholly in view)."""
        img = self.render(camera_ned, euler, target_ne, target_heading_rad)
        self.last_image = img
        return None if img is None else self.measure(t_us, img)
