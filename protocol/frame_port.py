"""MAVLink frames over any connection string: one modem port, datagram or byte stream.

A UDP modem delivers one frame per datagram; a serial radio (``/dev/ttyUSB0,57600``, a
pty, ``loop://``) or TCP delivers a byte stream with no boundaries. `FramePort` hides the
difference: `read_frames()` returns whole frames, byte for byte as they were sent — the
datagrams themselves, or what `StreamFramer` cuts out of the stream (junk and damaged bytes
between frames are counted by its parser, never passed on) — and `write(frame)` sends one.
The ground station's modem and the vehicle's radio both use it, so either end can sit on a
real serial link. `wait(timeout)` blocks in select() when the backend has a descriptor and
polls otherwise.
"""

from __future__ import annotations

import select
import time

from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.transports import InMemoryPair, Transport, open_transport

POLL_S = 0.005  # the wait step for backends with no descriptor (loop://, TCP)


class StreamFramer:
    """Whole MAVLink frames out of a byte stream; `parser` holds the counters."""

    def __init__(self, name: str = "stream") -> None:
        rx, _ = InMemoryPair(name)
        self.parser = MavlinkEndpoint(rx, 0, 0, datagram_framing=False)

    def feed(self, data: bytes) -> list[bytes]:
        """The frames completed by `data` (a cut frame waits for the rest)."""
        return [bytes(m.get_msgbuf()) for m in self.parser.feed(data)]


def _fileno(t: Transport) -> int | None:
    try:
        return int(t.fileno())  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError, TypeError):
        return None


class FramePort:
    """Frames in from `rx`, out to `tx` (the same transport for a two-way connection)."""

    def __init__(self, rx: Transport, tx: Transport | None = None) -> None:
        self.rx = rx
        self.tx = tx if tx is not None else rx
        self.is_datagram = bool(getattr(rx, "is_datagram", False))
        self.framer = None if self.is_datagram else StreamFramer(rx.name)
        self._fd = _fileno(rx)

    @classmethod
    def open(cls, conn: str, tx_conn: str = "") -> FramePort:
        """One two-way connection string, or separate receive and send ones."""
        rx = open_transport(conn)
        try:
            tx = open_transport(tx_conn) if tx_conn else None
        except BaseException:
            rx.close()
            raise
        return cls(rx, tx)

    @property
    def name(self) -> str:
        return self.rx.name if self.tx is self.rx else f"{self.rx.name} / {self.tx.name}"

    def fileno(self) -> int | None:
        """A descriptor select() can wait on, or None (then `wait` polls)."""
        return self._fd

    def wait(self, timeout_s: float) -> None:
        """Block up to `timeout_s` for input."""
        if timeout_s <= 0:
            return
        if self._fd is not None:
            select.select([self._fd], [], [], timeout_s)
        else:
            time.sleep(min(timeout_s, POLL_S))

    def read_frames(self) -> list[bytes]:
        """Every frame readable now: whole datagrams, or the stream's completed frames."""
        out: list[bytes] = []
        if self.framer is None:
            while (d := self.rx.read_datagram()) is not None:  # type: ignore[attr-defined]
                out.append(d)
            return out
        while data := self.rx.read():
            out += self.framer.feed(data)
        return out

    def write(self, frame: bytes) -> None:
        self.tx.write(frame)

    def stats(self) -> dict:
        """Byte counters, and for a stream the framing parser's bad-byte counts."""
        out: dict = {"name": self.name, "datagram": self.is_datagram}
        if self.framer is not None:
            p = self.framer.parser
            out.update(frames=p.messages_rx, junk_bytes=p.junk_bytes, bad_frames=p.bad_frames)
        return out

    def close(self) -> None:
        self.rx.close()
        if self.tx is not self.rx:
            self.tx.close()
