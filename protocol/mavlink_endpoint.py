"""A MAVLink 2 endpoint on a byte transport: encode and send, parse and count.

One `MavlinkEndpoint` is one link of one node (the vehicle's modem port, the ground
station's uplink, a GCS port). It owns a pymavlink ``common`` `MAVLink` instance whose
"file" is the transport, so packing, sequence numbers, signing and CRC_EXTRA are
pymavlink's own; so is the verification of every received frame (`MAVLink.decode`).

Reception is built to survive any input: every bad frame is **counted and dropped, never
raised** — CRC failures, bad signatures, malformed headers, bytes between frames, frames of
ids the dialect does not know (unverifiable: their CRC cannot be checked) and frames cut off
at the end of a datagram. The framing is our own, and it rescans: when a candidate frame
fails, the search for the next frame resumes one byte after its start marker, so a
truncated or corrupted frame costs only itself — pymavlink's stream parser (like the C
library) skips the whole claimed length and can swallow the good frames behind a damaged
one. On datagram transports (UDP), where MAVLink never splits a frame across datagrams, a
frame still incomplete at the end of a datagram is given up at once.

Loss is measured per sender (system id, component id) from the 8-bit sequence number, the
way `mavutil` does, with two refinements so that link-model duplication and reordering are
not misread as 255 lost packets: a repeated sequence number is a duplicate, and a number up
to `REORDER_WINDOW` behind the newest is a late arrival (it refunds the loss counted when it
was skipped). A forward jump of d counts d − 1 lost — so a burst of more than
255 − `REORDER_WINDOW` lost frames is ambiguous, as it must be with 8 bits.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from typing import Self

from pymavlink.dialects.v20 import common as mavlink2

from protocol import signing as mavsign
from protocol.transports import Transport

MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z, the signing timestamp origin
REORDER_WINDOW = 16


@dataclass
class SourceStats:
    """Per-(system, component) reception statistics."""

    received: int = 0
    lost: int = 0
    duplicates: int = 0
    late: int = 0
    last_seq: int = -1

    def observe(self, seq: int) -> None:
        """Account for one accepted frame with sequence number `seq`."""
        self.received += 1
        if self.last_seq < 0:
            self.last_seq = seq
            return
        d = (seq - self.last_seq) % 256
        if d == 0:
            self.duplicates += 1
        elif d >= 256 - REORDER_WINDOW:
            self.late += 1
            self.lost = max(0, self.lost - 1)
        else:
            self.lost += d - 1
            self.last_seq = seq


def _next_marker(buf: bytearray, i: int) -> int:
    """Index of the next MAVLink start-of-frame byte (v2 0xFD or v1 0xFE) at or after i."""
    a = buf.find(b"\xfd", i)
    b = buf.find(b"\xfe", i)
    if a < 0:
        return b
    if b < 0:
        return a
    return min(a, b)


def _candidate_length(buf: bytearray, i: int) -> int | None:
    """Length of the frame starting at i from its header; None if the header is incomplete,
    0 if it is a v2 header with unknown incompatibility flags."""
    avail = len(buf) - i
    if buf[i] == mavlink2.PROTOCOL_MARKER_V2:
        if avail < 3:
            return None
        flags = buf[i + 2]
        if flags & ~mavlink2.MAVLINK_IFLAG_SIGNED:
            return 0
        extra = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN if flags else 0
        return mavlink2.HEADER_LEN_V2 + buf[i + 1] + 2 + extra
    if avail < 2:
        return None
    return mavlink2.HEADER_LEN_V1 + buf[i + 1] + 2


class _TransportFile:
    """The file-like object pymavlink writes packed frames into."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport

    def write(self, data: bytes) -> None:
        self.transport.write(bytes(data))


def signing_key_from(key: bytes | str) -> bytes:
    """A 32-byte MAVLink signing key: bytes as given, or SHA-256 of a passphrase (MAVProxy)."""
    if isinstance(key, str):
        return hashlib.sha256(key.encode("utf-8")).digest()
    key = bytes(key)
    if len(key) != 32:
        raise ValueError(f"a MAVLink signing key is 32 bytes, got {len(key)}")
    return key


class MavlinkEndpoint:
    """MAVLink 2 (`common`) sender/receiver with per-link counters.

    `signing_key` (32 bytes, or a passphrase) signs every outgoing frame and rejects
    incoming frames that are unsigned or badly signed (counted in `signature_errors`),
    unless `allow_unsigned`. The signing timestamp starts at `signing_timestamp` (units of
    10 µs since 2015-01-01, as the spec says) or, by default, at the wall clock — pass a
    value for byte-identical lockstep runs, and give both ends comparable values: pymavlink
    rejects a new stream whose timestamp is more than a minute behind the receiver's own.
    """

    def __init__(
        self,
        transport: Transport,
        sysid: int,
        compid: int,
        signing_key: bytes | str | None = None,
        *,
        signing_link_id: int = 0,
        signing_timestamp: int | None = None,
        allow_unsigned: bool = False,
        datagram_framing: bool | None = None,
    ) -> None:
        if not 0 <= sysid <= 255 or not 0 <= compid <= 255:
            raise ValueError(f"sysid/compid must be 0..255, got {sysid}/{compid}")
        self.transport = transport
        self.sysid = sysid
        self.compid = compid
        self.mav = mavlink2.MAVLink(_TransportFile(transport), srcSystem=sysid, srcComponent=compid)
        self._rx = bytearray()
        self._base = 0  # stream offset of _rx[0]
        self._bad_end = 0  # stream offset where the last frame counted as bad ends
        self.datagram_framing = (
            bool(getattr(transport, "is_datagram", False))
            if datagram_framing is None
            else datagram_framing
        )
        if self.datagram_framing and not hasattr(transport, "read_datagram"):
            raise ValueError(f"{transport.name}: datagram framing needs read_datagram()")
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key_from(signing_key)
            s.link_id = signing_link_id
            s.sign_outgoing = True
            if signing_timestamp is None:
                signing_timestamp = int((time.time() - MAVLINK_EPOCH_UNIX_S) * 100_000)
            s.timestamp = signing_timestamp
            if allow_unsigned:
                s.allow_unsigned_callback = _accept_any
        self.messages_tx = 0
        self.bytes_tx = 0
        self.raw_writes = 0
        self.messages_rx = 0
        self.bytes_rx = 0
        self.crc_errors = 0
        self.signature_errors = 0
        self.parse_errors = 0
        self.truncated_frames = 0
        self.junk_bytes = 0
        self.unknown_messages = 0
        self.internal_errors = 0
        # Why signed frames were refused: unsigned, bad_signature, replay, stale_signature.
        self.signature_causes: dict[str, int] = {}
        self.sources: dict[tuple[int, int], SourceStats] = {}
        # Per-datagram verdict (datagram framing): the cause of the first failure in the
        # last datagram fed, or None if it yielded a message (`protocol.rejections`).
        self.last_datagram_cause: str | None = None
        self._first_cause: str | None = None

    # -- sending -------------------------------------------------------------------------

    def send(self, msg: mavlink2.MAVLink_message) -> bytes:
        """Pack `msg` with this endpoint's ids and next sequence number, write it, return it."""
        self.mav.send(msg)
        frame = bytes(msg.get_msgbuf())
        self.messages_tx += 1
        self.bytes_tx += len(frame)
        return frame

    def send_bytes(self, raw: bytes) -> None:
        """Write already-packed bytes unchanged (forwarding, replay, fault injection)."""
        self.transport.write(bytes(raw))
        self.raw_writes += 1
        self.bytes_tx += len(raw)

    # -- receiving -----------------------------------------------------------------------

    def poll(self, max_bytes: int = 1 << 20) -> list[mavlink2.MAVLink_message]:
        """Every valid message readable now (up to ~`max_bytes` read); bad frames are counted."""
        out: list[mavlink2.MAVLink_message] = []
        got = 0
        while got < max_bytes:
            if self.datagram_framing:
                data = self.transport.read_datagram()  # type: ignore[attr-defined]
                if data is None:
                    break
            else:
                data = self.transport.read(min(65536, max_bytes - got))
                if not data:
                    break
            got += len(data)
            self.feed(data, out, end_of_datagram=self.datagram_framing)
        return out

    def feed(
        self,
        data: bytes,
        out: list[mavlink2.MAVLink_message] | None = None,
        *,
        end_of_datagram: bool = False,
    ) -> list[mavlink2.MAVLink_message]:
        """Parse bytes obtained elsewhere (a tlog, a link model); returns the valid messages.

        With `end_of_datagram`, a frame still incomplete at the end of `data` is given up
        (counted in `truncated_frames`) instead of waiting for more bytes.
        """
        if out is None:
            out = []
        before = len(out)
        self._first_cause = None
        self.bytes_rx += len(data)
        self._rx += data
        self._scan(out, flush=end_of_datagram)
        if end_of_datagram:
            self.last_datagram_cause = None if len(out) > before else \
                (self._first_cause or "junk")
        return out

    def _scan(self, out: list[mavlink2.MAVLink_message], flush: bool) -> None:
        """Frame, verify and classify everything in the receive buffer.

        A candidate frame starts at a marker byte; if it fails (bad header, CRC, signature,
        unknown id, cut off) scanning resumes one byte after its marker, so a damaged frame
        never hides the good frames that follow it. Only the first failure in a damaged
        region is counted: further marker bytes inside a frame already counted as bad are
        artefacts of the rescan, not new errors.
        """
        buf = self._rx
        n = len(buf)
        i = 0
        while i < n:
            j = _next_marker(buf, i)
            if j < 0:
                self._discard(i, n)
                i = n
                break
            if j > i:
                self._discard(i, j)
                i = j
            length = _candidate_length(buf, i)
            if length == 0:  # a v2 header with incompatibility flags we cannot honour
                self._bad(i, mavlink2.HEADER_LEN_V2, "parse")
                i += 1
                continue
            if length is None or i + length > n:
                if not flush:
                    break  # wait for the rest of the frame
                self._bad(i, n - i, "truncated")
                i += 1
                continue
            frame = bytearray(buf[i : i + length])
            sig_cause = mavsign.precheck(self.mav.signing, frame) \
                if self.mav.signing.secret_key is not None else ""
            try:
                m = mavsign.guarded_decode(self.mav, frame)
            except mavlink2.MAVError as err:
                text = str(err.message)
                kind = "crc" if "CRC" in text else "sig" if "signature" in text else "parse"
                self._bad(i, length, kind, sig_cause)
                i += 1
                continue
            except Exception:  # pymavlink should only raise MAVError; never let it escape
                self.internal_errors += 1
                self._bad(i, length, "parse")
                i += 1
                continue
            if isinstance(m, mavlink2.MAVLink_unknown):  # id not in the dialect: no CRC check
                self._bad(i, length, "unknown")
                i += 1
                continue
            self._bad_end = min(self._bad_end, self._base + i)
            self._accept(m, out)
            i += length
        del buf[:i]
        self._base += i
        if flush:  # a datagram's end ends every frame: no bad region spills into the next
            self._bad_end = min(self._bad_end, self._base)

    def _bad(self, i: int, length: int, kind: str, sig_cause: str = "") -> None:
        start = self._base + i
        if start < self._bad_end:
            return  # inside a frame already counted as bad
        self._bad_end = start + length
        if self._first_cause is None:
            self._first_cause = _CAUSES.get(kind, "bad_frame") if kind != "sig" else \
                (sig_cause or "bad_signature")
        if kind == "crc":
            self.crc_errors += 1
        elif kind == "sig":
            self.signature_errors += 1
            c = sig_cause or "bad_signature"
            self.signature_causes[c] = self.signature_causes.get(c, 0) + 1
        elif kind == "truncated":
            self.truncated_frames += 1
        elif kind == "unknown":
            self.unknown_messages += 1
        else:
            self.parse_errors += 1

    def _discard(self, i: int, j: int) -> None:
        start, end = self._base + i, self._base + j
        n = max(0, end - max(start, self._bad_end))
        self.junk_bytes += n
        if n and self._first_cause is None:
            self._first_cause = "junk"

    def _accept(self, m: mavlink2.MAVLink_message, out: list) -> None:
        self.messages_rx += 1
        key = (m.get_srcSystem(), m.get_srcComponent())
        stats = self.sources.get(key)
        if stats is None:
            stats = self.sources[key] = SourceStats()
        stats.observe(m.get_seq())
        out.append(m)

    # -- statistics and lifetime ---------------------------------------------------------

    @property
    def bad_frames(self) -> int:
        """Candidate frames rejected for any reason (CRC, signature, header, unknown id, cut)."""
        return (
            self.crc_errors
            + self.signature_errors
            + self.parse_errors
            + self.truncated_frames
            + self.unknown_messages
        )

    @property
    def lost(self) -> int:
        """Frames inferred lost from sequence gaps, over all senders."""
        return sum(s.lost for s in self.sources.values())

    def stats(self) -> dict[str, object]:
        """All counters of this link, JSON-ready (senders keyed "sysid:compid")."""
        lost = self.lost
        received = sum(s.received for s in self.sources.values())
        return {
            "name": self.transport.name,
            "sysid": self.sysid,
            "compid": self.compid,
            "messages_tx": self.messages_tx,
            "bytes_tx": self.bytes_tx,
            "raw_writes": self.raw_writes,
            "messages_rx": self.messages_rx,
            "bytes_rx": self.bytes_rx,
            "bad_frames": self.bad_frames,
            "crc_errors": self.crc_errors,
            "signature_errors": self.signature_errors,
            "signature_causes": dict(sorted(self.signature_causes.items())),
            "parse_errors": self.parse_errors,
            "truncated_frames": self.truncated_frames,
            "junk_bytes": self.junk_bytes,
            "unknown_messages": self.unknown_messages,
            "internal_errors": self.internal_errors,
            "lost": lost,
            "duplicates": sum(s.duplicates for s in self.sources.values()),
            "late": sum(s.late for s in self.sources.values()),
            "loss_fraction": lost / (lost + received) if lost + received else 0.0,
            "sources": {
                f"{k[0]}:{k[1]}": {
                    "received": s.received,
                    "lost": s.lost,
                    "duplicates": s.duplicates,
                    "late": s.late,
                    "last_seq": s.last_seq,
                }
                for k, s in sorted(self.sources.items())
            },
        }

    def close(self) -> None:
        """Close the transport."""
        self.transport.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _accept_any(mav: object, msg_id: int) -> bool:
    return True


# `_bad` kinds → `protocol.rejections` causes.
_CAUSES = {"crc": "crc", "truncated": "truncated", "unknown": "unknown_id", "parse": "bad_frame"}
