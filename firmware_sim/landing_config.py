"""Typed configuration of seed 003's closed-loop landing (`configs/landing.toml`).

`configs/landing.toml` is a session file (`[vehicle] kind = "landing"`): the landing's own
sections are rooted at `[landing]` (`LandingParams`, a typed field of `VehicleConfig`:
`[landing.noise]`, `[landing.pad_camera]`, `[landing.groundstation]`, `[landing.controller]`,
`[landing.descent]`), its wires are the session's `[video_link]` and `[modem]`. The harness's
flat view of it is `LandingConfig` (`landing_config_of`). Every key is checked: an unknown one,
a wrong type or an invalid value raises naming the dotted key (`LandingConfigError` from the
loaders here, `ConfigError` from the session's; the CLIs exit with status 2, nothing started).
Units SI; angles in radians unless the key says otherwise.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from protocol.config import ConfigError

if TYPE_CHECKING:
    from firmware_sim.vehicle_config import VehicleConfig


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


@dataclass(frozen=True)
class LandingParams:
    """The `[landing]` section of a session file: start, reference, how a fix is used, and the
    sub-tables of the noise, pad camera, ground station's vision cost, controller, descent."""

    start_offset_m: tuple[float, float, float] = (2.0, 1.0, -5.0)
    start_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.4)
    reference_height_m: float = 1.0
    fix_attitude: str = "ahrs"
    airframe: str = "hummingbird"
    noise: NoiseSection = field(default_factory=NoiseSection)
    pad_camera: PadCameraSection = field(default_factory=PadCameraSection)
    groundstation: GroundStationSection = field(default_factory=GroundStationSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    descent: DescentSection = field(default_factory=DescentSection)

    def __post_init__(self) -> None:
        try:
            _check(_flat(self, SessionSection(), LinkSection(), LinkSection()))
        except LandingConfigError as exc:  # "[noise] key why" → landing.noise.key
            text = str(exc)
            section, _, rest = text[1:].partition("] ")
            key, _, why = rest.partition(" ")
            where = "landing" if section == "landing" else f"landing.{section}"
            raise ConfigError(f"{where}.{key}".replace("/", ","), why) from None


def _flat(L: LandingParams, session: SessionSection, video: LinkSection,
          modem: LinkSection) -> LandingConfig:
    return LandingConfig(
        session=session, vehicle=VehicleSection("landing", L.airframe),
        landing=LandingSection(L.start_offset_m, L.start_euler_rad, L.reference_height_m,
                               L.fix_attitude),
        noise=L.noise, pad_camera=L.pad_camera, video_link=video,
        groundstation=L.groundstation, modem=modem, controller=L.controller, descent=L.descent)


def _link_section(lk: Any) -> LinkSection:
    return LinkSection(baud=float(lk.baud), bits_per_byte=float(lk.bits_per_byte),
                       propagation_us=int(lk.propagation_us),
                       tx_buffer_bytes=int(lk.tx_buffer_bytes))


def landing_config_of(cfg: VehicleConfig) -> LandingConfig:
    """The harness's flat view of a session config of `[vehicle] kind = "landing"` (the
    links' modelled figures beyond baud, byte size, propagation and buffer — jitter, loss —
    are the session's alone: `LandingVehicle` takes the session's link model itself)."""
    s = cfg.session
    return _flat(cfg.landing, SessionSection(s.duration_s, s.seed, s.physics_rate_hz),
                 _link_section(cfg.video_link), _link_section(cfg.modem))


#: What a landing file need not say: the kind, its one position source, the seed's default.
LANDING_DEFAULTS = {"vehicle": {"kind": "landing"},
                    "session": {"position_source": "pad_camera", "seed": 1}}


def landing_config_from_dict(data: dict[str, Any]) -> LandingConfig:
    """A LandingConfig from a parsed session file of the landing (defaults for what is
    absent; `LANDING_DEFAULTS`), checked (LandingConfigError naming the dotted key)."""
    from firmware_sim.vehicle_config import load_vehicle_config

    table = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for section, keys in LANDING_DEFAULTS.items():
        if not isinstance(table.setdefault(section, {}), dict):
            raise LandingConfigError(f"[{section}] must be a table")
        for k, v in keys.items():
            table[section].setdefault(k, v)
    try:
        cfg = load_vehicle_config(table=table)
    except ConfigError as exc:
        raise LandingConfigError(str(exc)) from None
    if cfg.vehicle.kind != "landing":
        raise LandingConfigError(f"config key 'vehicle.kind': must be \"landing\" here, "
                                 f"not {cfg.vehicle.kind!r}")
    return landing_config_of(cfg)


def load_landing_config(path: str | Path) -> LandingConfig:
    """Read and check a landing session file (LandingConfigError naming the key)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise LandingConfigError(f"--config {p}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise LandingConfigError(f"--config {p}: not valid TOML ({exc})") from None
    return landing_config_from_dict(data)
