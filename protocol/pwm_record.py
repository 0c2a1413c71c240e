"""The PWM output record: one motor's pulse width, set by an MCU at an event key.

What a PWM line carries in hardware is the pulse width; the record adds when the MCU set it
(session µs and the priority of the task that did, the lockstep key's first parts,
`protocol.lockstep_sync`), so the plant applies it at the same point of its event order as
in-process — from its next physics step. 14 bytes, little-endian.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

_FMT = struct.Struct("<qhhH")


@dataclass(frozen=True, slots=True)
class PwmOutput:
    t_us: int
    priority: int
    motor: int  # 0-based: 0 = M1
    pulse_us: int

    def encode(self) -> bytes:
        return _FMT.pack(self.t_us, self.priority, self.motor, self.pulse_us)

    @classmethod
    def decode(cls, data: bytes) -> PwmOutput:
        if len(data) != _FMT.size:
            raise ValueError(f"a PWM record is {_FMT.size} bytes, not {len(data)}")
        return cls(*_FMT.unpack(data))
