"""MCU2's vision failsafe: what the lateral loop does when the position fixes stop.

MCU2's loop runs only when a fix arrives, so without a watchdog the lateral rotors would keep
the last command for ever. The state machine, checked by MCU2's watchdog task:

    servoing ──(no fix for stale_us)──▶ hold ──(no fix for descend_us)──▶ descend
        ▲                                 │
        └──────────(a fix arrives)────────┘

- hold: no position feedback; M5..M8 hold the learned trim and cancel the main thrust's tilt
  (`Mcu2.hold`, re-applied at every check with MCU1's attitude); MCU1 keeps
  holding attitude on its IMU and, its altitude (MCU2's, from vision) gone stale, hover thrust.
- descend: MCU2 asks MCU1 to land (CAN); latched — a fix arriving then brings lateral
  servoing back (`resumed_landing`), but the landing continues.
Times are MCU2-local integer µs. The first check starts the clock, so a session whose fixes
never arrive still fails safe.
"""

from __future__ import annotations

SERVOING = "servoing"
HOLD = "hold"
DESCEND = "descend"


class VisionFailsafe:
    """Staleness state machine over the arrival times of the fixes MCU2 used."""

    def __init__(self, stale_us: int, descend_us: int, enabled: bool = True) -> None:
        self.stale_us = stale_us
        self.descend_us = descend_us
        self.enabled = enabled
        self.state = SERVOING
        self.last_fix_us: int | None = None
        self.lateral_servo = True  # False while hold, or while descend without fixes

    def on_fix(self, now_us: int) -> str | None:
        """A fix was used at `now_us`; returns "recovered" / "resumed_landing" on a change."""
        self.last_fix_us = now_us
        if self.lateral_servo:
            return None
        self.lateral_servo = True
        if self.state == HOLD:
            self.state = SERVOING
            return "recovered"
        return "resumed_landing"

    def check(self, now_us: int) -> str | None:
        """Watchdog: returns "stale" or "descend" when the state advances, else None."""
        if not self.enabled:
            return None
        if self.last_fix_us is None:
            self.last_fix_us = now_us  # start of supervision
            return None
        age = now_us - self.last_fix_us
        if self.state == SERVOING and age >= self.stale_us:
            self.state = HOLD
            self.lateral_servo = False
            return "stale"
        if self.state == HOLD and age >= self.descend_us:
            self.state = DESCEND
            return "descend"
        if self.state == DESCEND and self.lateral_servo and age >= self.stale_us:
            self.lateral_servo = False
            return "stale"
        return None

    def age_s(self, now_us: int) -> float | None:
        """Seconds since the last fix (None before any)."""
        return None if self.last_fix_us is None else (now_us - self.last_fix_us) * 1e-6
