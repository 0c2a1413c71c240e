"""CAN frames between MCU1 and MCU2 (python-can `Message`s, 11-bit ids, little-endian).

    id     from → to    DLC  payload
    0x110  MCU2 → MCU1  8    float32 u_x [N], float32 u_y [N]   lateral forces (67)–(68), body
    0x111  MCU2 → MCU1  8    float32 z [m], float32 ż [m/s]      filtered altitude for law (69)
    0x113  MCU2 → MCU1  8    int16 a_x, a_y, a_z, uint16 σ_a [1e-3 m/s²]  acceleration estimate
    0x120  MCU1 → MCU2  8    int16 ψ, θ, φ [1e-4 rad], uint16 seq  attitude (MCU2 rotates u by ψ
                                                                   and turns sightings into ξ)
    0x112  MCU2 → MCU1  8    uint8 action (1 = land), 7 zero bytes  failsafe request
    0x121  MCU1 → MCU2  8    uint8 action (2 = disarm), 7 zero bytes failsafe notice
    0x122  MCU1 → MCU2  8    float32 z̈_cmd [m/s²], 4 zero bytes  MCU1's commanded vertical
                                                                   acceleration

MCU1 needs u_x, u_y for the −b·u_x, −b·u_y terms of (58)–(59) and the extra lift b·ū of (69);
MCU2 needs ψ to express its inertial-frame law in the body frame, and MCU1's attitude at each
exposure to turn the camera's view of the target into a position; MCU1's accelerometer needs
MCU2's vision-only acceleration estimate (0x113) to tell gravity from manoeuvres; MCU2's
latency-aware filter predicts z with MCU1's commanded vertical acceleration (0x122) as it
predicts x, y with its own. A frame with
an unknown id, a wrong DLC or a non-finite value is counted and dropped by the receiver.
"""

from __future__ import annotations

import math
import struct

import can

from protocol.plausibility import PlausibilityLimits
from protocol.records import (
    AccelerationEstimate,
    AltitudeEstimate,
    AttitudeEstimate,
    FailsafeCommand,
    LateralCommand,
    VerticalCommand,
)
from protocol.rejections import Rejected

ID_LATERAL = 0x110
ID_ALTITUDE = 0x111
ID_ACCELERATION = 0x113
ID_ATTITUDE = 0x120
ID_VERTICAL = 0x122
ID_FAILSAFE_2TO1 = 0x112
ID_FAILSAFE_1TO2 = 0x121
FAILSAFE_ACTIONS = {1: "land", 2: "disarm"}
_FS = struct.Struct("<B7x")
_FF = struct.Struct("<ff")
_F4 = struct.Struct("<f4x")
_ATT = struct.Struct("<hhhH")
ATT_LSB = 1e-4
ACC_LSB = 1e-3
_LIMITS = PlausibilityLimits()  # |u| ≤ max_force_n, |z| ≤ max_position_m, |ż| ≤ max_speed_m_s


def _i16(x: float, lsb: float = ATT_LSB) -> int:
    c = int(round(x / lsb))
    return 32767 if c > 32767 else -32768 if c < -32768 else c


def lateral_frame(u_x: float, u_y: float) -> can.Message:
    return can.Message(arbitration_id=ID_LATERAL, data=_FF.pack(u_x, u_y), is_extended_id=False)


def altitude_frame(z: float, vz: float) -> can.Message:
    return can.Message(arbitration_id=ID_ALTITUDE, data=_FF.pack(z, vz), is_extended_id=False)


def attitude_frame(psi: float, theta: float, phi: float, seq: int) -> can.Message:
    data = _ATT.pack(_i16(psi), _i16(theta), _i16(phi), seq & 0xFFFF)
    return can.Message(arbitration_id=ID_ATTITUDE, data=data, is_extended_id=False)


def acceleration_frame(ax: float, ay: float, az: float, std: float) -> can.Message:
    """MCU2's acceleration estimate and its σ, saturated to ±32.767 m/s² (and σ to
    65.535 m/s²: far beyond this airframe)."""
    s = min(65535, max(0, int(round(std / ACC_LSB))))
    data = _ATT.pack(_i16(ax, ACC_LSB), _i16(ay, ACC_LSB), _i16(az, ACC_LSB), s)
    return can.Message(arbitration_id=ID_ACCELERATION, data=data, is_extended_id=False)


def vertical_frame(az_cmd: float) -> can.Message:
    """MCU1's commanded vertical acceleration (scenario z, m/s²)."""
    return can.Message(arbitration_id=ID_VERTICAL, data=_F4.pack(az_cmd), is_extended_id=False)


def failsafe_frame(action: str) -> can.Message:
    """A failsafe request/notice: "land" goes MCU2 → MCU1, "disarm" MCU1 → MCU2."""
    code = {v: k for k, v in FAILSAFE_ACTIONS.items()}[action]
    fid = ID_FAILSAFE_2TO1 if action == "land" else ID_FAILSAFE_1TO2
    return can.Message(arbitration_id=fid, data=_FS.pack(code), is_extended_id=False)


def decode(msg: can.Message, t_us: int
           ) -> (LateralCommand | AltitudeEstimate | AttitudeEstimate | AccelerationEstimate
                 | VerticalCommand | FailsafeCommand):
    """Frame → record; raises `Rejected` (a ValueError) with the cause: ``bad_frame`` (bad
    DLC, a malformed failsafe frame, an extended id), ``unknown_id``, ``nan`` or
    ``out_of_range`` (a force beyond `max_force_n`, an altitude or climb rate beyond the
    `protocol.plausibility` defaults)."""
    data = bytes(msg.data)
    if len(data) != 8 or msg.is_extended_id:
        raise Rejected("bad_frame", f"CAN id 0x{msg.arbitration_id:x}: DLC {len(data)}")
    if msg.arbitration_id in (ID_LATERAL, ID_ALTITUDE):
        a, b = _FF.unpack(data)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise Rejected("nan", "non-finite value")
        if msg.arbitration_id == ID_LATERAL:
            if max(abs(a), abs(b)) > _LIMITS.max_force_n:
                raise Rejected("out_of_range", f"lateral force {a:g}, {b:g} N")
            return LateralCommand(t_us, a, b)
        if abs(a) > _LIMITS.max_position_m or abs(b) > _LIMITS.max_speed_m_s:
            raise Rejected("out_of_range", f"altitude {a:g} m, {b:g} m/s")
        return AltitudeEstimate(t_us, a, b)
    if msg.arbitration_id == ID_ACCELERATION:
        ax, ay, az, std = _ATT.unpack(data)
        return AccelerationEstimate(t_us, (ax * ACC_LSB, ay * ACC_LSB, az * ACC_LSB),
                                    std * ACC_LSB)
    if msg.arbitration_id == ID_VERTICAL:
        (az,) = _F4.unpack(data)
        if not math.isfinite(az):
            raise Rejected("nan", "non-finite value")
        if data[4:] != bytes(4) or abs(az) > 100.0:
            raise Rejected("out_of_range" if abs(az) > 100.0 else "bad_frame",
                           f"vertical command {az:g} m/s²")
        return VerticalCommand(t_us, az)
    if msg.arbitration_id == ID_ATTITUDE:
        psi, th, ph, _ = _ATT.unpack(data)
        return AttitudeEstimate(t_us, (psi * ATT_LSB, th * ATT_LSB, ph * ATT_LSB), (0.0, 0.0, 0.0))
    if msg.arbitration_id in (ID_FAILSAFE_2TO1, ID_FAILSAFE_1TO2):
        (code,) = _FS.unpack(data)
        action = FAILSAFE_ACTIONS.get(code)
        if action is None or data[1:] != bytes(7):
            raise Rejected("bad_frame", f"bad failsafe frame {data.hex()}")
        return FailsafeCommand(t_us, action)
    raise Rejected("unknown_id", f"unknown CAN id 0x{msg.arbitration_id:x}")


class CanInbox:
    """A computer's CAN receive: frames decoded into records, what it refuses counted by
    cause (the summary's ``rejected{can.*}``) — a malformed frame or one meant for the
    other computer never reaches its program."""

    def __init__(self) -> None:
        self.rejected = 0
        self.causes: dict[str, int] = {}

    def decode(self, msg: can.Message, now_us: int
               ) -> (LateralCommand | AltitudeEstimate | AttitudeEstimate
                     | AccelerationEstimate | VerticalCommand | FailsafeCommand | None):
        """The frame's record, or None (counted) when it is refused."""
        try:
            return decode(msg, now_us)
        except ValueError as err:
            self.refuse(getattr(err, "cause", "bad_frame"))
            return None

    def refuse(self, cause: str) -> None:
        """Count a refused frame (e.g. ``wrong_target``: a record for the other computer)."""
        self.rejected += 1
        self.causes[cause] = self.causes.get(cause, 0) + 1


class CanNode:
    """A computer on the bus: its `can_inbox` and the refusal counts the summary reads."""

    can_inbox: CanInbox

    @property
    def can_rejected(self) -> int:
        """CAN frames this computer refused."""
        return self.can_inbox.rejected

    @property
    def can_causes(self) -> dict[str, int]:
        """Refused CAN frames by cause."""
        return self.can_inbox.causes
