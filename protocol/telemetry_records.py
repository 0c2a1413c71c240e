"""Typed records for the MAVLink-facing traffic that `protocol.records` does not cover.

Same rules as `protocol.records`: frozen plain data, SI units, the paper's frames (inertial z
up, body x to M1, y to M4, z up), integer-µs timestamps. Nothing here imports pymavlink: the
vehicle and the ground station build and read these, and `protocol.mavlink_mapping` alone
turns them into MAVLink messages and back. Enumerated MAVLink values are carried as the
lower-case enum name without its prefix (``"standby"`` for ``MAV_STATE_STANDBY``,
``"accepted"`` for ``MAV_RESULT_ACCEPTED``) so that records read like English and stay
independent of the dialect's numbering.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """A position/velocity estimate in the scenario (paper) frame — LOCAL_POSITION_NED."""

    t_us: int
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class MotorOutputs:
    """Pulse widths (µs) commanded to the motors, in motor order M1..Mn — SERVO_OUTPUT_RAW.

    Up to 16 outputs; the paper's octorotor uses 8 (M1..M4 main, M5..M8 lateral).
    """

    t_us: int
    pwm_us: tuple[int, ...]
    port: int = 0


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Who a node is, whether it is armed and what it is doing — HEARTBEAT.

    `vehicle_type` is a MAV_TYPE name (``"octorotor"``, ``"quadrotor"``, ``"gcs"``…);
    `state` a MAV_STATE name (``"standby"``, ``"active"``, ``"critical"``…). `flight_mode`
    (a vehicle's) is one of `mavlink_mapping.FLIGHT_MODES` (``"guided"``, ``"alt_hold"``,
    ``"land"``); when given it decides `custom_mode`, otherwise `custom_mode` travels as is.
    """

    vehicle_type: str
    armed: bool = False
    state: str = "standby"
    custom_mode: int = 0
    flight_mode: str = ""


@dataclass(frozen=True, slots=True)
class SystemStatus:
    """Health and load of the vehicle — SYS_STATUS. None means "not measured".

    Sensor masks are MAV_SYS_STATUS_SENSOR bit sets (see `mavlink_mapping.sensor_mask`).
    """

    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    load_fraction: float = 0.0  # main-loop utilisation, 0..1
    voltage_v: float | None = None
    current_a: float | None = None
    battery_remaining_pct: int | None = None
    drop_rate_comm: float = 0.0  # fraction of packets dropped, 0..1
    errors_comm: int = 0


@dataclass(frozen=True, slots=True)
class ExtendedSysState:
    """Whether the vehicle is on the ground, in the air or landing — EXTENDED_SYS_STATE.

    `landed_state` is a MAV_LANDED_STATE name (``"on_ground"``, ``"in_air"``,
    ``"landing"``, ``"takeoff"``, ``"undefined"``); `vtol_state` a MAV_VTOL_STATE name
    (``"undefined"`` for a multirotor that is not a VTOL).
    """

    landed_state: str
    vtol_state: str = "undefined"


@dataclass(frozen=True, slots=True)
class TimeSync:
    """One TIMESYNC exchange step, in µs (the wire carries ns).

    A request has ``tc1_us == 0`` and the sender's time in `ts1_us`; the reply carries the
    responder's time in `tc1_us` and echoes `ts1_us`.
    """

    tc1_us: int
    ts1_us: int


@dataclass(frozen=True, slots=True)
class CommandLong:
    """A command to a component — COMMAND_LONG. `command` is a MAV_CMD number.

    `source_system`/`source_component` are filled from the frame header on reception (who
    to acknowledge); they are ignored when sending.
    """

    target_system: int
    target_component: int
    command: int
    params: tuple[float, float, float, float, float, float, float] = (0.0,) * 7
    confirmation: int = 0
    source_system: int = 0
    source_component: int = 0


@dataclass(frozen=True, slots=True)
class CommandAck:
    """The answer to a command — COMMAND_ACK. `result` is a MAV_RESULT name."""

    command: int
    result: str
    progress: int = 0
    result_param2: int = 0
    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, slots=True)
class ParamValue:
    """One parameter's value and its place in the list — PARAM_VALUE (REAL32 only)."""

    name: str  # at most 16 ASCII characters
    value: float
    index: int
    count: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """A request to change a parameter — PARAM_SET (REAL32 only)."""

    target_system: int
    target_component: int
    name: str
    value: float


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    """A request for every parameter — PARAM_REQUEST_LIST."""

    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """A request for one parameter by name, or by index when `index` ≥ 0 — PARAM_REQUEST_READ."""

    target_system: int
    target_component: int
    name: str = ""
    index: int = -1


@dataclass(frozen=True, slots=True)
class StatusText:
    """A human-readable event — STATUSTEXT. `severity` is a MAV_SEVERITY name."""

    severity: str
    text: str


@dataclass(frozen=True, slots=True)
class VehicleTruth:
    """The simulator's true state, for analysis only — HIL_STATE_QUATERNION on the truth port.

    Paper frames: position/velocity inertial (z up); `quaternion` (w, x, y, z) rotates body
    vectors into the inertial frame; rates and specific force (what an ideal accelerometer
    reads) are in the body frame.
    """

    t_us: int
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    body_rate_rad_s: tuple[float, float, float]
    specific_force_m_s2: tuple[float, float, float]
