"""The vehicle radio's transmit queue: what goes down the modem next, and when.

The downlink shares the modem's baud with nothing but itself, yet it can still saturate:
a GCS that asks for the whole parameter list or streams commands makes the vehicle answer,
and at 9 600 baud the nominal telemetry alone is 77 % of the wire. So MCU2's radio queues its
frames in three classes (`protocol.modem_traffic.DOWNLINK_CLASSES`, `protocol.modem_sender`),
highest priority first:

1. ``link`` — HEARTBEAT, TIMESYNC replies, STATUSTEXT events: small, rare, time-critical;
2. ``telemetry`` — the periodic streams, planned to fit `[downlink] telemetry_share` of the
   wire (`firmware_sim.telemetry_plan`); newest wins per message and component, so a stream
   never queues behind itself;
3. ``replies`` — answers to the GCS (COMMAND_ACK, PARAM_VALUE, …) in a bounded FIFO
   (`[downlink] reply_queue_frames`): beyond it they are dropped and counted, and a GCS asks
   again (the parameter protocol re-requests what it missed).

The host (`VehicleSim`) hands each frame to `offer`, writes what `take` releases to the modem
link model at its start time and comes back at `next_release_us` (a `WakeTimer`).
"""

from __future__ import annotations

from typing import Any

from firmware_sim.config import DownlinkParams
from protocol.link import LinkConfig
from protocol.modem_sender import ModemSender, TrafficClass
from protocol.modem_traffic import downlink_class

LINK_QUEUE_FRAMES = 16
TELEMETRY_QUEUE_FRAMES = 16


class DownlinkScheduler:
    """MCU2 radio's modem sender (see the module docstring)."""

    def __init__(self, modem: LinkConfig, params: DownlinkParams | None = None) -> None:
        p = params or DownlinkParams()
        self.sender = ModemSender(modem, (
            TrafficClass("link", LINK_QUEUE_FRAMES),
            TrafficClass("telemetry", TELEMETRY_QUEUE_FRAMES, newest_wins=True),
            TrafficClass("replies", p.reply_queue_frames),
        ))

    def offer(self, t_us: int, frame: bytes, msg_type: str, compid: int) -> None:
        self.sender.offer(t_us, frame, downlink_class(msg_type), key=(msg_type, compid))

    def advance(self, t_us: int) -> None:
        self.sender.advance(t_us)

    def take(self) -> list[tuple[int, bytes]]:
        """(start µs, frame) released since the last call, in wire order."""
        return [(t, f) for t, f, _ in self.sender.take()]

    def next_release_us(self) -> int | None:
        return self.sender.next_release_us()

    def report(self) -> dict[str, Any]:
        return self.sender.report()
