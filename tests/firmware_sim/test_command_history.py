"""MCU2's history of commanded accelerations and the latency-aware filter's prediction with
it, against closed-form kinematics."""

from __future__ import annotations

import pytest

from firmware_sim.mcu2.command_history import CommandHistory
from firmware_sim.mcu2.position_estimator import LatencyAwarePositionFilter


def test_effect_of_a_step_is_the_kinematics_of_each_segment():
    h = CommandHistory()
    h.set(100_000, (1.0, 0.0, -2.0))  # from 0.1 s
    h.set(300_000, (0.0, 0.0, 0.0))  # off at 0.3 s
    (px, _, pz), (vx, _, vz) = h.effect(0, 500_000)
    # 0.2 s at 1 m/s²: Δv = 0.2, Δp = ½·1·0.2² + 0.2·(0.5 − 0.3) = 0.02 + 0.04
    assert vx == pytest.approx(0.2) and px == pytest.approx(0.06)
    assert vz == pytest.approx(-0.4) and pz == pytest.approx(-0.12)
    # A window inside the pulse: constant 1 m/s² for 0.1 s.
    (px, _, _), (vx, _, _) = h.effect(150_000, 250_000)
    assert vx == pytest.approx(0.1) and px == pytest.approx(0.005)
    assert h.value_at(50_000) == (0.0, 0.0, 0.0) and h.value_at(200_000) == (1.0, 0.0, -2.0)


def test_lag_delays_every_command():
    h = CommandHistory(lag_us=40_000)
    h.set(0, (1.0, 0.0, 0.0))
    (px, _, _), (vx, _, _) = h.effect(0, 100_000)
    assert vx == pytest.approx(0.06) and px == pytest.approx(0.5 * 0.06**2)


def test_filter_brings_a_late_fix_forward_with_the_commands_given_since():
    """A fix 300 ms old of an aircraft that was pushed at 0.5 m/s² for the last 200 ms: the
    estimate now includes the 2 cm and 0.1 m/s the push caused."""
    h = CommandHistory()
    f = LatencyAwarePositionFilter(0.3, 0.005, h)
    for k in range(40):  # at rest at the origin, a fix every 50 ms
        f.update(50_000 * k, (0.0, 0.0, 0.0))
    h.set(50_000 * 39 + 100_000, (0.5, 0.0, 0.0))
    est = f.estimate_at(50_000 * 39 + 300_000)
    assert est.velocity[0] == pytest.approx(0.1, abs=1e-3)
    assert est.position[0] == pytest.approx(0.5 * 0.5 * 0.2**2, abs=1e-3)
    # A constant command given explicitly instead (the older interface) is kept as is.
    est_c = f.estimate_at(50_000 * 39 + 300_000, (0.0, 0.0, 0.0))
    assert est_c.position[0] == pytest.approx(0.0, abs=1e-3)


def test_filter_learns_the_constant_part_of_what_the_commands_get_wrong():
    """The aircraft accelerates 0.1 m/s² less than commanded (a mass 1 % off): the filter's
    acceleration bias converges to −0.1 m/s², and a fix 0.4 s old is brought forward without
    the ½·0.1·0.4² = 8 mm (and 40 mm/s) the commands alone would put on it."""
    h = CommandHistory()
    f = LatencyAwarePositionFilter(0.3, 0.001, h)
    a_cmd, bias, dt = 0.5, -0.1, 0.05
    h.set(0, (0.0, 0.0, a_cmd))
    z = v = 0.0
    a = a_cmd + bias  # what the aircraft really does
    f.update(0, (0.0, 0.0, 0.0))
    for k in range(1, 400):  # 20 s of fixes of the true motion
        z += v * dt + 0.5 * a * dt * dt
        v += a * dt
        f.update(int(k * dt * 1e6), (0.0, 0.0, z))
    assert f.acceleration_bias[2] == pytest.approx(bias, abs=0.01)
    t_fix = int(399 * dt * 1e6)
    est = f.estimate_at(t_fix + 400_000)
    true_v = v + a * 0.4
    assert est.velocity[2] == pytest.approx(true_v, abs=0.005)
