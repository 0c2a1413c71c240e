"""MCU1's blind vertical control: hold or sink at a set rate when no altitude is fresh.

MCU1's altitude comes from MCU2 (vision, over CAN). Without it — the fixes stopped (vision
failsafe), or while landing near the ground the target leaves the cameras' view — MCU1
estimates its vertical speed by integrating the accelerometer (the vertical part of the
specific force, minus g), starting from MCU2's last ż, and flies the thrust that holds a sink
rate: u = m (g + k_v (−rate − ż̂)); rate = 0 holds the altitude (as a vertical speed, so the
height drifts slowly), rate > 0 is the controlled descent. The accelerometer's bias and scale
error (≈ 0.02 m/s², i.e. 8 cm of height lost in 4 s) are learnt while the altitude is fresh
(`learn`: the mean vertical acceleration of a hover is zero, so a slow average of the
measured one is its error), leaving a drift of a few cm over a hold. Without a valid IMU the
caller falls back to a fixed fraction of the weight.
"""

from __future__ import annotations

from protocol.frames import euler_zyx_to_R


class BlindDescent:
    """Vertical-speed estimate from the accelerometer and the thrust that sinks at a rate."""

    def __init__(self, mass_kg: float, g: float, gain_s_inv: float = 3.0,
                 thrust_limits: tuple[float, float] = (0.5, 1.3)) -> None:
        self.mass = mass_kg
        self.g = g
        self.k = gain_s_inv
        self.lo, self.hi = thrust_limits
        self.vz: float | None = None  # None = not running
        self._last_t_us: int | None = None
        self.bias_m_s2 = 0.0  # learnt vertical-acceleration error of the accelerometer
        self.bias_tau_s = 3.0
        self._learn_t_us: int | None = None

    def _vertical_accel(self, euler: tuple[float, float, float],
                        a: tuple[float, float, float]) -> float:
        R = euler_zyx_to_R(*euler)
        return R[2, 0] * a[0] + R[2, 1] * a[1] + R[2, 2] * a[2] - self.g

    def learn(self, now_us: int, euler: tuple[float, float, float],
              accel_body_m_s2: tuple[float, float, float]) -> None:
        """With a fresh altitude (flying on it): average the measured vertical acceleration
        into the accelerometer's error (first-order, `bias_tau_s`)."""
        az = self._vertical_accel(euler, accel_body_m_s2)
        if self._learn_t_us is None:
            self.bias_m_s2 = az
        else:
            w = min(1.0, (now_us - self._learn_t_us) * 1e-6 / self.bias_tau_s)
            self.bias_m_s2 += w * (az - self.bias_m_s2)
        self._learn_t_us = now_us

    def start(self, now_us: int, vz0_m_s: float) -> None:
        """Begin integrating at `now_us` from the last known vertical speed."""
        self.vz = vz0_m_s
        self._last_t_us = now_us

    def stop(self) -> None:
        self.vz = None
        self._last_t_us = None

    @property
    def running(self) -> bool:
        return self.vz is not None

    def update(self, now_us: int, euler: tuple[float, float, float],
               accel_body_m_s2: tuple[float, float, float], sink_rate_m_s: float,
               trim_m_s2: float = 0.0) -> float:
        """Fold one accelerometer sample in; return the vertical thrust u [N] that sinks at
        `sink_rate_m_s` (0 = hold). `trim_m_s2`: the altitude loop's learnt trim (the hover
        thrust the nominal mass gets wrong, control/trim.py) — without it a 2 % mass error
        holds a climb of (g/k_v)·2 % ≈ 7 cm/s."""
        assert self.vz is not None and self._last_t_us is not None
        dt = (now_us - self._last_t_us) * 1e-6
        self._last_t_us = now_us
        self.vz += (self._vertical_accel(euler, accel_body_m_s2) - self.bias_m_s2) * dt
        u = self.mass * (self.g + trim_m_s2 + self.k * (-sink_rate_m_s - self.vz))
        w = self.mass * self.g
        return min(max(u, self.lo * w), self.hi * w)
