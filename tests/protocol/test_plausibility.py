"""Property tests on the message mapping behind the plausibility checks (issue 7, item 1).

Any float (NaN, ±inf, 1e38 included) and any timestamp in a well-formed MAVLink frame gives
either a counted rejection or a record that is finite and within the limits — never an
exception, never a NaN into a parameter table, a command handler or a control law.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.config import ControlGains
from firmware_sim.mavlink_commands import CommandHandler, msg_to_position_target
from firmware_sim.mavlink_params import ParamServer, ParamTable
from protocol import mavlink_mapping as mm
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.plausibility import PlausibilityLimits, check_downlink, check_uplink
from protocol.rejections import Rejected
from protocol.transports import InMemoryPair

FAST = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
LIMITS = PlausibilityLimits()
NOW = 20_000_000
F32 = st.floats(width=32)
GCS = mavlink2.MAVLink(None, 255, 190)


def _wire(msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """`msg` as the vehicle receives it: packed by pymavlink, decoded by the endpoint."""
    rx, _ = InMemoryPair("t")
    (out,) = MavlinkEndpoint(rx, 1, 2).feed(bytes(msg.pack(GCS)), end_of_datagram=True)
    return out


def _checked(msg: mavlink2.MAVLink_message) -> str | None:
    try:
        check_uplink(msg, NOW, LIMITS, 1, (1, 2))
    except Rejected as rej:
        return rej.cause
    return None


@FAST
@given(F32, F32, F32, F32, st.integers(0, (1 << 64) - 1))
def test_vision_fix_is_plausible_or_rejected(x: float, y: float, z: float, yaw: float,
                                             usec: int) -> None:
    msg = _wire(mavlink2.MAVLink_vision_position_estimate_message(
        usec=usec, x=x, y=y, z=z, roll=0.0, pitch=0.0, yaw=yaw, covariance=[0.0] * 21,
        reset_counter=0))
    cause = _checked(msg)
    if cause is not None:
        assert cause in {"nan", "out_of_range", "stale_timestamp", "future_timestamp"}
        return
    meas = mm.msg_to_vision_position(msg)
    assert all(math.isfinite(v) for v in meas.position_m)
    assert math.dist(meas.position_m, (0, 0, 0)) <= LIMITS.max_position_m * (1 + 1e-6)
    assert NOW - LIMITS.max_fix_age_us <= meas.exposure_us <= NOW + LIMITS.max_future_us
    assert meas.yaw_rad is None or math.isfinite(meas.yaw_rad)


@FAST
@given(F32, st.sampled_from(["SP_X", "POS_B1", "ATT_A1", "NOPE"]), st.integers(0, 255),
       st.integers(0, 255))
def test_param_set_never_stores_a_non_finite_value(value: float, name: str, ts: int,
                                                   tc: int) -> None:
    msg = _wire(mavlink2.MAVLink_param_set_message(ts, tc, name.encode(), value,
                                                   mavlink2.MAV_PARAM_TYPE_REAL32))
    cause = _checked(msg)
    if cause is not None:
        assert cause in {"nan", "out_of_range", "wrong_target"}
        return
    for part, compid in (("mcu1", 1), ("mcu2", 2)):
        table = ParamTable.from_gains(ControlGains(), part, setpoint_m=(0.0, 1.4, 0.6),
                                      setpoint_yaw_rad=0.0)
        ParamServer(table, 1, compid).handle(msg)
        assert all(math.isfinite(table[n]) for n in table)


@FAST
@given(st.lists(F32, min_size=7, max_size=7), st.integers(0, 65535), st.integers(0, 255))
def test_command_long_never_raises_and_refuses_infinities(params: list[float], command: int,
                                                          ts: int) -> None:
    msg = _wire(mavlink2.MAVLink_command_long_message(ts, 1, command, 0, *params))
    cause = _checked(msg)
    if cause is not None:
        assert cause in {"nan", "out_of_range", "wrong_target"}
        return
    armed = []
    h = CommandHandler(1, 1, on_arm=armed.append, on_land=lambda: None, armed=True)
    replies = h.handle(msg)
    assert h.last_error is None
    if ts in (0, 1):
        assert replies and replies[0].get_type() == "COMMAND_ACK"


@FAST
@given(F32, F32, F32, F32, st.integers(0, 0xFFFF))
def test_position_target_is_finite_and_bounded_or_rejected(x: float, y: float, z: float,
                                                           yaw: float, mask: int) -> None:
    msg = _wire(mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, mask, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0))
    if _checked(msg) is not None:
        return
    t = msg_to_position_target(msg)
    used = [v for v in t.position_m if v is not None]
    assert all(math.isfinite(v) for v in used)
    assert math.sqrt(sum(v * v for v in used)) <= LIMITS.max_position_m * (1 + 1e-6)
    assert t.yaw_rad is None or math.isfinite(t.yaw_rad)


@FAST
@given(st.lists(F32, min_size=6, max_size=6), st.lists(F32, min_size=6, max_size=6))
def test_downlink_telemetry_is_finite_or_rejected(att: list[float], lp: list[float]) -> None:
    for msg in (_wire(mavlink2.MAVLink_attitude_message(1000, *att)),
                _wire(mavlink2.MAVLink_local_position_ned_message(1000, *lp))):
        try:
            check_downlink(msg, LIMITS)
        except Rejected as rej:
            assert rej.cause in {"nan", "out_of_range"}
            continue
        rec = mm.msg_to_record(msg)
        vals = [*rec.euler_rad, *rec.euler_rate_rad_s] if msg.get_type() == "ATTITUDE" \
            else [*rec.position_m, *rec.velocity_m_s]
        assert all(math.isfinite(v) for v in vals)


def test_forbidden_senders_and_unsupported_messages_are_refused() -> None:
    spoof = mavlink2.MAVLink(None, 1, 1)  # claims to be the vehicle
    msg = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    rx, _ = InMemoryPair("t")
    (m,) = MavlinkEndpoint(rx, 1, 2).feed(bytes(msg.pack(spoof)), end_of_datagram=True)
    assert _checked(m) == "wrong_source"
    assert _checked(_wire(mavlink2.MAVLink_mission_clear_all_message(1, 1))) == "unsupported"
