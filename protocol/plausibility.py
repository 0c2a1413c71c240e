"""Plausibility limits: the one place that says which decoded values a node may act on.

A MAVLink frame with a good CRC (and signature) can still carry NaN, ±inf, a position of
1e9 m or a timestamp from next week. These checks run on every decoded message at an ingress
(`protocol.rejections`), *before* the message reaches a parameter table, a command handler
or a control law, and raise `Rejected(cause)` — so nothing that fails them can put a NaN into
a filter or send the aircraft 1000 km away. The limits are configuration (`[plausibility]`
in the session TOML, `--set plausibility.max_position_m=…`):

    max_position_m      |p| of a vision fix or a position setpoint (default 1000 m)
    max_speed_m_s       |v| of a velocity in telemetry (default 100 m/s)
    max_rate_rad_s      |ω| of an angular rate in telemetry (default 50 rad/s)
    max_force_n         |u_x|, |u_y| of a lateral command on the CAN bus (default 100 N;
                        the CAN decoder uses the defaults: it has no configuration)
    max_fix_age_us      a VISION_POSITION_ESTIMATE or LANDING_TARGET whose exposure is older
                        than this at arrival is stale (default 1 s; the real path is ~40 ms)
    max_future_us       … and one stamped later than arrival + this is from the future
                        (default 50 ms: the stamps are the vehicle's own clock)
    max_command_param   |param| of a COMMAND_LONG (default 1e7; NaN is allowed there: it
                        means "default" in MAVLink's command protocol)
    max_param_value     |value| of a PARAM_SET (default 1e6; the tables check their ranges)
    forbidden_source_sysids  senders refused outright (default [0, 1]: 0 is no valid sender,
                        1 is the vehicle itself — a frame claiming to come from it is a spoof)

Why these numbers: the flight area is tens of metres, so 1000 m is generous but still
catches garbage; the timestamp window keeps a fix from the far future from moving the
position filter's time ahead so that every real fix after it looks "too old".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from protocol.modem_traffic import POSITION_FIX_TYPES
from protocol.rejections import Rejected

Message = mavlink2.MAVLink_message

# What the vehicle takes on its uplink; anything else is counted "unsupported".
UPLINK_TYPES = frozenset({
    "VISION_POSITION_ESTIMATE", "LANDING_TARGET", "HEARTBEAT", "TIMESYNC", "COMMAND_LONG",
    "SET_POSITION_TARGET_LOCAL_NED", "PARAM_SET", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
})
# Uplink messages that name a target system/component.
_ADDRESSED = frozenset({"COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_SET",
                        "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"})


@dataclass(frozen=True)
class PlausibilityLimits:
    """The `[plausibility]` section: see the module docstring for each limit and why."""

    max_position_m: float = 1000.0
    max_speed_m_s: float = 100.0
    max_rate_rad_s: float = 50.0
    max_force_n: float = 100.0
    max_fix_age_us: int = 1_000_000
    max_future_us: int = 50_000
    max_command_param: float = 1e7
    max_param_value: float = 1e6
    forbidden_source_sysids: tuple[int, ...] = (0, 1)

    def __post_init__(self) -> None:
        for name in ("max_position_m", "max_speed_m_s", "max_rate_rad_s", "max_force_n",
                     "max_command_param", "max_param_value"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.max_fix_age_us <= 0 or self.max_future_us < 0:
            raise ValueError("max_fix_age_us must be > 0 and max_future_us ≥ 0")


def finite(values: Iterable[float], what: str) -> None:
    """Rejected("nan") unless every value is a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise Rejected("nan", f"{what} is {v}")


def bounded(values: Iterable[float], limit: float, what: str) -> None:
    """Rejected("nan"/"out_of_range") unless every value is finite and the vector's norm
    is ≤ limit."""
    vals = [float(v) for v in values]
    finite(vals, what)
    if math.sqrt(sum(v * v for v in vals)) > limit:
        raise Rejected("out_of_range", f"|{what}| > {limit:g}")


def check_timestamp(stamp_us: int, now_us: int, limits: PlausibilityLimits,
                    what: str = "timestamp") -> None:
    """Rejected("stale_timestamp"/"future_timestamp") outside [now − age, now + future]."""
    if stamp_us < now_us - limits.max_fix_age_us:
        raise Rejected("stale_timestamp", f"{what} {stamp_us} µs is older than "
                       f"{limits.max_fix_age_us} µs at {now_us} µs")
    if stamp_us > now_us + limits.max_future_us:
        raise Rejected("future_timestamp", f"{what} {stamp_us} µs is after {now_us} µs")


def check_source(msg: Message, limits: PlausibilityLimits) -> None:
    """Rejected("wrong_source") for a sender this node never takes input from."""
    if msg.get_srcSystem() in limits.forbidden_source_sysids:
        raise Rejected("wrong_source", f"sysid {msg.get_srcSystem()}")


def check_uplink(msg: Message, now_us: int | None, limits: PlausibilityLimits, sysid: int,
                 compids: Iterable[int]) -> None:
    """Every check of one decoded uplink message for the vehicle (sysid, compids).

    The vehicle's radio runs it on arrival; the ground station runs the same checks before
    the modem (`groundstation.ingress`), so nothing the vehicle would refuse costs airtime.
    `now_us` is the arrival time on the clock the ground station stamps fixes with (the
    session clock); None = not known yet (a station before its first frame): a time-stamped
    message is then refused as ``no_time_reference``. Returns quietly if the message may be
    acted on.
    """
    kind = msg.get_type()
    if kind not in UPLINK_TYPES:
        raise Rejected("unsupported", kind)
    check_source(msg, limits)
    if kind in _ADDRESSED:
        ts, tc = int(msg.target_system), int(msg.target_component)
        if ts not in (0, sysid) or tc not in (0, *compids):
            raise Rejected("wrong_target", f"{kind} for {ts}:{tc}")
    if kind == "VISION_POSITION_ESTIMATE":
        bounded((msg.x, msg.y, msg.z), limits.max_position_m, "position")
        finite((msg.roll, msg.pitch), "roll/pitch")
        if math.isinf(msg.yaw):  # NaN yaw = "not measured"
            raise Rejected("nan", "yaw is inf")
        if now_us is None:
            raise Rejected("no_time_reference", "exposure stamp with no session time")
        check_timestamp(int(msg.usec), now_us, limits, "exposure")
    elif kind == "LANDING_TARGET":
        # Only what MCU2 flies on: a valid target position in the body frame (FRD).
        if int(msg.frame) != mavlink2.MAV_FRAME_BODY_FRD or int(msg.position_valid) != 1:
            raise Rejected("unsupported", f"LANDING_TARGET frame {int(msg.frame)}, "
                           f"position_valid {int(msg.position_valid)}")
        bounded((msg.x, msg.y, msg.z), limits.max_position_m, "target position")
        finite((msg.angle_x, msg.angle_y, msg.distance, msg.size_x, msg.size_y),
               "target angles")
        check_timestamp(int(msg.time_usec), now_us, limits, "exposure")
    elif kind == "COMMAND_LONG":
        params = [float(getattr(msg, f"param{i}")) for i in range(1, 8)]
        for p in params:
            if math.isinf(p):
                raise Rejected("nan", "command parameter is inf")
            if math.isfinite(p) and abs(p) > limits.max_command_param:
                raise Rejected("out_of_range", f"command parameter {p:g}")
    elif kind == "PARAM_SET":
        finite((msg.param_value,), "param_value")
        if abs(msg.param_value) > limits.max_param_value:
            raise Rejected("out_of_range", f"param_value {msg.param_value:g}")
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        mask = int(msg.type_mask)
        used = [v for v, bit in ((msg.x, mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE),
                                 (msg.y, mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE),
                                 (msg.z, mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE))
                if not mask & bit]
        bounded(used, limits.max_position_m, "position target")
        if not mask & mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE and math.isinf(msg.yaw):
            raise Rejected("nan", "yaw is inf")


def fresh_until_us(msg: Message, limits: PlausibilityLimits) -> int | None:
    """The latest arrival (session µs) at which `check_uplink` still takes a time-stamped
    message that passed it, None if it carries no stamp: a sender that queues it must not
    start it so late that it arrives stale. Position fixes (`POSITION_FIX_TYPES`) carry their
    exposure stamp in ``usec`` (VISION_POSITION_ESTIMATE) or ``time_usec`` (LANDING_TARGET)."""
    if msg.get_type() in POSITION_FIX_TYPES:
        stamp = getattr(msg, "usec", None)
        if stamp is None:
            stamp = getattr(msg, "time_usec", None)
        if stamp is not None:
            return int(stamp) + limits.max_fix_age_us
    return None


def check_downlink(msg: Message, limits: PlausibilityLimits) -> None:
    """The ground station's checks of one decoded telemetry message (display, pose prior)."""
    if msg.get_srcSystem() == 0:
        raise Rejected("wrong_source", "sysid 0")
    kind = msg.get_type()
    if kind == "ATTITUDE":
        finite((msg.roll, msg.pitch, msg.yaw), "attitude")
        if max(abs(msg.roll), abs(msg.pitch), abs(msg.yaw)) > math.pi + 1e-3:
            raise Rejected("out_of_range", "attitude angle beyond ±π")
        bounded((msg.rollspeed, msg.pitchspeed, msg.yawspeed), limits.max_rate_rad_s,
                "angular rate")
    elif kind == "LOCAL_POSITION_NED":
        bounded((msg.x, msg.y, msg.z), limits.max_position_m, "position")
        bounded((msg.vx, msg.vy, msg.vz), limits.max_speed_m_s, "velocity")
