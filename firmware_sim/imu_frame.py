"""The IMU's serial frame: the bytes that cross the IMU → MCU1 serial line.

Layout (little-endian, 26 bytes):

    offset  size  field
    0       2     sync 0xA5 0x5A
    2       4     sample time, µs (uint32, wraps)
    6       6     gyro x, y, z       int16 counts, LSB = range / 32768 (°/s)
    12      6     accel x, y, z      int16 counts, LSB = range / 32768 (g)
    18      6     mag x, y, z        int16 counts, LSB = range / 32768 (gauss)
    24      2     CRC-16/CCITT (binascii.crc_hqx, init 0xFFFF) of bytes 0..23

The int16 encoding *is* the sensor's quantisation and range clipping. The decoder resyncs on
the sync word after garbage and counts bad frames instead of raising.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass

from firmware_sim.vehicle.params import G
from protocol.records import ImuSample

SYNC = b"\xa5\x5a"
_BODY = struct.Struct("<2sI9h")
FRAME_LEN = _BODY.size + 2  # 26
DEG = math.pi / 180.0


@dataclass(frozen=True)
class ImuScales:
    """Full-scale ranges; one LSB = range / 32768."""

    gyro_range_dps: float = 300.0
    accel_range_g: float = 6.0
    mag_range_gauss: float = 4.0

    @property
    def gyro_lsb(self) -> float:
        return self.gyro_range_dps * DEG / 32768.0  # rad/s per count

    @property
    def accel_lsb(self) -> float:
        return self.accel_range_g * G / 32768.0  # m/s² per count

    @property
    def mag_lsb(self) -> float:
        return self.mag_range_gauss / 32768.0


def _counts(value: float, lsb: float) -> int:
    c = int(round(value / lsb)) if math.isfinite(value) else 0
    return 32767 if c > 32767 else -32768 if c < -32768 else c


def encode(sample: ImuSample, scales: ImuScales) -> bytes:
    """One sample → 26 bytes (quantised and clipped to the sensor's ranges)."""
    g, a, m = sample.gyro_rad_s, sample.accel_m_s2, sample.mag_gauss
    gl, al, ml = scales.gyro_lsb, scales.accel_lsb, scales.mag_lsb
    body = _BODY.pack(
        SYNC, sample.t_us & 0xFFFFFFFF,
        _counts(g[0], gl), _counts(g[1], gl), _counts(g[2], gl),
        _counts(a[0], al), _counts(a[1], al), _counts(a[2], al),
        _counts(m[0], ml), _counts(m[1], ml), _counts(m[2], ml),
    )
    return body + struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))


class ImuFrameDecoder:
    """Byte-stream parser on MCU1's serial port: resyncs, checks CRC, counts what it drops."""

    def __init__(self, scales: ImuScales) -> None:
        self.scales = scales
        self._buf = bytearray()
        self.frames = 0
        self.crc_errors = 0
        self.bytes_skipped = 0

    def feed(self, data: bytes) -> list[ImuSample]:
        """Append received bytes; return every complete, valid sample."""
        buf = self._buf
        buf += data
        out: list[ImuSample] = []
        s = self.scales
        while True:
            i = buf.find(SYNC)
            if i < 0:
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self.bytes_skipped += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if i:
                self.bytes_skipped += i
                del buf[:i]
            if len(buf) < FRAME_LEN:
                break
            frame = bytes(buf[:FRAME_LEN])
            (crc,) = struct.unpack_from("<H", frame, FRAME_LEN - 2)
            if binascii.crc_hqx(frame[:-2], 0xFFFF) != crc:
                self.crc_errors += 1
                del buf[:1]  # resync past this sync word
                continue
            _, t, gx, gy, gz, ax, ay, az, mx, my, mz = _BODY.unpack(frame[:-2])
            del buf[:FRAME_LEN]
            self.frames += 1
            out.append(ImuSample(
                t, (gx * s.gyro_lsb, gy * s.gyro_lsb, gz * s.gyro_lsb),
                (ax * s.accel_lsb, ay * s.accel_lsb, az * s.accel_lsb),
                (mx * s.mag_lsb, my * s.mag_lsb, mz * s.mag_lsb)))
        return out
