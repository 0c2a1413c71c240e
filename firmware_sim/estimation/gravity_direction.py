"""The body-frame gravity direction ʳy from a gyro and an accelerometer (seed 001, (43)).

Ozawa & Chaumette's law needs only ʳy, "which only requires the acceleration and gyro sensors to
predict" (§1). An accelerometer alone is not a gravity sensor in flight (it reads the specific
force: thrust and drag, docs/attitude_estimation.md), so ʳy is *predicted* with the gyro —
a world-fixed direction seen from the body moves as ʳẏ = ʳy × ʳω — and pulled slowly toward the
accelerometer's direction, −f/|f|, which is exact whenever the vehicle does not accelerate
(hover, or steady drag-limited flight). A first-order complementary filter with time constant
τ: a gyro bias b leaves a tilt error of about |b|·τ, an acceleration a one of about a/g for
manoeuvres longer than τ.
"""

from __future__ import annotations

import math

import numpy as np

Array = np.ndarray


class GravityDirectionFilter:
    """ʳy from gyro (rad/s) and specific force (m/s²), both in the body frame of the law."""

    def __init__(self, time_constant_s: float = 1.0) -> None:
        if not time_constant_s > 0:
            raise ValueError("time_constant_s must be > 0")
        self.tau = float(time_constant_s)
        self.y: Array | None = None

    @staticmethod
    def _accel_direction(specific_force: Array) -> Array:
        f = np.asarray(specific_force, dtype=float).reshape(3)
        n = float(np.linalg.norm(f))
        if not n > 1e-6:
            raise ValueError("the specific force is zero (free fall): no gravity direction")
        return -f / n

    def update(self, dt: float, gyro: Array, specific_force: Array) -> Array:
        """Advance by dt with one IMU sample; returns the unit estimate ʳŷ."""
        a = self._accel_direction(specific_force)
        if self.y is None:  # first sample: the accelerometer's direction (the start is still)
            self.y = a
            return self.y.copy()
        y = self.y
        w = np.asarray(gyro, dtype=float).reshape(3)
        y = y + dt * np.cross(y, w) + (dt / self.tau) * (a - y)  # ʳẏ = ʳy × ʳω, then the pull
        self.y = y / math.sqrt(float(y @ y))
        return self.y.copy()
