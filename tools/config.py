"""The session configuration: one tree of frozen dataclasses, loaded from TOML.

`configs/paper.toml` reproduces seed 000 (Table I gains, Table II saturations, the setpoint
(0, 1.40, 0.60) m, 50 Hz IMU, 55 ms frames). The same defaults are embedded here, so a session
runs with no file at all; a file or `--set section.key=value` overrides only what it names.
Each section's dataclass lives with the side that owns it (vehicle: `firmware_sim`, ground
station: `groundstation`, wires: `protocol`); this module only assembles the tree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_sim.config import (
    CameraParams,
    ControlGains,
    DownlinkParams,
    FailsafeParams,
    IdealSensorParams,
    Mcu1Params,
    Mcu2Params,
)
from firmware_sim.faults import FaultParams
from firmware_sim.vehicle.airframe import PlantParams
from firmware_sim.vehicle.imu import ImuParams
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.pilot import PilotParams
from groundstation.config import UplinkParams, VisionParams
from protocol.config import ConfigError, apply_overrides, build, load_toml
from protocol.config_aliases import expand_aliases
from protocol.link import LinkConfig, default_modem
from protocol.plausibility import PlausibilityLimits

POSITION_SOURCES = ("stereo", "ideal")


@dataclass(frozen=True)
class SessionParams:
    """What to run: length, seed, integration and logging rates, where positions come from."""

    duration_s: float = 30.0
    seed: int = 7
    physics_rate_hz: float = 1000.0
    truth_rate_hz: float = 100.0
    # "stereo" = rendered stereo pairs through the ground station's vision pipeline;
    # "ideal" = truth + Gaussian noise: an IDEAL POSITION SENSOR standing in for vision.
    position_source: str = "stereo"
    settle_window_s: float = 10.0
    settle_tolerance_m: float = 0.05

    def __post_init__(self) -> None:
        if self.duration_s <= 0:
            raise ValueError("duration_s must be > 0")
        if self.seed < 0:
            raise ValueError("seed must be ≥ 0 (it seeds numpy's generators)")
        if self.physics_rate_hz <= 0:
            raise ValueError("physics_rate_hz must be > 0")
        if 1e6 % self.physics_rate_hz:
            raise ValueError("physics_rate_hz must divide 1 s into whole µs")
        if self.truth_rate_hz <= 0 or round(1e6 / self.truth_rate_hz) < 1:
            raise ValueError("truth_rate_hz must be > 0 and give a period of at least 1 µs")
        if self.position_source not in POSITION_SOURCES:
            raise ValueError(f"position_source must be one of {POSITION_SOURCES}, "
                             f"not {self.position_source!r}")
        if self.settle_window_s < 0:
            raise ValueError("settle_window_s must be ≥ 0")
        if self.settle_tolerance_m <= 0:
            raise ValueError("settle_tolerance_m must be > 0")


ALTITUDE_MODES = ("vision", "manual")


@dataclass(frozen=True)
class ScenarioParams:
    """The hover experiment of section VII: setpoint, the airborne start offset, and who flies
    the altitude — law (69) on the vision altitude, or (as in the paper's flight) a pilot by
    radio (`firmware_sim/vehicle/pilot.py`, `[pilot]`)."""

    setpoint_m: tuple[float, float, float] = (0.0, 1.40, 0.60)
    setpoint_yaw_deg: float = 0.0
    initial_offset_m: tuple[float, float, float] = (0.10, -0.10, -0.05)
    initial_yaw_deg: float = 5.0
    altitude: str = "vision"

    def __post_init__(self) -> None:
        if self.altitude not in ALTITUDE_MODES:
            raise ValueError(f"altitude must be one of {ALTITUDE_MODES}, not {self.altitude!r}")


def _imu_link() -> LinkConfig:
    return LinkConfig(baud=115200, bits_per_byte=10, propagation_us=100)


def _can_link() -> LinkConfig:
    return LinkConfig(baud=500_000, bits_per_byte=8, propagation_us=0)


def _video_link() -> LinkConfig:
    # USB 2.0 webcams: ~24 MB/s isochronous payload, plus a driver/capture delay.
    return LinkConfig(baud=192e6, bits_per_byte=8, propagation_us=2000)


def _modem_link() -> LinkConfig:
    return default_modem()  # protocol/link.py: the ground station needs the same defaults


@dataclass(frozen=True)
class SessionConfig:
    """Everything a session needs."""

    session: SessionParams = field(default_factory=SessionParams)
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    pilot: PilotParams = field(default_factory=PilotParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    rotors: RotorParams = field(default_factory=RotorParams)
    # The true airframe, apart from the nominal model above that the MCUs use.
    plant: PlantParams = field(default_factory=PlantParams)
    imu: ImuParams = field(default_factory=ImuParams)
    imu_link: LinkConfig = field(default_factory=_imu_link)
    can: LinkConfig = field(default_factory=_can_link)
    control: ControlGains = field(default_factory=ControlGains)
    mcu1: Mcu1Params = field(default_factory=Mcu1Params)
    mcu2: Mcu2Params = field(default_factory=Mcu2Params)
    ideal_sensor: IdealSensorParams = field(default_factory=IdealSensorParams)
    camera: CameraParams = field(default_factory=CameraParams)
    video_link: LinkConfig = field(default_factory=_video_link)
    vision: VisionParams = field(default_factory=VisionParams)
    modem: LinkConfig = field(default_factory=_modem_link)
    # The two ends' transmit queues on the modem (groundstation/uplink_scheduler.py,
    # firmware_sim/downlink_scheduler.py).
    uplink: UplinkParams = field(default_factory=UplinkParams)
    downlink: DownlinkParams = field(default_factory=DownlinkParams)
    # The vehicle's failsafes and the faults a test injects (docs/failsafes.md).
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    faults: FaultParams = field(default_factory=FaultParams)
    # What an ingress may act on (protocol/plausibility.py).
    plausibility: PlausibilityLimits = field(default_factory=PlausibilityLimits)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                table: dict[str, Any] | None = None) -> SessionConfig:
    """Embedded defaults ← TOML file ← `--set` overrides; raises ConfigError naming the key.

    Overrides may use the convenience keys of `protocol/config_aliases.py`.
    """
    data: dict[str, Any] = dict(table or {})
    if path is not None:
        data = load_toml(path)
    data = apply_overrides(data, expand_aliases(overrides or []))  # modem.latency_ms, …
    cfg = build(SessionConfig, data)
    if not isinstance(cfg, SessionConfig):  # pragma: no cover - build always returns cls
        raise ConfigError("config", "not a session configuration")
    return cfg
