"""The unicycle target of seed 002 (§7.6): closed-form motion checked by its own derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.ground_robot import Segment, Unicycle, circle, step_turn, straight


def _check_derivatives(robot: Unicycle, times: np.ndarray) -> None:
    """Position differences give the velocity, velocity differences the acceleration."""
    h = 1e-5
    for t in times:
        s, sp, sm = robot.state(t), robot.state(t + h), robot.state(t - h)
        v = (np.subtract(sp.position_ne_m, sm.position_ne_m)) / (2 * h)
        a = (np.subtract(sp.velocity_ne_m_s, sm.velocity_ne_m_s)) / (2 * h)
        assert v == pytest.approx(s.velocity_ne_m_s, abs=1e-6)
        assert a == pytest.approx(s.acceleration_ne_m_s2, abs=1e-4)
        assert (sp.heading_rad - sm.heading_rad) / (2 * h) == pytest.approx(s.turn_rate_rad_s,
                                                                            abs=1e-6)


def test_straight_line() -> None:
    r = straight(1.0, heading_rad=0.5)
    s = r.state(10.0)
    assert s.position_ne_m == pytest.approx((10 * math.cos(0.5), 10 * math.sin(0.5)))
    assert s.acceleration_ne_m_s2 == (0.0, 0.0)
    ramp = straight(2.0, ramp_s=4.0)
    assert ramp.state(2.0).speed_m_s == pytest.approx(1.0)
    assert ramp.state(4.0).position_ne_m[0] == pytest.approx(4.0)  # ½·0.5·4²
    assert ramp.state(6.0).position_ne_m[0] == pytest.approx(8.0)
    _check_derivatives(ramp, np.array([1.0, 3.0, 5.0]))


def test_circle_radius_period_and_centripetal_acceleration() -> None:
    r = circle(1.0, 5.0)
    period = 2 * math.pi * 5.0
    centre = (0.0, 5.0)  # clockwise from above, heading north: centre to the east
    for t in np.linspace(0.0, period, 13):
        s = r.state(float(t))
        assert math.dist(s.position_ne_m, centre) == pytest.approx(5.0, abs=1e-12)
        assert math.hypot(*s.acceleration_ne_m_s2) == pytest.approx(1.0 / 5.0)
    assert r.state(period).position_ne_m == pytest.approx((0.0, 0.0), abs=1e-12)
    _check_derivatives(r, np.array([1.0, 7.0, 20.0]))


def test_step_turn() -> None:
    r = step_turn(1.0, t_turn_s=5.0, turn_angle_rad=math.pi / 2, turn_rate_rad_s=0.5)
    assert r.state(4.9).heading_rad == 0.0
    assert r.state(5.0 + math.pi).heading_rad == pytest.approx(math.pi / 2)
    s = r.state(20.0)
    assert s.heading_rad == pytest.approx(math.pi / 2) and s.turn_rate_rad_s == 0.0
    # Arc of radius 2 m from (5, 0): ends at (7, 2), then east at 1 m/s.
    t_end = 5.0 + math.pi
    assert r.state(t_end).position_ne_m == pytest.approx((7.0, 2.0))
    assert s.position_ne_m == pytest.approx((7.0, 2.0 + (20.0 - t_end)))
    _check_derivatives(r, np.array([2.0, 6.0, 12.0]))


def test_bad_segments() -> None:
    with pytest.raises(ValueError, match="not both"):
        Segment(0.0, accel_m_s2=1.0, turn_rate_rad_s=0.1)
    with pytest.raises(ValueError, match="t = 0"):
        Unicycle([Segment(1.0)])
    with pytest.raises(ValueError, match="radius"):
        circle(1.0, 0.0)
