"""A CAN bus between processes, named by a connection string, through python-can.

`INTERFACE:CHANNEL[,PORT]` — python-can's interface and channel:
- `udp_multicast:ff11::5349:544c,47123`: python-can's `UdpMulticastBus` (every bus on the
  group and port hears every frame, as nodes on one CAN bus). The default group is in the
  IPv6 *interface-local* scope (ff11::/16, RFC 4291: never leaves the host) and the hop limit
  is 0, so a session's frames stay on this machine; a session picks its own PORT so two
  sessions on one host do not hear each other;
- `socketcan:vcan0` (a Linux virtual CAN interface, or a real `can0` adapter: the other node
  may then be hardware);
- `virtual:NAME` (python-can's in-process bus: one process only).
"""

from __future__ import annotations

import can

#: Interface-local IPv6 multicast ("SITL" in the group id): stays on the host.
DEFAULT_GROUP = "ff11::5349:544c"


def parse_can(conn: str) -> tuple[str, str, int | None]:
    """(interface, channel, port) of a CAN connection string; ValueError naming it."""
    iface, sep, rest = conn.partition(":")
    if not sep or not iface or not rest:
        raise ValueError(f"expected INTERFACE:CHANNEL for a CAN bus, not {conn!r}")
    port: int | None = None
    if iface == "udp_multicast":
        chan, _, p = rest.rpartition(",")
        if not chan or not p.isdigit() or not 0 < int(p) < 65536:
            raise ValueError(f"expected udp_multicast:GROUP,PORT, not {conn!r}")
        rest, port = chan, int(p)
    elif iface not in ("socketcan", "virtual"):
        raise ValueError(f"CAN interface must be udp_multicast, socketcan or virtual, "
                         f"not {iface!r} (in {conn!r})")
    return iface, rest, port


def open_can(conn: str, node: int) -> tuple[can.BusABC, can.BusABC]:
    """(transmit, receive) buses of node 0 or 1 on the bus `conn` names.

    socketcan and virtual: one bus for both (a node does not hear its own frames).
    udp_multicast: python-can's `UdpMulticastBus` hears its own frames (its socket is in the
    group it sends to, and `receive_own_messages=False` is not implemented), so each
    direction has its port — node 0 sends on PORT and listens on PORT + 1, node 1 the other
    way; `send` drains the transmitting socket's echo."""
    iface, chan, port = parse_can(conn)
    if iface != "udp_multicast":
        bus = can.Bus(interface=iface, channel=chan, receive_own_messages=False)
        return bus, bus
    assert port is not None
    tx_port, rx_port = (port, port + 1) if node == 0 else (port + 1, port)
    tx = can.Bus(interface=iface, channel=chan, port=tx_port, hop_limit=0)
    rx = can.Bus(interface=iface, channel=chan, port=rx_port, hop_limit=0)
    return tx, rx


def send_frame(tx: can.BusABC, msg: can.Message) -> None:
    """Put a frame on the bus (and drop a UdpMulticastBus's echo of it)."""
    tx.send(msg)
    if tx.__class__.__name__ == "UdpMulticastBus":
        while tx.recv(timeout=0) is not None:
            pass
