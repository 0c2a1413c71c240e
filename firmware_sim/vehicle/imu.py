"""The Microbotics-style IMU of seed 000: gyro (±300 °/s), accelerometer (±6 g), magnetometer.

Each axis reads y = k·x + β + η (seed 002's sensor model): scale factor k = 1 + ε (ε drawn once),
constant bias β (drawn once), white noise η (every sample); range clipping and quantisation
happen in the serial frame's int16 encoding (`firmware_sim.imu_frame`). The accelerometer
measures specific force (what the rotors and drag push, not gravity). All draws come from the
session's seeded RNG.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.imu_frame import DEG
from protocol.records import ImuSample


@dataclass(frozen=True)
class ImuParams:
    """Sampling, noise and bias of the IMU (σ values; biases are residuals after calibration)."""

    rate_hz: float = 50.0
    phase_us: int = 0
    gyro_range_dps: float = 300.0
    accel_range_g: float = 6.0
    mag_range_gauss: float = 4.0
    gyro_noise_dps: float = 0.05
    gyro_bias_dps: float = 0.3
    gyro_scale_error: float = 0.002
    accel_noise_m_s2: float = 0.02
    accel_bias_m_s2: float = 0.005
    accel_scale_error: float = 0.002
    mag_noise_gauss: float = 0.002
    mag_bias_gauss: float = 0.0
    # Earth field in the scenario frame (x toward magnetic north, z up), gauss.
    earth_field_gauss: tuple[float, float, float] = (0.25, 0.0, -0.40)
    # pyserial URL the IMU's bytes pass through ("loop://", a pty, a real port); "" = in memory.
    serial_url: str = ""

    def __post_init__(self) -> None:
        if self.rate_hz <= 0 or round(1e6 / self.rate_hz) < 1:
            raise ValueError("rate_hz must be > 0 and give a period of at least 1 µs")
        for name in ("gyro_range_dps", "accel_range_g", "mag_range_gauss"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("gyro_noise_dps", "gyro_bias_dps", "gyro_scale_error", "accel_noise_m_s2",
                     "accel_bias_m_s2", "accel_scale_error", "mag_noise_gauss",
                     "mag_bias_gauss"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")

    @property
    def period_us(self) -> int:
        return int(round(1e6 / self.rate_hz))


class Imu:
    """Samples the plant's truth into an `ImuSample` with the configured errors."""

    def __init__(self, params: ImuParams, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng
        self.gyro_k = 1.0 + rng.normal(0.0, params.gyro_scale_error, 3)
        self.gyro_b = rng.normal(0.0, params.gyro_bias_dps * DEG, 3)
        self.accel_k = 1.0 + rng.normal(0.0, params.accel_scale_error, 3)
        self.accel_b = rng.normal(0.0, params.accel_bias_m_s2, 3)
        self.mag_b = rng.normal(0.0, params.mag_bias_gauss, 3) if params.mag_bias_gauss else \
            np.zeros(3)
        self._field = np.asarray(params.earth_field_gauss, dtype=float)
        # The same numbers as plain floats, for `sample`.
        self._gyro = (tuple(self.gyro_k.tolist()), tuple(self.gyro_b.tolist()),
                      params.gyro_noise_dps * DEG)
        self._accel = (tuple(self.accel_k.tolist()), tuple(self.accel_b.tolist()),
                       params.accel_noise_m_s2)
        self._mag = (tuple(self.mag_b.tolist()), params.mag_noise_gauss,
                     tuple(self._field.tolist()))

    def sample(self, t_us: int, rates: list[float], specific_force: list[float],
               R_body_to_world: tuple[tuple[float, ...], ...]) -> ImuSample:
        """One reading of body rates, specific force and the body-frame magnetic field."""
        n0, n1, n2, n3, n4, n5, n6, n7, n8 = self.rng.normal(0.0, 1.0, 9).tolist()
        # Scalar arithmetic on 3-vectors (numpy's per-call cost is several times the work);
        # the element-wise products and sums are the ones numpy computed.
        (gk0, gk1, gk2), (gb0, gb1, gb2), gs = self._gyro
        (ak0, ak1, ak2), (ab0, ab1, ab2), as_ = self._accel
        (mb0, mb1, mb2), ms, (e0, e1, e2) = self._mag
        p, q, r = rates
        fx, fy, fz = specific_force
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_body_to_world
        # m_body = Rᵀ m_world
        m0 = r00 * e0 + r10 * e1 + r20 * e2
        m1 = r01 * e0 + r11 * e1 + r21 * e2
        m2 = r02 * e0 + r12 * e1 + r22 * e2
        return ImuSample(t_us,
                         (gk0 * p + gb0 + n0 * gs, gk1 * q + gb1 + n1 * gs,
                          gk2 * r + gb2 + n2 * gs),
                         (ak0 * fx + ab0 + n3 * as_, ak1 * fy + ab1 + n4 * as_,
                          ak2 * fz + ab2 + n5 * as_),
                         (m0 + mb0 + n6 * ms, m1 + mb1 + n7 * ms, m2 + mb2 + n8 * ms))
