"""Record ↔ MAVLink mapping, always through real bytes (pack → parse → record)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocol import mavlink_mapping as mm
from protocol.frames import quat_to_R, wrap_pi
from protocol.records import (
    AttitudeEstimate,
    ImuSample,
    LateralCommand,
    PositionMeasurement,
    TargetSighting,
)
from protocol.telemetry_records import (
    CommandAck,
    CommandLong,
    ExtendedSysState,
    Heartbeat,
    LocalPosition,
    MotorOutputs,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    StatusText,
    SystemStatus,
    TimeSync,
    VehicleTruth,
)

F32 = dict(rel=1e-6, abs=1e-6)  # float32 survives to ~7 digits


def wire(msg: mavlink2.MAVLink_message, sysid: int = 1, compid: int = 1):
    """Pack with a real MAVLink 2 instance and parse the bytes back (strict parser)."""
    tx = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    data = msg.pack(tx)
    assert data[0] == mavlink2.PROTOCOL_MARKER_V2
    rx = mavlink2.MAVLink(None)
    out = rx.parse_buffer(data)
    assert out is not None and len(out) == 1
    return out[0]


def approx3(v):
    return pytest.approx(tuple(v), **F32)


def same_angle(a: float, b: float) -> bool:
    return abs(wrap_pi(a - b)) < 1e-6


# ------------------------------------------------------------------ VISION_POSITION_ESTIMATE


def test_vision_position_is_ned_on_the_wire_and_stamped_with_exposure() -> None:
    rec = PositionMeasurement(exposure_us=1_234_567_891, position_m=(1.0, 2.0, 3.0), yaw_rad=0.5)
    msg = wire(mm.vision_position_to_msg(rec))
    assert msg.get_type() == "VISION_POSITION_ESTIMATE"
    assert msg.usec == 1_234_567_891
    assert (msg.x, msg.y, msg.z) == approx3((1.0, -2.0, -3.0))  # z up → NED
    assert msg.yaw == pytest.approx(-0.5, **F32)
    back = mm.msg_to_vision_position(msg)
    assert back.exposure_us == rec.exposure_us
    assert back.position_m == approx3(rec.position_m)
    assert back.yaw_rad == pytest.approx(0.5, **F32)


def test_vision_position_without_yaw_round_trips_as_none() -> None:
    msg = wire(mm.vision_position_to_msg(PositionMeasurement(10, (0.0, 1.4, 0.6))))
    assert math.isnan(msg.yaw) and math.isnan(msg.covariance[0])  # "unknown"
    assert mm.msg_to_vision_position(msg).yaw_rad is None
    assert mm.msg_to_position_covariance(msg) is None


def test_vision_position_yaw_wraps_into_minus_pi_pi() -> None:
    for psi in (3.5, -4.0, 7.0, math.pi - 1e-3):
        msg = wire(mm.vision_position_to_msg(PositionMeasurement(0, (0, 0, 0), psi)))
        assert -math.pi <= msg.yaw <= math.pi
        back = mm.msg_to_vision_position(msg).yaw_rad
        assert back is not None and -math.pi <= back <= math.pi and same_angle(back, psi)


def test_vision_position_covariance_is_rotated_to_ned_and_back() -> None:
    cov = np.array([[0.01, 0.002, 0.003], [0.002, 0.02, 0.004], [0.003, 0.004, 0.03]])
    msg = wire(mm.vision_position_to_msg(PositionMeasurement(0, (0, 0, 0)), cov))
    assert msg.covariance[1] == pytest.approx(-0.002, **F32)  # xy flips sign (y → −y)
    assert msg.covariance[7] == pytest.approx(0.004, **F32)  # yz keeps it (both flip)
    assert math.isnan(msg.covariance[15])  # roll variance: not measured
    np.testing.assert_allclose(mm.msg_to_position_covariance(msg), cov, rtol=1e-6)


# ------------------------------------------------------------------ ATTITUDE


def test_attitude_angles_map_to_ned_roll_pitch_yaw() -> None:
    rec = AttitudeEstimate(t_us=5_000_123, euler_rad=(0.3, 0.1, -0.2), euler_rate_rad_s=(0, 0, 0))
    msg = wire(mm.attitude_to_msg(rec))
    assert (msg.roll, msg.pitch, msg.yaw) == approx3((-0.2, -0.1, -0.3))
    assert msg.time_boot_ms == 5000  # floored to ms
    assert mm.msg_to_attitude(msg).t_us == 5_000_000


def test_attitude_rates_are_body_rates_in_frd() -> None:
    # Level, turning at ψ̇ = 0.5 rad/s about the paper's z (up): FRD yaw rate is −0.5.
    level_turn = AttitudeEstimate(0, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0))
    msg = wire(mm.attitude_to_msg(level_turn))
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == approx3((0.0, 0.0, -0.5))
    # Rolled 90°: a yaw rate ψ̇ shows up on the body y axis (q = ψ̇ cosθ sinφ), −q in FRD.
    rolled = AttitudeEstimate(0, (0.0, 0.0, math.pi / 2), (0.5, 0.0, 0.0))
    msg = wire(mm.attitude_to_msg(rolled))
    assert msg.pitchspeed == pytest.approx(-0.5, **F32)


def test_attitude_round_trips_angles_and_euler_rates() -> None:
    rec = AttitudeEstimate(42_000, (2.9, -0.4, 0.7), (0.11, -0.22, 0.33))
    back = mm.msg_to_attitude(wire(mm.attitude_to_msg(rec)))
    assert all(same_angle(a, b) for a, b in zip(back.euler_rad, rec.euler_rad, strict=True))
    assert back.euler_rate_rad_s == pytest.approx(rec.euler_rate_rad_s, rel=1e-5, abs=1e-6)


def test_attitude_yaw_wraps() -> None:
    back = mm.msg_to_attitude(wire(mm.attitude_to_msg(AttitudeEstimate(0, (4.0, 0, 0), (0, 0, 0)))))
    assert back.euler_rad[0] == pytest.approx(4.0 - 2 * math.pi, **F32)


# ------------------------------------------------------------------ HIGHRES_IMU, LOCAL_POSITION_NED


def test_imu_specific_force_at_rest_reads_minus_g_in_frd() -> None:
    rec = ImuSample(
        t_us=(1 << 40) + 7,
        gyro_rad_s=(0.1, 0.2, 0.3),
        accel_m_s2=(0.0, 0.0, 9.81),
        mag_gauss=(0.2, 0.05, -0.4),
    )
    msg = wire(mm.imu_to_msg(rec))
    assert msg.time_usec == (1 << 40) + 7  # full 64-bit µs, unchanged
    assert (msg.xacc, msg.yacc, msg.zacc) == approx3((0.0, 0.0, -9.81))
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == approx3((0.1, -0.2, -0.3))
    assert (msg.xmag, msg.ymag, msg.zmag) == approx3((0.2, -0.05, 0.4))
    assert msg.fields_updated == 0x1FF
    back = mm.msg_to_imu(msg)
    assert back.t_us == rec.t_us
    assert back.accel_m_s2 == approx3(rec.accel_m_s2)
    assert back.gyro_rad_s == approx3(rec.gyro_rad_s)
    assert back.mag_gauss == approx3(rec.mag_gauss)


def test_local_position_ned_round_trip() -> None:
    rec = LocalPosition(t_us=1_500_000, position_m=(0.0, 1.4, 0.6), velocity_m_s=(0.1, -0.2, 0.3))
    msg = wire(mm.local_position_to_msg(rec))
    assert (msg.x, msg.y, msg.z) == approx3((0.0, -1.4, -0.6))
    assert (msg.vx, msg.vy, msg.vz) == approx3((0.1, 0.2, -0.3))
    back = mm.msg_to_local_position(msg)
    assert back.t_us == 1_500_000
    assert back.position_m == approx3(rec.position_m) and back.velocity_m_s == approx3(
        rec.velocity_m_s
    )


# ------------------------------------------------------------------ SERVO_OUTPUT_RAW


def test_eight_motor_pwms_land_on_servo1_to_8() -> None:
    pwm = (1100, 1200, 1300, 1400, 1500, 1600, 1700, 1800)
    msg = wire(mm.motor_outputs_to_msg(MotorOutputs(t_us=20_000, pwm_us=pwm)))
    assert [getattr(msg, f"servo{i}_raw") for i in range(1, 9)] == list(pwm)
    assert msg.servo9_raw == 0
    assert mm.msg_to_motor_outputs(msg).pwm_us == pwm
    assert mm.msg_to_motor_outputs(msg, n_outputs=4).pwm_us == pwm[:4]


def test_servo_output_time_wraps_at_32_bits_and_unwraps_near_a_reference() -> None:
    t = (1 << 32) + 5
    msg = wire(mm.motor_outputs_to_msg(MotorOutputs(t, (1000,) * 8)))
    assert msg.time_usec == 5
    assert mm.msg_to_motor_outputs(msg, reference_us=t + 1000).t_us == t
    assert mm.unwrap_u32_us((1 << 32) - 10, reference_us=(1 << 32) + 3) == (1 << 32) - 10


def test_more_than_16_outputs_or_bad_pwm_is_refused() -> None:
    with pytest.raises(ValueError, match="16"):
        mm.motor_outputs_to_msg(MotorOutputs(0, (1000,) * 17))
    with pytest.raises(ValueError, match="pwm_us"):
        mm.motor_outputs_to_msg(MotorOutputs(0, (1000, 70000)))


# ------------------------------------------------------------------ HEARTBEAT, SYS_STATUS


def test_vehicle_heartbeat_is_an_armed_generic_octorotor() -> None:
    msg = wire(mm.heartbeat_to_msg(Heartbeat("octorotor", armed=True, state="active")))
    assert msg.type == mavlink2.MAV_TYPE_OCTOROTOR
    assert msg.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
    assert msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert msg.system_status == mavlink2.MAV_STATE_ACTIVE
    assert mm.msg_to_heartbeat(msg) == Heartbeat("octorotor", armed=True, state="active")


def test_gcs_heartbeat_and_disarmed_vehicle() -> None:
    gcs = wire(mm.heartbeat_to_msg(Heartbeat("gcs", state="active")))
    assert gcs.type == mavlink2.MAV_TYPE_GCS and gcs.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    quad = wire(mm.heartbeat_to_msg(Heartbeat("quadrotor")))
    assert not quad.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert mm.msg_to_heartbeat(quad).vehicle_type == "quadrotor"
    with pytest.raises(ValueError, match="MAV_TYPE"):
        mm.heartbeat_to_msg(Heartbeat("hovercraft-of-eels"))


def test_flight_mode_is_named_as_pymavlink_and_mavproxy_name_it() -> None:
    """custom_mode uses ArduCopter's numbers: mavutil.mode_string_v10 (what MAVProxy shows)
    names an octorotor's custom mode from that table whatever the autopilot field says."""
    from pymavlink import mavutil

    for mode, shown in (("guided", "GUIDED"), ("alt_hold", "ALT_HOLD"), ("land", "LAND")):
        msg = wire(mm.heartbeat_to_msg(Heartbeat("octorotor", armed=True, state="active",
                                                 flight_mode=mode)))
        assert msg.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert msg.base_mode & mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
        assert mavutil.mode_string_v10(msg) == shown
        back = mm.msg_to_heartbeat(msg)
        assert back.flight_mode == mode and back.custom_mode == mm.FLIGHT_MODES[mode][0]
    assert mm.msg_to_heartbeat(wire(mm.heartbeat_to_msg(Heartbeat("gcs")))).flight_mode == ""
    with pytest.raises(ValueError, match="flight mode"):
        mm.heartbeat_to_msg(Heartbeat("octorotor", flight_mode="acro"))


def test_extended_sys_state_landed_states() -> None:
    for state, value in (("on_ground", mavlink2.MAV_LANDED_STATE_ON_GROUND),
                         ("in_air", mavlink2.MAV_LANDED_STATE_IN_AIR),
                         ("landing", mavlink2.MAV_LANDED_STATE_LANDING)):
        msg = wire(mm.extended_sys_state_to_msg(ExtendedSysState(state)))
        assert msg.landed_state == value
        assert msg.vtol_state == mavlink2.MAV_VTOL_STATE_UNDEFINED
        assert mm.msg_to_extended_sys_state(msg) == ExtendedSysState(state)
    with pytest.raises(ValueError, match="MAV_LANDED_STATE"):
        mm.extended_sys_state_to_msg(ExtendedSysState("floating"))


def test_sys_status_units_and_unknown_markers() -> None:
    present = mm.sensor_mask("3d_gyro", "3d_accel", "3d_mag", "vision_position")
    rec = SystemStatus(
        sensors_present=present,
        sensors_enabled=present,
        sensors_health=present,
        load_fraction=0.42,
        voltage_v=11.1,
        current_a=None,
        battery_remaining_pct=None,
        drop_rate_comm=0.0125,
        errors_comm=3,
    )
    msg = wire(mm.system_status_to_msg(rec))
    assert msg.load == 420 and msg.voltage_battery == 11100 and msg.drop_rate_comm == 125
    assert msg.current_battery == -1 and msg.battery_remaining == -1
    assert msg.onboard_control_sensors_present & mavlink2.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert mm.msg_to_system_status(msg) == rec


# ------------------------------------------------------------------ TIMESYNC


def test_timesync_carries_ns_and_estimates_offset_and_rtt() -> None:
    req = mm.timesync_request(now_us=1_000_000)
    msg = wire(mm.timesync_to_msg(req))
    assert (msg.tc1, msg.ts1) == (0, 1_000_000_000)
    assert mm.msg_to_timesync(msg) == req
    # The peer's clock runs 5 ms ahead; each way takes 2 ms.
    reply = mm.timesync_reply(mm.msg_to_timesync(msg), now_us=1_000_000 + 2_000 + 5_000)
    assert reply is not None and mm.timesync_reply(reply, 0) is None  # replies are not requests
    back = mm.msg_to_timesync(wire(mm.timesync_to_msg(reply)))
    assert mm.timesync_offset(back, now_us=1_004_000) == (5_000, 4_000)


# ------------------------------------------------------------------ COMMAND_LONG / COMMAND_ACK


def test_arm_disarm_and_land_commands() -> None:
    arm = wire(mm.command_long_to_msg(mm.arm_disarm_command(1, 1, arm=True)), sysid=255, compid=190)
    assert arm.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and arm.param1 == 1.0
    cmd = mm.msg_to_command_long(arm)
    assert mm.command_action(cmd) == "arm"
    assert (cmd.source_system, cmd.source_component) == (255, 190)  # who to acknowledge
    forced = wire(mm.command_long_to_msg(mm.arm_disarm_command(1, arm=False, force=True)))
    assert forced.param1 == 0.0 and forced.param2 == 21196.0
    assert mm.command_action(mm.msg_to_command_long(forced)) == "disarm"
    land = wire(mm.command_long_to_msg(mm.land_command(1)))
    assert land.command == mavlink2.MAV_CMD_NAV_LAND
    assert mm.command_action(mm.msg_to_command_long(land)) == "land"


def test_unsupported_command_is_named_and_acknowledged_to_its_sender() -> None:
    req = CommandLong(1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, (33.0, 0, 0, 0, 0, 0, 0))
    cmd = mm.msg_to_command_long(wire(mm.command_long_to_msg(req), sysid=255, compid=190))
    assert mm.command_action(cmd) == "request_message"
    ack = mm.command_ack_for(cmd, "unsupported")
    msg = wire(mm.command_ack_to_msg(ack), sysid=1, compid=1)
    assert msg.result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert (msg.target_system, msg.target_component) == (255, 190)
    assert mm.msg_to_command_ack(msg) == ack
    with pytest.raises(ValueError, match="MAV_RESULT"):
        mm.command_ack_for(cmd, "maybe")


# ------------------------------------------------------------------ PARAM_*


def test_param_value_with_a_full_16_character_name() -> None:
    name = "ATT_SAT_SIGMA_A1"  # exactly 16: no terminator on the wire
    assert len(name) == 16
    rec = ParamValue(name=name, value=2.3, index=4, count=21)
    msg = wire(mm.param_value_to_msg(rec))
    assert msg.param_id == name and msg.param_type == mavlink2.MAV_PARAM_TYPE_REAL32
    back = mm.msg_to_param_value(msg)
    assert back.name == name and (back.index, back.count) == (4, 21)
    assert back.value == float(np.float32(2.3))  # REAL32 precision


def test_param_names_must_fit_and_be_ascii() -> None:
    with pytest.raises(ValueError, match="16"):
        mm.param_value_to_msg(ParamValue("THIS_NAME_IS_TOO_LONG", 1.0, 0, 1))
    with pytest.raises(ValueError, match="ASCII"):
        mm.param_set_to_msg(ParamSet(1, 1, "GAIN_Ψ", 1.0))


def test_param_set_and_requests_round_trip() -> None:
    ps = ParamSet(1, 1, "POS_B1", 2.5)
    assert mm.msg_to_param_set(wire(mm.param_set_to_msg(ps))) == ps
    rl = ParamRequestList(1, 1)
    assert mm.msg_to_param_request_list(wire(mm.param_request_list_to_msg(rl))) == rl
    by_name = ParamRequestRead(1, 1, name="POS_B1")
    assert mm.msg_to_param_request_read(wire(mm.param_request_read_to_msg(by_name))) == by_name
    by_index = ParamRequestRead(1, 1, index=7)
    assert mm.msg_to_param_request_read(wire(mm.param_request_read_to_msg(by_index))) == by_index
    with pytest.raises(ValueError, match="name or an index"):
        mm.param_request_read_to_msg(ParamRequestRead(1, 1))


# ------------------------------------------------------------------ STATUSTEXT


def test_short_status_text() -> None:
    msg = wire(mm.status_text_to_msg(StatusText("warning", "vision lost")))
    assert msg.severity == mavlink2.MAV_SEVERITY_WARNING and msg.id == 0
    assert mm.msg_to_status_text(msg) == StatusText("warning", "vision lost")


def test_long_status_text_is_chunked_and_reassembled() -> None:
    for length in (120, 100):  # 100: a multiple of 50 needs an empty closing chunk
        text = "".join(chr(ord("a") + i % 26) for i in range(length))
        msgs = mm.status_text_to_msgs(StatusText("info", text), chunk_id=7)
        assert len(msgs) == 3 and all(m.id == 7 for m in msgs)
        asm = mm.StatusTextAssembler()
        results = [asm.feed(wire(m)) for m in msgs]
        assert results[:-1] == [None, None]
        assert results[-1] == StatusText("info", text)
    with pytest.raises(ValueError, match="chunking"):
        mm.status_text_to_msg(StatusText("info", "x" * 51))


def test_status_text_replaces_non_ascii() -> None:
    msg = wire(mm.status_text_to_msg(StatusText("info", "ψ ok")))
    assert msg.text == "? ok"


# ------------------------------------------------------------------ HIL_STATE_QUATERNION


def test_truth_round_trip_within_the_message_resolution() -> None:
    q = (0.9833, 0.0430, -0.0860, 0.1530)
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)
    rec = VehicleTruth(
        t_us=123_456_789,
        position_m=(0.05, 1.40, 0.60),
        velocity_m_s=(0.12, -0.34, 0.05),
        quaternion=q,
        body_rate_rad_s=(0.01, -0.02, 0.03),
        specific_force_m_s2=(0.1, -0.2, 9.8),
    )
    origin = mm.GeoOrigin(lat_deg=49.4, lon_deg=2.8, alt_m=40.0)
    msg = wire(mm.truth_to_msg(rec, origin))
    assert msg.alt == 40_600  # mm, z up added to the origin's altitude
    assert msg.vz == -5  # cm/s, NED down
    assert msg.zacc == pytest.approx(-9.8 / 9.80665 * 1000, abs=1)  # mG, FRD
    back = mm.msg_to_truth(msg, origin)
    assert back.t_us == rec.t_us
    np.testing.assert_allclose(back.position_m, rec.position_m, atol=0.006)  # degE7 ≈ 1.1 cm
    np.testing.assert_allclose(back.velocity_m_s, rec.velocity_m_s, atol=0.005)
    np.testing.assert_allclose(back.body_rate_rad_s, rec.body_rate_rad_s, atol=1e-6)
    np.testing.assert_allclose(back.specific_force_m_s2, rec.specific_force_m_s2, atol=0.005)
    np.testing.assert_allclose(quat_to_R(back.quaternion), quat_to_R(rec.quaternion), atol=1e-6)


def test_truth_quaternion_is_expressed_in_ned() -> None:
    # Paper yaw ψ = 0.3 (counter-clockwise seen from above) is NED yaw −0.3.
    from protocol.frames import euler_zyx_to_quat, quat_to_euler_zyx

    rec = VehicleTruth(0, (0, 0, 0), (0, 0, 0), euler_zyx_to_quat(0.3, 0, 0), (0, 0, 0), (0, 0, 0))
    msg = wire(mm.truth_to_msg(rec))
    yaw, pitch, roll = quat_to_euler_zyx(tuple(msg.attitude_quaternion))
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.0, -0.3), abs=1e-6)


# ------------------------------------------------------------------ dispatch and errors


def test_landing_target_carries_the_body_frame_sighting_in_frd() -> None:
    """LANDING_TARGET: time_usec = exposure, MAV_FRAME_BODY_FRD, position_valid; paper body
    (x fwd, y left, z up) → FRD (x fwd, y right, z down) and back within float32."""
    rec = TargetSighting(2_000_000_123, (-1.39, 0.012, -0.004), angle_x_rad=0.01,
                         angle_y_rad=-0.02, distance_m=1.41, size_x_rad=0.28, size_y_rad=0.21)
    msg = wire(mm.target_sighting_to_msg(rec))
    assert msg.get_type() == "LANDING_TARGET"
    assert msg.time_usec == rec.exposure_us
    assert msg.frame == mavlink2.MAV_FRAME_BODY_FRD and msg.position_valid == 1
    assert msg.type == mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL
    assert (msg.x, msg.y, msg.z) == pytest.approx((-1.39, -0.012, 0.004), rel=1e-6)
    assert list(msg.q) == [0.0, 0.0, 0.0, 0.0]  # target orientation not measured
    back = mm.msg_to_target_sighting(msg)
    assert back.exposure_us == rec.exposure_us
    assert back.position_body_m == pytest.approx(rec.position_body_m, rel=1e-6)
    assert back.distance_m == pytest.approx(1.41, rel=1e-6)


def test_landing_target_in_another_frame_is_not_a_sighting() -> None:
    msg = wire(mavlink2.MAVLink_landing_target_message(
        10, 0, mavlink2.MAV_FRAME_LOCAL_NED, 0, 0, 1, 0, 0, 1.0, 2.0, 3.0, (1, 0, 0, 0), 0, 1))
    with pytest.raises(ValueError, match="body-FRD"):
        mm.msg_to_target_sighting(msg)


def test_every_record_type_maps_both_ways_through_dispatch() -> None:
    records = [
        PositionMeasurement(1, (1, 2, 3), 0.1),
        AttitudeEstimate(2000, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0)),
        ImuSample(3, (0, 0, 0), (0, 0, 9.81), (0.2, 0, 0.4)),
        LocalPosition(4000, (1, 2, 3), (0, 0, 0)),
        MotorOutputs(5, (1000,) * 8),
        Heartbeat("octorotor"),
        SystemStatus(),
        ExtendedSysState("in_air"),
        TimeSync(0, 6),
        mm.arm_disarm_command(1, arm=True),
        CommandAck(400, "accepted"),
        ParamValue("X", 1.0, 0, 1),
        ParamSet(1, 1, "X", 1.0),
        ParamRequestList(1, 1),
        ParamRequestRead(1, 1, "X"),
        StatusText("info", "hi"),
        TargetSighting(5, (1.4, 0.0, 0.0)),
        VehicleTruth(7, (0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 9.81)),
    ]
    seen = set()
    for rec in records:
        msg = wire(mm.record_to_msg(rec))
        back = mm.msg_to_record(msg)
        assert type(back) is type(rec), msg.get_type()
        seen.add(msg.get_type())
    assert seen == mm.MAPPED_MESSAGE_TYPES
    with pytest.raises(TypeError, match="LateralCommand"):
        mm.record_to_msg(LateralCommand(0, 0.0, 0.0))  # internal CAN traffic: not MAVLink
    assert mm.msg_to_record(wire(mavlink2.MAVLink_system_time_message(0, 0))) is None


def test_parsers_refuse_the_wrong_message_type() -> None:
    hb = wire(mm.heartbeat_to_msg(Heartbeat("octorotor")))
    with pytest.raises(ValueError, match="ATTITUDE"):
        mm.msg_to_attitude(hb)


def test_negative_stamps_are_refused() -> None:
    with pytest.raises(ValueError, match="exposure_us"):
        mm.vision_position_to_msg(PositionMeasurement(-1, (0, 0, 0)))
