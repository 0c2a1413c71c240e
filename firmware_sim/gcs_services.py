"""The services a GCS talks to on the vehicle: each MCU's parameters and MCU1's commands.

Each MCU owns its parameter table (`firmware_sim.mavlink_params`: MCU1 the attitude and
altitude gains and SP_Z, SP_YAW; MCU2 the position gains and SP_X, SP_Y), served by the
PARAM_* protocol as its own component; a change applies at that MCU's next loop. Commands
(`firmware_sim.mavlink_commands`: arm/disarm, land, SET_POSITION_TARGET_LOCAL_NED) are MCU1's,
the autopilot component. The radio routes their messages here directly and their replies
back as MCU1's or MCU2's (on the aircraft they would cross the CAN bus — a documented
simplification). Every accepted command that changes the vehicle's state is an event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from firmware_sim.config import ControlGains
from firmware_sim.events import EventLog
from firmware_sim.mavlink_commands import CommandHandler
from firmware_sim.mavlink_params import ParamServer, ParamTable
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.mcu2.radio import Radio, Uplink
from protocol.modem_traffic import MCU1_COMPID, MCU2_COMPID, VEHICLE_SYSID

PARAM_TYPES = ("PARAM_SET", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ")
COMMAND_TYPES = ("COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED")


class GcsServices:
    """Parameters of both MCUs and MCU1's commands, behind the radio's handler table."""

    def __init__(self, gains: ControlGains, setpoint_m: tuple[float, float, float],
                 setpoint_yaw_deg: float, radio: Radio, events: EventLog, mcu1: Mcu1,
                 mcu2: Mcu2, can_arm: Callable[[], bool]) -> None:
        self.radio = radio
        self.events = events
        self.mcu1 = mcu1
        self.mcu2 = mcu2
        yaw_d = math.radians(setpoint_yaw_deg)
        self.params1 = ParamTable.from_gains(gains, "mcu1", setpoint_m=setpoint_m,
                                             setpoint_yaw_rad=yaw_d)
        self.params2 = ParamTable.from_gains(gains, "mcu2", setpoint_m=setpoint_m,
                                             setpoint_yaw_rad=yaw_d)
        self.params1.subscribe(lambda name, value: mcu1.apply_params(self.params1))
        self.params2.subscribe(lambda name, value: mcu2.apply_params(self.params2))
        self.param_servers = [
            (ParamServer(self.params1, VEHICLE_SYSID, MCU1_COMPID), MCU1_COMPID, "mcu1"),
            (ParamServer(self.params2, VEHICLE_SYSID, MCU2_COMPID), MCU2_COMPID, "mcu2")]
        self.commands = CommandHandler(VEHICLE_SYSID, MCU1_COMPID, on_arm=self._on_arm,
                                       on_land=self._on_land, on_setpoint=self._on_setpoint,
                                       armed=True, can_arm=can_arm)
        radio.on(PARAM_TYPES, self._param)
        radio.on(COMMAND_TYPES, self._command)

    def _param(self, msg: Any, up: Uplink) -> None:
        for server, compid, source in self.param_servers:
            before = server.table.as_dict()
            for reply in server.handle(msg):
                self.radio.send(up.now_us, compid, reply)
            self._command_event(source, "param_set", before, server.table)

    def _command(self, msg: Any, up: Uplink) -> None:
        for reply in self.commands.handle(msg):
            self.radio.send(up.now_us, MCU1_COMPID, reply)

    def _on_arm(self, armed: bool) -> None:
        self.mcu1.set_armed(armed)
        self.mcu2.set_armed(armed)
        self.events.command("mcu1", "arm" if armed else "disarm", {"from": self.radio.sender})

    def _on_land(self) -> None:
        if not self.mcu1.landing:
            self.events.command("mcu1", "land", {"from": self.radio.sender})
        self.mcu1.land()

    def _command_event(self, source: str, action: str, before: dict, *tables: Any) -> None:
        """summary.json events[]: the parameters an accepted command changed, if any."""
        changed = {n: v for t in tables for n, v in t.as_dict().items() if before.get(n) != v}
        if changed:
            self.events.command(source, action, {**changed, "from": self.radio.sender})

    def _on_setpoint(self, target: Any) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: the new setpoint becomes the SP_* parameters, so
        what a GCS reads back is what the MCUs fly."""
        p1, p2 = self.params1, self.params2
        pos, yaw = target.merged((p2["SP_X"], p2["SP_Y"], p1["SP_Z"]), p1["SP_YAW"])
        values = {"SP_X": pos[0], "SP_Y": pos[1], "SP_Z": pos[2], "SP_YAW": yaw}
        for name, v in values.items():
            table = p2 if name in p2 else p1
            reason = table.check(name, v)
            if reason:
                raise ValueError(f"{name}: {reason}")
        before = {**p1.as_dict(), **p2.as_dict()}
        for name, v in values.items():
            (p2 if name in p2 else p1).set(name, v)
        self._command_event("mcu1", "setpoint", before, p1, p2)
