"""Seed 002's exteroceptive sensors as pure samplers: ultrasonic altimeter and downward camera.

The rate gyros and accelerometers (y = kΩ + β + η, §5.1–5.2) are the IMU of `imu.py`, which
implements that model; `quadrotor_imu_params` gives it seed 002's rates and noise. Each sampler
here takes the truth at its sample instant and a seeded numpy Generator; the scheduler (or a
harness) calls it at its own rate (`period_us`).

- Altimeter (54): y₁ = −p_z + η₁ = height above the ground + η₁, within its range.
- Downward camera (§5.3, §6.6): optical axis along body z, image x out the right rotor, image y
  toward the back (`protocol.frames.body_to_down_camera`); pinhole with focal length f in pixels
  and pixel coordinates from the image centre. It measures a square patch of side S lying on
  the ground robot: the pixel location (ε_x, ε_y) of its centre (55)–(56), its size ε_s =
  √(image area) (= fS/depth when level, the ε_s of (72)), and the heading of its front edge in
  the image (57): y₄ = −atan2(Δε_y, Δε_x) of the vector from the centre to the front edge's
  midpoint, which is π/2 + ψ̃ for a level camera, ψ̃ = ψ − ψ_t the relative heading. A frame
  in which the whole patch is not inside the image (or is behind the camera) yields nothing.
  This is exact projection plus Gaussian noise; a rendered image comes with the camera rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.imu import ImuParams
from protocol.frames import body_to_down_camera, euler_zyx_to_R, wrap_pi


def quadrotor_imu_params(**overrides: float) -> ImuParams:
    """The IMU of seed 002: 200 Hz (the seed's Kestrel samples at ~120 Hz; the issue asks
    100–200 Hz), MEMS-grade noise, biases and scale errors as residuals after calibration."""
    values: dict = dict(rate_hz=200.0, gyro_noise_dps=0.2, gyro_bias_dps=0.05,
                        gyro_scale_error=0.002, accel_noise_m_s2=0.05, accel_bias_m_s2=0.01,
                        accel_scale_error=0.002, mag_noise_gauss=0.0)
    values.update(overrides)
    return ImuParams(**values)


def _period_us(rate_hz: float, name: str) -> int:
    if rate_hz <= 0 or round(1e6 / rate_hz) < 1:
        raise ValueError(f"{name} must be > 0 and give a period of at least 1 µs")
    return int(round(1e6 / rate_hz))


# -- altimeter --------------------------------------------------------------------------------
@dataclass(frozen=True)
class AltimeterParams:
    """Ultrasonic range finder looking down (a 10 m-class sonar)."""

    rate_hz: float = 20.0
    noise_m: float = 0.02
    min_range_m: float = 0.2
    max_range_m: float = 10.0

    def __post_init__(self) -> None:
        _period_us(self.rate_hz, "rate_hz")
        if self.noise_m < 0:
            raise ValueError("noise_m must be ≥ 0")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 ≤ min_range_m < max_range_m")

    @property
    def period_us(self) -> int:
        return _period_us(self.rate_hz, "rate_hz")


@dataclass(frozen=True, slots=True)
class AltimeterReading:
    t_us: int
    height_m: float  # y₁ of (54)


class UltrasonicAltimeter:
    """y₁ = −p_z + η₁ (54), where −p_z is the height above the ground."""

    def __init__(self, params: AltimeterParams, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng

    def sample(self, t_us: int, height_m: float) -> AltimeterReading | None:
        """One reading at height `height_m`; None outside the sensor's range."""
        if not self.p.min_range_m <= height_m <= self.p.max_range_m:
            return None
        return AltimeterReading(t_us, height_m + self.p.noise_m * float(self.rng.normal()))


# -- downward camera --------------------------------------------------------------------------
@dataclass(frozen=True)
class DownCameraParams:
    """Resolution, field of view, rate and measurement noise of the downward camera."""

    rate_hz: float = 20.0
    width_px: int = 640
    height_px: int = 480
    fov_x_deg: float = 60.0  # η of (42)–(43), across the image x axis
    pixel_noise_px: float = 1.0  # σ of ε_x, ε_y
    size_noise_px: float = 0.5  # σ of ε_s
    heading_noise_rad: float = 0.02  # σ of y₄

    def __post_init__(self) -> None:
        _period_us(self.rate_hz, "rate_hz")
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError("width_px and height_px must be > 0")
        if not 0 < self.fov_x_deg < 180:
            raise ValueError("fov_x_deg must be in (0, 180)")
        for name in ("pixel_noise_px", "size_noise_px", "heading_noise_rad"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")

    @property
    def period_us(self) -> int:
        return _period_us(self.rate_hz, "rate_hz")

    @property
    def f_px(self) -> float:
        """Focal length in pixels: (M_x / 2) / tan(η / 2)."""
        return 0.5 * self.width_px / math.tan(math.radians(self.fov_x_deg) / 2)


@dataclass(frozen=True)
class TargetPatch:
    """The square patch the camera tracks, on top of the ground robot (its centre at m)."""

    side_m: float = 0.5

    def __post_init__(self) -> None:
        if self.side_m <= 0:
            raise ValueError("side_m must be > 0")


@dataclass(frozen=True, slots=True)
class VisionMeasurement:
    """One camera frame's measurement of the patch, stamped with its exposure time."""

    t_us: int
    eps_x_px: float  # y₂ (55)
    eps_y_px: float  # y₃ (56)
    eps_s_px: float  # size, for (72)
    heading_rad: float  # y₄ (57), π/2 + ψ̃


def project_to_down_camera(point_ned: tuple[float, float, float],
                           camera_ned: tuple[float, float, float],
                           euler: tuple[float, float, float],
                           f_px: float) -> tuple[float, float, float]:
    """(ε_x, ε_y, depth) of a NED point seen from the camera at `camera_ned`, attitude (φ, θ, ψ).

    The target relative to the camera, d = point − camera, is turned into the body by R_v^b and
    into the camera by R_b^c; ε = f (X, Y) / Z. Depth ≤ 0 means behind the camera.
    """
    phi, theta, psi = euler
    R_bv = euler_zyx_to_R(psi, theta, phi)  # body → NED
    d = np.array(point_ned, dtype=float) - np.array(camera_ned, dtype=float)
    X, Y, Z = body_to_down_camera(tuple((R_bv.T @ d).tolist()))  # type: ignore[arg-type]
    if Z <= 0.0:
        return (math.nan, math.nan, Z)
    return (f_px * X / Z, f_px * Y / Z, Z)


class DownCamera:
    """Samples the patch's centroid, size and heading in the image, with Gaussian noise."""

    def __init__(self, params: DownCameraParams, patch: TargetPatch,
                 rng: np.random.Generator) -> None:
        self.p = params
        self.patch = patch
        self.rng = rng
        self.f_px = params.f_px

    def sample(self, t_us: int, camera_ned: tuple[float, float, float],
               euler: tuple[float, float, float], target_ne: tuple[float, float],
               target_heading_rad: float) -> VisionMeasurement | None:
        """The measurement of one frame, or None when the patch is not wholly in view."""
        f = self.f_px
        half = 0.5 * self.patch.side_m
        c, s = math.cos(target_heading_rad), math.sin(target_heading_rad)
        n0, e0 = target_ne
        # Centre, front-edge midpoint and the four corners, on the ground (p_d = 0).
        pts = [(n0, e0), (n0 + half * c, e0 + half * s)]
        for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
            pts.append((n0 + half * (a * c - b * s), e0 + half * (a * s + b * c)))
        img = []
        for n, e in pts:
            x, y, z = project_to_down_camera((n, e, 0.0), camera_ned, euler, f)
            if z <= 0.0:
                return None
            img.append((x, y))
        hw, hh = 0.5 * self.p.width_px, 0.5 * self.p.height_px
        corners = img[2:]
        if any(abs(x) > hw or abs(y) > hh for x, y in corners):
            return None
        area = 0.5 * abs(sum(corners[i][0] * corners[i - 1][1] - corners[i - 1][0] * corners[i][1]
                             for i in range(4)))
        (cx, cy), (fx, fy) = img[0], img[1]
        heading = -math.atan2(fy - cy, fx - cx)
        n1, n2, n3, n4 = self.rng.normal(0.0, 1.0, 4).tolist()
        p = self.p
        return VisionMeasurement(t_us, cx + p.pixel_noise_px * n1, cy + p.pixel_noise_px * n2,
                                 math.sqrt(area) + p.size_noise_px * n3,
                                 wrap_pi(heading + p.heading_noise_rad * n4))
