"""Typed records the emulated computers and the plant exchange (PX4 uORB style).

Modules talk only through these, never through each other's internals. All values SI, paper
frame (see `protocol.frames`), timestamps integer µs of the *session* clock unless a field says
otherwise. MAVLink messages are produced from and parsed into these records by
`protocol.mavlink_mapping` only.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading as the MCU decodes it: body rates, specific force, magnetic field."""

    t_us: int  # sample (acquisition) time
    gyro_rad_s: tuple[float, float, float]
    accel_m_s2: tuple[float, float, float]  # specific force, body frame
    mag_gauss: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class PositionMeasurement:
    """A position fix of the aircraft in the scenario frame, stamped with its exposure time."""

    exposure_us: int
    position_m: tuple[float, float, float]
    yaw_rad: float | None = None
    source: str = "stereo"  # "stereo" (vision pipeline) or "ideal" (truth + noise)


@dataclass(frozen=True, slots=True)
class TargetSighting:
    """Where the cameras saw the target's gravity centre, relative to the aircraft, at the
    exposure — the paper's stereo measurement, before any attitude is applied.

    position_body_m: the centre in the *body* frame (paper axes: x to M1, y to M4, z up), m.
    angle_x_rad, angle_y_rad: its angular offset from the left camera's optical axis (image x
    right, y down); distance_m: from the left camera; size_x_rad, size_y_rad: the target's
    angular size — LANDING_TARGET's descriptive fields.
    """

    exposure_us: int
    position_body_m: tuple[float, float, float]
    angle_x_rad: float = 0.0
    angle_y_rad: float = 0.0
    distance_m: float = 0.0
    size_x_rad: float = 0.0
    size_y_rad: float = 0.0
    source: str = "stereo"


@dataclass(frozen=True, slots=True)
class AttitudeEstimate:
    """MCU1's attitude estimate (ψ, θ, φ) and Euler rates, at time t_us."""

    t_us: int
    euler_rad: tuple[float, float, float]  # (psi, theta, phi)
    euler_rate_rad_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class LateralCommand:
    """MCU2's lateral forces (67)–(68), body frame, N — what MCU1 needs for its −b u terms."""

    t_us: int
    u_x: float
    u_y: float


@dataclass(frozen=True, slots=True)
class VerticalCommand:
    """MCU1's commanded vertical acceleration (paper z up, m/s²), for MCU2's latency-aware
    filter (as MCU2's own commanded x–y accelerations are)."""

    t_us: int
    az_m_s2: float


@dataclass(frozen=True, slots=True)
class AltitudeEstimate:
    """MCU2's filtered altitude and vertical speed (paper z up), sent to MCU1's law (69)."""

    t_us: int
    z_m: float
    vz_m_s: float


@dataclass(frozen=True, slots=True)
class AccelerationEstimate:
    """MCU2's vision-only estimate of the inertial acceleration (scenario frame, m/s²), for
    MCU1's accelerometer compensation (the accelerometer feels a + g, not g)."""

    t_us: int
    accel_m_s2: tuple[float, float, float]
    std_m_s2: float  # σ of each component


@dataclass(frozen=True, slots=True)
class FailsafeCommand:
    """One MCU telling the other what a failsafe needs: MCU2 → MCU1 "land" (vision lost too
    long), MCU1 → MCU2 "disarm" (on the ground after a landing)."""

    t_us: int
    action: str  # "land" | "disarm"


@dataclass(frozen=True, slots=True)
class Mcu1Status:
    """What MCU1 (the autopilot) tells the radio about itself, for HEARTBEAT and SYS_STATUS:
    armed, landing, IMU working (its failsafe has not declared it failed), attitude filter
    initialised, MCU2's altitude fresh (≤ its staleness limit at `t_us`, MCU1's clock)."""

    t_us: int
    armed: bool
    landing: bool
    imu_ok: bool
    attitude_initialised: bool
    altitude_fresh: bool


@dataclass(frozen=True, slots=True)
class Mcu2Status:
    """What MCU2 tells the radio about its lateral servoing: on fresh fixes (not holding),
    and whether any fix has come yet."""

    lateral_servo: bool
    has_fix: bool
