"""The `[quadrotor]` section: airframe, sensors, target, estimator and control of seed 002.

Only read when `[vehicle] kind = "quadrotor"`; its sub-tables are `[quadrotor.imu]`,
`[quadrotor.altimeter]`, `[quadrotor.camera]`, `[quadrotor.target]`, `[quadrotor.ekf]` and
`[quadrotor.control]` (each a dataclass of the library, or one here). Defaults: the AscTec
Hummingbird 6 m above a ground robot driving a 5 m circle at 1 m/s (the issue's circle case),
the seed's sensors at the rates of docs/seed002_quadrotor.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from firmware_sim.control.successive_loops import SuccessiveLoopGains, design_gains
from firmware_sim.estimation.quadrotor_ekf import N_STATES, QuadrotorEkfParams
from firmware_sim.vehicle.ground_robot import Unicycle, circle, step_turn, straight
from firmware_sim.vehicle.imu import ImuParams
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams, hummingbird, ozawa_chaumette
from firmware_sim.vehicle.quadrotor_sensors import (
    AltimeterParams,
    DownCameraParams,
    TargetPatch,
    quadrotor_imu_params,
)

AIRFRAMES = {"hummingbird": hummingbird, "ozawa_chaumette": ozawa_chaumette}
TARGET_PATHS = ("circle", "straight", "step_turn", "still")
ESTIMATORS = ("ekf", "truth")
ALTITUDE_SOURCES = ("estimate", "image")


@dataclass(frozen=True)
class TargetParams:
    """The ground robot (unicycle, §7.6) and the patch on it the camera tracks."""

    path: str = "circle"
    speed_m_s: float = 1.0
    radius_m: float = 5.0  # circle
    heading_deg: float = 0.0  # initial ψ_t
    turn_at_s: float = 5.0  # step_turn: when
    turn_angle_deg: float = 90.0  # step_turn: by how much
    turn_rate_deg_s: float = 30.0  # step_turn: how fast
    patch_side_m: float = 0.5

    def __post_init__(self) -> None:
        if self.path not in TARGET_PATHS:
            raise ValueError(f"path must be one of {TARGET_PATHS}, not {self.path!r}")
        if self.speed_m_s < 0:
            raise ValueError("speed_m_s must be ≥ 0")
        if self.radius_m <= 0:
            raise ValueError("radius_m must be > 0")
        if self.turn_rate_deg_s <= 0 or self.turn_at_s <= 0:
            raise ValueError("turn_rate_deg_s and turn_at_s must be > 0")
        TargetPatch(self.patch_side_m)  # its own check

    def robot(self) -> Unicycle:
        psi = math.radians(self.heading_deg)
        if self.path == "circle":
            return circle(self.speed_m_s, self.radius_m, psi)
        if self.path == "step_turn":
            return step_turn(self.speed_m_s, self.turn_at_s, math.radians(self.turn_angle_deg),
                             math.radians(self.turn_rate_deg_s), psi)
        return straight(self.speed_m_s if self.path == "straight" else 0.0, psi)


@dataclass(frozen=True)
class EkfSettings:
    """The on-board estimator: Algorithm 2's sub-steps, model-error densities, P₀ (or
    `estimator = "truth"`: the loops fly on the true relative state, no estimation)."""

    estimator: str = "ekf"
    n_substeps: int = 5
    rotating_frame: bool = True  # the v1-rotation terms of f (docs/seed002_quadrotor.md)
    q_position: float = 1e-4
    q_velocity: float = 1e-3
    q_attitude: float = 1e-6
    q_heading: float = 1e-6
    initial_sigma: tuple[float, ...] = (0.2, 0.2, 0.1, 0.1, 0.1, 0.1, 0.02, 0.02, 0.05)

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, not {self.estimator!r}")
        if self.n_substeps < 1:
            raise ValueError("n_substeps must be ≥ 1")
        if len(self.initial_sigma) != N_STATES or min(self.initial_sigma) < 0:
            raise ValueError(f"initial_sigma must be {N_STATES} values ≥ 0")


@dataclass(frozen=True)
class ControlSettings:
    """Successive loop closure (§7): the gain rules' design limits, the setpoint relative to
    the target, and the options of the harness (feed-forward, rate LPF, altitude source)."""

    tilt_max_deg: float = 20.0
    step_xy_m: float = 2.0
    step_z_m: float = 2.0
    step_yaw_rad: float = 0.5
    zeta: float = 0.9
    setpoint_m: tuple[float, float, float] = (0.0, 0.0, -6.0)  # p_d = vehicle − target, v1
    heading_rad: float = 0.0  # ψ̃_d
    feedforward: bool = True  # the robot tells V_t, u₁, u₂ (§7.6)
    gyro_lpf_hz: float = 0.0  # LPF (45) on the rates for the inner loops; 0 = none
    altitude_source: str = "estimate"  # or "image": u_z from the patch's size, (72)

    def __post_init__(self) -> None:
        if not 0 < self.tilt_max_deg < 60:
            raise ValueError("tilt_max_deg must be in (0, 60)")
        for name in ("step_xy_m", "step_z_m", "step_yaw_rad", "zeta"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if self.setpoint_m[2] >= 0:
            raise ValueError("setpoint_m[2] must be < 0 (above the target, NED)")
        if self.gyro_lpf_hz < 0:
            raise ValueError("gyro_lpf_hz must be ≥ 0")
        if self.altitude_source not in ALTITUDE_SOURCES:
            raise ValueError(f"altitude_source must be one of {ALTITUDE_SOURCES}")


@dataclass(frozen=True)
class QuadrotorConfig:
    """Everything seed 002's vehicle adds to the session (module docstring)."""

    airframe: str = "hummingbird"
    # Where the vehicle starts relative to the target (NED, m), moving with it.
    start_offset_m: tuple[float, float, float] = (0.0, 0.0, -6.0)
    imu: ImuParams = field(default_factory=quadrotor_imu_params)
    altimeter: AltimeterParams = field(default_factory=AltimeterParams)
    camera: DownCameraParams = field(default_factory=DownCameraParams)
    # On-board image processing: exposure → measurement ready for the EKF (µs).
    vision_processing_us: int = 5000
    # true: the camera renders the patch and measures it with OpenCV (`image_camera`); false:
    # the seed's pixel model plus the camera's noise figures (which the EKF assumes in both).
    camera_images: bool = False
    image_noise_grey: float = 2.0  # σ of the rendered image's per-pixel noise (0–255)
    target: TargetParams = field(default_factory=TargetParams)
    # summary.json's tracking figures count from here (the start's transient excluded).
    converged_after_s: float = 5.0
    ekf: EkfSettings = field(default_factory=EkfSettings)
    control: ControlSettings = field(default_factory=ControlSettings)

    def __post_init__(self) -> None:
        if self.airframe not in AIRFRAMES:
            raise ValueError(f"airframe must be one of {sorted(AIRFRAMES)}, "
                             f"not {self.airframe!r}")
        if self.start_offset_m[2] >= 0:
            raise ValueError("start_offset_m[2] must be < 0 (airborne, NED)")
        if self.vision_processing_us < 0:
            raise ValueError("vision_processing_us must be ≥ 0")
        if self.converged_after_s < 0:
            raise ValueError("converged_after_s must be ≥ 0")
        if not 0 <= self.image_noise_grey < 100:
            raise ValueError("image_noise_grey must be in [0, 100)")

    def params(self) -> QuadrotorParams:
        return AIRFRAMES[self.airframe]()

    def gains(self) -> SuccessiveLoopGains:
        c = self.control
        return design_gains(self.params(), math.radians(c.tilt_max_deg), c.step_xy_m,
                            c.step_z_m, c.step_yaw_rad, zeta=c.zeta)

    def ekf_params(self) -> QuadrotorEkfParams:
        e, imu, cam = self.ekf, self.imu, self.camera
        return QuadrotorEkfParams(
            n_substeps=e.n_substeps, imu_period_s=imu.period_us * 1e-6,
            gyro_noise_rad_s=math.radians(imu.gyro_noise_dps),
            accel_noise_m_s2=imu.accel_noise_m_s2, q_position=e.q_position,
            q_velocity=e.q_velocity, q_attitude=e.q_attitude, q_heading=e.q_heading,
            altimeter_noise_m=self.altimeter.noise_m, pixel_noise_px=cam.pixel_noise_px,
            heading_noise_rad=cam.heading_noise_rad, f_px=cam.f_px,
            gravity_m_s2=self.params().gravity_m_s2, rotating_frame=e.rotating_frame)
