"""In-memory transport pairs: deterministic and thread-free, for in-process wiring and tests."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

from protocol.transports.base import BaseTransport


class InMemoryTransport(BaseTransport):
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

