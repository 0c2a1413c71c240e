"""MCU1's attitude estimate from the IMU: a filterpy Kalman filter on (ψ, θ, φ, gyro bias).

Prediction integrates the gyro through the Euler-rate Jacobian, η̇ = W_η⁻¹ (Ω_meas − β)
(section V), with the bias β as a random-walk state; the update uses the attitude the IMU sees
statically — roll and pitch from the accelerometer's gravity direction, yaw from the
tilt-compensated magnetometer. While the accelerometer reads far from 1 g (the aircraft is
accelerating) its tilt is trusted less. The matrices are re-linearised at each step, which keeps
the filter a plain linear `filterpy.kalman.KalmanFilter` with time-varying F and B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from protocol.frames import wrap_pi
from protocol.records import ImuSample


@dataclass(frozen=True)
class AttitudeEstimatorParams:
    """Noise model of the attitude filter (σ values)."""

    gyro_noise_rad_s: float = 0.002
    bias_walk_rad_s2: float = 1e-4
    tilt_noise_rad: float = 0.02
    yaw_noise_rad: float = 0.03
    accel_gate_m_s2: float = 0.5  # |‖a‖ − g| above this: tilt noise ×10
    initial_bias_std_rad_s: float = 0.01


def accel_tilt(a: tuple[float, float, float]) -> tuple[float, float]:
    """(θ, φ) of the gravity direction in a body-frame specific-force reading (z up)."""
    ax, ay, az = a
    return math.atan2(-ax, math.hypot(ay, az)), math.atan2(ay, az)


def mag_yaw(m: tuple[float, float, float], theta: float, phi: float,
            reference_yaw: float = 0.0) -> float:
    """Yaw from a body-frame magnetometer reading, de-rotated by pitch and roll (eq. 24).

    `reference_yaw` is the direction of the field's horizontal part in the scenario frame.
    """
    mx, my, mz = m
    cth, sth, cph, sph = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    # R_y(θ) R_x(φ) m_b = R_z(ψ)ᵀ m_I
    hx = cth * mx + sth * sph * my + sth * cph * mz
    hy = cph * my - sph * mz
    return wrap_pi(math.atan2(-hy, hx) + reference_yaw)


class AttitudeEstimator:
    """Kalman filter over x = (ψ, θ, φ, β_p, β_q, β_r)."""

    def __init__(self, params: AttitudeEstimatorParams, gravity: float,
                 field_yaw_rad: float = 0.0) -> None:
        self.p = params
        self.g = gravity
        self.field_yaw = field_yaw_rad
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        kf.P = np.diag([0.1, 0.1, 0.1] + [params.initial_bias_std_rad_s**2] * 3)
        self.kf = kf
        self.t_us: int | None = None
        self.initialised = False
        self.rates = (0.0, 0.0, 0.0)  # bias-corrected body rates
        self.euler_rates = (0.0, 0.0, 0.0)  # (ψ̇, θ̇, φ̇)

    def _measure(self, s: ImuSample) -> tuple[np.ndarray, float]:
        theta, phi = accel_tilt(s.accel_m_s2)
        psi = mag_yaw(s.mag_gauss, theta, phi, self.field_yaw)
        norm = math.sqrt(sum(v * v for v in s.accel_m_s2))
        gated = abs(norm - self.g) > self.p.accel_gate_m_s2
        return np.array([psi, theta, phi]), 10.0 if gated else 1.0

    def update(self, s: ImuSample) -> tuple[float, float, float]:
        """Fold in one IMU sample; returns the estimate (ψ, θ, φ)."""
        kf = self.kf
        z, gate = self._measure(s)
        if not self.initialised:
            kf.x = np.array([z[0], z[1], z[2], 0.0, 0.0, 0.0])
            self.initialised = True
            self.t_us = s.t_us
        dt = ((s.t_us - self.t_us) & 0xFFFFFFFF) * 1e-6 if self.t_us is not None else 0.0
        self.t_us = s.t_us
        psi, theta, phi = (float(v) for v in kf.x[:3])
        sph, cph = math.sin(phi), math.cos(phi)
        cth, tth = math.cos(theta), math.tan(theta)
        # η̇ = W_η⁻¹ Ω with η = (ψ, θ, φ), Ω = (p, q, r)
        winv = np.array([[0.0, sph / cth, cph / cth],
                         [0.0, cph, -sph],
                         [1.0, sph * tth, cph * tth]])
        if dt > 0:
            F = np.eye(6)
            F[:3, 3:] = -dt * winv
            B = np.zeros((6, 3))
            B[:3, :] = dt * winv
            gq = (self.p.gyro_noise_rad_s * dt) ** 2
            bq = (self.p.bias_walk_rad_s2 * dt) ** 2
            Q = np.diag([gq * 3, gq * 3, gq * 3, bq, bq, bq])
            kf.predict(u=np.asarray(s.gyro_rad_s), B=B, F=F, Q=Q)
        # Residual on yaw wrapped to (−π, π]: pre-wrap the measurement next to the estimate.
        z = z.copy()
        z[0] = float(kf.x[0]) + wrap_pi(z[0] - float(kf.x[0]))
        tn, yn = self.p.tilt_noise_rad * gate, self.p.yaw_noise_rad
        kf.update(z, R=np.diag([yn * yn, tn * tn, tn * tn]))
        kf.x[0] = wrap_pi(float(kf.x[0]))
        bias = kf.x[3:]
        w = np.asarray(s.gyro_rad_s) - bias
        self.rates = (float(w[0]), float(w[1]), float(w[2]))
        er = winv @ w
        self.euler_rates = (float(er[0]), float(er[1]), float(er[2]))
        return float(kf.x[0]), float(kf.x[1]), float(kf.x[2])

    @property
    def euler(self) -> tuple[float, float, float]:
        x = self.kf.x
        return float(x[0]), float(x[1]), float(x[2])
