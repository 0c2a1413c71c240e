"""The vehicle's health as a GCS reads it: SYS_STATUS bits follow the emulated sensors and
failsafes, HEARTBEAT names the flight mode, EXTENDED_SYS_STATE the landed state.

The GCS here is pymavlink's `mavutil` reading the modem's downlink (modem.tlog, every frame
the vehicle sent, stamped in session time) — the parse any pymavlink/MAVProxy GCS does. The
injected faults have exact onsets, so "within one second" is measured, not hoped for.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from tools.config import load_config
from tools.session import InProcessSession

BLACKOUT = (3.0, 4.0)  # cameras see black (vision lost, then back)
IMU_DROPOUT = 7.0  # the IMU goes silent for the rest of the flight: MCU1 lands blind
GYRO_ACCEL = mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
VISION = mavlink2.MAV_SYS_STATUS_SENSOR_VISION_POSITION
PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK


@pytest.fixture(scope="module")
def downlink(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("health")
    cfg = load_config(overrides=["session.duration_s=13.5",
                                 f"faults.camera_blackout_s=[[{BLACKOUT[0]}, {BLACKOUT[1]}]]",
                                 f"faults.imu_dropout_s=[[{IMU_DROPOUT}, 100.0]]"])
    return InProcessSession(cfg, out).run(), out / "modem.tlog"


def _read(tlog: Path) -> tuple[list, list, list]:
    gcs = mavutil.mavlink_connection(str(tlog))
    status, modes, landed = [], [], []
    while (m := gcs.recv_match(type=["SYS_STATUS", "HEARTBEAT", "EXTENDED_SYS_STATE"])):
        t = m._timestamp  # session seconds (tlog stamp)
        if m.get_type() == "SYS_STATUS":
            status.append((t, m.onboard_control_sensors_present,
                           m.onboard_control_sensors_enabled, m.onboard_control_sensors_health,
                           m.voltage_battery, m.battery_remaining))
        elif m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
            modes.append((t, gcs.flightmode, m.system_status))
        elif m.get_type() == "EXTENDED_SYS_STATE":
            landed.append((t, m.landed_state))
    return status, modes, landed


def _first(rows: list, after: float, cond) -> float | None:
    return next((r[0] for r in rows if r[0] >= after and cond(r)), None)


def test_a_healthy_armable_vehicle_before_the_faults(downlink):
    status, modes, landed = _read(downlink[1])
    healthy = [r for r in status if 0.5 <= r[0] < BLACKOUT[0]]
    assert len(healthy) >= 2  # at least 1 Hz
    for _, present, enabled, health, volts, charge in healthy:
        for bit in (GYRO_ACCEL, mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG, VISION, PREARM,
                    mavlink2.MAV_SYS_STATUS_AHRS):
            assert present & bit == enabled & bit == health & bit == bit
        assert volts == 0xFFFF and charge == -1  # no battery modelled: "unknown"
    assert all(mode == "GUIDED" and state == mavlink2.MAV_STATE_ACTIVE
               for t, mode, state in modes if t < BLACKOUT[0])
    assert all(s == mavlink2.MAV_LANDED_STATE_IN_AIR for t, s in landed if t < IMU_DROPOUT)


def test_camera_blackout_turns_vision_unhealthy_within_a_second_and_back(downlink):
    status, modes, _ = _read(downlink[1])
    lost = _first(status, BLACKOUT[0], lambda r: not r[3] & VISION)
    assert lost is not None and lost - BLACKOUT[0] < 1.0, lost
    assert all(r[3] & GYRO_ACCEL == GYRO_ACCEL for r in status if r[0] < IMU_DROPOUT)
    back = _first(status, lost, lambda r: r[3] & VISION)
    assert back is not None and back - BLACKOUT[1] < 1.0, back
    held = [(mode, state) for t, mode, state in modes if lost <= t <= back]
    assert ("ALT_HOLD", mavlink2.MAV_STATE_CRITICAL) in held  # the vision failsafe's hold
    print(f"\nvision position unhealthy {lost - BLACKOUT[0]:.3f} s after the blackout, "
          f"healthy {back - BLACKOUT[1]:.3f} s after it ended")


def test_imu_dropout_turns_gyro_and_accel_unhealthy_within_a_second(downlink):
    summary, tlog = downlink
    status, modes, landed = _read(tlog)
    bad = _first(status, IMU_DROPOUT, lambda r: r[3] & GYRO_ACCEL == 0)
    assert bad is not None and bad - IMU_DROPOUT < 1.0, bad
    row = next(r for r in status if r[0] == bad)
    assert not row[3] & PREARM  # not armable without an IMU
    assert row[2] & GYRO_ACCEL == GYRO_ACCEL  # still present and enabled: failed, not off
    assert [m for t, m, _ in modes if t > bad][:1] == ["LAND"]
    states = [s for t, s in landed if t >= bad]
    assert states[0] == mavlink2.MAV_LANDED_STATE_LANDING
    assert states[-1] == mavlink2.MAV_LANDED_STATE_ON_GROUND and not summary["armed_at_end"]
    print(f"\ngyro/accel unhealthy {bad - IMU_DROPOUT:.3f} s after the IMU went silent")
