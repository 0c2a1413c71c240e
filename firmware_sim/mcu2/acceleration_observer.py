"""MCU2's vision-only estimate of the inertial acceleration, for MCU1's accelerometer.

MCU1's accelerometer feels the specific force Rᵀ(a + g e_z); to read gravity's direction from
it, MCU1 needs a — and it must come from somewhere the controller's own assumptions do not: the
commanded force would only return what the controllers believe (circular; a plant that differs
from the model, a gust, a rotor that gives less than asked would all be invisible). So this
observer sees nothing but the position fixes: a constant-acceleration kinematic model (white
jerk) per axis, a filterpy Kalman filter at the fixes' *exposure* times, like MCU2's position
filter, but with no control input. Its σ of the acceleration goes with it, so that MCU1 can
weigh the compensation (noisy vision → little trust).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.control.small_matrix import inv3
from firmware_sim.estimation.kalman import KalmanFilter  # filterpy's, without scipy


def _model(dt: float, jerk: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of a constant-acceleration model per axis (x, v, a blocks of 3), white jerk."""
    F = np.eye(9)
    Q = np.zeros((9, 9))
    q1 = np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                   [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                   [dt**3 / 6, dt**2 / 2, dt]]) * jerk * jerk
    for k in range(3):
        F[k, 3 + k] = dt
        F[k, 6 + k] = 0.5 * dt * dt
        F[3 + k, 6 + k] = dt
        idx = [k, 3 + k, 6 + k]
        Q[np.ix_(idx, idx)] = q1
    return F, Q


class AccelerationObserver:
    """Constant-acceleration Kalman filter on the position fixes alone."""

    def __init__(self, jerk_noise_m_s3: float, measurement_noise_m: float) -> None:
        if not (jerk_noise_m_s3 > 0 and measurement_noise_m > 0):
            raise ValueError("jerk and measurement noise must be > 0")
        self.jerk = jerk_noise_m_s3

        kf = KalmanFilter(dim_x=9, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 6))])
        kf.R = np.eye(3) * measurement_noise_m**2
        kf.P = np.diag([1.0] * 3 + [1.0] * 3 + [1.0] * 3)
        kf.inv = inv3
        self.kf = kf
        self.t_us: int | None = None
        self._models: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def update(self, exposure_us: int, position: tuple[float, float, float]) -> bool:
        """Fold in one fix at its exposure time; False for a fix older than the filter."""
        kf = self.kf
        if self.t_us is None:
            kf.x = np.array([*position, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            self.t_us = exposure_us
            return True
        if exposure_us <= self.t_us:
            return False
        dt_us = exposure_us - self.t_us
        m = self._models.get(dt_us)
        if m is None:
            if len(self._models) > 256:
                self._models.clear()
            m = self._models[dt_us] = _model(dt_us * 1e-6, self.jerk)
        kf.F, kf.Q = m
        kf.predict()
        kf.update(np.array(position, dtype=float), H=kf.H)
        self.t_us = exposure_us
        return True

    @property
    def acceleration(self) -> tuple[float, float, float]:
        x = self.kf.x
        return float(x[6]), float(x[7]), float(x[8])

    @property
    def acceleration_std(self) -> float:
        """σ of the acceleration estimate (m/s², the largest of the three axes)."""
        P = self.kf.P
        return math.sqrt(max(float(P[6, 6]), float(P[7, 7]), float(P[8, 8])))
