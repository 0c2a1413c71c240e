"""What the GCS asks of MCU1, from MCU2's radio to MCU1's process (arm, land, parameters).

In-process the GCS services on MCU2's radio call MCU1's program directly (arm/disarm, land,
its parameter table). Across processes MCU2's side holds a stand-in (`Mcu1Commands`) that
sends each call as a record on a local socket, keyed like a PWM record (the MCU2 event that
made it); MCU1's process applies it at that key (`apply_command`), so a GCS command reaches
MCU1 at the same point of its event order as in-process.
"""

from __future__ import annotations

import json
from typing import Any

from firmware_sim.computers.mcu1_status import Mcu1Mirror


def encode_command(t_us: int, prio: int, op: str, *args: Any) -> bytes:
    return json.dumps([t_us, prio, op, list(args)]).encode()


def decode_command(data: bytes) -> tuple[int, int, str, list[Any]]:
    t, prio, op, args = json.loads(data)
    if op not in ("set_armed", "land", "param"):
        raise ValueError(f"unknown MCU1 command {op!r}")
    return int(t), int(prio), op, list(args)


class Mcu1Commands:
    """MCU1 as the GCS services on MCU2's side see it: calls become records."""

    def __init__(self, send: Any, mirror: Mcu1Mirror) -> None:
        self.send = send  # send(op, *args)
        self.mirror = mirror
        self._landing_asked = False

    @property
    def landing(self) -> bool:
        return self.mirror.snap.landing or self._landing_asked

    def set_armed(self, armed: bool) -> None:
        self.send("set_armed", bool(armed))
        if armed:
            self._landing_asked = False

    def land(self) -> None:
        self._landing_asked = True
        self.send("land")


def apply_command(octo: Any, op: str, args: list[Any]) -> None:
    """MCU1's side: the GCS's call on MCU1's program (a parameter through MCU1's own table,
    whose subscription applies it, as in-process)."""
    if op == "set_armed":
        octo.mcu1.set_armed(bool(args[0]))
    elif op == "land":
        octo.mcu1.land()
    else:
        name, value = args
        octo.services.params1.set(name, float(value))
