"""Seed 002 in closed loop (tools/quadrotor_harness.py): hover, 2 m steps, heading step, tracking.

The step responses are compared with the linear prediction of the designed loop — the PD double
integrator s² + k_d s + k_p (ζ = 0.9) simulated by scipy.signal, independent of the plant — and
the tracking runs have the EKF, not the truth, in the loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from firmware_sim.control.successive_loops import design_gains
from firmware_sim.vehicle.ground_robot import circle, step_turn, straight
from firmware_sim.vehicle.quadrotor_params import hummingbird
from tools.quadrotor_harness import HarnessConfig, run

GAINS = design_gains(hummingbird())
H = 6.0  # hover height above the target, m


def _step(axis: int, size: float, t0: float = 1.0):
    def setpoint(t: float) -> tuple[float, float, float]:
        p = [0.0, 0.0, -H]
        if t >= t0:
            p[axis] += size
        return (p[0], p[1], p[2])
    return setpoint


def _response_metrics(t: np.ndarray, y: np.ndarray, final: float,
                      t0: float) -> tuple[float, float]:
    """Overshoot (%) and 2 % settling time (s) of y(t) stepping to `final` at t0."""
    y0 = y[0]
    r = (y - y0) / (final - y0)
    after = t >= t0
    overshoot = max(0.0, (r[after].max() - 1.0) * 100)
    outside = np.nonzero(np.abs(r - 1.0) > 0.02)[0]
    return overshoot, float(t[outside[-1]] - t0) if outside.size else 0.0


def _linear_settling(kp: float, kd: float) -> float:
    t, y = signal.step(signal.lti([kp], [1.0, kd, kp]), T=np.linspace(0, 20, 20001))
    return float(t[np.nonzero(np.abs(y - 1.0) > 0.02)[0][-1]])


@pytest.mark.parametrize("axis, size, loop", [(0, 2.0, "x"), (1, -2.0, "y"), (2, -2.0, "z")])
def test_two_metre_steps_settle_like_zeta_0_9(axis: int, size: float, loop: str) -> None:
    log = run(HarnessConfig(estimator="truth"), 8.0, seed=1, setpoint=_step(axis, size))
    y = log.x_true[:, axis]
    overshoot, settle = _response_metrics(log.t_s, y, y[0] + size, 1.0)
    g = getattr(GAINS, loop)
    expected = _linear_settling(g.kp, g.kd)
    assert overshoot <= 5.0
    assert settle == pytest.approx(expected, rel=0.3)
    assert abs(y[-1] - (y[0] + size)) < 0.02 * abs(size)
    # The other axes stay put while this one moves.
    others = [i for i in range(3) if i != axis]
    assert np.abs(log.x_true[:, others] - log.x_true[0, others]).max() < 0.05


def test_heading_step_settles_like_zeta_0_9() -> None:
    log = run(HarnessConfig(estimator="truth"), 4.0, seed=1,
              heading_setpoint=lambda t: 0.5 if t >= 1.0 else 0.0)
    overshoot, settle = _response_metrics(log.t_s, log.x_true[:, 8], 0.5, 1.0)
    assert overshoot <= 5.0
    assert settle == pytest.approx(_linear_settling(GAINS.yaw.kp / hummingbird().inertia_kg_m2[2],
                                                    GAINS.yaw.kd / hummingbird().inertia_kg_m2[2]),
                                   rel=0.3)


def test_hover_recovers_from_a_disturbed_start_with_the_ekf_in_the_loop() -> None:
    log = run(HarnessConfig(), 8.0, seed=2, setpoint=lambda _t: (0.0, 0.0, -H),
              start_offset_ned=(0.5, -0.4, -H - 0.5),
              start_euler=(math.radians(8.0), math.radians(-5.0), 0.2))
    settled = log.t_s > 5.0
    assert log.vision_missed == 0
    assert log.horizontal_error()[settled].max() < 0.1
    assert np.abs(log.position_ned[settled, 2] + H).max() < 0.05
    assert np.degrees(np.abs(log.euler[settled, :2])).max() < 2.0


def test_step_with_the_ekf_in_the_loop() -> None:
    log = run(HarnessConfig(), 8.0, seed=3, setpoint=_step(0, 2.0))
    y = log.x_true[:, 0]
    overshoot, _ = _response_metrics(log.t_s, y, float(np.mean(y[log.t_s > 6.0])), 1.0)
    assert overshoot <= 5.0
    assert abs(np.mean(y[log.t_s > 6.0]) - 2.0) < 0.15  # the estimate's bias (gyro bias)


@pytest.mark.parametrize("name, robot", [("straight 1 m/s", straight(1.0)),
                                         ("5 m circle at 1 m/s", circle(1.0, 5.0)),
                                         ("step turn", step_turn(1.0, 4.0, math.pi / 2, 0.4))])
def test_tracking_the_ground_robot_with_the_ekf(name: str, robot) -> None:
    log = run(HarnessConfig(), 16.0, seed=4, robot=robot)
    converged = log.t_s > 4.0
    rms = float(np.sqrt(np.mean(log.horizontal_error()[converged] ** 2)))
    assert log.vision_missed == 0
    assert rms <= 0.3, f"{name}: RMS horizontal error {rms:.3f} m"


def test_runs_repeat_bit_for_bit() -> None:
    a = run(HarnessConfig(), 1.0, seed=9, robot=circle(1.0, 5.0))
    b = run(HarnessConfig(), 1.0, seed=9, robot=circle(1.0, 5.0))
    assert np.array_equal(a.x_hat, b.x_hat) and np.array_equal(a.position_ned, b.position_ned)
    c = run(HarnessConfig(), 1.0, seed=10, robot=circle(1.0, 5.0))
    assert not np.array_equal(a.x_hat, c.x_hat)


def test_altitude_from_the_image_size_eq_72() -> None:
    """u_z from ε_s alone (no altimeter in the altitude loop): a 1 m climb to 7 m."""
    log = run(HarnessConfig(altitude_source="image"), 12.0, seed=2,
              setpoint=lambda t: (0.0, 0.0, -H if t < 1.0 else -H - 1.0))
    h = -log.position_ned[:, 2]
    overshoot, _ = _response_metrics(log.t_s, h, H + 1.0, 1.0)
    assert overshoot <= 10.0  # ~5 %: ε̇_s from 20 Hz frames lags (docs/seed002_quadrotor.md)
    settled = log.t_s > 8.0
    assert abs(h[settled].mean() - (H + 1.0)) < 0.05
    assert np.sqrt(np.mean((h[settled] - H - 1.0) ** 2)) < 0.06
