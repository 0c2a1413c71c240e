"""CAN frames between MCU1 and MCU2 (python-can `Message`s, 11-bit ids, little-endian).

    id     from → to    DLC  payload
    0x110  MCU2 → MCU1  8    float32 u_x [N], float32 u_y [N]   lateral forces (67)–(68), body
    0x111  MCU2 → MCU1  8    float32 z [m], float32 ż [m/s]      filtered altitude for law (69)
    0x120  MCU1 → MCU2  8    int16 ψ, θ, φ [1e-4 rad], uint16 seq  attitude (MCU2 rotates u by ψ)

MCU1 needs u_x, u_y for the −b·u_x, −b·u_y terms of (58)–(59) and the extra lift b·ū of (69);
MCU2 needs ψ to express its inertial-frame law in the body frame. A frame with an unknown id,
a wrong DLC or a non-finite value is counted and dropped by the receiver.
"""

from __future__ import annotations

import math
import struct

import can

from protocol.records import AltitudeEstimate, AttitudeEstimate, LateralCommand

ID_LATERAL = 0x110
ID_ALTITUDE = 0x111
ID_ATTITUDE = 0x120
_FF = struct.Struct("<ff")
_ATT = struct.Struct("<hhhH")
ATT_LSB = 1e-4


def _i16(x: float) -> int:
    c = int(round(x / ATT_LSB))
    return 32767 if c > 32767 else -32768 if c < -32768 else c


def lateral_frame(u_x: float, u_y: float) -> can.Message:
    return can.Message(arbitration_id=ID_LATERAL, data=_FF.pack(u_x, u_y), is_extended_id=False)


def altitude_frame(z: float, vz: float) -> can.Message:
    return can.Message(arbitration_id=ID_ALTITUDE, data=_FF.pack(z, vz), is_extended_id=False)


def attitude_frame(psi: float, theta: float, phi: float, seq: int) -> can.Message:
    data = _ATT.pack(_i16(psi), _i16(theta), _i16(phi), seq & 0xFFFF)
    return can.Message(arbitration_id=ID_ATTITUDE, data=data, is_extended_id=False)


def decode(msg: can.Message, t_us: int) -> LateralCommand | AltitudeEstimate | AttitudeEstimate:
    """Frame → record; raises ValueError on an unknown id, bad DLC or non-finite payload."""
    data = bytes(msg.data)
    if len(data) != 8:
        raise ValueError(f"CAN id 0x{msg.arbitration_id:x}: DLC {len(data)} != 8")
    if msg.arbitration_id in (ID_LATERAL, ID_ALTITUDE):
        a, b = _FF.unpack(data)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError("non-finite value")
        if msg.arbitration_id == ID_LATERAL:
            return LateralCommand(t_us, a, b)
        return AltitudeEstimate(t_us, a, b)
    if msg.arbitration_id == ID_ATTITUDE:
        psi, th, ph, _ = _ATT.unpack(data)
        return AttitudeEstimate(t_us, (psi * ATT_LSB, th * ATT_LSB, ph * ATT_LSB), (0.0, 0.0, 0.0))
    raise ValueError(f"unknown CAN id 0x{msg.arbitration_id:x}")
