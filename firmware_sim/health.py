"""What the vehicle tells a ground station about itself: sensor health, landed state, mode.

A GCS judges a vehicle by three messages: HEARTBEAT (armed, MAV_STATE, flight mode),
SYS_STATUS (which sensors and controllers are present, enabled and healthy — MAVSDK, for
one, reads "calibrated" and "armable" from these bits) and EXTENDED_SYS_STATE (on the
ground, in the air, landing). This module derives them from the MCUs' status records
(`protocol.records.Mcu1Status`, `Mcu2Status`) — never from the simulator's truth, never from
the MCUs' objects — so that they follow the emulated sensors and failsafes:

* IMU (gyro, accelerometer, magnetometer: one serial frame) and everything that needs it
  (AHRS, rate/attitude/yaw control, the pre-arm check) turn unhealthy when MCU1's IMU
  failsafe declares the IMU failed (no valid frame for `imu_stale_s`, or implausible ones);
* the position sensor (VISION_POSITION for the stereo ground station, EXTERNAL_GROUND_TRUTH
  for the ideal sensor, which is truth + noise) and x/y position control turn unhealthy when
  MCU2's vision failsafe stops lateral servoing (no fix for `vision_stale_s`), and come back
  with the fixes;
* z/altitude control is healthy while MCU1's altitude (MCU2's filter, over CAN) is fresh;
  without it MCU1 holds or descends on its accelerometer;
* controllers and motor outputs are enabled only while armed.

No battery is modelled: SYS_STATUS carries MAVLink's "unknown" voltage, current and charge,
and no BATTERY_STATUS is sent. The flight mode (`protocol.mavlink_mapping.FLIGHT_MODES`) is
`land` while MCU1 lands, `alt_hold` while vision holds, else `guided`; a disarmed vehicle
keeps the mode it had, as autopilots do. MAV_STATE is `critical` while a failsafe holds
(IMU failed, lateral servoing stopped after it had started, modem lost).

`messages(...)` returns what to send at a telemetry tick: SYS_STATUS and EXTENDED_SYS_STATE
once a second, and at once (next 10 Hz tick) when the health bits or the landed state
change — so a GCS sees a failure within ~0.1 s of its detection. It depends on the flight
state only, so in-process and lockstep logs stay bit-identical.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from protocol.mavlink_mapping import sensor_mask
from protocol.records import Mcu1Status, Mcu2Status
from protocol.telemetry_records import ExtendedSysState, Heartbeat, SystemStatus

_IMU = sensor_mask("3d_gyro", "3d_accel", "3d_mag")
_ATTITUDE = sensor_mask("ahrs", "angular_rate_control", "attitude_stabilization",
                        "yaw_position")
_CONTROL = sensor_mask("angular_rate_control", "attitude_stabilization", "yaw_position",
                       "z_altitude_control", "xy_position_control", "motor_outputs")
_XY = sensor_mask("xy_position_control")
_Z = sensor_mask("z_altitude_control")
_MOTORS = sensor_mask("motor_outputs")
_PREARM = sensor_mask("prearm_check")
_AHRS = sensor_mask("ahrs")
POSITION_SENSOR = {"stereo": sensor_mask("vision_position"),
                   "ideal": sensor_mask("external_ground_truth")}


@dataclass(frozen=True)
class LinkHealth:
    """The radio's side of SYS_STATUS: the modem lost (its link monitor), sequence-gap losses,
    frames received and bad frames on the uplink."""

    lost: bool
    lost_frames: int
    received_frames: int
    bad_frames: int


class VehicleHealth:
    """Health, landed state and flight mode of one vehicle, from its computers' records.

    `mcu1(now_us)`, `mcu2()`: the MCUs' status records (MCU1's at its clock's `now_us`);
    `link()`: the radio's `LinkHealth` (sequence-gap loss and bad frames become SYS_STATUS
    drop_rate_comm / errors_comm).
    """

    def __init__(self, mcu1: Callable[[int], Mcu1Status], mcu2: Callable[[], Mcu2Status],
                 link: Callable[[], LinkHealth], position_source: str) -> None:
        self.mcu1 = mcu1
        self.mcu2 = mcu2
        self.link = link
        self.position = POSITION_SENSOR[position_source]
        self.present = _IMU | _ATTITUDE | _CONTROL | _PREARM | self.position
        self.mode = "guided"
        self._sent: tuple[int, int, str] | None = None  # (enabled, health, landed) last sent

    # -- the pieces -------------------------------------------------------------------------
    @staticmethod
    def position_ok(m2: Mcu2Status) -> bool:
        """Lateral servoing on fresh fixes (not before the first fix, not while holding)."""
        return m2.lateral_servo and m2.has_fix

    def flight_mode(self, m1: Mcu1Status, m2: Mcu2Status) -> str:
        """land / alt_hold / guided (see the module docstring); kept while disarmed."""
        if m1.armed:
            if m1.landing:
                self.mode = "land"
            elif not self.position_ok(m2) and m2.has_fix:
                self.mode = "alt_hold"
            else:
                self.mode = "guided"
        return self.mode

    @staticmethod
    def landed_state(m1: Mcu1Status) -> str:
        if not m1.armed:
            return "on_ground"
        return "landing" if m1.landing else "in_air"

    def failsafe_active(self, m1: Mcu1Status, m2: Mcu2Status) -> bool:
        return (not m1.imu_ok or self.link().lost
                or (m2.has_fix and not m2.lateral_servo))

    # -- the messages -----------------------------------------------------------------------
    def heartbeat(self, mcu1_now_us: int = 0) -> Heartbeat:
        m1, m2 = self.mcu1(mcu1_now_us), self.mcu2()
        state = ("critical" if self.failsafe_active(m1, m2) else "active") if m1.armed \
            else "standby"
        return Heartbeat("octorotor", armed=m1.armed, state=state,
                         flight_mode=self.flight_mode(m1, m2))

    def system_status(self, mcu1_now_us: int) -> SystemStatus:
        m1, m2 = self.mcu1(mcu1_now_us), self.mcu2()
        enabled = _IMU | _AHRS | _PREARM | self.position
        if m1.armed:
            enabled |= _CONTROL if self.position_ok(m2) else _CONTROL & ~_XY
        health = _MOTORS
        if m1.imu_ok:
            health |= _IMU | _PREARM | (_ATTITUDE if m1.attitude_initialised
                                        else _ATTITUDE & ~_AHRS)
        if self.position_ok(m2):
            health |= self.position | _XY
        if m1.altitude_fresh:
            health |= _Z
        ln = self.link()
        lost, received = ln.lost_frames, ln.received_frames
        return SystemStatus(sensors_present=self.present, sensors_enabled=enabled,
                            sensors_health=health,
                            drop_rate_comm=lost / (lost + received) if lost + received else 0.0,
                            errors_comm=ln.bad_frames)

    def messages(self, mcu1_now_us: int, every_second: bool) -> list[object]:
        """The records to send now: SYS_STATUS and EXTENDED_SYS_STATE at the 1 Hz tick or
        when the health bits or the landed state changed since they were last sent."""
        status = self.system_status(mcu1_now_us)
        landed = self.landed_state(self.mcu1(mcu1_now_us))
        key = (status.sensors_enabled, status.sensors_health, landed)
        if not every_second and key == self._sent:
            return []
        self._sent = key
        return [status, ExtendedSysState(landed)]

    def can_arm(self) -> bool:
        """The pre-arm check a GCS sees as MAV_SYS_STATUS_PREARM_CHECK: a working IMU."""
        return self.mcu1(0).imu_ok
