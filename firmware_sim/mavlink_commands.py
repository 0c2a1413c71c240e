"""Commands a ground station sends the vehicle: COMMAND_LONG and SET_POSITION_TARGET_LOCAL_NED.

`CommandHandler` is the command protocol (https://mavlink.io/en/services/command.html) of one
component: every COMMAND_LONG addressed to it gets exactly one COMMAND_ACK carrying the
command's id and a MAV_RESULT —

* MAV_CMD_COMPONENT_ARM_DISARM: param1 = 1 arms, 0 disarms (anything else is DENIED: the
  parameters are invalid). Arming is DENIED when the pre-arm check `can_arm()` says no,
  unless param2 is the force magic 21196; arming an armed vehicle or disarming a disarmed one
  is ACCEPTED without calling back (a GCS re-sends a command whose ack it lost);
* MAV_CMD_NAV_LAND: calls `on_land()` and is ACCEPTED (UNSUPPORTED if there is no callback);
* any other command: UNSUPPORTED, unless a handler was added with `register`;
* a callback that raises: FAILED (the exception is kept in `last_error`), so a bad command
  never stops the MCU's loop and the GCS still hears back.

SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, no acknowledgement in MAVLink) becomes a
`PositionTarget` in the paper frame — z up, ψ about z up — through `protocol.frames`, and is
passed to `on_setpoint`; axes flagged ignored in ``type_mask`` are None ("keep the current
value"). The paper's laws (57)–(59), (67)–(69) regulate to a fixed point, so velocity,
acceleration and yaw-rate fields are not used. A callback may refuse the target by raising
ValueError (e.g. a `ParamTable` range check); the refusal is counted and reported in a
STATUSTEXT.

COMMAND_LONG and COMMAND_ACK go through `protocol.mavlink_mapping`; the mapping has no
SET_POSITION_TARGET_LOCAL_NED entry yet, so `msg_to_position_target` reads it here with the
frame functions of `protocol.frames`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.mavlink_component import AddressedComponent
from protocol.frames import mavlink_euler_to_paper, ned_to_paper
from protocol.mavlink_mapping import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_NAV_LAND,
    command_ack_for,
    command_ack_to_msg,
    command_action,
    command_name,
    msg_to_command_long,
    status_text_to_msgs,
)
from protocol.telemetry_records import CommandLong, StatusText

Message = mavlink2.MAVLink_message
CommandFn = Callable[[CommandLong], str]

_IGNORE_X = mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
_IGNORE_Y = mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
_IGNORE_Z = mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE
_IGNORE_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """A setpoint received in SET_POSITION_TARGET_LOCAL_NED, in the paper's inertial frame.

    `position_m` is (x_d, y_d, z_d) with z up and `yaw_rad` is ψ_d; an entry is None when the
    sender flagged it ignored (keep the current value). `t_us` is the sender's
    ``time_boot_ms`` × 1000; the source ids say who sent it.
    """

    t_us: int
    position_m: tuple[float | None, float | None, float | None]
    yaw_rad: float | None
    source_system: int = 0
    source_component: int = 0

    @property
    def is_empty(self) -> bool:
        """True when every position axis and the yaw are ignored."""
        return self.yaw_rad is None and all(v is None for v in self.position_m)

    def merged(
        self, position_m: Sequence[float], yaw_rad: float
    ) -> tuple[tuple[float, float, float], float]:
        """The full (position, yaw): this target's values over the current ones given."""
        if len(position_m) != 3:
            raise ValueError(f"position_m must be (x, y, z), got {position_m!r}")
        x, y, z = (
            float(cur) if new is None else new
            for new, cur in zip(self.position_m, position_m, strict=True)
        )
        return (x, y, z), float(yaw_rad) if self.yaw_rad is None else self.yaw_rad


def msg_to_position_target(msg: Message) -> PositionTarget:
    """SET_POSITION_TARGET_LOCAL_NED → PositionTarget (paper frame).

    Only MAV_FRAME_LOCAL_NED is understood (ValueError otherwise: a body or offset frame
    needs the vehicle's state to resolve). A NaN/inf in a position axis that is not ignored
    is a ValueError; a NaN yaw means "keep the current yaw", as in MAVLink's commands.
    """
    if msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
        raise ValueError(f"expected SET_POSITION_TARGET_LOCAL_NED, got {msg.get_type()}")
    if msg.coordinate_frame != mavlink2.MAV_FRAME_LOCAL_NED:
        raise ValueError(f"frame {msg.coordinate_frame} is not LOCAL_NED")
    mask = int(msg.type_mask)
    used = (not mask & _IGNORE_X, not mask & _IGNORE_Y, not mask & _IGNORE_Z)
    ned = (float(msg.x), float(msg.y), float(msg.z))
    for axis, (is_used, v) in enumerate(zip(used, ned, strict=True)):
        if is_used and not math.isfinite(v):
            raise ValueError(f"{'xyz'[axis]} is {v}")
    paper = ned_to_paper(tuple(v if u else 0.0 for v, u in zip(ned, used, strict=True)))
    position = tuple(p if u else None for p, u in zip(paper, used, strict=True))
    yaw: float | None = None
    if not mask & _IGNORE_YAW and math.isfinite(msg.yaw):
        yaw = mavlink_euler_to_paper(0.0, 0.0, float(msg.yaw))[0]
    return PositionTarget(
        t_us=int(msg.time_boot_ms) * 1000,
        position_m=position,  # type: ignore[arg-type]
        yaw_rad=yaw,
        source_system=msg.get_srcSystem(),
        source_component=msg.get_srcComponent(),
    )


class CommandHandler(AddressedComponent):
    """COMMAND_LONG and SET_POSITION_TARGET_LOCAL_NED for one component (see the module doc).

    Callbacks (all optional): `can_arm()` → whether the pre-arm checks pass; `on_arm(armed)`
    after a change of the armed state; `on_land()` for MAV_CMD_NAV_LAND; `on_setpoint(target)`
    for each position target. The handler keeps the armed state (`armed`) so the MCU program
    can read it instead of keeping its own copy.
    """

    def __init__(
        self,
        sysid: int,
        compid: int,
        *,
        can_arm: Callable[[], bool] | None = None,
        on_arm: Callable[[bool], None] | None = None,
        on_land: Callable[[], None] | None = None,
        on_setpoint: Callable[[PositionTarget], None] | None = None,
        armed: bool = False,
        status_text: bool = True,
    ) -> None:
        super().__init__(sysid, compid)
        self.can_arm = can_arm
        self.on_arm = on_arm
        self.on_land = on_land
        self.on_setpoint = on_setpoint
        self.armed = armed
        self.status_text = status_text
        self._handlers: dict[int, CommandFn] = {MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm}
        if on_land is not None:
            self._handlers[MAV_CMD_NAV_LAND] = self._land
        self.commands = 0
        self.setpoints_accepted = 0
        self.setpoints_rejected = 0
        self.last_error: Exception | None = None
        self._notes: list[str] = []  # STATUSTEXTs to send after the current command's ack

    def register(self, command: int, fn: CommandFn) -> None:
        """Handle MAV_CMD `command` with `fn(cmd) -> MAV_RESULT name` (replaces a built-in)."""
        self._handlers[int(command)] = fn

    def handle(self, msg: Message) -> list[Message]:
        """The replies to one received message: [COMMAND_ACK (, STATUSTEXT…)] for a command
        addressed to us, a STATUSTEXT for a refused position target, else []."""
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            return self._command(msg_to_command_long(msg))
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            if not self._for_us(int(msg.target_system), int(msg.target_component)):
                return []
            return self._setpoint(msg)
        return []

    # -- COMMAND_LONG --------------------------------------------------------------------

    def _command(self, cmd: CommandLong) -> list[Message]:
        if not self._for_us(cmd.target_system, cmd.target_component):
            return []
        self.commands += 1
        self._notes = []
        fn = self._handlers.get(cmd.command)
        if fn is None:
            result = "unsupported"
        else:
            try:
                result = fn(cmd)
            except Exception as err:  # a command must never stop the MCU's loop
                self.last_error = err
                self._notes.append(f"{command_name(cmd.command)} failed: {err}")
                result = "failed"
        try:
            ack = command_ack_for(cmd, result)
        except ValueError:  # a registered handler answered something that is no MAV_RESULT
            self._notes.append(f"{command_name(cmd.command)}: bad result {result!r}")
            ack = command_ack_for(cmd, "failed")
        out: list[Message] = [command_ack_to_msg(ack)]
        for note in self._notes:
            out += self._warn(note)
        return out

    def _arm_disarm(self, cmd: CommandLong) -> str:
        if cmd.params[0] not in (0.0, 1.0):
            self._notes.append(f"arm/disarm: param1 {cmd.params[0]:g} is neither 0 nor 1")
            return "denied"
        arm = command_action(cmd) == "arm"
        if arm == self.armed:
            return "accepted"
        force = cmd.params[1] == ARM_FORCE_MAGIC
        if arm and not force and self.can_arm is not None and not self.can_arm():
            self._notes.append("Arming denied: pre-arm checks failed")
            return "denied"
        if self.on_arm is not None:
            self.on_arm(arm)
        self.armed = arm
        return "accepted"

    def _land(self, cmd: CommandLong) -> str:
        assert self.on_land is not None  # registered only with a callback
        self.on_land()
        return "accepted"

    # -- SET_POSITION_TARGET_LOCAL_NED ---------------------------------------------------

    def _setpoint(self, msg: Message) -> list[Message]:
        try:
            target = msg_to_position_target(msg)
        except ValueError as err:
            self.setpoints_rejected += 1
            return self._warn(f"Target refused: {err}")
        if target.is_empty or self.on_setpoint is None:
            return []
        try:
            self.on_setpoint(target)
        except ValueError as err:
            self.setpoints_rejected += 1
            return self._warn(f"Target refused: {err}")
        self.setpoints_accepted += 1
        return []

    def _warn(self, text: str) -> list[Message]:
        if not self.status_text:
            return []
        return list(status_text_to_msgs(StatusText("warning", text)))
