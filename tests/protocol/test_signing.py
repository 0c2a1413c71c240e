"""MAVLink 2 signing helpers: key files, rejection causes, the one-packet DoS (issue 7.2)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocol import signing as mavsign
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.transports import InMemoryPair

KEY = mavsign.key_from_passphrase("octo sitl")


def _receiver(timestamp: int = 1000) -> MavlinkEndpoint:
    rx, _ = InMemoryPair("rx")
    ep = MavlinkEndpoint(rx, 1, 2)
    mavsign.enable(ep.mav, KEY, timestamp=timestamp, sign_outgoing=False)
    return ep


def _sender(key: bytes | None = KEY, timestamp: int = 1000,
            sysid: int = 255) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, sysid, 190)
    if key is not None:
        mavsign.enable(mav, key, timestamp=timestamp)
    return mav


def _hb(mav: mavlink2.MAVLink) -> bytes:
    return bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav))


def test_key_files_follow_mavproxy_and_accept_raw_hex(tmp_path: Path) -> None:
    (tmp_path / "k").write_text("my passphrase\n")
    assert mavsign.load_key_file(tmp_path / "k") == hashlib.sha256(b"my passphrase").digest()
    (tmp_path / "h").write_text("hex:" + "ab" * 32 + "\n")
    assert mavsign.load_key_file(tmp_path / "h") == bytes([0xAB]) * 32
    for bad in ("", "\n", "hex:abcd", "hex:zz" + "0" * 62):
        (tmp_path / "b").write_text(bad)
        with pytest.raises(mavsign.SigningKeyError):
            mavsign.load_key_file(tmp_path / "b")
    with pytest.raises(mavsign.SigningKeyError):
        mavsign.load_key_file(tmp_path / "missing")


def test_each_refusal_is_counted_by_cause() -> None:
    ep = _receiver()
    tx = _sender()
    good = _hb(tx)
    cases = [
        (_hb(_sender(None)), "unsigned"),
        (_hb(_sender(mavsign.key_from_passphrase("wrong"))), "bad_signature"),
        (good, None),
        (good, "replay"),
        (_hb(_sender(timestamp=1, sysid=7)), None),  # new stream, within a minute: fine
    ]
    for frame, cause in cases:
        msgs = ep.feed(frame, end_of_datagram=True)
        assert (not msgs) == (cause is not None)
        assert ep.last_datagram_cause == cause
    ep.mav.signing.timestamp += 10 * mavsign.NEW_STREAM_WINDOW
    assert not ep.feed(_hb(_sender(timestamp=5, sysid=9)), end_of_datagram=True)
    assert ep.last_datagram_cause == "stale_signature"
    assert ep.signature_causes == {"unsigned": 1, "bad_signature": 1, "replay": 1,
                                   "stale_signature": 1}


def test_a_forged_frame_cannot_lock_out_the_genuine_sender() -> None:
    """pymavlink stores a stream's timestamp before verifying the signature: a forged frame
    of the genuine stream with timestamp 2⁴⁸−1 would make every later genuine frame a
    replay. The endpoint restores the stream's timestamp when a frame fails."""
    ep = _receiver()
    tx = _sender()
    assert ep.feed(_hb(tx), end_of_datagram=True)
    forger = _sender(mavsign.key_from_passphrase("guess"), timestamp=(1 << 48) - 2)
    assert not ep.feed(_hb(forger), end_of_datagram=True)
    assert ep.last_datagram_cause == "bad_signature"
    assert [m.get_type() for m in ep.feed(_hb(tx), end_of_datagram=True)] == ["HEARTBEAT"]
