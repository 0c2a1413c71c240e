"""FramePort: whole MAVLink frames over datagram and byte-stream connections alike."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink2

from protocol.frame_port import FramePort, StreamFramer
from protocol.transports import open_pty_pair


def _frames(n: int) -> list[bytes]:
    mav = mavlink2.MAVLink(None, 255, 190)
    return [bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, k, 4, 3).pack(mav))
            for k in range(n)]


def test_a_stream_cut_anywhere_gives_back_the_frames_byte_for_byte():
    frames = _frames(5)
    stream = frames[0] + b"\x00junk" + b"".join(frames[1:])
    framer = StreamFramer()
    got: list[bytes] = []
    for i in range(0, len(stream), 7):  # 7-byte reads: every frame is cut somewhere
        got += framer.feed(stream[i:i + 7])
    assert got == frames
    assert framer.parser.junk_bytes == 5  # counted, never passed on


def test_serial_url_and_udp_ports_deliver_whole_frames():
    frames = _frames(3)
    loop = FramePort.open("loop://,57600")  # pyserial's loopback: what is written comes back
    assert not loop.is_datagram and loop.fileno() is None  # no descriptor: polled
    for f in frames:
        loop.write(f)
    assert loop.read_frames() == frames
    loop.close()
    rx = FramePort.open("udpin:127.0.0.1:0")
    port = rx.rx.local_address[1]
    tx = FramePort.open("udpin:127.0.0.1:0", f"udpout:127.0.0.1:{port}")
    for f in frames:
        tx.write(f)
    deadline = time.monotonic() + 5
    got: list[bytes] = []
    while len(got) < 3 and time.monotonic() < deadline:
        rx.wait(0.2)
        got += rx.read_frames()
    assert rx.is_datagram and got == frames
    rx.close()
    tx.close()


def test_a_pty_serial_line_in_both_directions():
    master, slave = open_pty_pair(57600)
    a, b = FramePort(master), FramePort(slave)
    assert a.fileno() is not None and b.fileno() is not None
    frames = _frames(4)
    for f in frames:
        a.write(f)
    got: list[bytes] = []
    deadline = time.monotonic() + 5
    while len(got) < 4 and time.monotonic() < deadline:
        b.wait(0.2)
        got += b.read_frames()
    assert got == frames
    b.write(frames[0])
    a.wait(2.0)
    assert a.read_frames() == frames[:1]
    a.close()
    b.close()
