"""The video link's framing: stereo frames from the vehicle's cameras to the ground PC.

Frames are too large for UDP datagrams (2 × 320 × 240 × 3 bytes), so they travel on a TCP
stream (loopback, or a network in hardware-in-the-loop set-ups). Little-endian records:

    FRAME  "SVF1" u32 seq, i64 exposure_us, i64 arrival_us, u16 width, u16 height,
           u8 channels, 3 pad bytes, then left and right images (width·height·channels each,
           row-major BGR uint8)
    DONE   "SVA1" u32 seq, u16 n_datagrams        (ground → vehicle, lockstep only: "I have
           sent n uplink datagrams for frame seq")
    END    "SVE1" u32 0                            (vehicle → ground: the session is over)

exposure_us is the camera's exposure time, arrival_us the (session) time the USB link model
delivered the frame; both are session-clock µs from the vehicle.
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass

import numpy as np

FRAME = b"SVF1"
DONE = b"SVA1"
END = b"SVE1"
_FRAME_HDR = struct.Struct("<4sIqqHHB3x")
_DONE = struct.Struct("<4sIH")
_END = struct.Struct("<4sI")
MAX_SIDE = 4096


class VideoLinkError(ConnectionError):
    """The peer closed the stream or sent something that is not a video-link record."""


@dataclass
class VideoFrame:
    seq: int
    exposure_us: int
    arrival_us: int
    left: np.ndarray
    right: np.ndarray


def encode_frame(seq: int, exposure_us: int, arrival_us: int, left: np.ndarray,
                 right: np.ndarray) -> bytes:
    """One FRAME record."""
    h, w = left.shape[:2]
    c = 1 if left.ndim == 2 else left.shape[2]
    if right.shape != left.shape:
        raise ValueError("left and right images differ in shape")
    hdr = _FRAME_HDR.pack(FRAME, seq & 0xFFFFFFFF, exposure_us, arrival_us, w, h, c)
    return hdr + np.ascontiguousarray(left, np.uint8).tobytes() + \
        np.ascontiguousarray(right, np.uint8).tobytes()


def encode_done(seq: int, n_datagrams: int) -> bytes:
    return _DONE.pack(DONE, seq & 0xFFFFFFFF, n_datagrams)


def encode_end() -> bytes:
    return _END.pack(END, 0)


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise VideoLinkError("video link closed by the peer")
        buf += chunk
    return bytes(buf)


def read_record(sock: socket.socket) -> VideoFrame | tuple[int, int] | None:
    """Next record: a VideoFrame, (seq, n_datagrams) for DONE, or None for END."""
    magic = _recv_exact(sock, 4)
    if magic == FRAME:
        rest = _recv_exact(sock, _FRAME_HDR.size - 4)
        _, seq, exp, arr, w, h, c = _FRAME_HDR.unpack(magic + rest)
        if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE and c in (1, 3)):
            raise VideoLinkError(f"bad frame header {w}x{h}x{c}")
        n = w * h * c
        data = _recv_exact(sock, 2 * n)
        shape = (h, w) if c == 1 else (h, w, c)
        left = np.frombuffer(data[:n], np.uint8).reshape(shape)
        right = np.frombuffer(data[n:], np.uint8).reshape(shape)
        return VideoFrame(seq, exp, arr, left, right)
    if magic == DONE:
        _, seq, n = _DONE.unpack(magic + _recv_exact(sock, _DONE.size - 4))
        return seq, n
    if magic == END:
        _recv_exact(sock, _END.size - 4)
        return None
    raise VideoLinkError(f"unknown video-link record {magic!r}")
