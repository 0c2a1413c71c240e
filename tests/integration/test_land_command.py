"""MAV_CMD_NAV_LAND over the modem: the aircraft descends, touches down and disarms."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from protocol.frames import ned_to_paper
from tools.config import load_config
from tools.session import InProcessSession


def test_land_command_lands_and_disarms(tmp_path):
    s = InProcessSession(load_config(overrides=["session.duration_s=20"]), tmp_path)
    gcs = mavlink2.MAVLink(None, 255, 190)
    land = mavlink2.MAVLink_command_long_message(1, 1, mavlink2.MAV_CMD_NAV_LAND, 0,
                                                 0, 0, 0, 0, 0, 0, 0)
    frame = bytes(land.pack(gcs))
    s.sched.at(10_000_000, s.vehicle.radio_receive, 10_000_000, frame)
    summary = s.run()
    d = np.genfromtxt(tmp_path / "truth.csv", delimiter=",", names=True)
    before = d["t_s"] < 10.0
    assert np.all(d["z_m"][before][-100:] > 0.5)  # hovering before the command
    assert d["z_m"][-1] == 0.0  # on the ground at the end
    assert not s.vehicle.mcu1.armed
    assert np.all(d["pwm1_us"][-100:] == 1000)  # motors stopped
    # A gentle descent: never faster than 1 m/s down.
    assert d["vz_m_s"].min() > -1.0
    assert s.vehicle.radio.uplink_counts.get("COMMAND_LONG") == 1
    # The accepted command is an event, with its sender, before the land detector's disarm.
    ev = [(e["cause"], e["action"], e.get("detail")) for e in summary["events"]]
    assert ev[0] == ("command", "land", {"from": "255:190"})
    assert ("landed", "disarm", None) in ev[1:]
    assert 10.0 <= summary["events"][0]["time_s"] < 10.1
    # What a GCS saw: LAND mode, landed state LANDING then ON_GROUND, disarmed at the end.
    tlog = mavutil.mavlink_connection(str(tmp_path / "modem.tlog"))
    modes, landed = [], []
    while (m := tlog.recv_match(type=["HEARTBEAT", "EXTENDED_SYS_STATE"])) is not None:
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
            if not modes or modes[-1] != mavutil.mode_string_v10(m):
                modes.append(mavutil.mode_string_v10(m))
        elif m.get_type() == "EXTENDED_SYS_STATE":
            if not landed or landed[-1] != m.landed_state:
                landed.append(m.landed_state)
    assert modes == ["GUIDED", "LAND"]
    assert landed == [mavlink2.MAV_LANDED_STATE_IN_AIR, mavlink2.MAV_LANDED_STATE_LANDING,
                      mavlink2.MAV_LANDED_STATE_ON_GROUND]


def test_every_accepted_state_change_is_an_event_with_its_sender(tmp_path):
    """A setpoint, a parameter, a disarm and an arm — each once, in order, with what changed;
    a repeated arm (no change) and a refused parameter are not events."""
    s = InProcessSession(load_config(overrides=["session.duration_s=6",
                                                'session.position_source="ideal"']), tmp_path)
    gcs = mavlink2.MAVLink(None, 255, 190)
    ignore_z_yaw = (mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
                    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE | 0b111111000000)
    msgs = [
        (2.0, mavlink2.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, ignore_z_yaw, 1.5, 0.1, 0, 0, 0, 0,
            0, 0, 0, 0, 0)),
        (3.0, mavlink2.MAVLink_param_set_message(1, 1, b"SP_Z", 0.7,
                                                 mavlink2.MAV_PARAM_TYPE_REAL32)),
        (3.2, mavlink2.MAVLink_param_set_message(1, 1, b"SP_Z", -5.0,  # out of range
                                                 mavlink2.MAV_PARAM_TYPE_REAL32)),
        (4.0, mavlink2.MAVLink_command_long_message(
            1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)),
        (4.3, mavlink2.MAVLink_command_long_message(
            1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)),
        (4.6, mavlink2.MAVLink_command_long_message(  # already armed: no change
            1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)),
    ]
    for t_s, m in msgs:
        t = int(t_s * 1e6)
        s.sched.at(t, s.vehicle.radio_receive, t, bytes(m.pack(gcs)))
    summary = s.run()
    ev = [(e["source"], e["action"], e.get("detail")) for e in summary["events"]
          if e["cause"] == "command"]
    sender = {"from": "255:190"}
    assert ev[0][:2] == ("mcu1", "setpoint")
    x, y, _ = ned_to_paper((1.5, 0.1, 0.0))  # the one frame conversion (protocol/frames.py)
    assert ev[0][2] == {"SP_X": pytest.approx(x), "SP_Y": pytest.approx(y, rel=1e-6),
                        **sender}
    assert ev[1:] == [("mcu1", "param_set", {"SP_Z": pytest.approx(0.7), **sender}),
                      ("mcu1", "disarm", sender), ("mcu1", "arm", sender)]
