"""Consistency of seed 002's EKF: NEES and NIS inside their χ² bounds over seeded runs.

The filter flies in the loop (tools/quadrotor_harness.py) while the vehicle follows the robot
round a 5 m circle at 1 m/s — the case that exercises the feed-forward and the rotating-frame
terms. The truth is the plant and the sensors, not the EKF's model; the IMU is calibrated (no
bias or scale error: the 9-state filter has no bias states, see docs/seed002_quadrotor.md), and
the EKF's model-error densities are small (the remaining model errors are the zero-order hold of
the inputs and the camera's tilt effects). Each run starts with an initial error drawn from P₀.

- NEES: M independent runs give, at any instant, ANEES = mean of M values of χ²₉, so
  M·ANEES ~ χ²_{9M}; the test takes 99 % two-sided bounds at three separated instants and for
  the time average (a mean of correlated ANEES samples spreads less than one, so its bound is
  conservative).
- NIS: innovations of a consistent filter are white, so the sum of K values of a d-dimensional
  sensor's NIS is χ²_{dK}; 99 % bounds for each sensor.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from firmware_sim.vehicle.ground_robot import circle
from firmware_sim.vehicle.quadrotor_sensors import quadrotor_imu_params
from tools.quadrotor_harness import HarnessConfig, HarnessLog, run

M = 8
DURATION_S = 5.0
CALIBRATED_IMU = quadrotor_imu_params(gyro_bias_dps=0.0, gyro_scale_error=0.0,
                                      accel_bias_m_s2=0.0, accel_scale_error=0.0)
MATCHED = HarnessConfig(imu=CALIBRATED_IMU, q_position=1e-7, q_velocity=1e-6, q_attitude=1e-9,
                        q_heading=1e-9)


def _runs(config: HarnessConfig, m: int) -> list[HarnessLog]:
    return [run(config, DURATION_S, seed=1000 + i, robot=circle(1.0, 5.0)) for i in range(m)]


@pytest.fixture(scope="module")
def logs() -> list[HarnessLog]:
    return _runs(MATCHED, M)


def _anees_bounds(m: int) -> tuple[float, float]:
    lo, hi = chi2.ppf([0.005, 0.995], 9 * m) / m
    return float(lo), float(hi)


def test_nees_within_chi2_bounds(logs: list[HarnessLog]) -> None:
    lo, hi = _anees_bounds(M)
    nees = np.array([log.nees for log in logs])
    t = logs[0].t_s
    for instant in (1.5, 3.0, 4.5):
        anees = nees[:, int(np.argmin(np.abs(t - instant)))].mean()
        assert lo <= anees <= hi, f"ANEES {anees:.2f} at {instant} s outside [{lo:.2f}, {hi:.2f}]"
    mean = nees[:, t >= 0.5].mean()
    assert lo <= mean <= hi


@pytest.mark.parametrize("sensor, dim", [("altimeter", 1), ("pixels", 2), ("heading", 1)])
def test_nis_within_chi2_bounds(logs: list[HarnessLog], sensor: str, dim: int) -> None:
    nis = np.concatenate([log.nis[sensor] for log in logs])
    k = nis.size
    assert k >= M * 90  # 20 Hz for 5 s each
    lo, hi = chi2.ppf([0.005, 0.995], dim * k) / k
    assert lo <= nis.mean() <= hi, f"{sensor}: mean NIS {nis.mean():.3f} ∉ [{lo:.3f}, {hi:.3f}]"


def test_the_seeds_unrotated_model_is_inconsistent_on_the_circle() -> None:
    """Without the v1-rotation terms (the seed's f exactly) the same test fails: the NEES check
    can tell a wrong model."""
    m = 3
    nees = np.array([log.nees for log in _runs(
        HarnessConfig(imu=CALIBRATED_IMU, q_position=1e-7, q_velocity=1e-6, q_attitude=1e-9,
                      q_heading=1e-9, rotating_frame=False), m)])
    second_half = nees[:, nees.shape[1] // 2:]
    assert second_half.mean() > 3 * _anees_bounds(m)[1]
