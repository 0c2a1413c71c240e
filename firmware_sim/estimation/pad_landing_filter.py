"""The landing vehicle's position filter: vision fixes late, the IMU on time (seed 003 §6.1).

The seed's vision sensor gives p and ṗ; its INS gives p̈. Here the fixes (LANDING_TARGET:
p at the exposure; VISION_SPEED_ESTIMATE: ṗ at the mid-time of two frames) arrive after the
camera, the ground PC and the modem, so the filter lives at *measurement time*: each one is
folded in at its own stamp (predict from the previous stamp with the accelerations the IMU
measured meanwhile, then update), and the controller gets the state carried from that stamp
to *now* with the IMU samples since — the same latency-aware structure as MCU2's filter
(`firmware_sim.mcu2.position_estimator`), with the measured acceleration a = R f + g e3 in
place of a commanded one. State per axis: p, v and an acceleration bias b (a = measured + b,
a slow random walk: what the accelerometer's bias and the attitude reference's error leave).

Measurement noise follows the vision's error model (docs/seed003_landing.md): the pose error of
a homography from m corners grows with the square of the distance for a pad of fixed size,
σ_p = c·d²·√(σ_px² + σ_det²) per axis (c from the pad bench's figures; plus d·σ_att when the
fix is turned by the AHRS's attitude), σ_v likewise with the image-velocity noise. Fixes
whose innovation is improbable (χ² gate) are counted and dropped.
Once the pad leaves the image (below ~0.7 m for the 0.6 m pad) the filter runs on the IMU
alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PadFilterParams:
    """Noise model of the filter (SI; px are the camera's)."""

    accel_noise_m_s2: float = 0.3  # white acceleration noise of the prediction
    bias_walk_m_s2: float = 0.01  # random walk of the bias, per √s
    initial_bias_std_m_s2: float = 0.1
    initial_velocity_std_m_s: float = 0.5
    sigma_m_per_px_m2: float = 0.025  # c of σ_p = c d² σ
    correspondence_noise_px: float = 0.0  # σ_px the vision is known to have
    velocity_noise_px_s: float = 0.0
    detector_px: float = 0.03  # the corner detector's own error
    detector_velocity_px_s: float = 1.3  # … differenced over a frame time (33 ms)
    floor_m: float = 0.002
    attitude_noise_rad: float = 0.0  # the AHRS's error, which turns the body-frame fix (σ d)
    gate_chi2: float = 16.0  # 3 dof, ≈ 99.9 %
    history_s: float = 2.0  # IMU samples kept (longest latency a fix may have)

    def __post_init__(self) -> None:
        for k, v in self.__dict__.items():
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} must be ≥ 0, got {v}")

    def position_sigma(self, d: float) -> float:
        return math.hypot(self.floor_m, self.attitude_noise_rad * d,
                          self.sigma_m_per_px_m2 * d * d
                          * math.hypot(self.correspondence_noise_px, self.detector_px))

    def velocity_sigma(self, d: float) -> float:
        return math.hypot(self.floor_m, self.sigma_m_per_px_m2 * d * d
                          * math.hypot(self.velocity_noise_px_s, self.detector_velocity_px_s))


def _transition(dt: float, q: float, qb: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of x = (p, v, b) in blocks of 3: p += v dt + ½ b dt², v += b dt."""
    F = np.eye(9)
    Q = np.zeros((9, 9))
    h = 0.5 * dt * dt
    for k in range(3):
        F[k, 3 + k] = dt
        F[k, 6 + k] = h
        F[3 + k, 6 + k] = dt
        # white acceleration q entering like the input: G = (½dt², dt)
        Q[k, k] = h * h * q * q
        Q[k, 3 + k] = Q[3 + k, k] = h * dt * q * q
        Q[3 + k, 3 + k] = dt * dt * q * q
        Q[6 + k, 6 + k] = qb * qb * dt
    return F, Q


class PadLandingFilter:
    """filterpy Kalman filter on (p, v, b) at measurement time, IMU-driven (module notes)."""

    def __init__(self, params: PadFilterParams) -> None:
        from filterpy.kalman import KalmanFilter

        self.p = params
        kf = KalmanFilter(dim_x=9, dim_z=3)
        self.kf = kf
        self.t_us: int | None = None
        self._imu: deque[tuple[int, np.ndarray]] = deque()  # (t, a measured), pad frame
        self.fixes = 0
        self.velocities = 0
        self.gated = 0
        self.too_old = 0
        self._H_p = np.hstack([np.eye(3), np.zeros((3, 6))])
        self._H_v = np.hstack([np.zeros((3, 3)), np.eye(3), np.zeros((3, 3))])

    @property
    def initialised(self) -> bool:
        return self.t_us is not None

    # -- the IMU ---------------------------------------------------------------------------
    def add_acceleration(self, t_us: int, accel_m_s2: np.ndarray) -> None:
        """The acceleration measured at t_us (pad frame, gravity included: R f + g e3), held
        until the next sample."""
        self._imu.append((int(t_us), np.asarray(accel_m_s2, dtype=float)))
        keep_from = t_us - int(self.p.history_s * 1e6)
        while len(self._imu) > 2 and self._imu[1][0] <= keep_from:
            self._imu.popleft()

    def _effect(self, t0: int, t1: int) -> np.ndarray:
        """(Δp, Δv, 0) of the measured accelerations over [t0, t1] (zero-order hold)."""
        dp = np.zeros(3)
        dv = np.zeros(3)
        if t1 <= t0:
            return np.zeros(9)
        samples = self._imu
        n = len(samples)
        for i in range(n):
            ts, a = samples[i]
            te = samples[i + 1][0] if i + 1 < n else t1
            s, e = max(ts, t0), min(te, t1)
            if e <= s:
                continue
            h = (e - s) * 1e-6
            dp += dv * h + 0.5 * a * h * h
            dv += a * h
        # before the first sample: nothing measured (the filter starts after the IMU)
        return np.concatenate([dp, dv, np.zeros(3)])

    def _predict_to(self, t_us: int) -> None:
        assert self.t_us is not None
        kf = self.kf
        F, Q = _transition((t_us - self.t_us) * 1e-6, self.p.accel_noise_m_s2,
                           self.p.bias_walk_m_s2)
        kf.x = F @ kf.x + self._effect(self.t_us, t_us)
        kf.P = F @ kf.P @ F.T + Q
        self.t_us = t_us

    def _update(self, z: np.ndarray, H: np.ndarray, sigma: float) -> bool:
        kf = self.kf
        R = np.eye(3) * sigma * sigma
        y = z - H @ kf.x
        S = H @ kf.P @ H.T + R
        if float(y @ np.linalg.solve(S, y)) > self.p.gate_chi2:
            self.gated += 1
            return False
        kf.update(z, R=R, H=H)
        return True

    # -- the vision ------------------------------------------------------------------------
    def add_fix(self, exposure_us: int, position_m: np.ndarray, distance_m: float) -> bool:
        """A LANDING_TARGET's position at its exposure; False if dropped (old or gated)."""
        z = np.asarray(position_m, dtype=float)
        sigma = self.p.position_sigma(distance_m)
        if self.t_us is None:
            kf = self.kf
            kf.x = np.concatenate([z, np.zeros(6)])
            kf.P = np.diag([sigma**2] * 3 + [self.p.initial_velocity_std_m_s**2] * 3
                           + [self.p.initial_bias_std_m_s2**2] * 3)
            self.t_us = int(exposure_us)
            self.fixes += 1
            return True
        if exposure_us < self.t_us:
            self.too_old += 1
            return False
        self._predict_to(int(exposure_us))
        ok = self._update(z, self._H_p, sigma)
        self.fixes += ok
        return ok

    def add_velocity(self, t_us: int, velocity_m_s: np.ndarray, distance_m: float) -> bool:
        """A VISION_SPEED_ESTIMATE at its stamp; False if dropped (before the first fix, old
        or gated)."""
        if self.t_us is None or t_us < self.t_us:
            self.too_old += self.t_us is not None
            return False
        self._predict_to(int(t_us))
        ok = self._update(np.asarray(velocity_m_s, dtype=float), self._H_v,
                          self.p.velocity_sigma(distance_m))
        self.velocities += ok
        return ok

    def estimate_at(self, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        """(p, ṗ) carried from the last measurement to t_us with the IMU since."""
        assert self.t_us is not None, "no fix yet"
        F, _ = _transition(max(0, t_us - self.t_us) * 1e-6, 0.0, 0.0)
        x = F @ self.kf.x + self._effect(self.t_us, t_us)
        return x[:3], x[3:6]

    @property
    def bias(self) -> np.ndarray:
        return np.array(self.kf.x[6:9])
