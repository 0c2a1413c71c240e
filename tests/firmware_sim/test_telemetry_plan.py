"""The downlink's telemetry plan fits the modem (issue 12), checked against hand arithmetic.

Worst-case MAVLink 2 frames (header 10 + CRC 2 + the whole payload): ATTITUDE 28 + 12 = 40,
LOCAL_POSITION_NED 28 + 12 = 40, SERVO_OUTPUT_RAW 37 + 12 = 49 (with servo9..16 and port),
HEARTBEAT 9 + 12 = 21, SYS_STATUS 43 + 12 = 55 (with the extended sensor words),
EXTENDED_SYS_STATE 2 + 12 = 14 bytes — the sizes pymavlink packs when no trailing byte is zero.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.telemetry_plan import frame_bytes, telemetry_plan


def test_worst_case_sizes_are_what_pymavlink_packs_with_no_zero_to_trim() -> None:
    mav = mavlink2.MAVLink(None, 1, 1)
    msgs = {
        "ATTITUDE": mav.attitude_encode(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6),
        "LOCAL_POSITION_NED": mav.local_position_ned_encode(1, 1.0, 2, 3, 4, 5, 6),
        "SERVO_OUTPUT_RAW": mav.servo_output_raw_encode(1, 1, *range(1000, 1016)),
        "HEARTBEAT": mav.heartbeat_encode(13, 0, 1, 1, 4),
        "SYS_STATUS": mav.sys_status_encode(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13,
                                            0x01020304, 0x01020304, 0x01020304),
        "EXTENDED_SYS_STATE": mav.extended_sys_state_encode(1, 2),
    }
    for name, msg in msgs.items():
        assert len(msg.pack(mav)) == frame_bytes(name), name
    assert [frame_bytes(n) for n in msgs] == [40, 40, 49, 21, 55, 14]


def test_the_nominal_plan_fits_57600_baud_and_is_thinned_to_fit_9600() -> None:
    fast = telemetry_plan(57600, 10, 0.5)
    health = {"SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0}
    assert fast.rates_hz() == {"ATTITUDE": 10.0, "LOCAL_POSITION_NED": 5.0,
                               "SERVO_OUTPUT_RAW": 2.0, "HEARTBEAT": 1.0, **health}
    assert fast.bytes_per_s() == 40 * 10 + 40 * 5 + 49 * 2 + 2 * 21 + 55 + 14 == 809
    assert fast.report()["telemetry_load"] == pytest.approx(809 / 5760)
    slow = telemetry_plan(9600, 10, 0.5)
    assert 809 > 0.5 * 960  # the nominal plan would take 84 % of a 9 600-baud wire
    assert slow.rates_hz() == {"ATTITUDE": 2.5, "LOCAL_POSITION_NED": 2.5,
                               "SERVO_OUTPUT_RAW": 2.0, "HEARTBEAT": 1.0, **health}
    assert slow.bytes_per_s() == 40 * 2.5 + 40 * 2.5 + 49 * 2 + 2 * 21 + 55 + 14 == 409 <= 480


@pytest.mark.parametrize("baud", [19200, 4800, 2400, 1200])
def test_any_modem_gets_a_plan_within_its_budget(baud: int) -> None:
    plan = telemetry_plan(baud, 10, 0.5)
    assert plan.bytes_per_s() <= 0.5 * baud / 10
    assert plan.rates_hz()["HEARTBEAT"] == 1.0  # the link monitor's input is never thinned
    if baud >= 9600:
        assert plan.rates_hz()["SYS_STATUS"] == 1.0  # the health a GCS arms on
