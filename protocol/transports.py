"""Byte transports: one small interface, many backends chosen by connection string.

The shape is python-can's (one bus interface, backends by name) and the names are the ones
MAVProxy/pymavlink and pyserial users already type:

=============================  ===============================================================
``udpin:HOST:PORT``            bind HOST:PORT, reply to whoever sent the last datagram
``udp:HOST:PORT``              the same (pymavlink's meaning of ``udp:``)
``udpout:HOST:PORT``           send to HOST:PORT, receive its replies
``udpout:HOST:PORT?bind=H:P``  the same, sending from local address H:P (a fixed source a
                               receiver can recognise, e.g. a paired radio)
``tcp:HOST:PORT``              TCP client
``tcpin:HOST:PORT``            TCP server serving one client at a time
``/dev/ttyUSB0,57600``         serial device (``COM3,57600`` on Windows); baud optional
``loop://``, ``socket://H:P``  any pyserial URL, optional ``,BAUD`` suffix
``can:virtual:CHANNEL``        python-can bus; ``can:socketcan:vcan0`` etc., options as a
                               query: ``?tx_id=0x100&rx_id=0x101&extended=1&bitrate=500000``
=============================  ===============================================================

Every transport is **non-blocking**: `read` returns what is available now (``b''`` if
nothing) and `write` never waits for a peer — bytes a backend cannot take are dropped and
counted in `dropped_writes`/`dropped_bytes` (TCP first queues up to `max_tx_queue` bytes), as
a real UART overruns or a radio drops. UDP and the in-memory pair preserve datagrams and also
offer `read_datagram()`; `is_datagram` tells an endpoint whether frame boundaries line up
with reads. Port 0 asks the OS for an ephemeral port; `local_address` reports it.
"""

from __future__ import annotations

import os
import re
import socket
from collections import deque
from collections.abc import Iterator
from typing import Protocol, Self, runtime_checkable
from urllib.parse import parse_qs

import serial

DEFAULT_BAUD = 115_200  # pymavlink's default for serial links
MAX_DATAGRAM = 65_535


class TransportClosedError(OSError):
    """Raised by `read`/`write` on a transport that was closed with `close()`."""


@runtime_checkable
class Transport(Protocol):
    """A bidirectional byte pipe. `read` never blocks; `write` never waits for a peer."""

    name: str
    is_datagram: bool

    def write(self, data: bytes) -> None:
        """Send `data` (dropped and counted if the backend cannot take it now)."""
        ...

    def read(self, max_bytes: int = 65536) -> bytes:
        """Up to `max_bytes` bytes available now; ``b''`` if there are none."""
        ...

    def close(self) -> None:
        """Release the OS resources; idempotent."""
        ...


class _BaseTransport:
    """Counters, closed-state handling and context-manager support shared by the backends."""

    is_datagram = False

    def __init__(self, name: str) -> None:
        self.name = name
        self.bytes_written = 0
        self.bytes_read = 0
        self.dropped_writes = 0
        self.dropped_bytes = 0
        self.closed = False

    def _check_open(self) -> None:
        if self.closed:
            raise TransportClosedError(f"{self.name}: transport is closed")

    def _drop(self, n_bytes: int) -> None:
        self.dropped_writes += 1
        self.dropped_bytes += n_bytes

    def stats(self) -> dict[str, int | str]:
        """Byte counters of this transport (JSON-ready)."""
        return {
            "name": self.name,
            "bytes_written": self.bytes_written,
            "bytes_read": self.bytes_read,
            "dropped_writes": self.dropped_writes,
            "dropped_bytes": self.dropped_bytes,
        }

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"<{type(self).__name__} {self.name!r} {state}>"


# --------------------------------------------------------------------------------------------
# UDP


class UdpTransport(_BaseTransport):
    """UDP socket, datagram-preserving.

    ``listen=True`` (udpin) binds (host, port) and replies to the sender of the most recent
    datagram — writes before anyone has spoken are dropped and counted, as in MAVProxy.
    ``listen=False`` (udpout) connects to (host, port): the OS picks a local port (or it is
    `bind`) and only that peer's datagrams are accepted; an ICMP "port unreachable" (peer not
    started yet) is counted in `refused`, never raised. `last_sender` is the address the
    last datagram read came from.
    """

    is_datagram = True

    def __init__(self, host: str, port: int, *, listen: bool, name: str | None = None,
                 bind: tuple[str, int] | None = None) -> None:
        mode = "udpin" if listen else "udpout"
        super().__init__(name or f"{mode}:{host}:{port}")
        family, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.listen = listen
        self.refused = 0
        self.peer: tuple | None = None
        self.last_sender: tuple | None = None
        self._pending = b""
        try:
            if listen:
                self._sock.bind(addr)
            else:
                if bind is not None:
                    self._sock.bind(bind)
                self._sock.connect(addr)
                self.peer = addr
        except OSError:
            self._sock.close()
            raise

    @property
    def local_address(self) -> tuple[str, int]:
        """The (host, port) this socket is bound to — the real port when 0 was asked."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def write(self, data: bytes) -> None:
        self._check_open()
        if not data:
            return
        if self.listen and self.peer is None:
            self._drop(len(data))
            return
        try:
            if self.listen:
                self._sock.sendto(data, self.peer)
            else:
                self._sock.send(data)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            self.refused += 1
            self._drop(len(data))
            return
        self.bytes_written += len(data)

    def fileno(self) -> int:
        """The socket's descriptor, for select() in loops that wait on several inputs."""
        return self._sock.fileno()

    def read_datagram(self) -> bytes | None:
        """One whole datagram, or None if none is waiting (a zero-length datagram is b'')."""
        self._check_open()
        if self._pending:
            data, self._pending = self._pending, b""
            return data
        try:
            data, addr = self._sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:
            self.refused += 1
            return None
        if self.listen:
            self.peer = addr
        self.last_sender = addr
        self.bytes_read += len(data)
        return data

    def read(self, max_bytes: int = 65536) -> bytes:
        if self._pending:
            data = self._pending
        else:
            data = self.read_datagram() or b""
        self._pending = data[max_bytes:]
        return data[:max_bytes]

    def close(self) -> None:
        if not self.closed:
            self._sock.close()
        super().close()


# --------------------------------------------------------------------------------------------
# TCP


class _TcpStream(_BaseTransport):
    """A connected TCP socket with a bounded, non-blocking transmit queue."""

    def __init__(self, name: str, max_tx_queue: int) -> None:
        super().__init__(name)
        self.max_tx_queue = int(max_tx_queue)
        self._conn: socket.socket | None = None
        self._txq = bytearray()
        self.disconnects = 0

    @property
    def connected(self) -> bool:
        """True while a peer is attached."""
        return self._conn is not None

    def _attach(self, conn: socket.socket) -> None:
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # MAVLink frames are small
        self._conn = conn

    def _detach(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
            self.disconnects += 1
            if self._txq:
                self._drop(len(self._txq))
                self._txq.clear()

    def _service(self) -> None:
        """Hook for the server to accept a client."""

    def flush(self) -> None:
        """Push queued bytes to the kernel as far as it takes them now (never blocks).

        `read` and `write` do this too; call it when only sending.
        """
        self._check_open()
        self._service()
        self._flush_tx()

    @property
    def tx_queued(self) -> int:
        """Bytes accepted by `write` and not yet handed to the kernel."""
        return len(self._txq)

    def _flush_tx(self) -> None:
        while self._txq and self._conn is not None:
            try:
                n = self._conn.send(self._txq)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # reset, broken pipe: the peer is gone
                self._detach()
                return
            self.bytes_written += n
            del self._txq[:n]

    def write(self, data: bytes) -> None:
        self._check_open()
        self._service()
        if not data:
            return
        if self._conn is None or len(self._txq) + len(data) > self.max_tx_queue:
            self._drop(len(data))
            return
        self._txq += data
        self._flush_tx()

    def read(self, max_bytes: int = 65536) -> bytes:
        self._check_open()
        self._service()
        if self._conn is None:
            return b""
        self._flush_tx()
        if self._conn is None or max_bytes <= 0:
            return b""
        try:
            data = self._conn.recv(max_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._detach()
            return b""
        if not data:  # orderly shutdown by the peer
            self._detach()
            return b""
        self.bytes_read += len(data)
        return data

    def close(self) -> None:
        if not self.closed and self._conn is not None:
            self._conn.close()
            self._conn = None
        super().close()


class TcpClientTransport(_TcpStream):
    """``tcp:HOST:PORT``: connects at construction (blocking up to `connect_timeout` s).

    No automatic reconnection: after the peer closes, `connected` is False and writes are
    dropped and counted.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        connect_timeout: float = 5.0,
        max_tx_queue: int = 1 << 20,
        name: str | None = None,
    ) -> None:
        super().__init__(name or f"tcp:{host}:{port}", max_tx_queue)
        self._attach(socket.create_connection((host, port), timeout=connect_timeout))


class TcpServerTransport(_TcpStream):
    """``tcpin:HOST:PORT``: listens and serves one client at a time.

    Clients are accepted lazily on `read`/`write`/`connected`. While one is attached, any
    further client is accepted and closed at once (it sees EOF, not a silent hang) and
    counted in `rejected_clients`; after the client leaves, the next one is served.
    """

    def __init__(
        self, host: str, port: int, *, max_tx_queue: int = 1 << 20, name: str | None = None
    ) -> None:
        super().__init__(name or f"tcpin:{host}:{port}", max_tx_queue)
        family, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind(addr)
            self._listener.listen(4)
        except OSError:
            self._listener.close()
            raise
        self._listener.setblocking(False)
        self.rejected_clients = 0
        self.peer: tuple | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        """The listening (host, port) — the real port when 0 was asked."""
        host, port = self._listener.getsockname()[:2]
        return host, port

    @property
    def connected(self) -> bool:
        if not self.closed:
            self._service()
        return self._conn is not None

    def _service(self) -> None:
        while True:
            try:
                conn, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            if self._conn is None:
                self._attach(conn)
                self.peer = addr
            else:
                conn.close()
                self.rejected_clients += 1

    def close(self) -> None:
        if not self.closed:
            self._listener.close()
        super().close()


# --------------------------------------------------------------------------------------------
# Serial (pyserial), and pseudo-terminals for tests


class SerialTransport(_BaseTransport):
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


class PtyMasterTransport(_BaseTransport):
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


# --------------------------------------------------------------------------------------------
# In-memory pair


class InMemoryTransport(_BaseTransport):
    """One end of an `InMemoryPair`: writes appear, in order and at once, at the other end."""

    def __init__(self, name: str, datagram: bool) -> None:
        super().__init__(name)
        self.is_datagram = datagram
        self._rx: deque[bytes] = deque()
        self._peer: InMemoryTransport | None = None

    def write(self, data: bytes) -> None:
        self._check_open()
        if not data:
            return
        peer = self._peer
        if peer is None or peer.closed:
            self._drop(len(data))
            return
        peer._rx.append(bytes(data))
        self.bytes_written += len(data)

    def read_datagram(self) -> bytes | None:
        """The next write of the peer, whole, or None."""
        self._check_open()
        if not self._rx:
            return None
        data = self._rx.popleft()
        self.bytes_read += len(data)
        return data

    def read(self, max_bytes: int = 65536) -> bytes:
        self._check_open()
        out = bytearray()
        while self._rx and len(out) < max_bytes:
            chunk = self._rx.popleft()
            room = max_bytes - len(out)
            if len(chunk) > room:
                self._rx.appendleft(chunk[room:])
                chunk = chunk[:room]
            out += chunk
        self.bytes_read += len(out)
        return bytes(out)

    @property
    def pending(self) -> int:
        """Bytes written by the peer and not yet read."""
        return sum(len(c) for c in self._rx)


class InMemoryPair:
    """Two connected in-memory transports, deterministic and thread-free.

    ``a, b = InMemoryPair()``. With ``datagram=True`` each write is one datagram (a stand-in
    for UDP in tests); otherwise reads may merge or split writes like a byte stream.
    """

    def __init__(self, name: str = "mem", *, datagram: bool = False) -> None:
        self.a = InMemoryTransport(f"{name}:a", datagram)
        self.b = InMemoryTransport(f"{name}:b", datagram)
        self.a._peer, self.b._peer = self.b, self.a

    def __iter__(self) -> Iterator[InMemoryTransport]:
        return iter((self.a, self.b))


# --------------------------------------------------------------------------------------------
# CAN (python-can)


class CanTransport(_BaseTransport):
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


# --------------------------------------------------------------------------------------------
# Connection strings

_BAUD_SUFFIX = re.compile(r"^(?P<port>.+?),(?P<baud>[^,]*)$")
_CAN_OPTIONS = {"tx_id", "rx_id", "extended", "bitrate"}


def _bad(conn_str: str, why: str) -> ValueError:
    return ValueError(f"bad connection string {conn_str!r}: {why}")


def _host_port(rest: str, conn_str: str, *, allow_zero: bool) -> tuple[str, int]:
    """'HOST:PORT' or '[v6addr]:PORT' → (host, port), validated."""
    if rest.startswith("["):
        host, sep, port_s = rest[1:].partition("]:")
    else:
        host, sep, port_s = rest.rpartition(":")
    if not sep or not host:
        raise _bad(conn_str, "expected HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise _bad(conn_str, f"port {port_s!r} is not an integer") from None
    if not (0 if allow_zero else 1) <= port <= 65535:
        raise _bad(conn_str, f"port {port} out of range")
    return host, port


def _split_baud(spec: str, conn_str: str) -> tuple[str, int]:
    m = _BAUD_SUFFIX.match(spec)
    if m is None:
        return spec, DEFAULT_BAUD
    baud_s = m.group("baud")
    if not baud_s.isdigit() or int(baud_s) <= 0:
        raise _bad(conn_str, f"baud rate {baud_s!r} is not a positive integer")
    return m.group("port"), int(baud_s)


def _parse_int(value: str, key: str, conn_str: str) -> int:
    try:
        return int(value, 0)
    except ValueError:
        raise _bad(conn_str, f"{key}={value!r} is not an integer") from None


def _udp_bind(query: str, conn_str: str) -> tuple[str, int] | None:
    """The ``bind=HOST:PORT`` option of ``udpout:`` (None without one)."""
    if not query:
        return None
    try:
        opts = parse_qs(query, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        raise _bad(conn_str, f"unreadable options {query!r}") from None
    unknown = set(opts) - {"bind"}
    if unknown:
        raise _bad(conn_str, f"unknown UDP option(s) {sorted(unknown)}; known ['bind']")
    return _host_port(opts["bind"][-1], conn_str, allow_zero=True)


def _open_can(rest: str, conn_str: str) -> CanTransport:
    spec, _, query = rest.partition("?")
    interface, sep, channel = spec.partition(":")
    if not sep or not interface or not channel:
        raise _bad(conn_str, "expected can:INTERFACE:CHANNEL[?tx_id=..&rx_id=..]")
    try:
        opts = parse_qs(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise _bad(conn_str, f"unreadable options {query!r}") from None
    unknown = set(opts) - _CAN_OPTIONS
    if unknown:
        known = sorted(_CAN_OPTIONS)
        raise _bad(conn_str, f"unknown CAN option(s) {sorted(unknown)}; known {known}")
    kw: dict[str, object] = {}
    for key, values in opts.items():
        value = values[-1]
        if key == "extended":
            if value.lower() not in ("0", "1", "true", "false"):
                raise _bad(conn_str, f"extended={value!r} must be 0/1/true/false")
            kw[key] = value.lower() in ("1", "true")
        else:
            kw[key] = _parse_int(value, key, conn_str)
    return CanTransport(interface, channel, name=conn_str, **kw)  # type: ignore[arg-type]


def open_transport(conn_str: str) -> Transport:
    """Open the transport a connection string names (see the module docstring for forms).

    Raises ValueError, naming the string, when it is malformed; OS errors (port in use,
    missing device, refused TCP connection) propagate as OSError.
    """
    s = conn_str.strip()
    if not s:
        raise _bad(conn_str, "empty")
    scheme, sep, rest = s.partition(":")
    scheme_l = scheme.lower()
    if sep and scheme_l in ("udpin", "udp"):
        host, port = _host_port(rest, conn_str, allow_zero=True)
        return UdpTransport(host, port, listen=True, name=s)
    if sep and scheme_l == "udpout":
        rest, _, query = rest.partition("?")
        host, port = _host_port(rest, conn_str, allow_zero=False)
        return UdpTransport(host, port, listen=False, name=s, bind=_udp_bind(query, conn_str))
    if sep and scheme_l == "tcp" and not rest.startswith("//"):
        host, port = _host_port(rest, conn_str, allow_zero=False)
        return TcpClientTransport(host, port, name=s)
    if sep and scheme_l == "tcpin":
        host, port = _host_port(rest, conn_str, allow_zero=True)
        return TcpServerTransport(host, port, name=s)
    if sep and scheme_l == "can":
        return _open_can(rest, conn_str)
    if "://" in s or s.startswith("/") or re.match(r"^COM\d+", s, re.IGNORECASE):
        port_s, baud = _split_baud(s, conn_str)
        try:
            return SerialTransport(port_s, baud, name=s)
        except ValueError as err:  # pyserial: unknown URL scheme, unsupported baud rate…
            raise _bad(conn_str, str(err)) from None
    raise _bad(
        conn_str,
        "expected udpin:/udpout:/udp:/tcp:/tcpin:HOST:PORT, can:INTERFACE:CHANNEL, "
        "a serial device (/dev/ttyX[,BAUD], COMn[,BAUD]) or a pyserial URL (loop://, socket://)",
    )


def probe_transport(conn_str: str, flag: str) -> None:
    """Open and close the transport `conn_str` names, so that a command line can refuse a bad
    one before it starts anything (creates a directory, a child process or binds a port).

    Raises ValueError naming `flag` (e.g. "--gcs") for a malformed string and for what the OS
    refuses: an address already in use, an unknown host, a missing serial device.
    """
    try:
        transport = open_transport(conn_str)
    except ValueError as e:
        raise ValueError(f"{flag}: {e}") from None
    except OSError as e:
        why = e.strerror or str(e) or type(e).__name__
        raise ValueError(f"{flag}: cannot open {conn_str!r}: {why}") from None
    transport.close()
