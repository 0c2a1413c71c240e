"""The session configuration: one tree of frozen dataclasses, loaded from TOML.

`configs/paper.toml` reproduces seed 000 (Table I gains, Table II saturations, the setpoint
(0, 1.40, 0.60) m, 50 Hz IMU, 55 ms frames). The same defaults are embedded here, so a session
runs with no file at all; a file or `--set section.key=value` overrides only what it names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_sim.mcu1.attitude_estimator import AttitudeEstimatorParams
from firmware_sim.vehicle.imu import ImuParams
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from protocol.config import ConfigError, apply_overrides, build, load_toml
from protocol.link import LinkConfig

POSITION_SOURCES = ("ideal",)


@dataclass(frozen=True)
class SessionParams:
    """What to run: length, seed, integration and logging rates, where positions come from."""

    duration_s: float = 30.0
    seed: int = 7
    physics_rate_hz: float = 1000.0
    truth_rate_hz: float = 100.0
    # "ideal" = truth + Gaussian noise: an IDEAL POSITION SENSOR standing in for vision.
    position_source: str = "ideal"
    settle_window_s: float = 10.0
    settle_tolerance_m: float = 0.05

    def __post_init__(self) -> None:
        if self.duration_s <= 0:
            raise ValueError("duration_s must be > 0")
        if self.physics_rate_hz <= 0:
            raise ValueError("physics_rate_hz must be > 0")
        if 1e6 % self.physics_rate_hz:
            raise ValueError("physics_rate_hz must divide 1 s into whole µs")
        if self.truth_rate_hz <= 0:
            raise ValueError("truth_rate_hz must be > 0")
        if self.position_source not in POSITION_SOURCES:
            raise ValueError(f"position_source must be one of {POSITION_SOURCES}, "
                             f"not {self.position_source!r}")
        if self.settle_window_s < 0 or self.settle_tolerance_m <= 0:
            raise ValueError("settle_window_s must be ≥ 0 and settle_tolerance_m > 0")


@dataclass(frozen=True)
class ScenarioParams:
    """The hover experiment of section VII: setpoint and the airborne start offset."""

    setpoint_m: tuple[float, float, float] = (0.0, 1.40, 0.60)
    setpoint_yaw_deg: float = 0.0
    initial_offset_m: tuple[float, float, float] = (0.10, -0.10, -0.05)
    initial_yaw_deg: float = 5.0


@dataclass(frozen=True)
class ControlGains:
    """Table I gains and Table II saturations (units: s⁻¹, s⁻² and rad/s², m/s²)."""

    a1: float = 3.2
    a2: float = 1.5
    a3: float = 2.0
    a4: float = 0.3
    a5: float = 2.0
    a6: float = 0.3
    b1: float = 2.3
    b2: float = 1.2
    b3: float = 2.3
    b4: float = 1.2
    b5: float = 3.1
    b6: float = 1.8
    sigma_a: float = 150.0
    sigma_b: float = 250.0

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if v <= 0:
                raise ValueError(f"{name} must be > 0 (s² + a·s + b must be stable)")


@dataclass(frozen=True)
class Mcu1Params:
    """MCU1: its clock, its 50 Hz loop's phase after the IMU sample, its attitude filter."""

    loop_rate_hz: float = 50.0
    loop_phase_us: int = 3000
    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    remix_on_lateral: bool = True  # re-mix M1..M4 when MCU2's u_x, u_y arrive (see Mcu1)
    estimator: AttitudeEstimatorParams = field(default_factory=AttitudeEstimatorParams)

    def __post_init__(self) -> None:
        if self.loop_rate_hz <= 0:
            raise ValueError("loop_rate_hz must be > 0")
        if self.loop_phase_us < 0:
            raise ValueError("loop_phase_us must be ≥ 0")


@dataclass(frozen=True)
class Mcu2Params:
    """MCU2: its clock and its latency-aware position Kalman filter."""

    clock_offset_us: int = 0
    clock_drift_ppm: float = 0.0
    accel_noise_m_s2: float = 0.3
    measurement_noise_m: float = 0.005
    rotate_by_yaw: bool = True
    # Cancel the main thrust's horizontal part with MCU1's attitude (see Mcu2.body_forces).
    compensate_tilt: bool = True

    def __post_init__(self) -> None:
        if self.accel_noise_m_s2 <= 0 or self.measurement_noise_m <= 0:
            raise ValueError("accel_noise_m_s2 and measurement_noise_m must be > 0")


@dataclass(frozen=True)
class IdealSensorParams:
    """IDEAL POSITION SENSOR (not vision): truth + Gaussian noise every period, fixed latency."""

    period_us: int = 55_000
    phase_us: int = 0
    noise_m: float = 0.003
    latency_us: int = 40_000

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        if self.noise_m < 0 or self.latency_us < 0:
            raise ValueError("noise_m and latency_us must be ≥ 0")


def _imu_link() -> LinkConfig:
    return LinkConfig(baud=115200, bits_per_byte=10, propagation_us=100)


def _can_link() -> LinkConfig:
    return LinkConfig(baud=500_000, bits_per_byte=8, propagation_us=0)


@dataclass(frozen=True)
class SessionConfig:
    """Everything a session needs."""

    session: SessionParams = field(default_factory=SessionParams)
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    rotors: RotorParams = field(default_factory=RotorParams)
    imu: ImuParams = field(default_factory=ImuParams)
    imu_link: LinkConfig = field(default_factory=_imu_link)
    can: LinkConfig = field(default_factory=_can_link)
    control: ControlGains = field(default_factory=ControlGains)
    mcu1: Mcu1Params = field(default_factory=Mcu1Params)
    mcu2: Mcu2Params = field(default_factory=Mcu2Params)
    ideal_sensor: IdealSensorParams = field(default_factory=IdealSensorParams)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                table: dict[str, Any] | None = None) -> SessionConfig:
    """Embedded defaults ← TOML file ← `--set` overrides; raises ConfigError naming the key."""
    data: dict[str, Any] = dict(table or {})
    if path is not None:
        data = load_toml(path)
    data = apply_overrides(data, overrides or [])
    cfg = build(SessionConfig, data)
    if not isinstance(cfg, SessionConfig):  # pragma: no cover - build always returns cls
        raise ConfigError("config", "not a session configuration")
    return cfg
