"""Trim: slow integral action on an sPD loop — what lets the paper's laws fly a real airframe.

The paper's laws (57)–(59), (67)–(69) are saturated PD laws: against a constant disturbance
d (a mass 5 % off the model, a centre of mass 2 mm off the thrust centre, a motor that gives
5 % less than its neighbour) they settle at an offset e = d/k_p — with Table I's
b6 = 1.8 s⁻², a 5 % thrust error holds the aircraft 0.27 m low. Real autopilots carry an
integrator for exactly this (ArduPilot's I-terms and hover-throttle learning), and the paper's
pilots trimmed by hand (they flew the altitude by radio). `Trim` adds, inside the saturation,

    c = −(k_p / T_i) ∫ e dt,    |c| ≤ limit,

T_i the integral time (the loop becomes s³ + k_d s² + k_p s + k_p/T_i: stable for
T_i > 1/k_d; docs/control_reading.md), integrating only while the loop is near a steady state
— the sPD not saturated and the error changing slower than `rate_gate` — as ArduPilot learns
its hover throttle only while the climb rate is small: a trim learns the *constant* part of
the disturbance, so a transient (the approach to the setpoint) does not wind it up and turn
the paper's overdamped response into an overshoot.
"""

from __future__ import annotations


class Trim:
    """One loop's integral of the error, as a wanted acceleration (module notes)."""

    __slots__ = ("integral_time_s", "limit", "rate_gate", "integral")

    def __init__(self, integral_time_s: float, limit: float,
                 rate_gate: float = float("inf")) -> None:
        if integral_time_s < 0 or limit < 0 or not rate_gate > 0:
            raise ValueError("integral time and limit must be ≥ 0, the rate gate > 0")
        self.integral_time_s = integral_time_s  # 0: no trim
        self.limit = limit
        self.rate_gate = rate_gate
        self.integral = 0.0

    def value(self, kp: float) -> float:
        """The trim's wanted acceleration c for the loop's proportional gain `kp`."""
        if self.integral_time_s <= 0:
            return 0.0
        c = -kp * self.integral / self.integral_time_s
        return self.limit if c > self.limit else -self.limit if c < -self.limit else c

    def update(self, error: float, dt: float, kp: float, saturated: bool,
               rate: float = 0.0) -> None:
        """Integrate `error` over `dt` s unless the loop is saturated, the error's `rate` is
        beyond the gate, or the trim is at its limit in the direction the error pushes it."""
        if self.integral_time_s <= 0 or saturated or dt <= 0 or abs(rate) > self.rate_gate:
            return
        c = self.value(kp)
        pushing = -kp * error  # the sign in which this error moves c
        if (c >= self.limit and pushing > 0) or (c <= -self.limit and pushing < 0):
            return
        self.integral += error * dt

    def reset(self) -> None:
        self.integral = 0.0
