"""The radio's telemetry streams: what goes down the modem every 10 Hz tick.

Each stream goes every n-th tick (`firmware_sim.telemetry_plan`: by default ATTITUDE 10 Hz,
LOCAL_POSITION_NED 5 Hz, SERVO_OUTPUT_RAW 2 Hz, both MCUs' HEARTBEATs, SYS_STATUS and
EXTENDED_SYS_STATE 1 Hz — the latter two also at once when the health changes — thinned on a
slower modem). It reads the computers only through their records: MCU1's attitude estimate
and status, MCU2's position estimate and status, the motors' pulse widths — each a callable
that returns a typed record (`protocol.records`, `protocol.telemetry_records`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from firmware_sim.health import VehicleHealth
from firmware_sim.mcu2.radio import Radio
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView
from protocol.modem_traffic import MCU1_COMPID, MCU2_COMPID
from protocol.records import AttitudeEstimate
from protocol.telemetry_records import LocalPosition, MotorOutputs

#: The telemetry tick (MCU2's clock).
TELEMETRY_PERIOD_US = 100_000


class Telemetry:
    """The 10 Hz downlink tick (a task on MCU2's clock)."""

    def __init__(self, radio: Radio, health: VehicleHealth, mcu1_clock: ClockView,
                 attitude: Callable[[], AttitudeEstimate | None],
                 position: Callable[[int], LocalPosition | None],
                 motors: Callable[[int], MotorOutputs]) -> None:
        """`attitude()`: MCU1's latest estimate (None before its filter starts);
        `position(t_us)`: MCU2's latest position estimate stamped t_us (None before any
        fix); `motors(t_us)`: the eight pulse widths now."""
        self.radio = radio
        self.health = health
        self.mcu1_clock = mcu1_clock
        self.attitude = attitude
        self.position = position
        self.motors = motors
        self.tick = 0

    def __call__(self, t_us: int) -> None:
        k = self.tick
        self.tick += 1
        every = self.radio.telemetry_plan.every
        send = self.radio.send
        att = self.attitude()
        if att is not None and k % every["ATTITUDE"] == 0:
            send(t_us, MCU1_COMPID, mm.attitude_to_msg(dataclasses.replace(att, t_us=t_us)))
        if k % every["LOCAL_POSITION_NED"] == 0:
            lp = self.position(t_us)
            if lp is not None:
                send(t_us, MCU2_COMPID, mm.local_position_to_msg(lp))
        if k % every["SERVO_OUTPUT_RAW"] == 0:
            send(t_us, MCU1_COMPID, mm.motor_outputs_to_msg(self.motors(t_us)))
        if k % every["HEARTBEAT"] == 0:
            hb = self.health.heartbeat()  # armed, MAV_STATE, flight mode (firmware_sim/health)
            send(t_us, MCU1_COMPID, mm.heartbeat_to_msg(hb))
            send(t_us, MCU2_COMPID, mm.heartbeat_to_msg(hb))
        # SYS_STATUS + EXTENDED_SYS_STATE (MCU1, the autopilot): 1 Hz and on a change.
        for rec in self.health.messages(self.mcu1_clock.local_us(t_us),
                                        k % every["SYS_STATUS"] == 0):
            send(t_us, MCU1_COMPID, mm.record_to_msg(rec))
