"""UDP datagrams (``udpin:``, ``udp:``, ``udpout:HOST:PORT[?bind=H:P]``)."""

from __future__ import annotations

import socket
from urllib.parse import parse_qs

from protocol.transports.base import MAX_DATAGRAM, BaseTransport, bad_connection, host_port


class UdpTransport(BaseTransport):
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


def _udp_bind(query: str, conn_str: str) -> tuple[str, int] | None:
    """The ``bind=HOST:PORT`` option of ``udpout:`` (None without one)."""
    if not query:
        return None
    try:
        opts = parse_qs(query, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        raise bad_connection(conn_str, f"unreadable options {query!r}") from None
    unknown = set(opts) - {"bind"}
    if unknown:
        raise bad_connection(conn_str, f"unknown UDP option(s) {sorted(unknown)}; known ['bind']")
    return host_port(opts["bind"][-1], conn_str, allow_zero=True)


def open_udpin(rest: str, conn_str: str) -> UdpTransport:
    """``udpin:HOST:PORT`` (and pymavlink's ``udp:``): bind, reply to the last sender."""
    host, port = host_port(rest, conn_str, allow_zero=True)
    return UdpTransport(host, port, listen=True, name=conn_str)


def open_udpout(rest: str, conn_str: str) -> UdpTransport:
    """``udpout:HOST:PORT[?bind=H:P]``: send to HOST:PORT (from H:P if given)."""
    rest, _, query = rest.partition("?")
    host, port = host_port(rest, conn_str, allow_zero=False)
    return UdpTransport(host, port, listen=False, name=conn_str,
                        bind=_udp_bind(query, conn_str))
