"""A local socket for small typed records: a Unix datagram socket, one record a datagram.

Used by the per-computer topology (issue 18) for the wires that are pulse widths or status
records in hardware — MCU1/MCU2's PWM outputs to the plant, MCU1's status to MCU2's radio.
Named by a connection string `unix:NAME`: NAME beginning with "@" is Linux's abstract
namespace (no file, gone with the socket; no 108-byte path limit on a deep session
directory), anything else a filesystem path.
"""

from __future__ import annotations

import os
import select
import socket


def _address(conn: str) -> str | bytes:
    if not conn.startswith("unix:") or len(conn) <= 5:
        raise ValueError(f"expected unix:NAME or unix:@NAME, not {conn!r}")
    name = conn[5:]
    return b"\0" + name[1:].encode() if name.startswith("@") else name


class RecordSocket:
    """One end of a record wire: `listen` (the receiver binds) or `connect` (the sender)."""

    def __init__(self, conn: str, listen: bool) -> None:
        self.conn = conn
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.addr = _address(conn)
        if listen:
            if isinstance(self.addr, str) and os.path.exists(self.addr):
                os.unlink(self.addr)
            self.sock.bind(self.addr)
        self.connected = listen
        self.sent = 0
        self.received = 0

    def send(self, record: bytes) -> None:
        """Send one record (the sender connects on its first: its receiver may start
        after it)."""
        if not self.connected:
            self.sock.connect(self.addr)
            self.connected = True
        self.sock.send(record)
        self.sent += 1

    def recv(self, timeout_s: float) -> bytes:
        """The next record; TimeoutError if none came within `timeout_s`."""
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            raise TimeoutError(f"{self.conn}: no record within {timeout_s:g} s")
        self.received += 1
        return self.sock.recv(1 << 16)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
