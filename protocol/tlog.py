"""Standard MAVLink telemetry logs (.tlog): 8-byte big-endian µs stamp + raw frame, repeated.

This is the format MAVProxy, QGroundControl and Mission Planner write and that pymavlink's
`mavutil.mavlink_connection("x.tlog")`, `mavlogdump.py` and MAVExplorer read. Stamps here
are whatever integer-µs clock the caller passes (the session clock, by default starting at
0 — readers then show dates in 1970; pass `epoch_offset_us` for wall-clock dates). Note that
MAVProxy stores a link number in the low two bits of its stamps; we keep full µs, which
readers merely show as link 0–3.

Crash safety: records are collected in memory and handed to the OS in whole-record writes
at least every `flush_interval_us` of *stamp* time (and whenever 64 KiB accumulate), so a
process killed between writes leaves a log that ends on a record boundary and loses at most
that interval of records (a kill landing inside the write system call itself can at worst
cut the last record short; readers skip such a tail). ``flush_interval_us=0`` writes every
record at once; ``fsync=True`` also survives a power cut, at a much higher cost. Measured on
the development container (one 30-byte frame per record): ~1.4 µs/record buffered, ~2.6 µs
flushing every record, ~130 µs with fsync on every record. Buffering is the default less for
the microseconds than to keep a system call (and any page-cache stall) out of each real-time
message send.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Self

from pymavlink.dialects.v20 import common as mavlink2

_STAMP = struct.Struct(">Q")
_MAX_BUFFER = 64 * 1024
_V2_HEADER, _V1_HEADER, _CRC, _SIG = 10, 6, 2, 13


class TlogWriter:
    """Appends (stamp, frame) records to a .tlog, flushing by stamp time."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval_us: int = 100_000,
        epoch_offset_us: int = 0,
        append: bool = False,
        fsync: bool = False,
    ) -> None:
        if flush_interval_us < 0:
            raise ValueError(f"flush_interval_us must be ≥ 0, got {flush_interval_us}")
        self.path = Path(path)
        self.flush_interval_us = int(flush_interval_us)
        self.epoch_offset_us = int(epoch_offset_us)
        self.fsync = fsync
        self._f = open(self.path, "ab" if append else "wb", buffering=0)
        self._buf = bytearray()
        self._last_flush_us: int | None = None
        self.records_written = 0
        self.bytes_written = 0
        self.flushes = 0

    def write(self, t_us: int, frame: bytes) -> None:
        """Log one raw MAVLink frame taken/sent/received at `t_us`."""
        stamp = int(t_us) + self.epoch_offset_us
        if not 0 <= stamp < 1 << 64:
            raise ValueError(f"tlog stamp {stamp} µs outside 0..2^64")
        if self._f.closed:
            raise ValueError(f"{self.path}: tlog writer is closed")
        self._buf += _STAMP.pack(stamp)
        self._buf += frame
        self.records_written += 1
        if self._last_flush_us is None:
            self._last_flush_us = t_us
        if (
            t_us - self._last_flush_us >= self.flush_interval_us
            or t_us < self._last_flush_us
            or len(self._buf) >= _MAX_BUFFER
        ):
            self.flush()
            self._last_flush_us = t_us

    def write_message(self, t_us: int, msg: mavlink2.MAVLink_message) -> None:
        """Log a packed (sent or received) pymavlink message."""
        buf = msg.get_msgbuf()
        if not buf:
            raise ValueError(f"{msg.get_type()} has not been packed: send or parse it first")
        self.write(t_us, bytes(buf))

    def flush(self) -> None:
        """Hand every buffered record to the OS now (and to the disk if `fsync`)."""
        if self._buf:
            data, self._buf = bytes(self._buf), bytearray()
            done = 0
            while done < len(data):
                done += self._f.write(data[done:])
            self.bytes_written += len(data)
            self.flushes += 1
            if self.fsync:
                os.fsync(self._f.fileno())

    def close(self) -> None:
        """Flush and close; idempotent."""
        if not self._f.closed:
            self.flush()
            self._f.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _frame_length(data: bytes | memoryview, pos: int) -> int | None:
    """Length of the MAVLink frame at `pos`, or None if its start is not a frame marker."""
    marker = data[pos]
    if marker == mavlink2.PROTOCOL_MARKER_V2:
        if pos + 3 > len(data):
            return -1
        n = _V2_HEADER + data[pos + 1] + _CRC
        if data[pos + 2] & mavlink2.MAVLINK_IFLAG_SIGNED:
            n += _SIG
        return n
    if marker == mavlink2.PROTOCOL_MARKER_V1:
        if pos + 2 > len(data):
            return -1
        return _V1_HEADER + data[pos + 1] + _CRC
    return None


class TlogReader:
    """Reads a .tlog back: raw records with `records()`, decoded messages by iteration.

    Reading stops at the first record that is not a MAVLink frame (a foreign or damaged
    file) or that is cut short (a writer killed mid-write by something other than us); the
    bytes not read are counted in `unread_bytes`. Frames that fail their CRC (or are of
    unknown ids) are counted in `bad_frames` and skipped by the iterator.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.unread_bytes = 0
        self.bad_frames = 0

    def records(self) -> Iterator[tuple[int, bytes]]:
        """(stamp µs, raw frame) for every whole record, in file order."""
        data = self.path.read_bytes()
        pos = 0
        self.unread_bytes = 0
        while pos < len(data):
            start = pos + _STAMP.size
            if start >= len(data):
                break
            n = _frame_length(data, start)
            if n is None or n < 0 or start + n > len(data):
                break
            (stamp,) = _STAMP.unpack_from(data, pos)
            yield stamp, data[start : start + n]
            pos = start + n
        self.unread_bytes = len(data) - pos

    def __iter__(self) -> Iterator[tuple[int, mavlink2.MAVLink_message]]:
        """(stamp µs, decoded message) for every record whose frame checks out."""
        mav = mavlink2.MAVLink(None)
        self.bad_frames = 0
        for stamp, frame in self.records():
            try:
                msg = mav.decode(bytearray(frame))
            except mavlink2.MAVError:
                self.bad_frames += 1
                continue
            if isinstance(msg, mavlink2.MAVLink_unknown):
                self.bad_frames += 1
                continue
            yield stamp, msg
