"""MAVLink endpoint: counts what a link delivers, loses and mangles — and never crashes."""

from __future__ import annotations

import json
import time

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from protocol.mavlink_endpoint import REORDER_WINDOW, MavlinkEndpoint
from protocol.transports import InMemoryPair, open_transport

KEY = bytes(range(32))


def heartbeat() -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_OCTOROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 3, 3
    )


def frames(n: int, sysid: int = 1, compid: int = 1) -> list[bytes]:
    """`n` consecutive packed frames (seq 0, 1, …) from one sender, varied in type."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = []
    for i in range(n):
        if i % 2:
            msg = mavlink2.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0.0, 0.0, float(i))
        else:
            msg = heartbeat()
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def receiver(datagram: bool = False) -> tuple[MavlinkEndpoint, object]:
    """An endpoint on one end of an in-memory pair; returns it and the other end."""
    a, b = InMemoryPair(datagram=datagram)
    return MavlinkEndpoint(b, 255, 190), a


def test_counts_messages_and_bytes_both_ways() -> None:
    a, b = InMemoryPair()
    tx, rx = MavlinkEndpoint(a, 1, 1), MavlinkEndpoint(b, 255, 190)
    sent = [tx.send(heartbeat()) for _ in range(10)]
    got = rx.poll()
    assert len(got) == 10 and [m.get_seq() for m in got] == list(range(10))
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in got)
    assert tx.messages_tx == 10 and tx.bytes_tx == sum(map(len, sent))
    assert rx.messages_rx == 10 and rx.bytes_rx == tx.bytes_tx
    assert rx.stats()["lost"] == 0 and rx.stats()["loss_fraction"] == 0.0
    json.dumps(rx.stats())  # ready for summary.json


def test_sequence_gap_counts_lost_frames() -> None:
    rx, wire = receiver()
    for i, f in enumerate(frames(10)):
        if i not in (3, 4, 7):
            wire.write(f)
    assert len(rx.poll()) == 7
    assert rx.lost == 3
    assert rx.stats()["loss_fraction"] == 3 / 10


def test_loss_counting_survives_the_uint8_sequence_wrap() -> None:
    rx, wire = receiver()
    dropped = set(range(250, 261))  # seq 250..255 and 0..4 after the wrap
    for i, f in enumerate(frames(300)):
        if i not in dropped:
            wire.write(f)
    rx.poll()
    assert rx.lost == len(dropped)
    assert rx.sources[(1, 1)].received == 300 - len(dropped)


def test_duplicates_and_late_frames_are_not_loss() -> None:
    rx, wire = receiver()
    f = frames(6)
    for i in (0, 1, 1, 3, 2, 4, 5):  # 1 duplicated, 2 arrives after 3
        wire.write(f[i])
    rx.poll()
    s = rx.stats()
    assert s["duplicates"] == 1 and s["late"] == 1 and s["lost"] == 0


def test_loss_is_tracked_per_sender() -> None:
    rx, wire = receiver()
    fa, fb = frames(20, sysid=1, compid=1), frames(20, sysid=2, compid=191)
    for i in range(20):
        wire.write(fa[i])
        if i != 5:
            wire.write(fb[i])
    rx.poll()
    src = rx.stats()["sources"]
    assert src["1:1"]["lost"] == 0 and src["2:191"]["lost"] == 1


def test_crc_error_is_counted_and_the_next_frame_still_arrives() -> None:
    rx, wire = receiver()
    f = frames(3)
    bad = bytearray(f[1])
    bad[12] ^= 0x40  # flip a payload bit
    wire.write(f[0] + bytes(bad) + f[2])
    got = rx.poll()
    assert [m.get_seq() for m in got] == [0, 2]
    assert rx.crc_errors == 1 and rx.lost == 1


def test_junk_between_frames_is_skipped_and_counted() -> None:
    rx, wire = receiver()
    junk = b"\x00hello world\x10\x20"
    f = frames(4)
    wire.write(junk + f[0] + junk + f[1] + f[2] + junk + f[3])
    assert len(rx.poll()) == 4
    assert rx.junk_bytes == 3 * len(junk)


def test_truncated_datagram_costs_only_itself() -> None:
    rx, wire = receiver(datagram=True)
    f = frames(3)
    wire.write(f[0])
    wire.write(f[1][: len(f[1]) // 2])  # a datagram cut short
    wire.write(f[2])
    got = rx.poll()
    assert [m.get_seq() for m in got] == [0, 2]
    assert rx.truncated_frames == 1


def test_truncated_frame_on_a_stream_costs_only_itself() -> None:
    rx, wire = receiver()
    f = frames(6)
    wire.write(f[0] + f[1][:7] + b"".join(f[2:]))  # a long frame cut after its header
    got = rx.poll()
    assert [m.get_seq() for m in got] == [0, 2, 3, 4, 5]  # the rescan finds every successor
    assert rx.bad_frames == 1  # counted once, whatever it is taken for
    assert rx.lost == 1


def test_one_damaged_frame_is_one_error_even_if_it_contains_marker_bytes() -> None:
    rx, wire = receiver()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink2.MAVLink_attitude_message(0xFDFDFDFD, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    bad = bytearray(msg.pack(mav))
    assert bad.count(0xFD) >= 5
    bad[-1] ^= 0xFF  # break the CRC
    wire.write(bytes(bad) + frames(1)[0])
    assert len(rx.poll()) == 1
    assert rx.bad_frames == 1
    assert rx.junk_bytes == 0


def test_a_frame_split_across_stream_reads_is_reassembled() -> None:
    rx, wire = receiver()
    f = frames(2)[1]
    wire.write(f[:5])
    assert rx.poll() == []
    wire.write(f[5:])
    got = rx.poll()
    assert [m.get_type() for m in got] == ["ATTITUDE"] and rx.bad_frames == 0


def test_unknown_message_ids_are_counted_not_delivered() -> None:
    rx, wire = receiver()
    f = bytearray(frames(1)[0])
    f[7:10] = b"\xff\xff\xff"  # msgid 0xFFFFFF: not in the dialect, CRC unverifiable
    wire.write(bytes(f) + frames(2)[1])
    got = rx.poll()
    assert [m.get_type() for m in got] == ["ATTITUDE"]
    assert rx.unknown_messages == 1


def test_feed_parses_bytes_that_did_not_come_from_the_transport() -> None:
    rx, _ = receiver()
    got = rx.feed(b"".join(frames(5)))
    assert len(got) == 5 and rx.messages_rx == 5


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise(data: bytes) -> None:
    rx, wire = receiver()
    wire.write(data)
    for m in rx.poll():
        assert m.get_type() in mavlink2.mavlink_map[m.get_msgId()].msgname
    assert rx.bytes_rx == len(data)
    assert rx.internal_errors == 0


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(st.integers(0, 7), st.integers(0, 63), st.integers(0, 255)), max_size=8),
    st.booleans(),
)
def test_corrupted_streams_never_raise_and_every_clean_frame_arrives(
    edits: list[tuple[int, int, int]], datagram: bool
) -> None:
    rx, wire = receiver(datagram=datagram)
    stream = [bytearray(f) for f in frames(8)]
    touched = set()
    for frame_i, pos, value in edits:  # overwrite a byte of, or truncate, some frames
        f = stream[frame_i]
        touched.add(frame_i)
        if not f:
            continue
        if value % 3 == 0:
            del f[pos % len(f) :]
        else:
            f[pos % len(f)] = value
    for f in stream:
        wire.write(bytes(f))
    if not datagram:
        wire.write(bytes(300))  # a damaged length field may claim bytes still to come
    got = rx.poll()
    assert rx.internal_errors == 0
    assert set(range(8)) - touched <= {m.get_seq() for m in got}
    assert rx.messages_rx == len(got)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    st.lists(st.binary(max_size=40).map(lambda b: b.replace(b"\xfd", b"").replace(b"\xfe", b"")))
)
def test_frames_between_marker_free_junk_all_arrive_in_order(junks: list[bytes]) -> None:
    rx, wire = receiver()
    f = frames(len(junks))
    wire.write(b"".join(j + fr for j, fr in zip(junks, f, strict=True)))
    got = rx.poll()
    assert [m.get_seq() for m in got] == list(range(len(junks)))
    assert rx.junk_bytes == sum(map(len, junks))


def test_signed_link_accepts_its_key_and_counts_wrong_signatures() -> None:
    a, b = InMemoryPair()
    tx = MavlinkEndpoint(a, 1, 1, signing_key=KEY, signing_timestamp=1000)
    rx = MavlinkEndpoint(b, 255, 190, signing_key=KEY, signing_timestamp=1000)
    for _ in range(3):
        tx.send(heartbeat())
    got = rx.poll()
    assert len(got) == 3 and all(m.get_signed() for m in got)

    c, d = InMemoryPair()
    intruder = MavlinkEndpoint(c, 1, 1, signing_key="wrong passphrase", signing_timestamp=2000)
    victim = MavlinkEndpoint(d, 255, 190, signing_key=KEY, signing_timestamp=1000)
    intruder.send(heartbeat())
    unsigned = MavlinkEndpoint(c, 3, 1)
    unsigned.send(heartbeat())
    assert victim.poll() == []
    assert victim.signature_errors == 2 and victim.messages_rx == 0


def test_allow_unsigned_accepts_frames_without_signature() -> None:
    a, b = InMemoryPair()
    tx = MavlinkEndpoint(a, 1, 1)
    rx = MavlinkEndpoint(b, 255, 190, signing_key=KEY, signing_timestamp=0, allow_unsigned=True)
    tx.send(heartbeat())
    assert len(rx.poll()) == 1


def test_send_bytes_forwards_frames_unchanged() -> None:
    a, b = InMemoryPair()
    fwd, rx = MavlinkEndpoint(a, 9, 9), MavlinkEndpoint(b, 255, 190)
    f = frames(2, sysid=42)
    for fr in f:
        fwd.send_bytes(fr)
    got = rx.poll()
    assert [m.get_srcSystem() for m in got] == [42, 42]
    assert fwd.raw_writes == 2 and fwd.messages_tx == 0


def _poll_for(ep: MavlinkEndpoint, n: int, deadline_s: float = 3.0) -> list:
    got: list = []
    end = time.monotonic() + deadline_s
    while len(got) < n:
        got += ep.poll()
        assert time.monotonic() < end, f"only {len(got)} of {n} messages arrived"
        time.sleep(0.0005)
    return got


def test_endpoints_talk_over_udp_loopback() -> None:
    server_t = open_transport("udpin:127.0.0.1:0")
    port = server_t.local_address[1]  # type: ignore[attr-defined]
    vehicle = MavlinkEndpoint(server_t, 1, 1)
    gcs = MavlinkEndpoint(open_transport(f"udpout:127.0.0.1:{port}"), 255, 190)
    assert vehicle.datagram_framing and gcs.datagram_framing
    with vehicle, gcs:
        for _ in range(5):
            gcs.send(heartbeat())
        assert len(_poll_for(vehicle, 5)) == 5
        vehicle.send(heartbeat())  # goes back to the last sender
        assert _poll_for(gcs, 1)[0].get_srcSystem() == 1


def test_endpoints_talk_over_a_can_bus() -> None:
    a = MavlinkEndpoint(open_transport("can:virtual:ep_can?tx_id=0x101&rx_id=0x102"), 1, 1)
    b = MavlinkEndpoint(open_transport("can:virtual:ep_can?tx_id=0x102&rx_id=0x101"), 2, 1)
    with a, b:
        for _ in range(4):
            a.send(mavlink2.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
        got = _poll_for(b, 4)
        assert [m.get_type() for m in got] == ["ATTITUDE"] * 4 and b.lost == 0


def test_reorder_window_is_small_against_a_long_burst() -> None:
    # A forward jump beyond the window is loss, not reordering.
    rx, wire = receiver()
    f = frames(256)
    wire.write(f[0])
    wire.write(f[256 - REORDER_WINDOW - 1])
    rx.poll()
    assert rx.lost == 256 - REORDER_WINDOW - 2 and rx.stats()["late"] == 0
