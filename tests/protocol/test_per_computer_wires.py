"""The per-computer topology's transports: CAN between processes, record sockets, PWM."""

from __future__ import annotations

import os

import can
import pytest

from protocol.pwm_record import PwmOutput
from protocol.transports.can_node import open_can, parse_can, send_frame
from protocol.transports.record_socket import RecordSocket


def test_can_connection_strings() -> None:
    assert parse_can("udp_multicast:ff11::5349:544c,47000") == \
        ("udp_multicast", "ff11::5349:544c", 47000)
    assert parse_can("socketcan:vcan0") == ("socketcan", "vcan0", None)
    for bad in ("vcan0", "udp_multicast:ff11::1", "udp_multicast:ff11::1,0", "pcan:x"):
        with pytest.raises(ValueError, match="CAN|udp_multicast"):
            parse_can(bad)


def test_udp_multicast_carries_frames_between_nodes_on_the_host() -> None:
    """Interface-local group, hop limit 0: each node hears the other's frames, not its own."""
    port = 40000 + os.getpid() % 20000
    conn = f"udp_multicast:ff11::5349:544c,{port}"
    tx0, rx0 = open_can(conn, 0)
    tx1, rx1 = open_can(conn, 1)
    try:
        send_frame(tx0, can.Message(arbitration_id=0x110, data=b"\x01\x02", is_extended_id=False))
        send_frame(tx1, can.Message(arbitration_id=0x120, data=b"\x03", is_extended_id=False))
        got1, got0 = rx1.recv(2.0), rx0.recv(2.0)
        assert (got1.arbitration_id, bytes(got1.data)) == (0x110, b"\x01\x02")
        assert (got0.arbitration_id, bytes(got0.data)) == (0x120, b"\x03")
        assert rx0.recv(0.1) is None and rx1.recv(0.1) is None
    finally:
        for b in (tx0, rx0, tx1, rx1):
            b.shutdown()


def test_pwm_records_over_a_record_socket() -> None:
    name = f"unix:@octo-sitl-test-{os.getpid()}"
    rx = RecordSocket(name, listen=True)
    tx = RecordSocket(name, listen=False)
    try:
        recs = [PwmOutput(3000 + i, 30, i, 1500 + i) for i in range(8)]
        for r in recs:
            tx.send(r.encode())
        assert [PwmOutput.decode(rx.recv(1.0)) for _ in recs] == recs
        with pytest.raises(TimeoutError):
            rx.recv(0.05)
        with pytest.raises(ValueError):
            PwmOutput.decode(b"short")
    finally:
        tx.close()
        rx.close()
