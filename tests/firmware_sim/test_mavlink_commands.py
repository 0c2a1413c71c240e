"""Commands to the vehicle over MAVLink: COMMAND_LONG → exactly one COMMAND_ACK with the right
MAV_RESULT, and SET_POSITION_TARGET_LOCAL_NED → a paper-frame setpoint, through real bytes."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.config import ControlGains
from firmware_sim.mavlink_commands import CommandHandler, PositionTarget, msg_to_position_target
from firmware_sim.mavlink_params import ParamTable
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.mavlink_mapping import (
    StatusTextAssembler,
    arm_disarm_command,
    command_long_to_msg,
    land_command,
)
from protocol.telemetry_records import CommandLong
from protocol.transports import InMemoryPair

SYSID, COMPID = 1, 1
GCS_SYSID, GCS_COMPID = 255, 190
IGNORE_VEL_ACC = 0b111111000  # vx..az ignored
IGNORE_YAW_RATE = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class Link:
    """A GCS and the vehicle's command handler connected by an in-memory byte stream."""

    def __init__(self, handler: CommandHandler) -> None:
        a, b = InMemoryPair("modem")
        self.gcs = MavlinkEndpoint(a, GCS_SYSID, GCS_COMPID)
        self.vehicle = MavlinkEndpoint(b, handler.sysid, handler.compid)
        self.handler = handler

    def exchange(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        self.gcs.send(msg)
        for received in self.vehicle.poll():
            for reply in self.handler.handle(received):
                self.vehicle.send(reply)
        replies = self.gcs.poll()
        assert self.gcs.bad_frames == 0 and self.vehicle.bad_frames == 0
        return replies

    def command(self, cmd: CommandLong) -> tuple[mavlink2.MAVLink_message, list[str]]:
        """Send a command; return its single COMMAND_ACK and the texts of any STATUSTEXTs."""
        replies = self.exchange(command_long_to_msg(cmd))
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, replies
        ack = acks[0]
        assert ack.command == cmd.command
        assert (ack.target_system, ack.target_component) == (GCS_SYSID, GCS_COMPID)
        assert (ack.get_srcSystem(), ack.get_srcComponent()) == (SYSID, COMPID)
        assert all(m.get_type() == "STATUSTEXT" for m in replies if m is not ack)
        return ack, texts(replies)


def texts(replies: list[mavlink2.MAVLink_message]) -> list[str]:
    """The STATUSTEXTs among `replies`, chunks joined."""
    assembler = StatusTextAssembler()
    out = []
    for m in replies:
        if m.get_type() == "STATUSTEXT":
            rec = assembler.feed(m)
            if rec is not None:
                out.append(rec.text)
    return out


def target_msg(x: float, y: float, z: float, yaw: float = 0.0, *, mask: int | None = None,
               frame: int = mavlink2.MAV_FRAME_LOCAL_NED,
               target: tuple[int, int] = (SYSID, COMPID)
               ) -> mavlink2.MAVLink_set_position_target_local_ned_message:
    """SET_POSITION_TARGET_LOCAL_NED as a GCS builds it (NED, position + yaw)."""
    if mask is None:
        mask = IGNORE_VEL_ACC | IGNORE_YAW_RATE
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        1234, target[0], target[1], frame, mask, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)


def test_arm_then_disarm_is_accepted_and_calls_back() -> None:
    calls: list[bool] = []
    link = Link(CommandHandler(SYSID, COMPID, can_arm=lambda: True, on_arm=calls.append))
    ack, texts = link.command(arm_disarm_command(SYSID, COMPID, arm=True))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and texts == []
    assert link.handler.armed and calls == [True]
    ack, _ = link.command(arm_disarm_command(SYSID, COMPID, arm=True))  # a re-sent command
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and calls == [True]
    ack, _ = link.command(arm_disarm_command(SYSID, COMPID, arm=False))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert not link.handler.armed and calls == [True, False]


def test_arm_is_denied_when_the_pre_arm_check_fails_unless_forced() -> None:
    calls: list[bool] = []
    link = Link(CommandHandler(SYSID, COMPID, can_arm=lambda: False, on_arm=calls.append))
    ack, texts = link.command(arm_disarm_command(SYSID, COMPID, arm=True))
    assert ack.result == mavlink2.MAV_RESULT_DENIED
    assert not link.handler.armed and calls == [] and len(texts) == 1 and "denied" in texts[0]
    ack, _ = link.command(arm_disarm_command(SYSID, COMPID, arm=True, force=True))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and link.handler.armed and calls == [True]


def test_arm_with_an_invalid_param1_is_denied() -> None:
    link = Link(CommandHandler(SYSID, COMPID))
    cmd = CommandLong(SYSID, COMPID, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                      (0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    ack, texts = link.command(cmd)
    assert ack.result == mavlink2.MAV_RESULT_DENIED and not link.handler.armed and texts


def test_land_calls_back_and_is_accepted() -> None:
    landed: list[int] = []
    link = Link(CommandHandler(SYSID, COMPID, on_land=lambda: landed.append(1)))
    ack, _ = link.command(land_command(SYSID, COMPID))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and landed == [1]
    # Without a land callback the component cannot land: UNSUPPORTED.
    ack, _ = Link(CommandHandler(SYSID, COMPID)).command(land_command(SYSID, COMPID))
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED


def test_unknown_commands_are_unsupported_and_registered_ones_handled() -> None:
    link = Link(CommandHandler(SYSID, COMPID))
    for command in (mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_CMD_NAV_TAKEOFF, 31_000):
        ack, _ = link.command(CommandLong(SYSID, COMPID, command))
        assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    link.handler.register(mavlink2.MAV_CMD_NAV_TAKEOFF, lambda cmd: "temporarily_rejected")
    ack, _ = link.command(CommandLong(SYSID, COMPID, mavlink2.MAV_CMD_NAV_TAKEOFF))
    assert ack.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    link.handler.register(mavlink2.MAV_CMD_NAV_TAKEOFF, lambda cmd: "maybe")
    ack, notes = link.command(CommandLong(SYSID, COMPID, mavlink2.MAV_CMD_NAV_TAKEOFF))
    assert ack.result == mavlink2.MAV_RESULT_FAILED and "maybe" in notes[0]


def test_a_failing_callback_is_acknowledged_as_failed() -> None:
    def broken() -> None:
        raise RuntimeError("motor controller offline")

    link = Link(CommandHandler(SYSID, COMPID, on_land=broken))
    ack, texts = link.command(land_command(SYSID, COMPID))
    assert ack.result == mavlink2.MAV_RESULT_FAILED
    assert isinstance(link.handler.last_error, RuntimeError) and "offline" in texts[0]


def test_commands_for_another_component_get_no_ack_and_broadcasts_do() -> None:
    calls: list[bool] = []
    link = Link(CommandHandler(SYSID, COMPID, on_arm=calls.append))
    for target in ((SYSID + 1, COMPID), (SYSID, COMPID + 1), (SYSID + 1, 0)):
        assert link.exchange(command_long_to_msg(arm_disarm_command(*target, arm=True))) == []
    assert calls == [] and link.handler.ignored == 3 and link.handler.commands == 0
    ack, _ = link.command(arm_disarm_command(0, 0, arm=True))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and calls == [True]


def test_position_target_in_ned_becomes_the_paper_frame_setpoint() -> None:
    got: list[PositionTarget] = []
    link = Link(CommandHandler(SYSID, COMPID, on_setpoint=got.append))
    assert link.exchange(target_msg(0.2, -1.4, -0.8, yaw=0.3)) == []  # no ack in MAVLink
    (t,) = got
    assert t.position_m == pytest.approx((0.2, 1.4, 0.8), abs=1e-6)  # z up, y to the left
    assert t.position_m[2] == -f32(-0.8)
    assert t.yaw_rad == pytest.approx(-0.3, abs=1e-6)  # ψ about z up
    assert (t.t_us, t.source_system, t.source_component) == (1_234_000, GCS_SYSID, GCS_COMPID)
    assert link.handler.setpoints_accepted == 1


def test_ignored_axes_keep_the_current_setpoint() -> None:
    got: list[PositionTarget] = []
    link = Link(CommandHandler(SYSID, COMPID, on_setpoint=got.append))
    mask = (IGNORE_VEL_ACC | IGNORE_YAW_RATE | mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
            | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
    link.exchange(target_msg(math.nan, 5.0, -0.8, yaw=2.0, mask=mask))
    (t,) = got
    assert t.position_m[:2] == (None, None) and t.yaw_rad is None
    assert t.merged((0.0, 1.4, 0.6), 0.1) == ((0.0, 1.4, -f32(-0.8)), 0.1)
    # Everything ignored: nothing to do, no callback.
    link.exchange(target_msg(0.0, 0.0, 0.0, mask=0xFFF))
    assert len(got) == 1


def test_unusable_position_targets_are_refused_with_a_reason() -> None:
    got: list[PositionTarget] = []
    link = Link(CommandHandler(SYSID, COMPID, on_setpoint=got.append))
    (text,) = texts(link.exchange(target_msg(0.0, 0.0, -0.8, frame=mavlink2.MAV_FRAME_BODY_NED)))
    assert "frame" in text
    (text,) = texts(link.exchange(target_msg(0.0, math.nan, -0.8)))
    assert "y is nan" in text
    assert link.exchange(target_msg(0.0, 0.0, -0.8, target=(SYSID, COMPID + 1))) == []
    assert got == [] and link.handler.setpoints_rejected == 2 and link.handler.ignored == 1
    with pytest.raises(ValueError):
        msg_to_position_target(command_long_to_msg(land_command(SYSID)))


def test_position_target_through_the_parameter_tables_is_range_checked() -> None:
    """The recommended wiring: a target writes SP_* into the owning MCUs' tables, whose range
    checks can refuse it (ValueError → STATUSTEXT, nothing changed)."""
    gains, sp = ControlGains(), (0.0, 1.4, 0.6)
    t1 = ParamTable.from_gains(gains, "mcu1", setpoint_m=sp)
    t2 = ParamTable.from_gains(gains, "mcu2", setpoint_m=sp)

    def on_setpoint(target: PositionTarget) -> None:
        (x, y, z), yaw = target.merged((t2["SP_X"], t2["SP_Y"], t1["SP_Z"]), t1["SP_YAW"])
        for table, name, value in ((t2, "SP_X", x), (t2, "SP_Y", y), (t1, "SP_Z", z),
                                   (t1, "SP_YAW", yaw)):
            reason = table.check(name, value)
            if reason is not None:
                raise ValueError(reason)
        t2.set("SP_X", x), t2.set("SP_Y", y), t1.set("SP_Z", z), t1.set("SP_YAW", yaw)

    link = Link(CommandHandler(SYSID, COMPID, on_setpoint=on_setpoint))
    assert link.exchange(target_msg(0.0, -1.4, -0.8)) == []
    assert t1["SP_Z"] == pytest.approx(0.8, abs=1e-6) and t2["SP_Y"] == pytest.approx(1.4)
    (text,) = texts(link.exchange(target_msg(0.0, -1.4, 0.5)))  # NED z = +0.5: underground
    assert "SP_Z" in text and t1["SP_Z"] == pytest.approx(0.8, abs=1e-6)
    assert link.handler.setpoints_accepted == 1 and link.handler.setpoints_rejected == 1
