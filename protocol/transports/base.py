"""What every transport backend shares: the interface, counters and connection-string helpers."""

from __future__ import annotations

from typing import Protocol, Self, runtime_checkable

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


class BaseTransport:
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




# Connection-string helpers for the backends' openers (`protocol.transports.registry`).


def bad_connection(conn_str: str, why: str) -> ValueError:
    """The ValueError every opener raises for a malformed connection string."""
    return ValueError(f"bad connection string {conn_str!r}: {why}")


def host_port(rest: str, conn_str: str, *, allow_zero: bool) -> tuple[str, int]:
    """'HOST:PORT' or '[v6addr]:PORT' → (host, port), validated."""
    if rest.startswith("["):
        host, sep, port_s = rest[1:].partition("]:")
    else:
        host, sep, port_s = rest.rpartition(":")
    if not sep or not host:
        raise bad_connection(conn_str, "expected HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise bad_connection(conn_str, f"port {port_s!r} is not an integer") from None
    if not (0 if allow_zero else 1) <= port <= 65535:
        raise bad_connection(conn_str, f"port {port} out of range")
    return host, port


def parse_int(value: str, key: str, conn_str: str) -> int:
    """An integer option (decimal or 0x…) of a connection string."""
    try:
        return int(value, 0)
    except ValueError:
        raise bad_connection(conn_str, f"{key}={value!r} is not an integer") from None
