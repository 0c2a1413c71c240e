"""A byte stream over python-can (``can:INTERFACE:CHANNEL[?tx_id=..&rx_id=..]``)."""

from __future__ import annotations

from urllib.parse import parse_qs

from protocol.transports.base import BaseTransport, bad_connection, parse_int

_CAN_OPTIONS = {"tx_id", "rx_id", "extended", "bitrate"}


class CanTransport(BaseTransport):
    """A byte stream carried in classic CAN frames (≤ 8 data bytes) over python-can.

    Writes are cut into 8-byte frames with arbitration id `tx_id`; reads join the data of
    received frames whose id is `rx_id` (any id when None — right for a two-node bus where
    a node never hears itself, as on `virtual` and `socketcan`). There is no framing of our
    own: a lost CAN frame loses ≤ 8 bytes, which the MAVLink CRC then rejects. Filtering is
    done here, not with bus filters, so that a non-blocking `recv` returning None always
    means "nothing waiting". On a real bus give every node its own `tx_id`.
    """

    def __init__(
        self,
        interface: str,
        channel: str,
        *,
        tx_id: int = 0x100,
        rx_id: int | None = None,
        extended: bool = False,
        bitrate: int | None = None,
        name: str | None = None,
    ) -> None:
        import can

        super().__init__(name or f"can:{interface}:{channel}")
        limit = 0x1FFFFFFF if extended else 0x7FF
        for label, value in (("tx_id", tx_id), ("rx_id", rx_id)):
            if value is not None and not 0 <= value <= limit:
                raise ValueError(f"{self.name}: {label}={value:#x} outside 0..{limit:#x}")
        self.tx_id = tx_id
        self.rx_id = rx_id
        self.extended = extended
        kwargs: dict[str, object] = {}
        if bitrate is not None:
            kwargs["bitrate"] = bitrate
        self._can = can
        self._bus = can.Bus(interface=interface, channel=channel, **kwargs)
        self._pending = b""
        self.frames_sent = 0
        self.frames_received = 0

    def write(self, data: bytes) -> None:
        self._check_open()
        for i in range(0, len(data), 8):
            chunk = data[i : i + 8]
            msg = self._can.Message(
                arbitration_id=self.tx_id, data=chunk, is_extended_id=self.extended
            )
            try:
                self._bus.send(msg, timeout=0)
            except self._can.CanError:  # tx queue full / bus off: the rest is lost
                self._drop(len(data) - i)
                return
            self.frames_sent += 1
            self.bytes_written += len(chunk)

    def read(self, max_bytes: int = 65536) -> bytes:
        self._check_open()
        out = bytearray(self._pending[:max_bytes])
        self._pending = self._pending[max_bytes:]
        while len(out) < max_bytes:
            msg = self._bus.recv(timeout=0)
            if msg is None:
                break
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            if self.rx_id is not None and (
                msg.arbitration_id != self.rx_id or msg.is_extended_id != self.extended
            ):
                continue
            self.frames_received += 1
            data = bytes(msg.data)
            room = max_bytes - len(out)
            out += data[:room]
            self._pending += data[room:]
        self.bytes_read += len(out)
        return bytes(out)

    def close(self) -> None:
        if not self.closed:
            self._bus.shutdown()
        super().close()



def open_can(rest: str, conn_str: str) -> CanTransport:
    spec, _, query = rest.partition("?")
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise bad_connection(conn_str, "expected can:INTERFACE:CHANNEL[?tx_id=..&rx_id=..]")
    try:
        opts = parse_qs(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise bad_connection(conn_str, f"unreadable options {query!r}") from None
    unknown = set(opts) - _CAN_OPTIONS
    if unknown:
        known = sorted(_CAN_OPTIONS)
        raise bad_connection(conn_str, f"unknown CAN option(s) {sorted(unknown)}; known {known}")
    kw: dict[str, object] = {}
    for key, values in opts.items():
        value = values[-1]
        if key == "extended":
            if value.lower() not in ("0", "1", "true", "false"):
                raise bad_connection(conn_str, f"extended={value!r} must be 0/1/true/false")
            kw[key] = value.lower() in ("1", "true")
        else:
            kw[key] = parse_int(value, key, conn_str)
    return CanTransport(interface, channel, name=conn_str, **kw)  # type: ignore[arg-type]

