"""Scheduled fault injection (the `[faults]` section): what goes wrong, and when.

Deterministic windows of session time, [t0_s, t1_s) each, so a failsafe test knows the cause's
onset exactly and a SimClock run repeats bit for bit. Nothing is injected by default.

- `camera_blackout_s`: the cameras see black (lens covered): frames still cross the video
  link, the ground station locates nothing, no VISION_POSITION_ESTIMATE goes up; with the
  ideal position sensor, no fix is produced.
- `imu_dropout_s`: the IMU sends nothing (a loose connector).
- `imu_implausible_s`: the IMU reports a spin of `imu_fault_gyro_dps` on its x axis (a
  failed gyro; the IMU's `gyro_range_dps` must exceed it for the frame to carry it).

Modem outages are a property of the link model: `modem.outages_s` (protocol/link.py).
"""

from __future__ import annotations

from dataclasses import dataclass

Windows = tuple[tuple[float, float], ...]


def check_windows(name: str, windows: Windows) -> None:
    """ValueError naming `name` unless every window is [t0, t1) with 0 ≤ t0 < t1."""
    for t0, t1 in windows:
        if not 0.0 <= t0 < t1:
            raise ValueError(f"{name} windows must be [t0_s, t1_s] with 0 ≤ t0 < t1, "
                             f"not [{t0}, {t1}]")


def windows_us(windows: Windows) -> tuple[tuple[int, int], ...]:
    """Windows in s → integer µs."""
    return tuple((int(round(t0 * 1e6)), int(round(t1 * 1e6))) for t0, t1 in windows)


def in_windows(t_us: int, windows: tuple[tuple[int, int], ...]) -> bool:
    """True if `t_us` lies in one of the [t0, t1) µs windows."""
    for t0, t1 in windows:
        if t0 <= t_us < t1:
            return True
    return False


@dataclass(frozen=True)
class FaultParams:
    """Injected faults, as windows of session time in s (see the module docstring)."""

    camera_blackout_s: Windows = ()
    imu_dropout_s: Windows = ()
    imu_implausible_s: Windows = ()
    imu_fault_gyro_dps: float = 3000.0

    def __post_init__(self) -> None:
        for name in ("camera_blackout_s", "imu_dropout_s", "imu_implausible_s"):
            check_windows(name, getattr(self, name))
