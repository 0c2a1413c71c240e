"""A standard GCS client (pymavlink's mavutil) against the ground station's GCS port."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from pymavlink import mavutil

from tools.two_process import run_two_process


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _recv(gcs, kind: str, timeout_s: float, cond=lambda m: True):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = gcs.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and cond(m):
            return m
    return None


@pytest.fixture(scope="module")
def session_and_gcs(tmp_path_factory):
    port = _free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250,
                                     source_component=190)
    out = tmp_path_factory.mktemp("gcs")
    result: dict = {}

    def run() -> None:
        try:
            result["summary"] = run_two_process("realtime", out, None,
                                                ["session.duration_s=40", "session.seed=7"],
                                                gcs=f"udpout:127.0.0.1:{port}")
        except Exception as e:  # surfaced by the tests below
            result["error"] = e

    th = threading.Thread(target=run, daemon=True)
    th.start()
    yield gcs, result
    th.join(timeout=120)
    gcs.close()


def test_gcs_sees_an_octorotor_streaming_attitude(session_and_gcs):
    gcs, _ = session_and_gcs
    hb = _recv(gcs, "HEARTBEAT", 30, lambda m: m.get_srcSystem() == 1)
    assert hb is not None, "no vehicle heartbeat on the GCS port"
    assert hb.type == mavutil.mavlink.MAV_TYPE_OCTOROTOR
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 2.0:
        if gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.5) is not None:
            n += 1
    assert n >= 10, f"only {n} ATTITUDE messages in 2 s (expected ~20)"


def test_gcs_sees_a_healthy_armable_vehicle_its_mode_and_landed_state(session_and_gcs):
    """What MAVSDK/MAVProxy/QGroundControl read: SYS_STATUS sensor bits (gyro, accel, mag
    "calibrated"; PREARM_CHECK = armable), the flight mode, EXTENDED_SYS_STATE."""
    gcs, _ = session_and_gcs
    st = _recv(gcs, "SYS_STATUS", 10, lambda m: m.get_srcSystem() == 1
               and m.onboard_control_sensors_health
               & mavutil.mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION)
    assert st is not None, "no SYS_STATUS with a healthy vision position"
    for bit in (mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
                mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                mavutil.mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG,
                mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK):
        assert st.onboard_control_sensors_present & bit
        assert st.onboard_control_sensors_enabled & bit
        assert st.onboard_control_sensors_health & bit
    assert st.voltage_battery == 0xFFFF and st.battery_remaining == -1  # no battery model
    ext = _recv(gcs, "EXTENDED_SYS_STATE", 5)
    assert ext is not None and ext.landed_state == mavutil.mavlink.MAV_LANDED_STATE_IN_AIR
    assert _recv(gcs, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1) is not None
    assert gcs.flightmode == "GUIDED" and gcs.motors_armed()


def test_parameter_list_is_complete_and_param_set_takes_effect(session_and_gcs):
    gcs, _ = session_and_gcs
    gcs.mav.param_request_list_send(1, 0)
    seen: dict[tuple[int, str], float] = {}
    counts: dict[int, int] = {}
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is None:
            continue
        comp = m.get_srcComponent()
        counts[comp] = m.param_count
        seen[(comp, m.param_id)] = m.param_value
        if counts and all(sum(1 for k in seen if k[0] == c) == n for c, n in counts.items()) \
                and len(counts) == 2:
            break
    assert set(counts) == {1, 2}, f"parameters from components {sorted(counts)}"
    for comp, n in counts.items():
        assert sum(1 for k in seen if k[0] == comp) == n
    names = {k[1] for k in seen}
    assert {"ATT_A1", "ATT_A4", "POS_B2", "SP_X", "SP_Z"} <= names
    assert seen[(2, "POS_B2")] == pytest.approx(1.2)
    # Move the setpoint 0.25 m along x (MCU2 owns SP_X): the echo, then the aircraft follows.
    gcs.mav.param_set_send(1, 2, b"SP_X", 0.25, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = _recv(gcs, "PARAM_VALUE", 10, lambda m: m.param_id == "SP_X")
    assert echo is not None and echo.param_value == pytest.approx(0.25)
    moved = _recv(gcs, "LOCAL_POSITION_NED", 15, lambda m: m.x > 0.12)
    assert moved is not None, "the aircraft did not move toward the new SP_X"


def test_disarm_is_acknowledged_and_reported(session_and_gcs):
    gcs, _ = session_and_gcs
    gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                              0, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK", 10,
                lambda m: m.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    hb = _recv(gcs, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1 and not (
        m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
    assert hb is not None, "heartbeat still says armed after the disarm"
    gcs.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)  # no such command
    ack = _recv(gcs, "COMMAND_ACK", 10, lambda m: m.command == 31999)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED


def test_accepted_commands_are_events_in_the_summary(session_and_gcs):
    """The PARAM_SET and the disarm above, with their sender; the unsupported command is
    not (it changed nothing)."""
    _, result = session_and_gcs
    deadline = time.monotonic() + 90
    while "summary" not in result and "error" not in result and time.monotonic() < deadline:
        time.sleep(0.5)
    assert "error" not in result, result.get("error")
    commands = [(e["action"], e["detail"]) for e in result["summary"]["events"]
                if e["cause"] == "command"]
    assert commands == [("param_set", {"SP_X": pytest.approx(0.25), "from": "250:190"}),
                        ("disarm", {"from": "250:190"})]
