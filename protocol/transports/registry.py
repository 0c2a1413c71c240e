"""Connection string → transport: a scheme → opener registry, as python-can maps interface
names to bus classes.

`BACKENDS` names, for each scheme, the module and opener function that serve it; a backend
module is imported only when a string of its scheme is opened (so `udpin:` never imports
python-can). What carries no scheme of the table — a device path, a ``COMn`` port, a pyserial
URL — is a serial port. `register_backend` adds a scheme (a test double, a new bus).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from protocol.transports.base import Transport, bad_connection
from protocol.transports.serial_port import is_serial, open_serial

#: scheme → (module, opener): opener(rest after "scheme:", whole connection string).
BACKENDS: dict[str, tuple[str, str]] = {
    "udpin": ("protocol.transports.udp", "open_udpin"),
    "udp": ("protocol.transports.udp", "open_udpin"),  # pymavlink's meaning of udp:
    "udpout": ("protocol.transports.udp", "open_udpout"),
    "tcp": ("protocol.transports.tcp", "open_tcp"),
    "tcpin": ("protocol.transports.tcp", "open_tcpin"),
    "can": ("protocol.transports.can_bus", "open_can"),
}

Opener = Callable[[str, str], Transport]
_EXTRA: dict[str, Opener] = {}


def register_backend(scheme: str, opener: Opener) -> None:
    """Serve ``scheme:…`` with `opener(rest, conn_str)` (replaces a registered one)."""
    _EXTRA[scheme.lower()] = opener


def _opener(scheme: str) -> Opener | None:
    if scheme in _EXTRA:
        return _EXTRA[scheme]
    entry = BACKENDS.get(scheme)
    if entry is None:
        return None
    module, name = entry
    return getattr(importlib.import_module(module), name)


def open_transport(conn_str: str) -> Transport:
    """Open the transport a connection string names (`protocol.transports` lists the forms).

    Raises ValueError, naming the string, when it is malformed; OS errors (port in use,
    missing device, refused TCP connection) propagate as OSError.
    """
    s = conn_str.strip()
    if not s:
        raise bad_connection(conn_str, "empty")
    scheme, sep, rest = s.partition(":")
    # "tcp://…" is pyserial's socket URL family, not our tcp: client.
    opener = _opener(scheme.lower()) if sep and not rest.startswith("//") else None
    if opener is not None:
        return opener(rest, s)
    if is_serial(s):
        return open_serial(s)
    raise bad_connection(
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
