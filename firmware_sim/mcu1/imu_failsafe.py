"""MCU1's IMU failsafe: refuse implausible frames, notice when valid ones stop.

A frame that passed the serial CRC can still be nonsense — a failed gyro, a stuck ADC. One is
*implausible* if any value is non-finite, a rate exceeds `gyro_limit_dps` or a specific force
exceeds `accel_limit_g` on any axis (far beyond what this airframe can do: its attitude law
saturates at σ_a). Implausible frames are counted and never reach the attitude filter. When
`stale_releases` consecutive releases of MCU1's loop (T_imu × loop rate: 5 at 0.1 s and
50 Hz) found no new valid frame, the IMU has failed (latched: a flaky IMU is not trusted again
in this flight), and MCU1 lands on MCU2's altitude without attitude feedback. Counting
releases, not microseconds, keeps a realtime session on a loaded host from mistaking a stall
of its own process (the loop and the IMU frames it runs late together) for a dead IMU.
Times are MCU1-local integer µs.
"""

from __future__ import annotations

import math

from firmware_sim.vehicle.params import G
from protocol.records import ImuSample

DEG = math.pi / 180.0


def plausible(s: ImuSample, gyro_limit_rad_s: float, accel_limit_m_s2: float) -> bool:
    """True if every value of `s` is finite and within the plausibility limits."""
    for v in s.gyro_rad_s:
        if not abs(v) <= gyro_limit_rad_s:  # also False for NaN
            return False
    for v in s.accel_m_s2:
        if not abs(v) <= accel_limit_m_s2:
            return False
    return all(math.isfinite(v) for v in s.mag_gauss)


class ImuFailsafe:
    """Plausibility filter and staleness watchdog over the IMU frames MCU1 receives."""

    def __init__(self, stale_releases: int, gyro_limit_dps: float, accel_limit_g: float,
                 enabled: bool = True) -> None:
        self.stale_releases = max(1, stale_releases)
        self._missing = 0  # consecutive releases without a new valid frame
        self._new = False
        self.gyro_limit = gyro_limit_dps * DEG
        self.accel_limit = accel_limit_g * G
        self.enabled = enabled
        self.last_valid_us: int | None = None  # receive time of the last valid frame
        self.implausible = 0
        self.implausible_since_valid = 0
        self.failed = False

    def accept(self, now_us: int, s: ImuSample) -> bool:
        """A decoded frame arrived at `now_us`: True if it may be used."""
        if self.enabled and not plausible(s, self.gyro_limit, self.accel_limit):
            self.implausible += 1
            self.implausible_since_valid += 1
            return False
        self.last_valid_us = now_us
        self.implausible_since_valid = 0
        self._new = True
        return True

    def check(self, now_us: int) -> str | None:
        """At each loop release; once, when the IMU is declared failed: "imu_implausible"
        or "imu_stale"."""
        if not self.enabled or self.failed:
            return None
        if self.last_valid_us is None:
            self.last_valid_us = now_us  # start of supervision
        self._missing = 0 if self._new else self._missing + 1
        self._new = False
        if self._missing < self.stale_releases:
            return None
        self.failed = True
        return "imu_implausible" if self.implausible_since_valid else "imu_stale"

    def age_s(self, now_us: int) -> float | None:
        """Seconds since the last valid frame (None before any)."""
        return None if self.last_valid_us is None else (now_us - self.last_valid_us) * 1e-6
