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
class AltitudeEstimate:
    """MCU2's filtered altitude and vertical speed (paper z up), sent to MCU1's law (69)."""

    t_us: int
    z_m: float
    vz_m_s: float


@dataclass(frozen=True, slots=True)
class FailsafeCommand:
    """One MCU telling the other what a failsafe needs: MCU2 → MCU1 "land" (vision lost too
    long), MCU1 → MCU2 "disarm" (on the ground after a landing)."""

    t_us: int
    action: str  # "land" | "disarm"
