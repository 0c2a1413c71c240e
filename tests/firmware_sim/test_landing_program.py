"""Seed 003 on board: the Euler-acceleration → body map and the latency-aware pad filter."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.estimation.pad_landing_filter import PadFilterParams, PadLandingFilter
from firmware_sim.landing_program import euler_accel_to_body
from protocol.frames import euler_rates_to_body_rates


def _body_rates(th, thd):
    p, q, r = euler_rates_to_body_rates(thd[2], thd[1], thd[0], th[1], th[0])
    return np.array([p, q, r])


def test_euler_acceleration_to_body_against_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(20):
        a0, a1, a2 = rng.normal(0, 0.4, 3), rng.normal(0, 1.0, 3), rng.normal(0, 2.0, 3)
        def theta(t, a0=a0, a1=a1, a2=a2):  # a smooth Euler-angle history
            return a0 + a1 * t + 0.5 * a2 * t * t
        def theta_dot(t, a1=a1, a2=a2):
            return a1 + a2 * t
        h = 1e-5
        fd = (_body_rates(theta(h), theta_dot(h)) - _body_rates(theta(-h), theta_dot(-h))) \
            / (2 * h)
        assert euler_accel_to_body(theta(0.0), theta_dot(0.0), a2) == pytest.approx(fd,
                                                                                     abs=1e-7)


def _feed_imu(f: PadLandingFilter, t0_us: int, t1_us: int, a: np.ndarray, dt_us: int = 5000):
    for t in range(t0_us - t0_us % dt_us, t1_us, dt_us):
        f.add_acceleration(t, a)


def test_filter_carries_late_fixes_to_now_with_the_imu():
    """Constant acceleration a: p(t) = p0 + v0 t + ½ a t². Fixes arrive 80 ms late; the
    estimate at 'now' must still be the truth (the IMU's Δp, Δv are exact for constant a)."""
    a = np.array([0.3, -0.2, 0.1])
    p0, v0 = np.array([2.0, 1.0, -6.0]), np.array([0.0, 0.0, 0.0])
    def truth(t_us):
        t = t_us * 1e-6
        return p0 + v0 * t + 0.5 * a * t * t, v0 + a * t
    f = PadLandingFilter(PadFilterParams(accel_noise_m_s2=0.01, bias_walk_m_s2=0.0,
                                         initial_bias_std_m_s2=1e-6, floor_m=1e-4,
                                         detector_px=0.0))
    now = 0
    for k in range(0, 80):  # 30 Hz fixes, each used 80 ms after its exposure
        t_exp = k * 33_333
        _feed_imu(f, now, t_exp + 80_000, a)  # the IMU runs on time meanwhile
        now = t_exp + 80_000
        f.add_fix(t_exp, truth(t_exp)[0], 1.0)
    p, v = f.estimate_at(now)
    pt, vt = truth(now)
    assert p == pytest.approx(pt, abs=2e-3) and v == pytest.approx(vt, abs=5e-3)
    assert f.fixes == 80 and f.gated == 0


def test_filter_learns_an_accelerometer_bias_and_gates_outliers():
    a_true = np.array([0.0, 0.0, 0.0])
    bias = np.array([0.05, -0.04, 0.03])  # the IMU reads a_true − bias
    f = PadLandingFilter(PadFilterParams(accel_noise_m_s2=0.05, floor_m=0.002,
                                         detector_px=0.0, bias_walk_m_s2=0.001))
    for k in range(600):
        _feed_imu(f, k * 33_333, (k + 1) * 33_333, a_true - bias, dt_us=33_333)
        f.add_fix(k * 33_333, np.array([0.0, 0.0, -1.0]), 1.0)
    assert f.bias == pytest.approx(bias, abs=0.01)
    # a fix 1 m off when the filter is sure to mm: dropped and counted
    assert not f.add_fix(600 * 33_333, np.array([1.0, 0.0, -1.0]), 1.0)
    assert f.gated == 1
    # an older fix than the filter's time is refused, not applied out of order
    assert not f.add_fix(10, np.zeros(3), 1.0) and f.too_old == 1


def test_filter_noise_model_grows_with_the_square_of_the_height():
    p = PadFilterParams(correspondence_noise_px=1.0, detector_px=0.0, floor_m=0.0)
    assert p.position_sigma(4.0) == pytest.approx(4 * p.position_sigma(2.0))
    assert p.position_sigma(5.0) == pytest.approx(0.025 * 25)  # the pad bench: 0.62 m at 5 m
    with pytest.raises(ValueError, match="accel_noise_m_s2"):
        PadFilterParams(accel_noise_m_s2=-1.0)


def test_program_takes_fixes_from_bytes_counts_bad_ones_and_stops_on_contact():
    from pymavlink.dialects.v20 import common as mavlink2

    from firmware_sim.landing_program import LandingProgram, LandingProgramParams
    from firmware_sim.vehicle.quadrotor_params import hummingbird
    from protocol.frames import R_to_quat
    from protocol.landing_fix import PadFix
    from protocol.mavlink_endpoint import MavlinkEndpoint
    from protocol.mavlink_mapping import pad_fix_to_msg
    from protocol.transports.memory import InMemoryPair

    motors = []
    prog = LandingProgram(LandingProgramParams(), hummingbird(), motors.append)
    gcs = MavlinkEndpoint(InMemoryPair().a, sysid=255, compid=190)
    prog.on_imu(0, (0.0, 0.0, 0.0), (0.0, 0.0, -9.80665), (0.0, 0.0, 0.4))
    prog.control(10_000)  # no fix yet: level hover at the hover thrust
    hover = hummingbird().hover_delta
    assert motors[-1] == pytest.approx((hover,) * 4, rel=1e-6)
    stereo = mavlink2.MAVLink_landing_target_message(
        time_usec=1, target_num=0, frame=mavlink2.MAV_FRAME_BODY_FRD, angle_x=0, angle_y=0,
        distance=1, size_x=0, size_y=0, x=0, y=0, z=1, q=(0, 0, 0, 0), position_valid=1)
    frame = gcs.send(stereo)
    prog.receive(20_000, b"\xfd\x00garbage" + frame)
    assert prog.bad_messages == 1 and not prog.filter.initialised
    assert prog.endpoint.junk_bytes + prog.endpoint.parse_errors + prog.endpoint.crc_errors > 0
    # a pad fix: the pad 1 m ahead and 6 m below in body FRD at ψ = 0.4 → p = −R c_B
    R = np.array([[np.cos(0.4), -np.sin(0.4), 0], [np.sin(0.4), np.cos(0.4), 0], [0, 0, 1]])
    p_true = np.array([2.0, 1.0, -6.0])
    fix = PadFix(5_000, tuple(p_true), R_to_quat(R), 6.0)
    prog.receive(60_000, gcs.send(pad_fix_to_msg(fix)))
    assert prog.filter.initialised and prog.plan is not None
    assert np.array(prog.plan.start) == pytest.approx(p_true, abs=1e-5)
    prog.control(70_000)
    prog.on_contact(80_000)
    prog.control(90_000)
    assert motors[-1] == (0.0, 0.0, 0.0, 0.0) and prog.landed
