"""The ground robot that carries seed 002's target: a unicycle (§7.6), as a pure function of time.

ṁ_n = V_t cos ψ_t, ṁ_e = V_t sin ψ_t, V̇_t = u₁, ψ̇_t = u₂. A motion is a list of segments with
constant (u₁, u₂) — either the speed or the heading held constant within a segment — so that the
state at any instant is exact in closed form (straight lines, speed ramps and circular arcs):
`straight`, `circle` and `step_turn` build the three cases of the issue. The robot also tells
the quadrotor its V_t, u₁ and u₂ (the feed-forward of §7.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RobotState:
    """The robot at one instant (NED, on the ground)."""

    t_s: float
    position_ne_m: tuple[float, float]
    heading_rad: float  # ψ_t
    speed_m_s: float  # V_t
    accel_m_s2: float  # u₁ = V̇_t
    turn_rate_rad_s: float  # u₂ = ψ̇_t
    velocity_ne_m_s: tuple[float, float]
    acceleration_ne_m_s2: tuple[float, float]


@dataclass(frozen=True)
class Segment:
    """From `t_start_s` on (until the next segment): V̇_t = accel, ψ̇_t = turn_rate."""

    t_start_s: float
    accel_m_s2: float = 0.0
    turn_rate_rad_s: float = 0.0

    def __post_init__(self) -> None:
        if self.accel_m_s2 != 0.0 and self.turn_rate_rad_s != 0.0:
            raise ValueError("a segment may change the speed or the heading, not both")


class Unicycle:
    """The robot's motion from an initial pose and speed through a list of segments."""

    def __init__(self, segments: list[Segment], position_ne_m: tuple[float, float] = (0.0, 0.0),
                 heading_rad: float = 0.0, speed_m_s: float = 0.0) -> None:
        if not segments or segments[0].t_start_s != 0.0:
            raise ValueError("segments must start at t = 0")
        if any(b.t_start_s <= a.t_start_s for a, b in zip(segments, segments[1:], strict=False)):
            raise ValueError("segments must be in increasing start time")
        self.segments = list(segments)
        # The state at each segment's start, integrated once.
        n, e, psi, v = float(position_ne_m[0]), float(position_ne_m[1]), heading_rad, speed_m_s
        self._starts: list[tuple[float, float, float, float]] = []
        for i, seg in enumerate(self.segments):
            self._starts.append((n, e, psi, v))
            if i + 1 < len(self.segments):
                n, e, psi, v = _advance(n, e, psi, v, seg,
                                        self.segments[i + 1].t_start_s - seg.t_start_s)
                if v < 0:
                    raise ValueError("the speed ramp would drive the robot backwards")

    def state(self, t_s: float) -> RobotState:
        """The exact state at time `t_s` ≥ 0."""
        if t_s < 0:
            raise ValueError("t_s must be ≥ 0")
        i = len(self.segments) - 1
        while self.segments[i].t_start_s > t_s:
            i -= 1
        seg = self.segments[i]
        n0, e0, psi0, v0 = self._starts[i]
        n, e, psi, v = _advance(n0, e0, psi0, v0, seg, t_s - seg.t_start_s)
        v = max(v, 0.0)
        a, w = seg.accel_m_s2, seg.turn_rate_rad_s
        c, s = math.cos(psi), math.sin(psi)
        return RobotState(t_s, (n, e), psi, v, a, w, (v * c, v * s),
                          (a * c - v * w * s, a * s + v * w * c))


def _advance(n: float, e: float, psi: float, v: float, seg: Segment,
             tau: float) -> tuple[float, float, float, float]:
    """The unicycle's state `tau` seconds into a segment with constant (u₁, u₂)."""
    a, w = seg.accel_m_s2, seg.turn_rate_rad_s
    if w != 0.0:  # circular arc of radius v / w
        p1 = psi + w * tau
        return (n + v / w * (math.sin(p1) - math.sin(psi)),
                e - v / w * (math.cos(p1) - math.cos(psi)), p1, v)
    d = v * tau + 0.5 * a * tau * tau
    return (n + d * math.cos(psi), e + d * math.sin(psi), psi, v + a * tau)


def straight(speed_m_s: float, heading_rad: float = 0.0, ramp_s: float = 0.0,
             position_ne_m: tuple[float, float] = (0.0, 0.0)) -> Unicycle:
    """A straight line at `speed_m_s`, reached from rest over `ramp_s` (0: moving at once)."""
    if ramp_s > 0:
        return Unicycle([Segment(0.0, accel_m_s2=speed_m_s / ramp_s), Segment(ramp_s)],
                        position_ne_m, heading_rad, 0.0)
    return Unicycle([Segment(0.0)], position_ne_m, heading_rad, speed_m_s)


def circle(speed_m_s: float, radius_m: float, heading_rad: float = 0.0,
           position_ne_m: tuple[float, float] = (0.0, 0.0), clockwise: bool = True) -> Unicycle:
    """A circle of `radius_m` at `speed_m_s` from t = 0 (clockwise seen from above: ψ̇_t > 0)."""
    if radius_m <= 0:
        raise ValueError("radius_m must be > 0")
    w = speed_m_s / radius_m
    return Unicycle([Segment(0.0, turn_rate_rad_s=w if clockwise else -w)], position_ne_m,
                    heading_rad, speed_m_s)


def step_turn(speed_m_s: float, t_turn_s: float, turn_angle_rad: float,
              turn_rate_rad_s: float, heading_rad: float = 0.0,
              position_ne_m: tuple[float, float] = (0.0, 0.0)) -> Unicycle:
    """Straight, then at `t_turn_s` a turn by `turn_angle_rad` at |`turn_rate_rad_s`|, then
    straight again."""
    if turn_rate_rad_s <= 0 or t_turn_s <= 0:
        raise ValueError("turn_rate_rad_s and t_turn_s must be > 0")
    w = math.copysign(turn_rate_rad_s, turn_angle_rad)
    t_end = t_turn_s + abs(turn_angle_rad) / turn_rate_rad_s
    return Unicycle([Segment(0.0), Segment(t_turn_s, turn_rate_rad_s=w), Segment(t_end)],
                    position_ne_m, heading_rad, speed_m_s)
