"""The safety pilot of seed 000's experiment: altitude flown by hand over the RC radio.

"For security reasons" the paper's team flew the altitude open loop by radio — a pilot on the
throttle stick, the vision closing only x–y. `scenario.altitude = "manual"` reproduces that:
this pilot watches the aircraft (the simulator's truth: eyes, not a sensor on the vehicle),
reacts after `reaction_delay_s` (a human operator's ≈ 0.2–0.3 s, McRuer's crossover model),
and moves the throttle like a PD with a slow hand trim; the stick travels to MCU1 over the RC
link (a 50 Hz PPM frame, `rc_latency_us`) into an input-capture channel (the Rabbit's two per
board, section IV). The pilot's gains are soft (k_p = 1 s⁻², k_d = 1.5 s⁻¹), as a human
holds a hover, so the manual altitude is looser than law (69) — which is the point of comparing
the x–y margin with and without it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class PilotParams:
    """`[pilot]`: the human on the throttle when `scenario.altitude = "manual"`."""

    reaction_delay_s: float = 0.25
    kp_s2: float = 1.0
    kd_s: float = 1.5
    trim_time_s: float = 5.0
    rate_hz: float = 50.0
    rc_latency_us: int = 22_000  # one 20 ms PPM frame + the receiver

    def __post_init__(self) -> None:
        if not 0.0 <= self.reaction_delay_s <= 2.0:
            raise ValueError("reaction_delay_s must be in [0, 2]")
        for name in ("kp_s2", "kd_s", "rate_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.trim_time_s < 0 or self.rc_latency_us < 0:
            raise ValueError("trim_time_s and rc_latency_us must be ≥ 0")


class HumanPilot:
    """What the pilot's thumb does: a delayed PD on the altitude they see, plus hand trim.

    The output is the collective thrust the stick asks for, in newtons (the RC channel is
    calibrated to it); `hover_thrust_n` is the pilot's feel for the hover throttle (the
    nominal weight — the trim learns the rest).
    """

    def __init__(self, p: PilotParams, setpoint_z_m: float, hover_thrust_n: float) -> None:
        self.p = p
        self.z_d = setpoint_z_m
        self.hover = hover_thrust_n
        self.mass = hover_thrust_n / 9.80665
        self._seen: deque[tuple[int, float, float]] = deque()
        self._reacted_to: tuple[int, float, float] | None = None
        self.trim_n = 0.0
        self._last_us: int | None = None

    def throttle(self, t_us: int, z_m: float, vz_m_s: float) -> float | None:
        """Look at the aircraft at `t_us`; the thrust the stick asks for now (None while the
        pilot has not yet reacted to anything)."""
        self._seen.append((t_us, z_m, vz_m_s))
        delay = int(round(self.p.reaction_delay_s * 1e6))
        while self._seen and self._seen[0][0] <= t_us - delay:
            self._reacted_to = self._seen.popleft()
        if self._reacted_to is None:
            return None
        _, z, vz = self._reacted_to
        e = z - self.z_d
        dt = 0.0 if self._last_us is None else (t_us - self._last_us) * 1e-6
        self._last_us = t_us
        if self.p.trim_time_s > 0:
            self.trim_n -= self.mass * self.p.kp_s2 * e * dt / self.p.trim_time_s
        return self.hover + self.trim_n - self.mass * (self.p.kp_s2 * e + self.p.kd_s * vz)
