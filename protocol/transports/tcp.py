"""TCP byte streams (``tcp:HOST:PORT`` client, ``tcpin:HOST:PORT`` one-client server)."""

from __future__ import annotations

import socket

from protocol.transports.base import BaseTransport, host_port


class _TcpStream(BaseTransport):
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



def open_tcp(rest: str, conn_str: str) -> TcpClientTransport:
    """``tcp:HOST:PORT``: a client, connected at once."""
    host, port = host_port(rest, conn_str, allow_zero=False)
    return TcpClientTransport(host, port, name=conn_str)


def open_tcpin(rest: str, conn_str: str) -> TcpServerTransport:
    """``tcpin:HOST:PORT``: a server for one client at a time."""
    host, port = host_port(rest, conn_str, allow_zero=True)
    return TcpServerTransport(host, port, name=conn_str)
