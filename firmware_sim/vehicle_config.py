"""The vehicle's configuration: one typed tree of frozen dataclasses, owned by the vehicle.

`VehicleConfig` holds every section the aircraft is built from — what to run (`[session]`,
`[scenario]`, `[pilot]`), the airframe and its true deviations (`[vehicle]`, whose `kind`
chooses the composition, `[rotors]`, `[plant]`), the sensors and camera rig (`[imu]`,
`[ideal_sensor]`, `[camera]`, `[[cameras]]`), the computers (`[control]`, `[mcu1]`,
`[mcu2]`, `[failsafe]`, `[downlink]`), the wires (`[imu_link]`, `[can]`, `[video_link]`,
`[modem]`), what an ingress may act on (`[plausibility]`) and the host's real-time
policy (`[realtime]`), plus the faults a test injects;
the other kinds' own sections (`[quadrotor]`, seed 002; `[ozawa]`, seed 001's case).
A session's tree (`tools.config.SessionConfig`) is this one with the ground station's sections
added, so the vehicle takes either; nothing typed `Any` reaches the vehicle.

`load_vehicle_config` reads the vehicle's own sections from TOML and `--set` overrides, with
the errors of `protocol.config` (the dotted key named; unknown keys refused).
"""

from __future__ import annotations

import dataclasses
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
from firmware_sim.landing_config import LandingParams
from firmware_sim.ozawa_config import IbvsCase, check_session_table
from firmware_sim.quadrotor.config import QuadrotorConfig
from firmware_sim.vehicle.airframe import PlantParams
from firmware_sim.vehicle.camera_rig import MAX_CAMERAS, PAPER_STEREO, CameraSpec
from firmware_sim.vehicle.imu import ImuParams
from firmware_sim.vehicle.params import KIND_POSITION_SOURCES, RotorParams, VehicleParams
from firmware_sim.vehicle.pilot import PilotParams
from protocol.config import (
    GROUND_STATION_SECTIONS,
    ConfigError,
    apply_overrides,
    build,
    load_toml,
)
from protocol.config_aliases import expand_aliases
from protocol.link import LinkConfig, default_modem
from protocol.plausibility import PlausibilityLimits
from protocol.realtime_policy import RealtimeParams

POSITION_SOURCES = ("stereo", "ideal", "down_camera", "pad_camera")
ALTITUDE_MODES = ("vision", "manual")


TOPOLOGIES = ("vehicle_process", "per_computer")


@dataclass(frozen=True)
class SessionParams:
    """What to run: length, seed, integration and logging rates, where positions come from."""

    duration_s: float = 30.0
    seed: int = 7
    physics_rate_hz: float = 1000.0
    truth_rate_hz: float = 100.0
    # "stereo" = rendered stereo pairs through the ground station's vision pipeline;
    # "ideal" = truth + Gaussian noise: an IDEAL POSITION SENSOR standing in for vision.
    # "down_camera" = seed 002's quadrotor: its downward camera, processed on board.
    # "pad_camera" = seed 003's landing: the downward pad camera, the pad vision on the ground.
    position_source: str = "stereo"
    settle_window_s: float = 10.0
    settle_tolerance_m: float = 0.05
    # "vehicle_process": the vehicle's computers share one process (every mode);
    # "per_computer": the plant, MCU1, MCU2 and the ground station as four processes on real
    # wires (lockstep; issue 18, tools/per_computer.py).
    topology: str = "vehicle_process"

    def __post_init__(self) -> None:
        if self.topology not in TOPOLOGIES:
            raise ValueError(f"topology must be one of {TOPOLOGIES}, not {self.topology!r}")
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
class VehicleConfig:
    """Everything the vehicle is built from (sections: the module docstring)."""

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
    # The camera rig: its schedule and degradations, and each camera (id = index).
    camera: CameraParams = field(default_factory=CameraParams)
    cameras: tuple[CameraSpec, ...] = PAPER_STEREO
    video_link: LinkConfig = field(default_factory=_video_link)
    modem: LinkConfig = field(default_factory=_modem_link)
    # The vehicle radio's transmit queue on the modem (firmware_sim/downlink_scheduler.py).
    downlink: DownlinkParams = field(default_factory=DownlinkParams)
    # The vehicle's failsafes and the faults a test injects (docs/failsafes.md).
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    faults: FaultParams = field(default_factory=FaultParams)
    # What an ingress may act on (protocol/plausibility.py).
    plausibility: PlausibilityLimits = field(default_factory=PlausibilityLimits)
    # Seed 002's quadrotor (`vehicle.kind = "quadrotor"`): airframe, sensors, target, EKF, PID.
    quadrotor: QuadrotorConfig = field(default_factory=QuadrotorConfig)
    # Seed 001's case (`vehicle.kind = "ozawa"`; configs/ozawa/caseN.toml): poses, friction,
    # the law's gains and variants, vision, IMU (its length and seed: `[session]`'s).
    ozawa: IbvsCase = field(default_factory=IbvsCase)
    # Seed 003's landing (`vehicle.kind = "landing"`): start, noise, pad camera, controller.
    landing: LandingParams = field(default_factory=LandingParams)
    # How realtime sessions' processes are scheduled on the host (protocol/realtime_policy.py).
    realtime: RealtimeParams = field(default_factory=RealtimeParams)

    def __post_init__(self) -> None:
        sources = KIND_POSITION_SOURCES[self.vehicle.kind]
        if self.session.position_source not in sources:
            raise ValueError(f"session.position_source must be one of {sources} for "
                             f"vehicle.kind = \"{self.vehicle.kind}\", not "
                             f"{self.session.position_source!r}")
        if self.session.position_source == "down_camera" and self.camera.video == "on":
            raise ValueError("camera.video must be \"off\" with session.position_source = "
                             "\"down_camera\": that camera is processed on board, it streams "
                             "no frames")
        n = len(self.cameras)
        if n > MAX_CAMERAS:
            raise ValueError(f"cameras must be at most {MAX_CAMERAS} (one-byte ids), not {n}")
        if len({c.name for c in self.cameras}) != n:
            raise ValueError("cameras must each have a name of their own")
        if self.session.position_source == "stereo" and n != 2:
            raise ValueError(f"cameras must be a stereo pair (two) for session.position_source"
                             f" = \"stereo\", not {n}")
        if self.video_streams and n == 0:
            raise ValueError("cameras must be at least one with camera.video = \"on\"")

    @property
    def video_streams(self) -> bool:
        """Do the cameras run and their frames travel the video link?"""
        return self.session.position_source == "stereo" or self.camera.video == "on"


def load_vehicle_config(path: str | Path | None = None, overrides: list[str] | None = None,
                        table: dict[str, Any] | None = None,
                        cls: type[VehicleConfig] = VehicleConfig) -> VehicleConfig:
    """Embedded defaults ← TOML file ← `--set` overrides; raises ConfigError naming the key.

    Overrides may use the convenience keys of `protocol/config_aliases.py`. `cls`: the tree
    to build (a session's, which adds the ground station's sections, is a subclass). A
    session file's ground-station tables (`GROUND_STATION_SECTIONS`) that `cls` does not
    hold are left to the station; any other unknown table is an error.
    """
    data: dict[str, Any] = dict(table or {})
    if path is not None:
        data = load_toml(path)
    data = apply_overrides(data, expand_aliases(overrides or []))  # modem.latency_ms, …
    own = {f.name for f in dataclasses.fields(cls)}
    data = {k: v for k, v in data.items() if k in own or k not in GROUND_STATION_SECTIONS}
    check_session_table(data)  # ozawa.duration_s / ozawa.seed are [session]'s
    cfg = build(cls, data)
    if not isinstance(cfg, cls):  # pragma: no cover - build always returns cls
        raise ConfigError("config", "not a vehicle configuration")
    return cfg
