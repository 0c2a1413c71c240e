"""Byte transports: one small interface, many backends chosen by connection string.

The shape is python-can's — one bus interface, one file per backend (`udp`, `tcp`,
`serial_port`, `pty`, `memory`, `can_bus`), chosen by name through a scheme → opener registry
(`registry.BACKENDS`) — and the names are the ones MAVProxy/pymavlink and pyserial users
already type:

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

from protocol.transports.base import (
    DEFAULT_BAUD,
    MAX_DATAGRAM,
    BaseTransport,
    Transport,
    TransportClosedError,
)
from protocol.transports.memory import InMemoryPair, InMemoryTransport
from protocol.transports.pty import PtyMasterTransport, create_pty, open_pty_pair
from protocol.transports.registry import (
    BACKENDS,
    open_transport,
    probe_transport,
    register_backend,
)
from protocol.transports.serial_port import SerialTransport
from protocol.transports.tcp import TcpClientTransport, TcpServerTransport
from protocol.transports.udp import UdpTransport


def __getattr__(name: str) -> object:
    """`CanTransport` on first use: python-can is imported only by those who need it."""
    if name == "CanTransport":
        from protocol.transports.can_bus import CanTransport

        return CanTransport
    raise AttributeError(f"module 'protocol.transports' has no attribute {name!r}")


__all__ = ["BACKENDS", "DEFAULT_BAUD", "MAX_DATAGRAM", "BaseTransport", "CanTransport",
           "InMemoryPair", "InMemoryTransport", "PtyMasterTransport", "SerialTransport",
           "TcpClientTransport", "TcpServerTransport", "Transport", "TransportClosedError",
           "UdpTransport", "create_pty", "open_pty_pair", "open_transport", "probe_transport",
           "register_backend"]
