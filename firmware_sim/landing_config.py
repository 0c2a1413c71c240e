"""Typed configuration of seed 003's closed-loop landing (`configs/landing.toml`).

Every section and key is checked: an unknown one, a wrong type or an invalid value raises
`LandingConfigError` naming `[section] key` (the CLI exits with status 2, nothing started).
Units SI; angles in radians unless the key says otherwise.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any


class LandingConfigError(ValueError):
    """A bad key or value in the landing configuration."""


@dataclass(frozen=True)
class SessionSection:
    duration_s: float = 30.0
    seed: int = 1
    physics_rate_hz: float = 1000.0


@dataclass(frozen=True)
class VehicleSection:
    kind: str = "landing"
    airframe: str = "hummingbird"  # seed 002's quadrotor (firmware_sim.vehicle.quadrotor_params)


@dataclass(frozen=True)
class LandingSection:
    # the start relative to the desired pose (d0 above the pad), pad frame (x front, y right,
    # z down): seed 003 §6.2's "(2, 1, 5) m away", read as 5 m *above* (docs: deviation 8)
    start_offset_m: tuple[float, float, float] = (2.0, 1.0, -5.0)
    start_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.4)  # (φ, θ, ψ)
    reference_height_m: float = 1.0  # d0: the desired pose, where the reference image is taken
    # how the vehicle turns a fix into its position: "ahrs" (the pad's body-frame vector of
    # LANDING_TARGET turned by its own attitude) or "vision" (the homography's pose as is)
    fix_attitude: str = "ahrs"


@dataclass(frozen=True)
class NoiseSection:
    correspondence_px: float = 0.0  # σ on every current corner (§6.2)
    image_velocity_px_s: float = 0.0  # σ on every image velocity (§6.2)
    attitude_rad: float = 0.0035  # σ of the AHRS's white error per angle (0.2°)
    imu: str = "quadrotor"  # seed 002's IMU noise and biases ("quadrotor") or "ideal"


@dataclass(frozen=True)
class PadCameraSection:
    rate_hz: float = 30.0
    phase_us: int = 0
    width: int = 640
    height: int = 480
    hfov_deg: float = 60.0
    # "forward": image x along body x (the long side forward, so the seed's start sees the
    # pad); "seed002": image x to the body's right, as seed 002's downward camera
    mount: str = "forward"
    sensor_noise_grey: float = 2.0


@dataclass(frozen=True)
class LinkSection:
    baud: float = 0.0
    bits_per_byte: float = 10.0
    propagation_us: int = 0
    tx_buffer_bytes: int = 0


@dataclass(frozen=True)
class GroundStationSection:
    processing_us: int = 20_000  # pad detection + estimates per frame (bench_pad_vision)


@dataclass(frozen=True)
class ControllerSection:
    rate_hz: float = 100.0
    outer_poles: tuple[float, float] = (-2.0, -0.45)
    attitude_poles_real: tuple[float, ...] = (-10.0, -7.0)  # −10 and −7 ± 7.1414i
    attitude_poles_imag: float = 7.1414
    thrust_pole: float = -5.0
    feedforward: bool = True


@dataclass(frozen=True)
class DescentSection:
    hover_height_m: float = 1.0
    t_approach_s: float = 10.0
    t_hold_s: float = 2.0
    t_descent_s: float = 6.0
    touchdown_speed_m_s: float = 0.2


@dataclass(frozen=True)
class LandingConfig:
    session: SessionSection = field(default_factory=SessionSection)
    vehicle: VehicleSection = field(default_factory=VehicleSection)
    landing: LandingSection = field(default_factory=LandingSection)
    noise: NoiseSection = field(default_factory=NoiseSection)
    pad_camera: PadCameraSection = field(default_factory=PadCameraSection)
    video_link: LinkSection = field(default_factory=lambda: LinkSection(
        baud=192e6, bits_per_byte=8.0, propagation_us=2000))
    groundstation: GroundStationSection = field(default_factory=GroundStationSection)
    modem: LinkSection = field(default_factory=lambda: LinkSection(
        baud=57600.0, bits_per_byte=10.0, propagation_us=5000, tx_buffer_bytes=4096))
    controller: ControllerSection = field(default_factory=ControllerSection)
    descent: DescentSection = field(default_factory=DescentSection)

    def with_noise(self, px: float, seed: int | None = None) -> LandingConfig:
        """The same landing with σ px on the correspondences and σ px/s on the image
        velocities (the seed's study), and optionally another seed."""
        cfg = replace(self, noise=replace(self.noise, correspondence_px=float(px),
                                          image_velocity_px_s=float(px)))
        return cfg if seed is None else replace(cfg, session=replace(cfg.session,
                                                                     seed=int(seed)))


def _coerce(section: str, key: str, value: Any, default: Any) -> Any:
    where = f"[{section}] {key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise LandingConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise LandingConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise LandingConfigError(f"{where} must be a finite number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise LandingConfigError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list) or (len(default) and len(value) != len(default)
                                           and key != "attitude_poles_real"):
            raise LandingConfigError(f"{where} must be a list of {len(default)} numbers, "
                                     f"got {value!r}")
        return tuple(_coerce(section, key, v, 0.0) for v in value)
    raise LandingConfigError(f"{where}: unsupported type")  # pragma: no cover


def _check(cfg: LandingConfig) -> None:
    def bad(where: str, why: str) -> None:
        raise LandingConfigError(f"{where} {why}")

    s = cfg.session
    if s.duration_s <= 0:
        bad("[session] duration_s", "must be > 0")
    if s.physics_rate_hz <= 0 or 1e6 % s.physics_rate_hz:
        bad("[session] physics_rate_hz", "must divide 1 s into whole µs")
    if cfg.vehicle.kind != "landing":
        bad("[vehicle] kind", f"must be \"landing\" here, got {cfg.vehicle.kind!r}")
    if cfg.vehicle.airframe != "hummingbird":
        bad("[vehicle] airframe", "must be \"hummingbird\" (seed 002's quadrotor)")
    if cfg.landing.reference_height_m <= 0:
        bad("[landing] reference_height_m", "must be > 0")
    if cfg.landing.fix_attitude not in ("ahrs", "vision"):
        bad("[landing] fix_attitude", "must be \"ahrs\" or \"vision\"")
    if cfg.landing.start_offset_m[2] - cfg.landing.reference_height_m >= 0:
        bad("[landing] start_offset_m", "puts the start below the ground (z is down)")
    n = cfg.noise
    for k in ("correspondence_px", "image_velocity_px_s", "attitude_rad"):
        if getattr(n, k) < 0:
            bad(f"[noise] {k}", "must be ≥ 0")
    if n.imu not in ("quadrotor", "ideal"):
        bad("[noise] imu", "must be \"quadrotor\" or \"ideal\"")
    c = cfg.pad_camera
    if c.rate_hz <= 0:
        bad("[pad_camera] rate_hz", "must be > 0")
    if c.mount not in ("forward", "seed002"):
        bad("[pad_camera] mount", "must be \"forward\" or \"seed002\"")
    if not 0 < c.hfov_deg < 180:
        bad("[pad_camera] hfov_deg", "must be in (0, 180)")
    if c.width <= 0 or c.height <= 0 or c.sensor_noise_grey < 0:
        bad("[pad_camera] width/height/sensor_noise_grey", "must be > 0 (noise ≥ 0)")
    for name in ("video_link", "modem"):
        lk = getattr(cfg, name)
        if lk.baud < 0 or lk.propagation_us < 0 or lk.bits_per_byte <= 0 \
                or lk.tx_buffer_bytes < 0:
            bad(f"[{name}]", "baud, propagation_us, tx_buffer_bytes must be ≥ 0, "
                "bits_per_byte > 0")
    if cfg.groundstation.processing_us < 0:
        bad("[groundstation] processing_us", "must be ≥ 0")
    k = cfg.controller
    if k.rate_hz <= 0:
        bad("[controller] rate_hz", "must be > 0")
    if len(k.attitude_poles_real) != 2:
        bad("[controller] attitude_poles_real", "must be [real pole, real part of the pair]")
    d = cfg.descent
    for key in ("hover_height_m", "t_approach_s", "t_descent_s"):
        if getattr(d, key) <= 0:
            bad(f"[descent] {key}", "must be > 0")
    if d.t_hold_s < 0 or d.touchdown_speed_m_s < 0:
        bad("[descent] t_hold_s/touchdown_speed_m_s", "must be ≥ 0")


def landing_config_from_dict(data: dict[str, Any]) -> LandingConfig:
    """A LandingConfig from parsed TOML (defaults for what is absent), checked."""
    base = LandingConfig()
    known = {f.name: f for f in fields(LandingConfig)}
    sections = {}
    for name, table in data.items():
        if name not in known:
            raise LandingConfigError(f"[{name}]: unknown section (known: {', '.join(known)})")
        if not isinstance(table, dict):
            raise LandingConfigError(f"[{name}] must be a table")
        default = getattr(base, name)
        keys = {f.name for f in fields(default)}
        values = {}
        for key, value in table.items():
            if key not in keys:
                raise LandingConfigError(f"[{name}] {key}: unknown key (known: "
                                         f"{', '.join(sorted(keys))})")
            values[key] = _coerce(name, key, value, getattr(default, key))
        sections[name] = replace(default, **values)
    cfg = replace(base, **sections)
    try:
        _check(cfg)
    except LandingConfigError:
        raise
    except ValueError as exc:  # pragma: no cover - a dataclass's own check
        raise LandingConfigError(str(exc)) from exc
    return cfg


def load_landing_config(path: str | Path) -> LandingConfig:
    """Read and check a landing TOML file (LandingConfigError naming the key)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise LandingConfigError(f"--config {p}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise LandingConfigError(f"--config {p}: not valid TOML ({exc})") from None
    return landing_config_from_dict(data)
