"""MCU2 turns a sighting into a position with MCU1's attitude at the exposure (target_fix.py),
checked against hand-computed values and against a session-free round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.mcu2.target_fix import AttitudeHistory, position_from_sighting
from protocol.frames import euler_zyx_to_R
from protocol.records import TargetSighting

CENTRE = (0.0, 0.0, 0.60)


def test_level_aircraft_in_front_of_the_board():
    # Hovering at (0.02, 1.40, 0.61), level: the centre is 1.40 m behind (−y), 2 cm right
    # (−x) and 1 cm below (−z) in the body frame.
    s = TargetSighting(1000, (-0.02, -1.40, -0.01))
    p = position_from_sighting(s, (0.0, 0.0, 0.0), CENTRE)
    assert p.exposure_us == 1000 and p.source == "stereo"
    assert p.position_m == pytest.approx((0.02, 1.40, 0.61), abs=1e-12)


@pytest.mark.parametrize("euler", [(0.3, 0.0, 0.0), (0.05, -0.08, 0.1), (-2.9, 0.2, -0.3)])
def test_round_trip_through_any_attitude(euler):
    pos = np.array([0.1, 1.3, 0.7])
    R = euler_zyx_to_R(*euler)
    body = R.T @ (np.asarray(CENTRE) - pos)
    p = position_from_sighting(TargetSighting(5, tuple(body)), euler, CENTRE)
    np.testing.assert_allclose(p.position_m, pos, atol=1e-12)
    assert p.yaw_rad == euler[0]


def test_one_degree_of_yaw_error_is_lever_times_angle():
    """The attitude's share of the fix: 1° of yaw at 1.4 m moves x by 1.4·sin 1° = 24 mm."""
    body = (0.0, -1.40, 0.0)
    p = position_from_sighting(TargetSighting(0, body), (math.radians(1.0), 0.0, 0.0), CENTRE)
    assert p.position_m[0] == pytest.approx(-1.40 * math.sin(math.radians(1.0)), rel=1e-9)


def test_history_interpolates_at_the_exposure_and_ages_its_entries():
    h = AttitudeHistory(keep_us=150_000, age_us=3_200)
    for k in range(10):  # one frame every 20 ms, ψ rising 0.01 rad per frame
        h.add(3_200 + 20_000 * k, (0.01 * k, 0.002 * k, -0.001 * k))
    # Entry k stands for 20 000·k µs (receive time minus the frame's age).
    assert h.at(50_000) == pytest.approx((0.025, 0.005, -0.0025))
    assert h.at(180_000) == pytest.approx((0.09, 0.018, -0.009))  # the newest entry itself
    assert h.at(180_000 + 40_000) == pytest.approx((0.09, 0.018, -0.009))  # held ≤ 50 ms
    assert h.at(180_000 + 60_000) is None  # too far past the history
    assert h.at(20_000) is None  # older than keep_us (before 30 ms): dropped


def test_history_unwraps_yaw_across_pi():
    h = AttitudeHistory()
    h.add(0, (math.pi - 0.01, 0.0, 0.0))
    h.add(20_000, (-math.pi + 0.01, 0.0, 0.0))
    psi = h.at(10_000)[0]
    assert abs(abs(psi) - math.pi) < 1e-9  # halfway is ±π, not 0


def test_history_ignores_out_of_order_frames():
    h = AttitudeHistory()
    h.add(40_000, (0.4, 0.0, 0.0))
    h.add(20_000, (0.2, 0.0, 0.0))  # arrived after a newer one: dropped
    assert h.at(40_000) == (0.4, 0.0, 0.0) and h.at(30_000) is None


def test_non_finite_sighting_raises():
    with pytest.raises(ValueError):
        position_from_sighting(TargetSighting(0, (math.nan, -1.4, 0.0)), (0.0, 0.0, 0.0),
                               CENTRE)
