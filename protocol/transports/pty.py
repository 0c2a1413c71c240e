"""Pseudo-terminals: a "serial port" to hand another program (MAVProxy, a firmware build)."""

from __future__ import annotations

import os

from protocol.transports.base import DEFAULT_BAUD, BaseTransport
from protocol.transports.serial_port import SerialTransport


class PtyMasterTransport(BaseTransport):
    """The master side of a pseudo-terminal; the slave path behaves like a serial device.

    Holds the slave descriptor open too, so the pty does not hang up between users of the
    slave path; both are closed by `close()`.
    """

    def __init__(self, master_fd: int, slave_fd: int, slave_path: str) -> None:
        super().__init__(f"pty:{slave_path}")
        self.slave_path = slave_path
        self._master = master_fd
        self._slave = slave_fd
        os.set_blocking(master_fd, False)

    def write(self, data: bytes) -> None:
        self._check_open()
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except (BlockingIOError, InterruptedError):
                self._drop(len(view))
                return
            self.bytes_written += n
            view = view[n:]

    def fileno(self) -> int:
        """The master descriptor, for select()."""
        return self._master

    def read(self, max_bytes: int = 65536) -> bytes:
        self._check_open()
        try:
            data = os.read(self._master, max_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:  # EIO: slave side hung up
            return b""
        self.bytes_read += len(data)
        return data

    def close(self) -> None:
        if not self.closed:
            os.close(self._master)
            os.close(self._slave)
        super().close()


def create_pty() -> PtyMasterTransport:
    """A raw (binary-clean, no echo) pseudo-terminal; open `.slave_path` as a serial port.

    POSIX only. Use it to hand another program (MAVProxy, a firmware build) a "serial port".
    """
    if not hasattr(os, "openpty"):
        raise OSError("pseudo-terminals need a POSIX system (os.openpty is unavailable)")
    import tty

    master_fd, slave_fd = os.openpty()
    tty.setraw(slave_fd)
    return PtyMasterTransport(master_fd, slave_fd, os.ttyname(slave_fd))


def open_pty_pair(baudrate: int = DEFAULT_BAUD) -> tuple[PtyMasterTransport, SerialTransport]:
    """Two connected transports through a real pty: (master, pyserial on the slave path)."""
    master = create_pty()
    try:
        slave = SerialTransport(master.slave_path, baudrate)
    except Exception:
        master.close()
        raise
    return master, slave

