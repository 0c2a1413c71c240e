"""MCU parameters over MAVLink: the tables each MCU owns, and the parameter protocol spoken
through real bytes — a GCS endpoint and a vehicle endpoint on an in-memory byte stream."""

from __future__ import annotations

import dataclasses
import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.config import ControlGains, Mcu2Params
from firmware_sim.mavlink_params import ParamServer, ParamSpec, ParamTable
from firmware_sim.mcu2.lateral_loop import position_spd
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import motor_maps
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.mavlink_mapping import (
    param_request_list_to_msg,
    param_request_read_to_msg,
    param_set_to_msg,
)
from protocol.records import PositionMeasurement
from protocol.telemetry_records import ParamRequestList, ParamRequestRead, ParamSet
from protocol.transports import InMemoryPair

SYSID, COMPID = 1, 2
GCS_SYSID, GCS_COMPID = 255, 190
SETPOINT = (0.0, 1.40, 0.60)
GAINS = ControlGains()

MCU1_NAMES = ("ATT_A1", "ATT_A2", "ATT_A3", "ATT_A4", "ATT_A5", "ATT_A6", "ATT_SIGMA_A",
              "ATT_TIME_UNIT", "ATT_TRIM_TI", "ALT_B5", "ALT_B6", "ALT_SIGMA_B", "ALT_TRIM_TI",
              "SP_Z", "SP_YAW")
MCU2_NAMES = ("POS_B1", "POS_B2", "POS_B3", "POS_B4", "POS_SIGMA_B", "POS_TRIM_TI", "SP_X",
              "SP_Y")


def f32(x: float) -> float:
    """What a float becomes after one trip through a REAL32 field."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


class Link:
    """A GCS and a vehicle component connected by an in-memory byte stream."""

    def __init__(self, server: ParamServer) -> None:
        a, b = InMemoryPair("modem")
        self.gcs = MavlinkEndpoint(a, GCS_SYSID, GCS_COMPID)
        self.vehicle = MavlinkEndpoint(b, server.sysid, server.compid)
        self.server = server

    def exchange(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        """Send `msg` from the GCS, let the vehicle answer everything it got, return replies."""
        self.gcs.send(msg)
        for received in self.vehicle.poll():
            for reply in self.server.handle(received):
                self.vehicle.send(reply)
        replies = self.gcs.poll()
        assert self.gcs.bad_frames == 0 and self.vehicle.bad_frames == 0
        return replies


def mcu2_link() -> tuple[Link, ParamTable]:
    table = ParamTable.from_gains(GAINS, "mcu2", setpoint_m=SETPOINT)
    return Link(ParamServer(table, SYSID, COMPID)), table


def of_type(msgs: list[mavlink2.MAVLink_message], kind: str) -> list[mavlink2.MAVLink_message]:
    return [m for m in msgs if m.get_type() == kind]


def param_set(name: str, value: float,
              target: tuple[int, int] = (SYSID, COMPID)) -> mavlink2.MAVLink_param_set_message:
    return param_set_to_msg(ParamSet(target[0], target[1], name, value))


# -- the tables ---------------------------------------------------------------------------


def test_each_mcu_owns_the_parameters_its_laws_use() -> None:
    t1 = ParamTable.from_gains(GAINS, "mcu1", setpoint_m=SETPOINT, setpoint_yaw_rad=0.25)
    t2 = ParamTable.from_gains(GAINS, "mcu2", setpoint_m=SETPOINT)
    assert t1.names() == MCU1_NAMES and t2.names() == MCU2_NAMES
    assert t1["ATT_A4"] == GAINS.a4 and t1["ALT_SIGMA_B"] == GAINS.sigma_b
    assert t1["SP_Z"] == SETPOINT[2] and t1["SP_YAW"] == 0.25
    wrapped = ParamTable.from_gains(GAINS, "mcu1", setpoint_m=SETPOINT, setpoint_yaw_rad=4.0)
    assert wrapped["SP_YAW"] == pytest.approx(4.0 - 2 * math.pi)
    with pytest.raises(ValueError, match="SP_Y"):
        ParamTable.from_gains(GAINS, "mcu2", setpoint_m=(0.0, 80.0, 0.6))
    assert t2["POS_B2"] == GAINS.b2 and t2["POS_SIGMA_B"] == GAINS.sigma_b
    assert (t2["SP_X"], t2["SP_Y"]) == SETPOINT[:2]
    # Every ControlGains field is tunable on exactly the MCU(s) that use it.
    owned1 = {t1.spec(n).gains_field for n in t1} - {None}
    owned2 = {t2.spec(n).gains_field for n in t2} - {None}
    # (`reading` is a choice of interpretation, not a number to tune in flight.)
    assert owned1 | owned2 == {f.name for f in dataclasses.fields(ControlGains)} - {"reading"}
    assert owned1 & owned2 == {"sigma_b", "position_integral_time_s"}  # each its own copy
    assert all(len(n) <= 16 for n in (*t1, *t2))


def test_exposing_a_table_changes_nothing_until_written() -> None:
    for owner in ("mcu1", "mcu2"):
        table = ParamTable.from_gains(GAINS, owner, setpoint_m=SETPOINT)  # type: ignore[arg-type]
        assert table.apply_to_gains(GAINS) is GAINS
        assert table.apply_to_setpoint(SETPOINT, 0.0) == (SETPOINT, 0.0)


def test_a_write_changes_only_the_owners_gains_and_setpoint() -> None:
    t1 = ParamTable.from_gains(GAINS, "mcu1", setpoint_m=SETPOINT)
    seen: list[tuple[str, float]] = []
    t1.subscribe(lambda n, v: seen.append((n, v)))
    t1.set("ALT_SIGMA_B", 9.5)
    t1.set("SP_Z", 0.8)
    t1.set("SP_YAW", -0.1)
    t1.set("SP_Z", 0.8)  # same value: no second notification
    assert seen == [("ALT_SIGMA_B", 9.5), ("SP_Z", 0.8), ("SP_YAW", -0.1)]
    g1 = t1.apply_to_gains(GAINS)
    assert g1.sigma_b == 9.5 and g1.b2 == GAINS.b2 and GAINS.sigma_b == 250.0
    assert t1.apply_to_setpoint((0.1, 1.4, 0.6), 0.0) == ((0.1, 1.4, 0.8), -0.1)


def test_out_of_range_writes_are_refused_and_leave_everything_unchanged() -> None:
    table = ParamTable.from_gains(GAINS, "mcu1", setpoint_m=SETPOINT)
    seen: list[str] = []
    table.subscribe(lambda n, v: seen.append(n))
    for name, bad in (("ATT_A4", 0.0), ("ATT_A4", -1.0), ("ATT_A4", 1e6),
                      ("ATT_A4", math.nan), ("SP_Z", -0.1), ("SP_YAW", 4.0)):
        assert table.check(name, bad) is not None
        with pytest.raises(ValueError, match=name):
            table.set(name, bad)
    with pytest.raises(KeyError):
        table.set("POS_B2", 1.0)  # MCU2's, not in MCU1's table
    assert seen == [] and table["ATT_A4"] == GAINS.a4 and table["SP_Z"] == SETPOINT[2]


def test_param_spec_rejects_bad_definitions() -> None:
    with pytest.raises(ValueError, match="16"):
        ParamSpec("A" * 17, 0.0, 1.0)
    with pytest.raises(ValueError, match="minimum"):
        ParamSpec("X", 2.0, 1.0)
    with pytest.raises(ValueError, match="ControlGains"):
        ParamSpec("X", 0.0, 1.0, gains_field="nope")
    table = ParamTable()
    table.add(ParamSpec("X", 0.0, 1.0), 0.5)
    with pytest.raises(ValueError, match="already"):
        table.add(ParamSpec("X", 0.0, 1.0), 0.5)


# -- the protocol over bytes --------------------------------------------------------------


def test_request_list_returns_every_parameter_once_with_index_and_count() -> None:
    link, table = mcu2_link()
    replies = link.exchange(param_request_list_to_msg(ParamRequestList(SYSID, COMPID)))
    values = of_type(replies, "PARAM_VALUE")
    assert len(values) == len(replies) == len(table)
    assert [m.param_index for m in values] == list(range(len(table)))
    assert all(m.param_count == len(table) for m in values)
    assert len({m.param_id for m in values}) == len(table)
    assert tuple(m.param_id for m in values) == table.names()
    assert all(m.param_type == mavlink2.MAV_PARAM_TYPE_REAL32 for m in values)
    assert all(m.param_value == f32(table[m.param_id]) for m in values)
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (SYSID, COMPID) for m in values)


def test_read_by_id_and_by_index() -> None:
    link, table = mcu2_link()
    (by_id,) = link.exchange(param_request_read_to_msg(ParamRequestRead(SYSID, COMPID, "POS_B4")))
    assert (by_id.param_id, by_id.param_index) == ("POS_B4", table.index_of("POS_B4"))
    assert by_id.param_value == f32(GAINS.b4) and by_id.param_count == len(table)
    # An index ≥ 0 wins over the id (the spec: the id is then ignored).
    (by_index,) = link.exchange(
        param_request_read_to_msg(ParamRequestRead(SYSID, COMPID, "POS_B4", index=5)))
    assert (by_index.param_id, by_index.param_index) == (table.name_at(5), 5)
    assert link.exchange(param_request_read_to_msg(ParamRequestRead(SYSID, COMPID, "NOPE"))) == []
    assert link.exchange(param_request_read_to_msg(
        ParamRequestRead(SYSID, COMPID, index=len(table)))) == []


def test_set_echoes_the_new_value_and_changes_what_mcu2_flies_with() -> None:
    """PARAM_SET → PARAM_VALUE echo, and the real MCU2 program uses the new gain and setpoint
    on its next release (the integration the module recommends: replace `mcu2.gains`)."""
    vehicle = VehicleParams()
    mcu2 = Mcu2(Mcu2Params(), GAINS, vehicle, motor_maps(RotorParams()), lambda i, v: None,
                lambda t, m: None, SETPOINT)
    link, table = mcu2_link()

    def apply(name: str, value: float) -> None:
        mcu2.gains = table.apply_to_gains(mcu2.gains)
        mcu2.setpoint, _ = table.apply_to_setpoint(mcu2.setpoint, 0.0)

    table.subscribe(apply)
    (echo,) = link.exchange(param_set("POS_B2", 2.5))
    assert (echo.get_type(), echo.param_id, echo.param_value) == ("PARAM_VALUE", "POS_B2", 2.5)
    assert echo.param_index == table.index_of("POS_B2") and echo.param_count == len(table)
    (echo_x,) = link.exchange(param_set("SP_X", 0.1))
    assert echo_x.param_value == f32(0.1) and table["SP_X"] == f32(0.1)
    assert table["POS_B2"] == 2.5 and link.server.sets_accepted == 2
    assert mcu2.gains.b2 == 2.5 and mcu2.gains.b1 == GAINS.b1 and mcu2.setpoint[0] == f32(0.1)

    mcu2.lateral_loop(60_000, PositionMeasurement(10_000, (0.3, 1.2, 0.6), None, "ideal"))
    est = mcu2.last_estimate
    assert est is not None
    g = mcu2.gains
    expected = position_spd(est.position[:2], est.velocity[:2], (f32(0.1), SETPOINT[1]),
                            (g.b1, g.b2, g.b3, g.b4), g.sigma_b)
    assert mcu2.accel_cmd[:2] == pytest.approx(expected, rel=1e-12)
    # A second list shows the new values to every GCS.
    values = link.exchange(param_request_list_to_msg(ParamRequestList(SYSID, COMPID)))
    assert {m.param_id: m.param_value for m in values}["POS_B2"] == 2.5


def test_refused_set_echoes_the_unchanged_value_with_a_reason() -> None:
    link, table = mcu2_link()
    changes: list[str] = []
    table.subscribe(lambda n, v: changes.append(n))
    for bad in (-1.0, 0.0, 5000.0, math.inf):
        replies = link.exchange(param_set("POS_B2", bad))
        (echo,) = of_type(replies, "PARAM_VALUE")
        assert (echo.param_id, echo.param_value) == ("POS_B2", f32(GAINS.b2))
        (text,) = of_type(replies, "STATUSTEXT")
        assert "POS_B2" in text.text and text.severity == mavlink2.MAV_SEVERITY_WARNING
    assert table["POS_B2"] == GAINS.b2 and changes == [] and link.server.sets_rejected == 4
    # A non-REAL32 write is refused the same way.
    msg = param_set("POS_B2", 2.0)
    msg.param_type = mavlink2.MAV_PARAM_TYPE_INT32
    (echo,) = of_type(link.exchange(msg), "PARAM_VALUE")
    assert echo.param_value == f32(GAINS.b2)


def test_set_of_an_unknown_parameter_only_reports_it() -> None:
    link, _ = mcu2_link()
    replies = link.exchange(param_set("ATT_A1", 1.0))  # MCU1's parameter, not MCU2's
    assert of_type(replies, "PARAM_VALUE") == []
    (text,) = of_type(replies, "STATUSTEXT")
    assert "ATT_A1" in text.text
    quiet = ParamServer(ParamTable(), SYSID, COMPID, status_text=False)
    assert quiet.handle(param_set("ATT_A1", 1.0)) == []


def test_messages_for_another_component_are_ignored_and_broadcasts_answered() -> None:
    link, table = mcu2_link()
    for target in ((SYSID + 1, COMPID), (SYSID, COMPID + 1), (SYSID + 1, 0)):
        assert link.exchange(param_request_list_to_msg(ParamRequestList(*target))) == []
        assert link.exchange(param_request_read_to_msg(
            ParamRequestRead(*target, "POS_B2"))) == []
        assert link.exchange(param_set("POS_B2", 2.0, target)) == []
    assert table["POS_B2"] == GAINS.b2 and link.server.ignored == 9
    assert len(link.exchange(param_request_list_to_msg(ParamRequestList(0, 0)))) == len(table)
    assert len(link.exchange(param_request_list_to_msg(ParamRequestList(SYSID, 0)))) == len(table)
    (echo,) = link.exchange(param_set("POS_B2", 2.0, (0, 0)))
    assert echo.param_value == 2.0


def test_a_sixteen_character_id_survives_the_wire() -> None:
    name = "SIXTEEN_CHARS_ID"
    assert len(name) == 16
    table = ParamTable()
    table.add(ParamSpec("FIRST", 0.0, 1.0), 0.5)
    table.add(ParamSpec(name, -1.0, 1.0), 0.25)
    link = Link(ParamServer(table, SYSID, COMPID))
    (read,) = link.exchange(param_request_read_to_msg(ParamRequestRead(SYSID, COMPID, name)))
    assert (read.param_id, read.param_index, read.param_value) == (name, 1, 0.25)
    (echo,) = link.exchange(param_set(name, -0.5))
    assert (echo.param_id, echo.param_value) == (name, -0.5) and table[name] == -0.5


def test_other_messages_are_not_answered() -> None:
    link, _ = mcu2_link()
    hb = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                            0, 0, 0, 3)
    assert link.exchange(hb) == [] and link.server.ignored == 0
