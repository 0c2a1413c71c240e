"""Property tests: every codec boundary survives arbitrary bytes (issue 7, item 1).

Each decoder (MAVLink endpoint, IMU serial frame, CAN frame, video stream) is fed
hypothesis-generated input: it never raises, everything it returns is finite and within
range, and everything it refuses is counted under a known cause.
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim import can_frames
from firmware_sim.imu_frame import FRAME_LEN, ImuFrameDecoder, ImuScales, encode
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.plausibility import PlausibilityLimits
from protocol.records import AltitudeEstimate, ImuSample, LateralCommand
from protocol.rejections import IngressLedger, Rejected
from protocol.transports import InMemoryPair
from protocol.video_link import (
    Done,
    Tick,
    VideoFrame,
    VideoStreamDecoder,
    encode_done,
    encode_end,
    encode_frame,
    encode_tick,
    read_record,
    send_frame,
)

FAST = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])
FRAME_CAUSES = {"junk", "crc", "truncated", "bad_frame", "unknown_id", "unsigned",
                "bad_signature", "replay", "stale_signature"}


def _endpoint() -> MavlinkEndpoint:
    rx, _ = InMemoryPair("fuzz")
    return MavlinkEndpoint(rx, 1, 2)


def _heartbeat() -> bytes:
    mav = mavlink2.MAVLink(None, 255, 190)
    return bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav))


@FAST
@given(st.lists(st.binary(max_size=300), max_size=8))
def test_endpoint_judges_every_datagram_of_arbitrary_bytes(datagrams: list[bytes]) -> None:
    ep = _endpoint()
    for d in datagrams:
        msgs = ep.feed(d, end_of_datagram=True)
        if msgs:
            assert ep.last_datagram_cause is None
        else:
            assert ep.last_datagram_cause in FRAME_CAUSES
    # A good datagram after any garbage is still decoded: no bad region spills over.
    assert [m.get_type() for m in ep.feed(_heartbeat(), end_of_datagram=True)] == ["HEARTBEAT"]


@FAST
@given(st.binary(min_size=1, max_size=60), st.integers(0, 63))
def test_endpoint_refuses_every_damaged_frame(noise: bytes, where: int) -> None:
    frame = bytearray(_heartbeat())
    i = 1 + where % (len(frame) - 1)
    assume(frame[i] != noise[0])
    frame[i] = noise[0]  # one byte changed anywhere after the marker
    ep = _endpoint()
    msgs = ep.feed(bytes(frame), end_of_datagram=True)
    if msgs:  # only possible if the change left a valid frame (e.g. in the seq byte)
        assert i == 4 and msgs[0].get_type() == "HEARTBEAT"
    else:
        assert ep.last_datagram_cause in FRAME_CAUSES


SCALES = ImuScales()


@FAST
@given(st.lists(st.binary(max_size=80), max_size=10))
def test_imu_decoder_never_raises_and_only_yields_in_range_samples(chunks: list[bytes]) -> None:
    dec = ImuFrameDecoder(SCALES)
    good = encode(ImuSample(123, (0.1, -0.2, 0.3), (0.0, 0.0, 9.8), (0.2, 0.0, 0.4)), SCALES)
    samples = []
    for c in chunks:
        samples += dec.feed(c)
    samples += dec.feed(good)
    for s in samples:
        for v, lim in ((s.gyro_rad_s, SCALES.gyro_lsb * 32768),
                       (s.accel_m_s2, SCALES.accel_lsb * 32768),
                       (s.mag_gauss, SCALES.mag_lsb * 32768)):
            assert all(math.isfinite(x) and abs(x) <= lim for x in v)
    assert dec.frames == len(samples) >= 1  # the good frame is found after any garbage
    assert samples[-1].t_us == 123
    assert dec.crc_errors * 1 <= sum(len(c) for c in chunks) + FRAME_LEN


LIMITS = PlausibilityLimits()


@FAST
@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans())
def test_can_decode_returns_a_plausible_record_or_a_counted_cause(
        arb_id: int, data: bytes, extended: bool) -> None:
    msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=extended)
    try:
        rec = can_frames.decode(msg, 0)
    except Rejected as rej:
        assert rej.cause in {"bad_frame", "unknown_id", "nan", "out_of_range"}
        return
    if isinstance(rec, LateralCommand):
        assert max(abs(rec.u_x), abs(rec.u_y)) <= LIMITS.max_force_n
    elif isinstance(rec, AltitudeEstimate):
        assert abs(rec.z_m) <= LIMITS.max_position_m and math.isfinite(rec.vz_m_s)


@FAST
@given(st.floats(width=32), st.floats(width=32))
def test_can_float_frames_never_pass_nan_or_absurd_values(a: float, b: float) -> None:
    for make in (can_frames.lateral_frame, can_frames.altitude_frame):
        try:
            rec = can_frames.decode(make(a, b), 0)
        except Rejected as rej:
            assert rej.cause in {"nan", "out_of_range"}
            assert not (math.isfinite(a) and math.isfinite(b) and abs(a) <= 100
                        and abs(b) <= 100)
            continue
        vals = (rec.u_x, rec.u_y) if isinstance(rec, LateralCommand) else \
            (rec.z_m, rec.vz_m_s)
        assert all(math.isfinite(v) for v in vals)


def _video_frame(seq: int, exposure: int) -> bytes:
    img = np.full((3, 4), seq % 256, np.uint8)
    return encode_frame(seq, exposure, exposure + 10, [img, img])


@FAST
@given(st.binary(max_size=400), st.integers(1, 64))
def test_video_decoder_resyncs_after_garbage(garbage: bytes, cut: int) -> None:
    assume(b"SV" not in garbage)
    ledger = IngressLedger("video")
    dec = VideoStreamDecoder(ledger, image_size=(4, 3))
    stream = garbage + _video_frame(1, 1000) + _video_frame(2, 2000) + encode_end()
    recs = []
    for i in range(0, len(stream), cut):
        recs += dec.feed(stream[i:i + cut])
    frames = [r for r in recs if isinstance(r, VideoFrame)]
    assert [f.seq for f in frames] == [1, 2] and recs[-1] is None
    assert ledger.rejected_total == (1 if garbage else 0)
    assert set(ledger.rejected) <= {"bad_frame"}


@FAST
@given(st.binary(max_size=600))
def test_video_decoder_never_raises_on_arbitrary_bytes(data: bytes) -> None:
    dec = VideoStreamDecoder(image_size=(4, 3))
    for rec in dec.feed(b"SVF2" + data) + dec.feed(data):
        if isinstance(rec, VideoFrame):
            assert rec.left.shape[:2] == (3, 4) and rec.exposure_us >= 0
    assert set(dec.ledger.rejected) <= {"bad_frame", "out_of_range", "stale_timestamp"}


def test_video_decoder_refuses_frames_out_of_order_and_of_the_wrong_size() -> None:
    dec = VideoStreamDecoder(image_size=(4, 3))
    big = np.zeros((5, 5), np.uint8)
    recs = dec.feed(_video_frame(1, 5000) + _video_frame(2, 4000)
                    + encode_frame(3, 6000, 6000, [big, big]) + _video_frame(4, 7000))
    assert [r.seq for r in recs] == [1, 4]
    assert dec.ledger.rejected == {"stale_timestamp": 1, "bad_frame": 1}


def test_a_frame_carries_n_images_with_their_camera_ids() -> None:
    """One camera looking down, or three of different sizes: each image comes back with its
    camera's id, shape and bytes; the stereo FRAME of before (SVF1) is refused."""
    down = np.arange(12, dtype=np.uint8).reshape(3, 4)
    colour = np.arange(5 * 6 * 3, dtype=np.uint8).reshape(5, 6, 3)
    one = encode_frame(7, 1000, 1010, [down], camera_ids=(4,))
    three = encode_frame(8, 2000, 2010, [down, colour, down[::-1]], camera_ids=(0, 1, 2))
    dec = VideoStreamDecoder()
    a, b = dec.feed(one + three)
    assert a.camera_ids == (4,) and len(a.images) == 1 and (a.images[0] == down).all()
    assert b.camera_ids == (0, 1, 2) and b.images[1].shape == (5, 6, 3)
    assert (b.images[1] == colour).all() and (b.images[2] == down[::-1]).all()
    assert (b.left == down).all() and b.right is b.images[1]
    assert dec.ledger.accepted == 2
    old = b"SVF1" + bytes(40)
    assert VideoStreamDecoder().feed(old) == []
    with pytest.raises(ValueError, match="1..255 images"):
        encode_frame(1, 0, 0, [])
    # The station's size check applies to every image of a frame.
    dec = VideoStreamDecoder(image_size=(4, 3))
    assert dec.feed(three) == [] and dec.ledger.rejected == {"bad_frame": 1}


def test_lockstep_records_round_trip_and_resync() -> None:
    """DONE (start times of each datagram, next wake-up) and TICK (session time) — the
    lockstep exchange with the station's modem sender — through both readers."""
    import socket

    stream = (encode_done(7, [1_000, 9_334, 13_000], 20_000, 10_000) + encode_tick(8, 20_000)
              + encode_done(8, [], None) + encode_end())
    dec = VideoStreamDecoder()
    recs = []
    for i in range(0, len(stream), 5):
        recs += dec.feed(stream[i:i + 5])
    want = [Done(7, (1_000, 9_334, 13_000), 20_000, 10_000), Tick(8, 20_000),
            Done(8, (), None, None), None]
    assert recs == want and dec.ledger.rejected_total == 0
    a, b = socket.socketpair()
    with a, b:
        a.sendall(stream)
        assert [read_record(b) for _ in range(4)] == want
    # A TICK before session time 0 is refused and counted; the decoder carries on.
    recs = dec.feed(encode_tick(9, -5) + encode_end())
    assert recs == [None] and dec.ledger.rejected == {"out_of_range": 1}


def test_a_frame_written_from_its_images_buffers_is_the_encoded_record() -> None:
    """`send_frame` (one sendmsg of the header and each image's own buffer, issue 17) puts
    the bytes of `encode_frame` on the stream — also for a non-contiguous image — and a
    frame fed a few bytes at a time decodes once, whole."""
    import socket
    import threading

    rng = np.random.default_rng(3)
    left = rng.integers(0, 255, (240, 320), dtype=np.uint8)
    right = rng.integers(0, 255, (240, 640), dtype=np.uint8)[:, ::2]  # a strided view
    want = encode_frame(5, 1_000, 9_400, [left, right]) + encode_done(6, [1], None, 0)
    got = bytearray()

    def read(sock: socket.socket) -> None:
        while len(got) < len(want) and (chunk := sock.recv(1 << 20)):
            got.extend(chunk)

    a, b = socket.socketpair()
    with a, b:
        reader = threading.Thread(target=read, args=(b,))
        reader.start()  # (the record may not fit the socket's buffer: read meanwhile)
        send_frame(a, 5, 1_000, 9_400, (left, right))
        a.sendall(encode_done(6, [1], None, 0))
        reader.join(10)
    assert bytes(got) == want
    dec = VideoStreamDecoder()
    recs = []
    for i in range(0, len(want), 4093):
        recs += dec.feed(want[i:i + 4093])
    assert len(recs) == 2 and dec.ledger.rejected_total == 0
    frame, done = recs
    assert np.array_equal(frame.left, left) and np.array_equal(frame.right, right)
    assert frame.arrival_us == 9_400 and done == Done(6, (1,), None, 0)
