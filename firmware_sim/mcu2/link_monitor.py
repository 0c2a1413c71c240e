"""The radio's modem-link monitor: has the ground station gone quiet, and is it back?

MCU2's radio counts every uplink message it accepts. Nothing for `lost_us` → "modem_lost";
the next accepted message → "modem_restored". The ground station sends a HEARTBEAT about
every second and a VISION_POSITION_ESTIMATE per located frame, so `lost_us` should exceed
the heartbeat period (a station that sees no target is still a live link). Supervision starts
with the first message: a session with no ground station at all (ideal sensor) never "loses"
it. What the aircraft does about a silent modem is the vision failsafe's business when the
fixes ride the modem; this monitor reports the link itself. Times are integer µs.
"""

from __future__ import annotations


class LinkMonitor:
    """Lost/restored state of the uplink from its message arrival times."""

    def __init__(self, lost_us: int, enabled: bool = True) -> None:
        self.lost_us = lost_us
        self.enabled = enabled
        self.last_rx_us: int | None = None
        self.lost = False
        self.outages = 0

    def on_message(self, now_us: int) -> float | None:
        """An accepted uplink message at `now_us`; returns the silence in s if it restores
        a lost link, else None."""
        gap = None if self.last_rx_us is None else (now_us - self.last_rx_us) * 1e-6
        self.last_rx_us = now_us
        if self.lost:
            self.lost = False
            return gap
        return None

    def check(self, now_us: int) -> float | None:
        """Watchdog: returns the silence in s when the link is declared lost, else None."""
        if not self.enabled or self.lost or self.last_rx_us is None:
            return None
        silence = now_us - self.last_rx_us
        if silence < self.lost_us:
            return None
        self.lost = True
        self.outages += 1
        return silence * 1e-6
