"""Serial ports and pyserial URLs (``/dev/ttyUSB0,57600``, ``COM3``, ``loop://``, ``socket://``)."""

from __future__ import annotations

import re

import serial

from protocol.transports.base import DEFAULT_BAUD, BaseTransport, bad_connection

_BAUD_SUFFIX = re.compile(r"^(?P<port>.+?),(?P<baud>[^,]*)$")


class SerialTransport(BaseTransport):
    """A pyserial port or URL (``/dev/ttyUSB0``, ``COM3``, ``loop://``, ``socket://h:p``…).

    Opened with ``timeout=0`` so reads return at once. A write that the driver cannot take
    within `write_timeout` s is dropped and counted (a UART overrun); device errors
    (unplugged adapter, closed socket:// peer) propagate as `serial.SerialException`.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = DEFAULT_BAUD,
        *,
        write_timeout: float = 1.0,
        name: str | None = None,
    ) -> None:
        super().__init__(name or f"{port},{baudrate}")
        self.baudrate = int(baudrate)
        self._ser = serial.serial_for_url(
            port, baudrate=self.baudrate, timeout=0, write_timeout=write_timeout
        )

    def write(self, data: bytes) -> None:
        self._check_open()
        if not data:
            return
        try:
            n = self._ser.write(data)
        except serial.SerialTimeoutException:
            self._drop(len(data))
            return
        n = len(data) if n is None else int(n)
        self.bytes_written += n
        if n < len(data):
            self._drop(len(data) - n)

    def read(self, max_bytes: int = 65536) -> bytes:
        self._check_open()
        data = bytes(self._ser.read(max_bytes))
        self.bytes_read += len(data)
        return data

    def fileno(self) -> int:
        """The device's descriptor, for select(); AttributeError for URLs that have none
        (``loop://``: poll those)."""
        return self._ser.fileno()

    def close(self) -> None:
        if not self.closed:
            self._ser.close()
        super().close()



def _split_baud(spec: str, conn_str: str) -> tuple[str, int]:
    m = _BAUD_SUFFIX.match(spec)
    if m is None:
        return spec, DEFAULT_BAUD
    baud_s = m.group("baud")
    if not baud_s.isdigit() or int(baud_s) <= 0:
        raise bad_connection(conn_str, f"baud rate {baud_s!r} is not a positive integer")
    return m.group("port"), int(baud_s)


def is_serial(conn_str: str) -> bool:
    """A device path, a COM port or a pyserial URL (what no scheme of the registry names)."""
    return "://" in conn_str or conn_str.startswith("/") or \
        re.match(r"^COM\d+", conn_str, re.IGNORECASE) is not None


def open_serial(conn_str: str) -> SerialTransport:
    """A serial device or pyserial URL with an optional ``,BAUD`` suffix."""
    port_s, baud = _split_baud(conn_str, conn_str)
    try:
        return SerialTransport(port_s, baud, name=conn_str)
    except ValueError as err:  # pyserial: unknown URL scheme, unsupported baud rate…
        raise bad_connection(conn_str, str(err)) from None
