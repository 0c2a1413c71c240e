"""MAV_CMD_NAV_LAND over the modem: the aircraft descends, touches down and disarms."""

from __future__ import annotations

import numpy as np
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
    s.run()
    d = np.genfromtxt(tmp_path / "truth.csv", delimiter=",", names=True)
    before = d["t_s"] < 10.0
    assert np.all(d["z_m"][before][-100:] > 0.5)  # hovering before the command
    assert d["z_m"][-1] == 0.0  # on the ground at the end
    assert not s.vehicle.mcu1.armed
    assert np.all(d["pwm1_us"][-100:] == 1000)  # motors stopped
    # A gentle descent: never faster than 1 m/s down.
    assert d["vz_m_s"].min() > -1.0
    assert s.vehicle.uplink_counts.get("COMMAND_LONG") == 1
