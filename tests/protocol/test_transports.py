"""Byte transports: every backend moves bytes intact and in order, never blocks, and
reports what it had to drop. Sockets use 127.0.0.1 and ephemeral ports only."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import pytest

from protocol.transports import (
    CanTransport,
    InMemoryPair,
    SerialTransport,
    TcpClientTransport,
    TcpServerTransport,
    Transport,
    TransportClosedError,
    UdpTransport,
    open_pty_pair,
    open_transport,
)

DEADLINE_S = 3.0


def poll_until(fn: Callable[[], object], deadline_s: float = DEADLINE_S) -> object:
    """Call `fn` until it returns something truthy; fail after the deadline."""
    end = time.monotonic() + deadline_s
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"condition not met within {deadline_s} s")
        time.sleep(0.0005)


def read_exactly(t: Transport, n: int, pump: Callable[[], None] | None = None) -> bytes:
    """Read until `n` bytes arrived (bounded by the deadline)."""
    buf = bytearray()

    def step() -> bool:
        if pump is not None:
            pump()
        buf.extend(t.read(n - len(buf)))
        return len(buf) >= n

    poll_until(step)
    return bytes(buf)


def free_udp_port() -> int:
    """A loopback UDP port nobody listens on (bound, then released)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# ---------------------------------------------------------------------------- UDP


def udp_pair() -> tuple[UdpTransport, UdpTransport]:
    server = open_transport("udpin:127.0.0.1:0")
    assert isinstance(server, UdpTransport)
    port = server.local_address[1]
    client = open_transport(f"udpout:127.0.0.1:{port}")
    assert isinstance(client, UdpTransport)
    return server, client


def test_udp_preserves_datagrams_and_replies_to_last_sender() -> None:
    server, client = udp_pair()
    with server, client:
        client.write(b"first")
        client.write(b"second datagram")
        assert poll_until(server.read_datagram) == b"first"
        assert poll_until(server.read_datagram) == b"second datagram"
        assert server.peer == client.local_address
        server.write(b"reply")
        assert poll_until(client.read_datagram) == b"reply"
        assert server.read_datagram() is None  # non-blocking: nothing waiting
        assert client.read() == b""


def test_udpout_can_send_from_a_fixed_source_that_the_receiver_sees() -> None:
    """`udpout:H:P?bind=H:Q`: a paired radio's fixed source address (issue 12)."""
    src = free_udp_port()
    with open_transport("udpin:127.0.0.1:0") as server:
        port = server.local_address[1]  # type: ignore[attr-defined]
        with open_transport(f"udpout:127.0.0.1:{port}?bind=127.0.0.1:{src}") as client, \
                open_transport(f"udpout:127.0.0.1:{port}") as other:
            client.write(b"paired")
            assert poll_until(server.read_datagram) == b"paired"
            assert server.last_sender == ("127.0.0.1", src)  # type: ignore[attr-defined]
            other.write(b"someone else")
            assert poll_until(server.read_datagram) == b"someone else"
            assert server.last_sender != ("127.0.0.1", src)  # type: ignore[attr-defined]


def test_udp_read_splits_a_datagram_over_small_reads() -> None:
    server, client = udp_pair()
    with server, client:
        client.write(bytes(range(100)))
        first = poll_until(lambda: server.read(30))
        assert first == bytes(range(30))
        assert server.read(1000) == bytes(range(30, 100))


def test_udpin_drops_writes_until_someone_has_spoken() -> None:
    server, client = udp_pair()
    with server, client:
        server.write(b"nobody to send to")
        assert server.dropped_writes == 1 and server.dropped_bytes == 17
        assert server.bytes_written == 0


def test_udpout_to_silent_port_counts_refusals_and_never_raises() -> None:
    with open_transport(f"udpout:127.0.0.1:{free_udp_port()}") as client:
        assert isinstance(client, UdpTransport)
        for _ in range(5):
            client.write(b"hello?")
            client.read()
        # Linux reports the ICMP port-unreachable on the next socket call.
        poll_until(lambda: client.write(b"x") or client.read() or client.refused > 0)
        assert client.refused > 0


def test_closed_transport_raises_a_named_error() -> None:
    server, client = udp_pair()
    client.close()
    client.close()  # idempotent
    with pytest.raises(TransportClosedError, match="udpout"):
        client.write(b"x")
    server.close()


# ---------------------------------------------------------------------------- TCP


def tcp_pair() -> tuple[TcpServerTransport, TcpClientTransport]:
    server = open_transport("tcpin:127.0.0.1:0")
    assert isinstance(server, TcpServerTransport)
    client = open_transport(f"tcp:127.0.0.1:{server.local_address[1]}")
    assert isinstance(client, TcpClientTransport)
    poll_until(lambda: server.connected)
    return server, client


def test_tcp_moves_a_large_stream_intact_both_ways() -> None:
    server, client = tcp_pair()
    payload = bytes(i * 7 % 251 for i in range(300_000))
    with server, client:
        client.write(payload)  # more than the socket buffers: queued, sent as read pumps
        got = read_exactly(server, len(payload), pump=client.flush)
        assert got == payload
        server.write(b"ack")
        assert read_exactly(client, 3) == b"ack"
        assert client.dropped_bytes == 0 and client.bytes_written == len(payload)
        assert client.tx_queued == 0


def test_tcpin_serves_one_client_and_accepts_the_next_after_it_leaves() -> None:
    server, first = tcp_pair()
    with server:
        second = socket.create_connection(server.local_address, timeout=DEADLINE_S)
        server.read()  # services the listener: the extra client is turned away
        second.settimeout(DEADLINE_S)
        assert second.recv(10) == b""  # it sees EOF rather than hanging
        second.close()
        assert server.rejected_clients == 1

        first.close()
        poll_until(lambda: not server.read() and not server.connected)
        server.write(b"to nobody")
        assert server.dropped_writes >= 1

        third = TcpClientTransport(*server.local_address)
        with third:
            poll_until(lambda: server.connected)
            third.write(b"hello again")
            assert read_exactly(server, 11) == b"hello again"


# ---------------------------------------------------------------------------- serial


def test_pyserial_loop_url_echoes_and_parses_baud() -> None:
    with open_transport("loop://,57600") as t:
        assert isinstance(t, SerialTransport) and t.baudrate == 57600
        t.write(b"\xfd\x00binary\r\n")
        assert read_exactly(t, 10) == b"\xfd\x00binary\r\n"
        assert t.read() == b""


def test_pty_pair_is_binary_clean_both_ways() -> None:
    master, slave = open_pty_pair()
    every_byte = bytes(range(256)) * 4  # includes CR, LF, ^C, XON/XOFF, NUL
    with master, slave:
        master.write(every_byte)
        assert read_exactly(slave, len(every_byte)) == every_byte
        slave.write(every_byte[::-1])
        assert read_exactly(master, len(every_byte)) == every_byte[::-1]
        assert master.slave_path.startswith("/dev/")


# ---------------------------------------------------------------------------- in-memory


def test_in_memory_stream_pair_is_ordered_and_splits_reads() -> None:
    a, b = InMemoryPair()
    a.write(b"abc")
    a.write(b"defgh")
    assert b.read(4) == b"abcd"
    assert b.read() == b"efgh"
    assert b.read() == b""
    b.write(b"back")
    assert a.read() == b"back"
    assert not a.is_datagram


def test_in_memory_datagram_pair_keeps_write_boundaries() -> None:
    pair = InMemoryPair(datagram=True)
    pair.a.write(b"one")
    pair.a.write(b"two")
    assert pair.b.is_datagram
    assert pair.b.read_datagram() == b"one"
    assert pair.b.read_datagram() == b"two"
    assert pair.b.read_datagram() is None


def test_in_memory_write_to_closed_peer_is_dropped_and_counted() -> None:
    a, b = InMemoryPair()
    b.close()
    a.write(b"lost")
    assert a.dropped_writes == 1 and a.dropped_bytes == 4


# ---------------------------------------------------------------------------- CAN


def test_can_virtual_segments_into_8_byte_frames_and_reassembles() -> None:
    a = open_transport("can:virtual:test_seg?tx_id=0x123")
    b = open_transport("can:virtual:test_seg?rx_id=0x123")
    assert isinstance(a, CanTransport) and isinstance(b, CanTransport)
    with a, b:
        payload = bytes(range(100))
        a.write(payload)
        assert a.frames_sent == 13  # ceil(100 / 8)
        assert read_exactly(b, 100) == payload
        assert b.frames_received == 13


def test_can_rx_filter_ignores_other_ids_and_small_reads_keep_the_rest() -> None:
    with (
        CanTransport("virtual", "test_filter", tx_id=0x10) as talker,
        CanTransport("virtual", "test_filter", tx_id=0x11) as other,
        CanTransport("virtual", "test_filter", tx_id=0x20, rx_id=0x10) as listener,
    ):
        other.write(b"noise!!!")
        talker.write(b"0123456789")
        assert listener.read(3) == b"012"
        assert listener.read() == b"3456789"
        assert listener.read() == b""


def test_can_rejects_ids_outside_the_frame_format() -> None:
    with pytest.raises(ValueError, match="tx_id"):
        CanTransport("virtual", "test_ids", tx_id=0x800)
    ext = CanTransport("virtual", "test_ids", tx_id=0x1ABCDEF, extended=True)
    ext.close()


def test_socketcan_vcan0_when_available() -> None:
    if not (socket.if_nameindex and any(n == "vcan0" for _, n in socket.if_nameindex())):
        pytest.skip("no vcan0 interface on this host")
    with open_transport("can:socketcan:vcan0") as a, open_transport("can:socketcan:vcan0") as b:
        a.write(b"over vcan0")
        assert read_exactly(b, 10) == b"over vcan0"


# ---------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(
    "conn_str",
    [
        "",
        "udpin:127.0.0.1",
        "udpin:127.0.0.1:99999",
        "udpout:127.0.0.1:0",
        "tcp:127.0.0.1:http",
        "tcpin::14550",
        "serial-port-please",
        "can:virtual",
        "can:virtual:ch?bogus=1",
        "can:virtual:ch?tx_id=zz",
        "/dev/ttyUSB0,fast",
        "loop://,-5",
        "nosuchscheme://x",
    ],
)
def test_bad_connection_string_raises_value_error_naming_it(conn_str: str) -> None:
    with pytest.raises(ValueError) as err:
        open_transport(conn_str)
    assert repr(conn_str) in str(err.value)


def test_every_backend_satisfies_the_transport_protocol() -> None:
    server, client = udp_pair()
    a, b = InMemoryPair()
    master, slave = open_pty_pair()
    can_t = open_transport("can:virtual:test_proto")
    loop = open_transport("loop://")
    for t in (server, client, a, b, master, slave, can_t, loop):
        assert isinstance(t, Transport), t
        assert isinstance(t.name, str) and t.name
        t.close()


def test_the_registry_maps_schemes_to_backend_modules_loaded_on_use():
    import sys

    from protocol.transports import BACKENDS, register_backend
    from protocol.transports.registry import _EXTRA

    assert BACKENDS["udpin"] == BACKENDS["udp"] == ("protocol.transports.udp", "open_udpin")
    assert {"udpout", "tcp", "tcpin", "can"} <= set(BACKENDS)
    # A scheme of one's own (a test double, a new bus) is served like the built-in ones.
    opened = []

    def opener(rest: str, conn: str) -> InMemoryPair:
        opened.append((rest, conn))
        return InMemoryPair("x").a
    register_backend("Fake", opener)
    try:
        t = open_transport(" fake:a:b ")
        assert opened == [("a:b", "fake:a:b")] and t.name == "x:a"
    finally:
        _EXTRA.pop("fake")
    with pytest.raises(ValueError, match="bad connection string 'fake:1'"):
        open_transport("fake:1")
    # A backend module is imported when its scheme is first opened: UDP never needs
    # python-can (a fresh interpreter, so that other tests' imports do not count).
    import subprocess

    code = ("import sys; from protocol.transports import open_transport; "
            "open_transport('udpin:127.0.0.1:0').close(); "
            "print('protocol.transports.can_bus' in sys.modules, 'can' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
