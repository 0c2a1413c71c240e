"""MCU1's attitude filter on its own: IMU samples built by hand from a known motion (specific
force Rᵀ(a + g e_z), field Rᵀ m_I, gyro = rate + bias), estimates checked against that truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.mcu1.attitude_estimator import (
    AttitudeEstimator,
    AttitudeEstimatorParams,
    accel_tilt,
    mag_yaw,
)
from protocol.frames import euler_zyx_to_R
from protocol.records import ImuSample

G = 9.80665
FIELD = np.array([0.25, 0.0, -0.40])  # the scenario's: x magnetic north, 58° inclination
BIAS = (0.004, -0.006, 0.003)  # rad/s, ≈ 0.3 °/s: the IMU model's order


def sample(t_us: int, euler: tuple[float, float, float], accel_world=(0.0, 0.0, 0.0),
           rates=(0.0, 0.0, 0.0), rng: np.random.Generator | None = None,
           gyro_noise: float = 0.0) -> ImuSample:
    R = euler_zyx_to_R(*euler)
    f = R.T @ (np.asarray(accel_world) + [0.0, 0.0, G])
    m = R.T @ FIELD
    n = rng.normal(0.0, gyro_noise, 3) if rng is not None else np.zeros(3)
    gyro = tuple(float(r + b + e) for r, b, e in zip(rates, BIAS, n, strict=True))
    return ImuSample(t_us, gyro, tuple(f.tolist()), tuple(m.tolist()))


def aligned(euler=(0.1, 0.0, 0.0), params: AttitudeEstimatorParams | None = None,
            seconds: float = 10.0) -> AttitudeEstimator:
    est = AttitudeEstimator(params or AttitudeEstimatorParams(), G, 0.0)
    rng = np.random.default_rng(3)
    n = int(seconds * 50)
    est.align([sample(-(n - k) * 20_000, euler, rng=rng, gyro_noise=8.7e-4)
                for k in range(n)])
    return est


def test_alignment_finds_the_bias_and_the_attitude():
    est = aligned((0.1, 0.02, -0.03))
    a = est.alignment
    assert a is not None and a.samples == 500
    np.testing.assert_allclose(est.gyro_bias, BIAS, atol=3 * 8.7e-4 / math.sqrt(500))
    np.testing.assert_allclose(est.euler, (0.1, 0.02, -0.03), atol=1e-9)


def test_raw_accelerometer_tilt_is_wrong_by_a_over_g_and_the_norm_gate_cannot_see_it():
    f = sample(0, (0.0, 0.0, 0.0), accel_world=(0.5, 0.0, 0.0)).accel_m_s2
    theta, _ = accel_tilt(f)
    assert theta == pytest.approx(-math.atan(0.5 / G), rel=1e-9)  # ≈ −2.9° of false tilt
    assert math.sqrt(sum(v * v for v in f)) - G < 0.02  # |f| − g is second order


@pytest.mark.parametrize("compensate", [False, True])
def test_a_sustained_lateral_acceleration_barely_tilts_the_estimate(compensate):
    """2 s at 0.5 m/s² sideways (a/g = 2.9°): the aligned filter moves < 0.1° (its gyro
    carries the attitude, the gate de-weights the accelerometer); with MCU2's acceleration
    estimate the accelerometer reads gravity again and the error is ≈ 0."""
    est = aligned((0.0, 0.0, 0.0),
                  AttitudeEstimatorParams(compensate_acceleration=compensate))
    a = (0.5, 0.0, 0.0)
    for k in range(100):
        t = k * 20_000
        if compensate:
            est.set_acceleration(t, a, 0.01)
        est.update(sample(t, (0.0, 0.0, 0.0), accel_world=a))
    psi, theta, phi = est.euler
    assert abs(math.degrees(theta)) < (0.02 if compensate else 0.1)
    assert abs(math.degrees(phi)) < 0.02 and abs(math.degrees(psi)) < 0.05
    assert est.gated == (0 if compensate else 100)
    assert est.compensated == (100 if compensate else 0)


def test_yaw_from_the_magnetometer_uses_the_filters_tilt():
    """De-rotating the field by the accelerometer's false tilt (−2.9°) turns it into
    ≈ tan(58°)·2.9° of yaw error; with the filter's tilt the yaw is right."""
    s = sample(0, (0.2, 0.0, 0.0), accel_world=(0.0, 0.5, 0.0))
    th, ph = accel_tilt(s.accel_m_s2)
    assert abs(mag_yaw(s.mag_gauss, th, ph) - 0.2) > math.radians(3.0)
    assert mag_yaw(s.mag_gauss, 0.0, 0.0) == pytest.approx(0.2, abs=1e-9)


def test_gyro_carries_a_rotation_and_the_bias_is_removed():
    est = aligned((0.0, 0.0, 0.0))
    r = math.radians(10.0)  # 10 °/s yaw for 1 s, starting at t = 0
    est.update(sample(0, (0.0, 0.0, 0.0)))
    for k in range(1, 51):
        est.update(sample(k * 20_000, (r * k * 0.02, 0.0, 0.0), rates=(0.0, 0.0, r)))
    assert est.euler[0] == pytest.approx(math.radians(10.0), abs=math.radians(0.05))
    assert est.rates[2] == pytest.approx(r, abs=1e-3)


def test_without_alignment_it_starts_from_the_first_sample():
    est = AttitudeEstimator(AttitudeEstimatorParams(), G, 0.0)
    est.update(sample(0, (0.3, 0.05, -0.02)))
    np.testing.assert_allclose(est.euler, (0.3, 0.05, -0.02), atol=1e-6)
    assert est.alignment is None and est.gyro_bias == (0.0, 0.0, 0.0)


def test_bad_parameters_name_themselves():
    with pytest.raises(ValueError, match="mag_tilt"):
        AttitudeEstimatorParams(mag_tilt="compass")
    with pytest.raises(ValueError, match="tilt_noise_rad"):
        AttitudeEstimatorParams(tilt_noise_rad=0.0)
    with pytest.raises(ValueError, match="alignment needs"):
        AttitudeEstimator(AttitudeEstimatorParams(), G).align([])
