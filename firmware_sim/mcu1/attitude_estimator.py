"""MCU1's attitude estimate from the IMU: a filterpy Kalman filter on (ψ, θ, φ, gyro bias).

Prediction integrates the gyro through the Euler-rate Jacobian, η̇ = W_η⁻¹ (Ω_meas − β)
(section V), with the bias β as a random-walk state. The update uses the attitude the IMU sees
*as far as its readings are gravity and the Earth's field*: roll and pitch from the direction of
gravity in the accelerometer, yaw from the magnetometer.

An accelerometer does not measure gravity: it measures the specific force f = Rᵀ(a + g e_z).
This aircraft makes horizontal force directly (M5–M8), so during any lateral acceleration the
raw accelerometer "tilt" is wrong by ≈ a/g rad, and |f| ≈ g still holds (|f| − g is second
order in a/g), so a gate on |f| never fires. The remedies, each a parameter here (their
effect is measured in `benchmarks/bench_attitude.py`, docs/attitude_estimation.md):

1. **Ground alignment** (`align`): before the flight the aircraft stands still; the mean gyro
   reading is the bias, the mean accelerometer reading is gravity, the mean magnetometer
   reading (de-rotated by that tilt) is the heading. The filter then starts with the bias known
   to σ_gyro/√N instead of having to learn it in flight from accelerometers that lie.
2. **Acceleration compensation** (`compensate_acceleration`): the gravity direction is
   f − R̂ᵀ â, where â is an *independent* estimate of the inertial acceleration — MCU2's
   vision-only kinematic filter, sent over CAN (0x113) — not the commanded force, which would
   close the loop on the controller's own assumptions.
3. **A low accelerometer weight** (`tilt_noise_rad`): with the bias known, the gyro carries the
   attitude through manoeuvres and the accelerometer only removes the slow drift (a time
   constant of several seconds), so an uncompensated acceleration pulse of Δv moves the tilt
   by only ≈ Δv/(g τ).
4. **Gating on the expected specific force** (`accel_gate_m_s2`): a reading further than the
   gate from f̂ = R̂ᵀ(â + g e_z) — a manoeuvre the compensation does not know — is trusted ×10
   less.
5. **Tilt-compensated magnetometer with the filter's tilt** (`mag_tilt = "estimate"`): de-rotating
   the field with the accelerometer's raw tilt turns every tilt error into ≈ tan(inclination)
   = 1.6× as much yaw error at this site's field.

The matrices are re-linearised at each step, which keeps the filter a plain linear
`filterpy.kalman.KalmanFilter` with time-varying F and B.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from firmware_sim.control.small_matrix import inv3
from firmware_sim.estimation.kalman import KalmanFilter  # filterpy's, without scipy
from protocol.frames import wrap_pi
from protocol.records import ImuSample

MAG_TILT_SOURCES = ("estimate", "accelerometer")

__all__ = ["Alignment", "AttitudeEstimator", "AttitudeEstimatorParams", "accel_tilt", "mag_yaw"]


@dataclass(frozen=True)
class AttitudeEstimatorParams:
    """Noise model and remedies of MCU1's attitude filter (σ values, SI; module notes).

    gyro_noise_rad_s: σ of the gyro's white noise (the process noise of the integrated angle).
    bias_walk_rad_s2: σ of the bias random walk per √s.
    tilt_noise_rad: σ of one accelerometer tilt (what is left of manoeuvres after compensation).
    yaw_noise_rad: σ of one magnetometer yaw.
    accel_gate_m_s2: |f − f̂| above this: tilt noise ×10.
    initial_bias_std_rad_s: σ of the bias at the first sample when there was no alignment.
    compensate_acceleration: use MCU2's acceleration estimate (CAN 0x113) when fresh.
    acceleration_max_age_s: an acceleration estimate older than this is not used.
    mag_tilt: "estimate" (the filter's tilt) or "accelerometer" (the raw reading's, as before).
    """

    gyro_noise_rad_s: float = 0.002
    bias_walk_rad_s2: float = 2e-5
    tilt_noise_rad: float = 0.08
    yaw_noise_rad: float = 0.08
    accel_gate_m_s2: float = 0.2
    initial_bias_std_rad_s: float = 0.01
    compensate_acceleration: bool = False
    acceleration_max_age_s: float = 0.3
    mag_tilt: str = "estimate"

    def __post_init__(self) -> None:
        for name in ("gyro_noise_rad_s", "tilt_noise_rad", "yaw_noise_rad", "accel_gate_m_s2",
                     "initial_bias_std_rad_s", "acceleration_max_age_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.bias_walk_rad_s2 < 0:
            raise ValueError("bias_walk_rad_s2 must be ≥ 0")
        if self.mag_tilt not in MAG_TILT_SOURCES:
            raise ValueError(f"mag_tilt must be one of {MAG_TILT_SOURCES}, not "
                             f"{self.mag_tilt!r}")


def accel_tilt(a: Sequence[float]) -> tuple[float, float]:
    """(θ, φ) of the gravity direction in a body-frame specific-force reading (z up)."""
    ax, ay, az = a
    return math.atan2(-ax, math.hypot(ay, az)), math.atan2(ay, az)


def mag_yaw(m: Sequence[float], theta: float, phi: float, reference_yaw: float = 0.0) -> float:
    """Yaw from a body-frame magnetometer reading, de-rotated by pitch and roll (eq. 24).

    `reference_yaw` is the direction of the field's horizontal part in the scenario frame.
    """
    mx, my, mz = m
    cth, sth, cph, sph = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    # R_y(θ) R_x(φ) m_b = R_z(ψ)ᵀ m_I
    hx = cth * mx + sth * sph * my + sth * cph * mz
    hy = cph * my - sph * mz
    return wrap_pi(math.atan2(-hy, hx) + reference_yaw)


def _world_to_body(psi: float, theta: float, phi: float,
                   v: Sequence[float]) -> tuple[float, float, float]:
    """Rᵀ v for R of eq. (24) at (ψ, θ, φ)."""
    cps, sps = math.cos(psi), math.sin(psi)
    cth, sth = math.cos(theta), math.sin(theta)
    cph, sph = math.cos(phi), math.sin(phi)
    x, y, z = v
    return (cps * cth * x + sps * cth * y - sth * z,
            (cps * sth * sph - sps * cph) * x + (sps * sth * sph + cps * cph) * y
            + cth * sph * z,
            (cps * sth * cph + sps * sph) * x + (sps * sth * cph - cps * sph) * y
            + cth * cph * z)


@dataclass(frozen=True)
class Alignment:
    """What a ground alignment found: attitude, gyro bias and their σ (rad, rad/s)."""

    euler_rad: tuple[float, float, float]
    gyro_bias_rad_s: tuple[float, float, float]
    samples: int
    attitude_std_rad: float
    bias_std_rad_s: float


class AttitudeEstimator:
    """Kalman filter over x = (ψ, θ, φ, β_p, β_q, β_r).

    The filter is filterpy's `KalmanFilter`, stepped with its own `predict` and `update`. The
    matrices it is given are built in place in arrays owned here (F, B: only their W_η⁻¹
    blocks change) or cached (Q per step length, R per gate value): the same numbers as
    freshly built ones, without a dozen small numpy allocations per sample. The 3×3
    innovation covariance is inverted by cofactors (`inv3`, the filter's `inv` hook).
    """

    def __init__(self, params: AttitudeEstimatorParams, gravity: float,
                 field_yaw_rad: float = 0.0) -> None:
        self.p = params
        self.g = gravity
        self.field_yaw = field_yaw_rad

        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        kf.P = np.diag([0.1, 0.1, 0.1] + [params.initial_bias_std_rad_s**2] * 3)
        kf.inv = inv3
        self.kf = kf
        self.t_us: int | None = None
        self.initialised = False
        self.alignment: Alignment | None = None
        self.rates = (0.0, 0.0, 0.0)  # bias-corrected body rates
        self.euler_rates = (0.0, 0.0, 0.0)  # (ψ̇, θ̇, φ̇)
        # MCU2's inertial acceleration estimate (scenario frame) and its local receive time.
        self._accel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._accel_std = 0.0
        self._accel_us: int | None = None
        self.gated = 0  # samples whose tilt was de-weighted by the gate
        self.compensated = 0  # samples whose tilt used MCU2's acceleration
        # Working matrices: F = [[I, −dt W_η⁻¹], [0, I]], B = [[dt W_η⁻¹], [0]].
        self._F = np.eye(6)
        self._B = np.zeros((6, 3))
        self._F_blk = self._F[:3, 3:]
        self._B_blk = self._B[:3, :]
        self._Q: dict[float, np.ndarray] = {}
        self._R: dict[tuple[float, float], np.ndarray] = {}
        self._noise_of = params  # the parameters the cached Q and R were built from

    # -- inputs besides the IMU -------------------------------------------------------------
    def set_acceleration(self, t_us: int, accel_m_s2: tuple[float, float, float],
                         std_m_s2: float) -> None:
        """MCU2's estimate of the inertial acceleration (scenario frame) and its σ, received
        at t_us (MCU1's clock)."""
        self._accel = accel_m_s2
        self._accel_std = std_m_s2
        self._accel_us = t_us

    def align(self, samples: Sequence[ImuSample]) -> Alignment:
        """Ground alignment on samples taken at rest (module notes, remedy 1)."""
        n = len(samples)
        if n < 2:
            raise ValueError("alignment needs at least 2 IMU samples")
        gyro = np.array([s.gyro_rad_s for s in samples]).mean(axis=0)
        accel = np.array([s.accel_m_s2 for s in samples]).mean(axis=0)
        mag = np.array([s.mag_gauss for s in samples]).mean(axis=0)
        gyro_std = float(np.array([s.gyro_rad_s for s in samples]).std(axis=0).max())
        theta, phi = accel_tilt(accel.tolist())
        psi = mag_yaw(mag.tolist(), theta, phi, self.field_yaw)
        kf = self.kf
        kf.x = np.array([psi, theta, phi, *gyro.tolist()])
        bias_std = max(gyro_std / math.sqrt(n), 1e-5)
        att_std = max(self.p.tilt_noise_rad / math.sqrt(n), 1e-3)
        kf.P = np.diag([att_std**2] * 3 + [bias_std**2] * 3)
        self.initialised = True
        self.t_us = samples[-1].t_us
        self.alignment = Alignment((psi, theta, phi), tuple(gyro.tolist()), n, att_std,
                                   bias_std)
        return self.alignment

    # -- the filter --------------------------------------------------------------------------
    def _acceleration(self, now_us: int) -> tuple[float, float, float] | None:
        if not self.p.compensate_acceleration or self._accel_us is None:
            return None
        if now_us - self._accel_us > self.p.acceleration_max_age_s * 1e6:
            return None
        return self._accel

    def _measure(self, s: ImuSample, predicted: tuple[float, float, float]
                 ) -> tuple[tuple[float, float, float], float, float]:
        """(ψ, θ, φ) the sample says, the tilt-noise factor of the gate, and the extra tilt
        σ (rad) the acceleration estimate's own uncertainty brings."""
        psi_p, theta_p, phi_p = predicted
        fx, fy, fz = s.accel_m_s2
        a = self._acceleration(s.t_us)
        extra = 0.0
        if a is not None:
            extra = self._accel_std / self.g
            self.compensated += 1
            ab = _world_to_body(psi_p, theta_p, phi_p, a)
            gx, gy, gz = fx - ab[0], fy - ab[1], fz - ab[2]
            expected = _world_to_body(psi_p, theta_p, phi_p, (a[0], a[1], a[2] + self.g))
        else:
            gx, gy, gz = fx, fy, fz
            expected = _world_to_body(psi_p, theta_p, phi_p, (0.0, 0.0, self.g))
        theta, phi = accel_tilt((gx, gy, gz))
        ex, ey, ez = fx - expected[0], fy - expected[1], fz - expected[2]
        gated = math.sqrt(ex * ex + ey * ey + ez * ez) > self.p.accel_gate_m_s2
        if gated:
            self.gated += 1
        if self.p.mag_tilt == "estimate":
            psi = mag_yaw(s.mag_gauss, theta_p, phi_p, self.field_yaw)
        else:
            psi = mag_yaw(s.mag_gauss, theta, phi, self.field_yaw)
        return (psi, theta, phi), 10.0 if gated else 1.0, extra

    def _check_noise_cache(self) -> None:
        if self._noise_of is not self.p:  # new noise parameters: rebuild Q and R
            self._Q.clear()
            self._R.clear()
            self._noise_of = self.p

    def _process_noise(self, dt: float) -> np.ndarray:
        Q = self._Q.get(dt)
        if Q is None:
            gq = self.p.gyro_noise_rad_s ** 2 * dt * dt
            bq = self.p.bias_walk_rad_s2 ** 2 * dt
            Q = np.diag([gq * 3, gq * 3, gq * 3, bq, bq, bq])
            Q.flags.writeable = False
            if len(self._Q) > 64:  # irregular sample times: keep the cache small
                self._Q.clear()
            self._Q[dt] = Q
        return Q

    def _measurement_noise(self, gate: float, extra: float) -> np.ndarray:
        key = (gate, extra)
        R = self._R.get(key)
        if R is None:
            tn, yn = self.p.tilt_noise_rad * gate, self.p.yaw_noise_rad
            t2 = tn * tn + extra * extra
            R = np.diag([yn * yn, t2, t2])
            R.flags.writeable = False
            if len(self._R) > 256:
                self._R.clear()
            self._R[key] = R
        return R

    def update(self, s: ImuSample) -> tuple[float, float, float]:
        """Fold in one IMU sample; returns the estimate (ψ, θ, φ)."""
        kf = self.kf
        self._check_noise_cache()
        if not self.initialised:
            # No alignment: start from what this one sample says (raw accelerometer tilt).
            theta0, phi0 = accel_tilt(s.accel_m_s2)
            psi0 = mag_yaw(s.mag_gauss, theta0, phi0, self.field_yaw)
            kf.x = np.array([psi0, theta0, phi0, 0.0, 0.0, 0.0])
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
        psi_p, theta_p, phi_p = kf.x[:3].tolist()
        z, gate, extra = self._measure(s, (psi_p, theta_p, phi_p))
        # Residual on yaw wrapped to (−π, π]: pre-wrap the measurement next to the estimate.
        kf.R = self._measurement_noise(gate, extra)
        # z is already the 1-D vector filterpy's reshape would make; passing H skips it.
        kf.update(np.array([psi_p + wrap_pi(z[0] - psi_p), z[1], z[2]]), H=kf.H)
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

    @property
    def gyro_bias(self) -> tuple[float, float, float]:
        x = self.kf.x
        return float(x[3]), float(x[4]), float(x[5])
