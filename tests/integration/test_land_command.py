"""MAV_CMD_NAV_LAND over the modem: the aircraft descends, touches down and disarms."""

from __future__ import annotations

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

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
    assert s.vehicle.uplink_counts.get("COMMAND_LONG") == 1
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
