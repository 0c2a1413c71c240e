"""Wires inside one process: the link model decides *when*, a real transport carries the bytes.

A `SerialWire` moves its bytes through a pyserial port when given a URL (`loop://`, a pty, any
pyserial URL) or hands them over in memory when the URL is empty (pyserial's `loop://` queues
every byte separately: ~0.5 µs a byte, a tenth of an in-process session's time); a `CanWire`
moves its frames through a python-can bus, at the delivery time the `Link` model computes on
the scheduler's clock: by default `protocol.inprocess_can.InProcessCanBus` (a python-can bus
for one thread, which hands the wire's snapshot of a frame over without python-can
`virtual`'s per-frame deep copy, wall-clock stamp and locked queue), or any python-can
interface by name (`interface="virtual"`, …). So the IMU line and the
CAN bus are real byte/frame paths with modelled timing, deterministic on `SimClock`.
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Callable

import can
import serial

from protocol.inprocess_can import InProcessCanBus
from protocol.link import Link
from protocol.scheduler import PRIO_DELIVERY, Scheduler

_CHANNELS = itertools.count()


class SerialWire:
    """A serial line: bytes written at t reach the receiver's `on_bytes` at the modelled time."""

    def __init__(self, link: Link, scheduler: Scheduler, on_bytes: Callable[[int, bytes], None],
                 url: str = "") -> None:
        self.link = link
        self.scheduler = scheduler
        self.on_bytes = on_bytes
        self.port = serial.serial_for_url(url, timeout=0) if url else None

    def write(self, now_us: int, data: bytes) -> None:
        """Send `data` now; it arrives after serialisation + delay (or never, if lost)."""
        for t in self.link.send(now_us, len(data)):
            self.scheduler.at(t, self._deliver, data, priority=PRIO_DELIVERY)

    def _deliver(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data)
            data = self.port.read(len(data))
        self.on_bytes(self.scheduler.clock.now_us(), data)

    def close(self) -> None:
        if self.port is not None:
            self.port.close()


class _WireFrame(can.Message):
    """A frame in flight on a `CanWire`: the sender's `Message` as it was when sent.

    python-can's virtual bus deep-copies every frame for each receiver; `copy.deepcopy` of a
    plain `Message` spends most of its ~8 µs in the generic reduce path for the `bytearray`
    payload. This subclass gives the same deep copy (every field; payload and channel
    copied) in a third of the time, and what a receiver gets is a plain `can.Message`.
    """

    __slots__ = ()

    @classmethod
    def snapshot(cls, msg: can.Message) -> _WireFrame:
        """Every field of `msg`, its payload copied (later changes to `msg` do not travel)."""
        return _snapshot(msg, msg.timestamp, cls)  # type: ignore[return-value]

    def __deepcopy__(self, memo: dict | None) -> can.Message:
        return can.Message(
            timestamp=self.timestamp, arbitration_id=self.arbitration_id,
            is_extended_id=self.is_extended_id, is_remote_frame=self.is_remote_frame,
            is_error_frame=self.is_error_frame, channel=copy.deepcopy(self.channel, memo),
            dlc=self.dlc, data=bytearray(self.data), is_fd=self.is_fd, is_rx=self.is_rx,
            bitrate_switch=self.bitrate_switch,
            error_state_indicator=self.error_state_indicator)


class CanWire:
    """One node-to-node direction of a CAN bus; frames are sent on the bus at delivery time.

    `interface`: "inprocess" (`InProcessCanBus`, the default) or a python-can interface name
    (`can.Bus(interface=...)`). Either way the receiver gets a plain `can.Message` of its own
    — a copy of the frame as it was when sent — stamped (in-process) with the session time of
    its delivery in seconds.
    """

    # Standard 11-bit frame: ~47 bits of framing around 8·DLC data bits, ignoring stuffing.
    FRAME_OVERHEAD_BITS = 47

    def __init__(self, link: Link, scheduler: Scheduler,
                 on_frame: Callable[[int, can.Message], None],
                 interface: str = "inprocess", channel: str | None = None) -> None:
        self.link = link
        self.scheduler = scheduler
        self.on_frame = on_frame
        ch = channel if channel is not None else f"sitl-can-{next(_CHANNELS)}"
        self.inprocess = interface == "inprocess"
        if self.inprocess:
            self.tx: can.BusABC = InProcessCanBus(channel=ch)
            self.rx: can.BusABC = InProcessCanBus(channel=ch)
        else:
            self.tx = can.Bus(interface=interface, channel=ch, receive_own_messages=False)
            self.rx = can.Bus(interface=interface, channel=ch, receive_own_messages=False)

    def send(self, now_us: int, msg: can.Message) -> None:
        """Queue a frame on the bus now; the receiver gets it at the modelled time."""
        nbytes = (self.FRAME_OVERHEAD_BITS + 8 * len(msg.data) + 7) // 8
        times = self.link.send(now_us, nbytes)
        if not times:
            return
        at = self.scheduler.at
        if self.inprocess:
            for t in times:  # one copy per delivery (a duplicate is a frame of its own)
                at(t, self._deliver, _snapshot(msg, t / 1e6), priority=PRIO_DELIVERY)
        else:  # the interface copies what it sends (python-can's virtual: a deep copy)
            frame = _WireFrame.snapshot(msg)
            for t in times:
                at(t, self._deliver, frame, priority=PRIO_DELIVERY)

    def _deliver(self, msg: can.Message) -> None:
        self.tx.send(msg)
        got = self.rx.recv(timeout=0)
        if got is not None:
            self.on_frame(self.scheduler.clock.now_us(), got)

    def close(self) -> None:
        self.tx.shutdown()
        self.rx.shutdown()


def _snapshot(msg: can.Message, timestamp: float,
              cls: type[can.Message] = can.Message) -> can.Message:
    """A `cls` (a plain `can.Message`) with every field of `msg` (payload copied), stamped
    `timestamp` — `Message.__init__`'s checks skipped: `msg` passed them."""
    f = cls.__new__(cls)
    f.timestamp = timestamp
    f.arbitration_id = msg.arbitration_id
    f.is_extended_id = msg.is_extended_id
    f.is_remote_frame = msg.is_remote_frame
    f.is_error_frame = msg.is_error_frame
    f.channel = msg.channel
    f.dlc = msg.dlc
    f.data = bytearray(msg.data)
    f.is_fd = msg.is_fd
    f.is_rx = msg.is_rx
    f.bitrate_switch = msg.bitrate_switch
    f.error_state_indicator = msg.error_state_indicator
    return f
