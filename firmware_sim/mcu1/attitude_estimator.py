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


def inv3(S: np.ndarray) -> np.ndarray:
    """Inverse of a 3×3 matrix by cofactors (the innovation covariance of a 3-D update).

    Set as a filterpy `KalmanFilter.inv` (its documented hook for the inversion): a third of
    `numpy.linalg.inv`'s cost at this size, equal to it within rounding for a well-conditioned
    S; a singular S raises `numpy.linalg.LinAlgError` as `inv` does.
    """
    (a, b, c), (d, e, f), (g, h, i) = S.tolist()
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    if det == 0.0:
        raise np.linalg.LinAlgError("Singular matrix")
    r = 1.0 / det
    return np.array([[A * r, (c * h - b * i) * r, (b * f - c * e) * r],
                     [B * r, (a * i - c * g) * r, (c * d - a * f) * r],
                     [C * r, (b * g - a * h) * r, (a * e - b * d) * r]])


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
    """Kalman filter over x = (ψ, θ, φ, β_p, β_q, β_r).

    The filter is filterpy's `KalmanFilter`, stepped with its own `predict` and `update`. The
    matrices it is given are built in place in arrays owned here (F, B: only their W_η⁻¹
    blocks change) or cached (Q per step length, R per gate value): the same numbers as
    freshly built ones, without a dozen small numpy allocations per sample. The 3×3
    innovation covariance is inverted by cofactors (`inv3`, the filter's `inv` hook) and the
    bias-corrected rates are mapped to Euler rates in scalar Python: both agree with the numpy
    versions to rounding (≲ 1e-16 absolute on the estimates).
    """

    def __init__(self, params: AttitudeEstimatorParams, gravity: float,
                 field_yaw_rad: float = 0.0) -> None:
        self.p = params
        self.g = gravity
        self.field_yaw = field_yaw_rad
        # Imported here: filterpy pulls in scipy.stats (≈ 1.5 s), which a process that only
        # reads the configuration (`sitl`'s supervisor) should not pay for.
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        kf.P = np.diag([0.1, 0.1, 0.1] + [params.initial_bias_std_rad_s**2] * 3)
        kf.inv = inv3
        self.kf = kf
        self.t_us: int | None = None
        self.initialised = False
        self.rates = (0.0, 0.0, 0.0)  # bias-corrected body rates
        self.euler_rates = (0.0, 0.0, 0.0)  # (ψ̇, θ̇, φ̇)
        # Working matrices: F = [[I, −dt W_η⁻¹], [0, I]], B = [[dt W_η⁻¹], [0]].
        self._F = np.eye(6)
        self._B = np.zeros((6, 3))
        self._F_blk = self._F[:3, 3:]
        self._B_blk = self._B[:3, :]
        self._Q: dict[float, np.ndarray] = {}
        self._R: dict[float, np.ndarray] = {}
        self._noise_of = params  # the parameters the cached Q and R were built from

    def _measure(self, s: ImuSample) -> tuple[tuple[float, float, float], float]:
        theta, phi = accel_tilt(s.accel_m_s2)
        psi = mag_yaw(s.mag_gauss, theta, phi, self.field_yaw)
        ax, ay, az = s.accel_m_s2
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        gated = abs(norm - self.g) > self.p.accel_gate_m_s2
        return (psi, theta, phi), 10.0 if gated else 1.0

    def _check_noise_cache(self) -> None:
        if self._noise_of is not self.p:  # new noise parameters: rebuild Q and R
            self._Q.clear()
            self._R.clear()
            self._noise_of = self.p

    def _process_noise(self, dt: float) -> np.ndarray:
        Q = self._Q.get(dt)
        if Q is None:
            gq = (self.p.gyro_noise_rad_s * dt) ** 2
            bq = (self.p.bias_walk_rad_s2 * dt) ** 2
            Q = np.diag([gq * 3, gq * 3, gq * 3, bq, bq, bq])
            Q.flags.writeable = False
            if len(self._Q) > 64:  # irregular sample times: keep the cache small
                self._Q.clear()
            self._Q[dt] = Q
        return Q

    def _measurement_noise(self, gate: float) -> np.ndarray:
        R = self._R.get(gate)
        if R is None:
            tn, yn = self.p.tilt_noise_rad * gate, self.p.yaw_noise_rad
            R = np.diag([yn * yn, tn * tn, tn * tn])
            R.flags.writeable = False
            self._R[gate] = R
        return R

    def update(self, s: ImuSample) -> tuple[float, float, float]:
        """Fold in one IMU sample; returns the estimate (ψ, θ, φ)."""
        kf = self.kf
        self._check_noise_cache()
        z, gate = self._measure(s)
        if not self.initialised:
            kf.x = np.array([z[0], z[1], z[2], 0.0, 0.0, 0.0])
            self.initialised = True
            self.t_us = s.t_us
        dt = ((s.t_us - self.t_us) & 0xFFFFFFFF) * 1e-6 if self.t_us is not None else 0.0
        self.t_us = s.t_us
        _, theta, phi = kf.x[:3].tolist()
        sph, cph = math.sin(phi), math.cos(phi)
        cth, tth = math.cos(theta), math.tan(theta)
        # η̇ = W_η⁻¹ Ω with η = (ψ, θ, φ), Ω = (p, q, r)
        w01, w02, w21, w22 = sph / cth, cph / cth, sph * tth, cph * tth
        winv = np.array([[0.0, w01, w02],
                         [0.0, cph, -sph],
                         [1.0, w21, w22]])
        if dt > 0:
            np.multiply(winv, -dt, out=self._F_blk)
            np.multiply(winv, dt, out=self._B_blk)
            # The filter's own F, B, Q (set rather than passed: filterpy then skips its
            # scalar checks).
            kf.F, kf.B, kf.Q = self._F, self._B, self._process_noise(dt)
            kf.predict(u=np.array(s.gyro_rad_s))
        # Residual on yaw wrapped to (−π, π]: pre-wrap the measurement next to the estimate.
        x0 = float(kf.x[0])
        kf.R = self._measurement_noise(gate)
        # z is already the 1-D vector filterpy's reshape would make; passing H skips it.
        kf.update(np.array([x0 + wrap_pi(z[0] - x0), z[1], z[2]]), H=kf.H)
        x = kf.x
        x[0] = psi = wrap_pi(float(x[0]))
        _, theta_, phi_, bp, bq, br = x.tolist()
        gp, gq, gr = s.gyro_rad_s
        p, q, r = gp - bp, gq - bq, gr - br
        self.rates = (p, q, r)
        # Euler rates of the corrected gyro through the W_η⁻¹ of the prediction.
        self.euler_rates = (w01 * q + w02 * r, cph * q - sph * r, p + w21 * q + w22 * r)
        return psi, theta_, phi_

    @property
    def euler(self) -> tuple[float, float, float]:
        x = self.kf.x
        return float(x[0]), float(x[1]), float(x[2])
