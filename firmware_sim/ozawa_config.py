"""Seed 001's case configuration: one run of Ozawa & Chaumette's simulation (§6, Table 2) as data.

`configs/ozawa/caseN.toml` → `IbvsCase` (schema in configs/ozawa/README.md). Each file is a
session config (`sitl run --config`): `[vehicle] kind = "ozawa"`, the run's length and seed in
`[session]` (`duration_s`, `seed`: the session's, so `--duration`/`--seed` act on the case), and
the case in `[ozawa]` (`VehicleConfig.ozawa`): its name, the start and goal poses, the plant's
friction, the law's gains and variants, the vision (period, noise, camera, landmarks), the IMU
and the timing. Every key maps to one field of a frozen
dataclass here, built by `protocol.config.build`: an unknown key or a bad value is refused
with an error naming the dotted key (`plant.d1`, `vision.period_us`). The vehicle that flies a
case is `firmware_sim.ozawa.OzawaQuadrotor`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from firmware_sim.control.ibvs_controller import IbvsLawOptions
from firmware_sim.control.ibvs_spring import SpringIbvsGains
from firmware_sim.vehicle.landmarks import DEFAULT_LANDMARKS_W, DownwardCameraSpec
from protocol.config import build, load_toml

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Pose:
    """A level pose in the paper's world frame (z up): position (m) and yaw θ3 (rad)."""

    position_m: Vec3 = (0.0, 0.0, 0.5)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.position_m) != 3 or not self.position_m[2] > 0:
            raise ValueError("position_m must be (x, y, z) with z > 0 (above the landmarks)")


@dataclass(frozen=True)
class PlantSpec:
    """The friction of seed 001: quadratic (66), Table 2's (d1, d2), and the first-power part of
    §2, (c1, c2) (remedy (a)); `actuators`: "ideal" (the wrench exactly) or "motors"."""

    d1: float = 100.0  # kg/m
    d2: float = 0.5  # kg·m²/rad²
    c1: float = 0.0  # N·s/m
    c2: float = 0.0  # N·m·s/rad
    k1_n: float = 9.0  # one rotor's thrust at δ = 1 (only with actuators = "motors")
    actuators: Literal["ideal", "motors"] = "ideal"

    def __post_init__(self) -> None:
        for name in ("d1", "d2", "c1", "c2"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")
        if self.actuators not in ("ideal", "motors"):
            raise ValueError("actuators must be 'ideal' or 'motors'")


@dataclass(frozen=True)
class VisionSpec:
    """The camera frames: period (µs), Gaussian pixel noise σ (px), the camera and landmarks.

    `source`: "projected" (the default) — the landmarks' exact projections plus the pixel
    noise; "rendered" — discs of `landmark_radius_m` drawn into the camera's image (their
    centres displaced by the pixel noise, `image_noise` grey levels of sensor noise) and found
    again by blob detection (`firmware_sim.vehicle.landmark_render`). `clip_to_image = false`
    keeps every landmark in front of the camera wherever it projects: the unbounded image plane
    of a simulation that projects points (the paper gives no image size; docs/seed001_ibvs.md
    §7 says which cases need it); a rendered image is bounded, so it needs `true`.
    """

    period_us: int = 33_000
    noise_px: float = 0.0
    clip_to_image: bool = True
    source: Literal["projected", "rendered"] = "projected"
    landmark_radius_m: float = 0.03
    image_noise: float = 0.0
    camera: DownwardCameraSpec = field(default_factory=DownwardCameraSpec)
    landmarks_m: tuple[tuple[float, float, float], ...] = DEFAULT_LANDMARKS_W

    def __post_init__(self) -> None:
        if self.period_us <= 0:
            raise ValueError("period_us must be > 0")
        if self.noise_px < 0:
            raise ValueError("noise_px must be ≥ 0")
        if self.source not in ("projected", "rendered"):
            raise ValueError("source must be 'projected' or 'rendered'")
        if not self.landmark_radius_m > 0:
            raise ValueError("landmark_radius_m must be > 0")
        if self.image_noise < 0:
            raise ValueError("image_noise must be ≥ 0")
        if self.source == "rendered" and not self.clip_to_image:
            raise ValueError("clip_to_image must be true with source = 'rendered' (an image "
                             "holds only what falls on the sensor)")


@dataclass(frozen=True)
class ImuSpec:
    """ʳy and ʳω for the law: "true", or "noisy" (imu.py's model with seed 002's MEMS numbers at
    the control rate, ʳy from the complementary filter with `filter_tau_s`)."""

    model: Literal["true", "noisy"] = "true"
    filter_tau_s: float = 1.0

    def __post_init__(self) -> None:
        if self.model not in ("true", "noisy"):
            raise ValueError("model must be 'true' or 'noisy'")
        if not self.filter_tau_s > 0:
            raise ValueError("filter_tau_s must be > 0")


@dataclass(frozen=True)
class IbvsCase:
    """One run: start and goal, plant, law (gains and variant), vision, IMU, timing, seed."""

    name: str = "case"
    start: Pose = field(default_factory=lambda: Pose((0.5, 0.5, 5.5), 0.2 * math.pi))
    goal: Pose = field(default_factory=Pose)
    duration_s: float = 30.0
    seed: int = 1
    control_period_us: int = 1000
    physics_dt_us: int = 250
    plant: PlantSpec = field(default_factory=PlantSpec)
    gains: SpringIbvsGains = field(default_factory=SpringIbvsGains)
    law: IbvsLawOptions = field(default_factory=IbvsLawOptions)
    vision: VisionSpec = field(default_factory=VisionSpec)
    imu: ImuSpec = field(default_factory=ImuSpec)

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError("duration_s must be > 0")
        if self.control_period_us <= 0:
            raise ValueError("control_period_us must be > 0")
        if self.physics_dt_us <= 0 or self.control_period_us % self.physics_dt_us:
            raise ValueError("physics_dt_us must divide control_period_us")
        if self.vision.period_us % self.control_period_us:
            raise ValueError("vision.period_us must be a multiple of control_period_us")


# -- the cases as data -------------------------------------------------------------------------
def case_from_table(table: dict[str, Any], name: str = "case") -> IbvsCase:
    """An `IbvsCase` from a TOML table (schema: configs/ozawa/README.md); bad keys are named."""
    table = dict(table)
    table.setdefault("name", name)
    return build(IbvsCase, table)


#: The keys of a case a session file holds in `[session]`, not in `[ozawa]`.
SESSION_KEYS = ("duration_s", "seed")


def check_session_table(data: dict[str, Any]) -> None:
    """Refuse `ozawa.duration_s` / `ozawa.seed` in a session's tree: they are `[session]`'s."""
    from protocol.config import ConfigError

    for k in SESSION_KEYS:
        if isinstance(data.get("ozawa"), dict) and k in data["ozawa"]:
            raise ConfigError(f"ozawa.{k}", f"a session's is session.{k}")


def case_from_session_table(table: dict[str, Any], name: str = "case") -> IbvsCase:
    """The case of a session config's tree: `[ozawa]` with `[session]`'s duration and seed."""
    check_session_table(table)
    session = table.get("session", {})
    return case_from_table({**table.get("ozawa", {}),
                            **{k: session[k] for k in SESSION_KEYS if k in session}}, name)


def session_case(case: IbvsCase, duration_s: float, seed: int) -> IbvsCase:
    """The case a session flies: its `[ozawa]` section at the session's length and seed."""
    return replace(case, duration_s=float(duration_s), seed=int(seed))


def load_case(path: str | Path, **overrides: Any) -> IbvsCase:
    """Read configs/ozawa/caseN.toml (a session config, module docstring); keyword
    overrides replace top-level fields after."""
    p = Path(path)
    case = case_from_session_table(load_toml(p), p.stem)
    return replace(case, **overrides) if overrides else case
