"""The session configuration: the vehicle's tree plus the ground station's sections.

`configs/paper.toml` reproduces seed 000 (Table I gains, Table II saturations, the setpoint
(0, 1.40, 0.60) m, 50 Hz IMU, 55 ms frames). The same defaults are embedded here, so a session
runs with no file at all; a file or `--set section.key=value` overrides only what it names.
Each section's dataclass lives with the side that owns it: the vehicle's whole tree is
`firmware_sim.vehicle_config.VehicleConfig`, the ground station adds `[vision]` and
`[uplink]` (`groundstation/config.py`); this module only joins them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_sim.vehicle_config import (
    ALTITUDE_MODES,
    POSITION_SOURCES,
    ScenarioParams,
    SessionParams,
    VehicleConfig,
    load_vehicle_config,
)
from groundstation.config import UplinkParams, VisionParams

__all__ = ["ALTITUDE_MODES", "POSITION_SOURCES", "ScenarioParams", "SessionConfig",
           "SessionParams", "load_config"]


@dataclass(frozen=True)
class SessionConfig(VehicleConfig):
    """Everything a session needs: the vehicle's sections and the ground station's."""

    vision: VisionParams = field(default_factory=VisionParams)
    # The ground station's transmit queue on the modem (groundstation/uplink_scheduler.py).
    uplink: UplinkParams = field(default_factory=UplinkParams)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None,
                table: dict[str, Any] | None = None) -> SessionConfig:
    """Embedded defaults ← TOML file ← `--set` overrides; raises ConfigError naming the key.

    Overrides may use the convenience keys of `protocol/config_aliases.py`.
    """
    cfg = load_vehicle_config(path, overrides, table, cls=SessionConfig)
    assert isinstance(cfg, SessionConfig)
    return cfg
