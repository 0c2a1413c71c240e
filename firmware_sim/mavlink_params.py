"""The MCUs' tunable parameters and the MAVLink parameter protocol that exposes them.

Each MCU owns the Table I gains and saturations its own law uses (section VI) and the part
of the setpoint it servoes on; a ground station reads and tunes them with the standard
parameter protocol (https://mavlink.io/en/services/parameter.html):

* `ParamSpec` — one parameter's name (≤ 16 ASCII characters, the PARAM_* id field), its
  admissible interval and what it means;
* `ParamTable` — the ordered table of one component's float parameters (the order is the
  protocol's ``param_index``), validating every write and telling listeners what changed;
  `ParamTable.from_gains` builds MCU1's or MCU2's table from `ControlGains` and the setpoint,
  and `apply_to_gains` / `apply_to_setpoint` give back what the MCU program must now use;
* `ParamServer` — answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET addressed to
  its (system, component) with PARAM_VALUEs (plus a STATUSTEXT saying why a write was
  refused).

All values are MAV_PARAM_TYPE_REAL32 and SI in the paper's frames: gains in s⁻¹ / s⁻²,
saturations in rad/s² and m/s², the setpoint in metres in the inertial frame (z **up**) and
its yaw ψ_d in radians. The table stores Python floats: a value set over the wire has already
been rounded to float32 by the message, while the defaults keep the configuration's exact
values, so exposing a table changes nothing in a flight until someone writes to it.

Messages are built and read only through `protocol.mavlink_mapping`; the server returns them
unsent, for the caller's `MavlinkEndpoint` to pack with the component's own ids.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.config import ControlGains
from firmware_sim.mavlink_component import AddressedComponent
from protocol.frames import wrap_pi
from protocol.mavlink_mapping import (
    PARAM_ID_LEN,
    msg_to_param_request_list,
    msg_to_param_request_read,
    msg_to_param_set,
    param_value_to_msg,
    status_text_to_msgs,
)
from protocol.telemetry_records import ParamValue, StatusText

Message = mavlink2.MAVLink_message
ChangeCallback = Callable[[str, float], None]
Owner = Literal["mcu1", "mcu2"]
OWNERS: tuple[str, ...] = ("mcu1", "mcu2")

# Sanity bounds against typing errors at a ground station, wide enough for any configuration
# worth flying (a configured value outside them makes `from_gains` fail, naming it).
_GAIN_MAX = 1000.0  # s⁻¹ / s⁻²: Table I's gains are 0.3..3.2
_SIGMA_MAX = 10_000.0  # rad/s², m/s²: Table II prints 150 and 250
_SP_XY_MAX_M = 50.0  # |x_d|, |y_d|: the flight area around the target
_SP_Z_MAX_M = 50.0  # z_d above the ground (z up)


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: its MAVLink id, the interval it may take and what it stands for.

    The interval is ``[minimum, maximum]``, or ``(minimum, maximum]`` with
    `exclusive_minimum` — the sPD gains must be strictly positive for s² + a·s + b to be
    stable, which an inclusive bound cannot say. `gains_field` names the `ControlGains`
    field the parameter sets (None for setpoint parameters).
    """

    name: str
    minimum: float
    maximum: float
    exclusive_minimum: bool = False
    gains_field: str | None = None
    units: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > PARAM_ID_LEN:
            raise ValueError(f"parameter name {self.name!r} must be 1..{PARAM_ID_LEN} characters")
        if not self.name.isascii() or not self.name.isprintable():
            raise ValueError(f"parameter name {self.name!r} must be printable ASCII")
        if not (math.isfinite(self.minimum) and math.isfinite(self.maximum)):
            raise ValueError(f"{self.name}: bounds must be finite")
        if self.minimum > self.maximum:
            raise ValueError(f"{self.name}: minimum {self.minimum} > maximum {self.maximum}")
        if self.gains_field is not None and self.gains_field not in _GAIN_FIELDS:
            raise ValueError(f"{self.name}: {self.gains_field!r} is not a ControlGains field")

    def interval(self) -> str:
        """The admissible interval in mathematical notation, for messages."""
        left = "(" if self.exclusive_minimum else "["
        return f"{left}{self.minimum:g}, {self.maximum:g}]"

    def check(self, value: float) -> str | None:
        """Why `value` may not be stored (a short, human-readable reason), or None if it may."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"{self.name}: {value!r} is not a number"
        value = float(value)
        if not math.isfinite(value):
            return f"{self.name}: {value} is not finite"
        below = value <= self.minimum if self.exclusive_minimum else value < self.minimum
        if below or value > self.maximum:
            return f"{self.name}: {value:g} outside {self.interval()}"
        return None


_GAIN_FIELDS = frozenset(f.name for f in dataclasses.fields(ControlGains))


def _gain(name: str, field: str, units: str, description: str, maximum: float) -> ParamSpec:
    return ParamSpec(name, 0.0, maximum, exclusive_minimum=True, gains_field=field,
                     units=units, description=description)


# Every gain parameter, keyed by its ControlGains field (sigma_b has one per MCU: each holds
# its own copy, as the two Rabbit processors of the paper would).
_ATT = {
    "a1": _gain("ATT_A1", "a1", "1/s", "yaw rate gain of (57)", _GAIN_MAX),
    "a2": _gain("ATT_A2", "a2", "1/s^2", "yaw angle gain of (57)", _GAIN_MAX),
    "a3": _gain("ATT_A3", "a3", "1/s", "pitch rate gain of (58)", _GAIN_MAX),
    "a4": _gain("ATT_A4", "a4", "1/s^2", "pitch angle gain of (58)", _GAIN_MAX),
    "a5": _gain("ATT_A5", "a5", "1/s", "roll rate gain of (59)", _GAIN_MAX),
    "a6": _gain("ATT_A6", "a6", "1/s^2", "roll angle gain of (59)", _GAIN_MAX),
    "sigma_a": _gain("ATT_SIGMA_A", "sigma_a", "rad/s^2", "attitude saturation of (57)-(59)",
                     _SIGMA_MAX),
    # How the printed gains are read (control.reading "airframe"; firmware_sim/config.py).
    "attitude_time_unit_s": ParamSpec("ATT_TIME_UNIT", 0.001, 1.0, units="s",
                                      gains_field="attitude_time_unit_s",
                                      description="time unit of the pitch/roll gains a3-a6"),
    "attitude_integral_time_s": ParamSpec("ATT_TRIM_TI", 0.0, 1000.0, units="s",
                                          gains_field="attitude_integral_time_s",
                                          description="trim integral time of (57)-(59), 0=off"),
}
_ALT = {
    "b5": _gain("ALT_B5", "b5", "1/s", "vertical rate gain of (69)", _GAIN_MAX),
    "b6": _gain("ALT_B6", "b6", "1/s^2", "altitude gain of (69)", _GAIN_MAX),
    "sigma_b": _gain("ALT_SIGMA_B", "sigma_b", "m/s^2", "MCU1's copy of sigma_b, for (69)",
                     _SIGMA_MAX),
    "position_integral_time_s": ParamSpec("ALT_TRIM_TI", 0.0, 1000.0, units="s",
                                          gains_field="position_integral_time_s",
                                          description="trim integral time of (69), 0=off"),
}
_POS = {
    "b1": _gain("POS_B1", "b1", "1/s", "x rate gain of (67)", _GAIN_MAX),
    "b2": _gain("POS_B2", "b2", "1/s^2", "x position gain of (67)", _GAIN_MAX),
    "b3": _gain("POS_B3", "b3", "1/s", "y rate gain of (68)", _GAIN_MAX),
    "b4": _gain("POS_B4", "b4", "1/s^2", "y position gain of (68)", _GAIN_MAX),
    "sigma_b": _gain("POS_SIGMA_B", "sigma_b", "m/s^2", "MCU2's sigma_b, for (67)-(68)",
                     _SIGMA_MAX),
    "position_integral_time_s": ParamSpec("POS_TRIM_TI", 0.0, 1000.0, units="s",
                                          gains_field="position_integral_time_s",
                                          description="trim integral time of (67)-(68), 0=off"),
}
SP_X = ParamSpec("SP_X", -_SP_XY_MAX_M, _SP_XY_MAX_M, units="m",
                 description="setpoint x_d, inertial paper frame")
SP_Y = ParamSpec("SP_Y", -_SP_XY_MAX_M, _SP_XY_MAX_M, units="m",
                 description="setpoint y_d, inertial paper frame")
SP_Z = ParamSpec("SP_Z", 0.0, _SP_Z_MAX_M, units="m",
                 description="setpoint z_d, inertial paper frame (z up)")
SP_YAW = ParamSpec("SP_YAW", -math.pi, math.pi, units="rad",
                   description="setpoint yaw psi_d of (57), paper frame")
_SETPOINT_AXES = {"SP_X": 0, "SP_Y": 1, "SP_Z": 2}


class ParamTable:
    """An ordered table of named float parameters with validated writes and change listeners.

    The insertion order is the parameter protocol's ``param_index`` (0..count−1) and never
    changes, so a ground station can re-request a missing index after a loss. A write that
    passes its `ParamSpec` stores the value and, if the value changed, calls every listener
    with ``(name, new_value)`` in registration order — that is how the owning MCU learns it
    must use new gains. A refused write leaves the table untouched.
    """

    def __init__(self, on_change: ChangeCallback | None = None) -> None:
        self._specs: dict[str, ParamSpec] = {}
        self._values: dict[str, float] = {}
        self._order: list[str] = []
        self._listeners: list[ChangeCallback] = []
        if on_change is not None:
            self._listeners.append(on_change)

    # -- building --------------------------------------------------------------------------

    def add(self, spec: ParamSpec, value: float) -> None:
        """Append `spec` with its initial `value` (ValueError if invalid or a duplicate)."""
        if spec.name in self._specs:
            raise ValueError(f"parameter {spec.name!r} is already in the table")
        reason = spec.check(value)
        if reason is not None:
            raise ValueError(reason)
        self._specs[spec.name] = spec
        self._values[spec.name] = float(value)
        self._order.append(spec.name)

    @classmethod
    def from_gains(
        cls,
        gains: ControlGains,
        owner: Owner,
        *,
        setpoint_m: Sequence[float],
        setpoint_yaw_rad: float = 0.0,
        on_change: ChangeCallback | None = None,
    ) -> ParamTable:
        """The table of the parameters `owner` ("mcu1" or "mcu2") uses, at their current values.

        MCU1 (attitude (57)–(59), altitude (69)): ATT_A1..ATT_A6, ATT_SIGMA_A, ALT_B5, ALT_B6,
        ALT_SIGMA_B (its own σ_b), SP_Z, SP_YAW. MCU2 (position (67)–(68)): POS_B1..POS_B4,
        POS_SIGMA_B, SP_X, SP_Y. `setpoint_m` is the paper-frame (x, y, z) setpoint in
        metres; only the axes the owner servoes on become parameters. The yaw is wrapped to
        (−π, π]. A value outside its parameter's interval is a ValueError naming it.
        """
        if owner not in OWNERS:
            raise ValueError(f"owner must be one of {OWNERS}, not {owner!r}")
        if len(setpoint_m) != 3:
            raise ValueError(f"setpoint_m must be (x, y, z), got {setpoint_m!r}")
        table = cls(on_change)
        if owner == "mcu1":
            for spec in (*_ATT.values(), *_ALT.values()):
                table.add(spec, getattr(gains, spec.gains_field))  # type: ignore[arg-type]
            table.add(SP_Z, setpoint_m[2])
            table.add(SP_YAW, wrap_pi(float(setpoint_yaw_rad)))
        else:
            for spec in _POS.values():
                table.add(spec, getattr(gains, spec.gains_field))  # type: ignore[arg-type]
            table.add(SP_X, setpoint_m[0])
            table.add(SP_Y, setpoint_m[1])
        return table

    def subscribe(self, callback: ChangeCallback) -> None:
        """Call `callback(name, value)` after every write that changes a value."""
        self._listeners.append(callback)

    # -- reading ---------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._order))

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> tuple[str, ...]:
        """Parameter names in index order."""
        return tuple(self._order)

    def spec(self, name: str) -> ParamSpec:
        """The `ParamSpec` of `name` (KeyError if unknown)."""
        return self._specs[name]

    def index_of(self, name: str) -> int:
        """The ``param_index`` of `name` (KeyError if unknown)."""
        if name not in self._specs:
            raise KeyError(name)
        return self._order.index(name)

    def name_at(self, index: int) -> str:
        """The name at ``param_index`` `index` (IndexError outside 0..len−1)."""
        if not 0 <= index < len(self._order):
            raise IndexError(f"parameter index {index} outside 0..{len(self._order) - 1}")
        return self._order[index]

    def as_dict(self) -> dict[str, float]:
        """Name → value in index order (JSON-ready)."""
        return {n: self._values[n] for n in self._order}

    # -- writing ---------------------------------------------------------------------------

    def check(self, name: str, value: float) -> str | None:
        """Why writing `value` to `name` would be refused, or None if it would be stored."""
        spec = self._specs.get(name)
        if spec is None:
            return f"{name}: no such parameter"
        return spec.check(value)

    def set(self, name: str, value: float) -> float:
        """Store `value` in `name` and tell the listeners; returns the stored value.

        KeyError for an unknown name, ValueError (with the reason) for a value outside the
        parameter's interval; in both cases nothing changes.
        """
        if name not in self._specs:
            raise KeyError(name)
        reason = self._specs[name].check(value)
        if reason is not None:
            raise ValueError(reason)
        value = float(value)
        old = self._values[name]
        self._values[name] = value
        if value != old:
            for callback in tuple(self._listeners):
                callback(name, value)
        return value

    # -- what the MCU uses -------------------------------------------------------------------

    def apply_to_gains(self, gains: ControlGains) -> ControlGains:
        """`gains` with every field this table owns replaced by the table's value.

        Fields the table does not own (the other MCU's gains) are kept, so each MCU can hold
        its own `ControlGains` and refresh it from its own table. Returns `gains` itself when
        nothing differs (no new object, nothing for the program to notice).
        """
        changes = {
            spec.gains_field: self._values[name]
            for name, spec in self._specs.items()
            if spec.gains_field is not None
            and getattr(gains, spec.gains_field) != self._values[name]
        }
        return dataclasses.replace(gains, **changes) if changes else gains

    def apply_to_setpoint(
        self, position_m: Sequence[float], yaw_rad: float
    ) -> tuple[tuple[float, float, float], float]:
        """(position, yaw) with the axes this table owns (SP_X/Y/Z, SP_YAW) replaced."""
        if len(position_m) != 3:
            raise ValueError(f"position_m must be (x, y, z), got {position_m!r}")
        pos = [float(v) for v in position_m]
        for name, axis in _SETPOINT_AXES.items():
            if name in self._values:
                pos[axis] = self._values[name]
        yaw = self._values.get("SP_YAW", float(yaw_rad))
        return (pos[0], pos[1], pos[2]), yaw


class ParamServer(AddressedComponent):
    """The parameter protocol of one component, answering from a `ParamTable`.

    `handle(msg)` returns the messages to send back (unsent, possibly none):

    * PARAM_REQUEST_LIST → every parameter as PARAM_VALUE, indices 0..count−1 in order;
    * PARAM_REQUEST_READ → that parameter's PARAM_VALUE: by ``param_index`` when it is ≥ 0
      (the id is then ignored), by ``param_id`` when it is −1; nothing for an unknown one;
    * PARAM_SET → the value is validated and written (listeners run before the reply), and
      the PARAM_VALUE echo carries the value now stored: the new one, or on refusal the
      unchanged current one — with a STATUSTEXT (severity warning) giving the reason when
      `status_text` is on. An unknown id has no value to echo: STATUSTEXT only.

    Messages addressed to another system or component are ignored (counted in `ignored`);
    a target of 0 is a broadcast. Types other than the three requests return [] uncounted.
    """

    def __init__(self, table: ParamTable, sysid: int, compid: int, *,
                 status_text: bool = True) -> None:
        super().__init__(sysid, compid)
        self.table = table
        self.status_text = status_text
        self.sets_accepted = 0
        self.sets_rejected = 0

    def value_msg(self, name: str) -> mavlink2.MAVLink_param_value_message:
        """The PARAM_VALUE of `name` with its index and the table's count."""
        t = self.table
        return param_value_to_msg(ParamValue(name, t[name], t.index_of(name), len(t)))

    def all_value_msgs(self) -> list[mavlink2.MAVLink_param_value_message]:
        """Every PARAM_VALUE in index order (also what a vehicle may send unrequested)."""
        return [self.value_msg(n) for n in self.table.names()]

    def handle(self, msg: Message) -> list[Message]:
        """The replies to one received message (see the class docstring)."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            req = msg_to_param_request_list(msg)
            if not self._for_us(req.target_system, req.target_component):
                return []
            return list(self.all_value_msgs())
        if kind == "PARAM_REQUEST_READ":
            read = msg_to_param_request_read(msg)
            if not self._for_us(read.target_system, read.target_component):
                return []
            return self._read(read.name, read.index)
        if kind == "PARAM_SET":
            pset = msg_to_param_set(msg)
            if not self._for_us(pset.target_system, pset.target_component):
                return []
            return self._set(pset.name, pset.value, int(msg.param_type))
        return []

    def _read(self, name: str, index: int) -> list[Message]:
        if index >= 0:
            if index >= len(self.table):
                return []
            return [self.value_msg(self.table.name_at(index))]
        if index == -1 and name in self.table:
            return [self.value_msg(name)]
        return []

    def _set(self, name: str, value: float, param_type: int) -> list[Message]:
        if name not in self.table:
            self.sets_rejected += 1
            return self._warn(f"PARAM_SET {name}: no such parameter")
        if param_type != mavlink2.MAV_PARAM_TYPE_REAL32:
            reason: str | None = f"{name}: type {param_type} is not REAL32"
        else:
            reason = self.table.check(name, value)
        if reason is None:
            self.table.set(name, value)
            self.sets_accepted += 1
            return [self.value_msg(name)]
        self.sets_rejected += 1
        return [self.value_msg(name), *self._warn(f"PARAM_SET {reason}")]

    def _warn(self, text: str) -> list[Message]:
        if not self.status_text:
            return []
        return list(status_text_to_msgs(StatusText("warning", text)))
