"""The video link's framing: frames from the vehicle's camera rig to the ground PC.

Frames are too large for UDP datagrams (2 × 320 × 240 × 3 bytes for the stereo pair), so they
travel on a TCP stream (loopback, or a network in hardware-in-the-loop set-ups). A FRAME holds
one exposure of every camera of the rig — N images, each with its camera's id (its index in
the rig: the stereo pair is 0 = left, 1 = right) and its own size. Little-endian records:

    FRAME  "SVF2" u32 seq, i64 exposure_us, i64 arrival_us, u8 n, 3 pad bytes,
           then n × (u8 camera_id, u8 channels, u16 width, u16 height),
           then the n images in that order (width·height·channels each, row-major BGR or
           grey uint8)
    DONE   "SVA3" u32 seq, u16 n, i64 next_us, i64 lead_us, then n × i64 start_us
                                                 (ground → vehicle, lockstep only: "for
           record seq my modem sender started n uplink datagrams, the i-th at start_us[i]
           (I have sent them); ask me again at next_us" — −1: nothing is queued; lead_us:
           "what I start for a FRAME arriving at a starts at a + lead_us or later, or at
           the next_us I last gave you" — the modelled processing time; −1: no promise)
    TICK   "SVT1" u32 seq, i64 t_us              (vehicle → ground, lockstep only: "it is
           t_us: start what your modem sender would start by now", at a DONE's next_us)
    END    "SVE1" u32 0                            (vehicle → ground: the session is over)

exposure_us is the camera's exposure time, arrival_us the (session) time the USB link model
delivered the frame; both are session-clock µs from the vehicle. In lockstep the vehicle owns
simulated time; a FRAME or a TICK is the only way the station learns what time it is, and
each is answered by exactly one DONE. A DONE's lead_us lets the vehicle keep simulating
after a FRAME until arrival + lead_us (or the last next_us, whichever is first) before it
must have the DONE (`firmware_sim.process`): the station's vision runs while the vehicle
flies on.

Writing a FRAME (`send_frame`) hands the kernel the header and each image's own buffer in
one `sendmsg` — the images are not copied into a record first; the receiver
(`VideoStreamDecoder`) parses a FRAME's header once and waits for the whole body.
"""

from __future__ import annotations

import socket
import struct
from dataclasses import dataclass

import numpy as np

from protocol.rejections import IngressLedger

FRAME = b"SVF2"  # SVF1 was the two-image stereo FRAME (no camera ids): refused now
DONE = b"SVA3"  # SVA2 had no lead_us
TICK = b"SVT1"
END = b"SVE1"
_FRAME_HDR = struct.Struct("<4sIqqB3x")
_IMAGE_HDR = struct.Struct("<BBHH")
_DONE = struct.Struct("<4sIHqq")
_START = struct.Struct("<q")
_TICK = struct.Struct("<4sIq")
_END = struct.Struct("<4sI")
MAX_DONE_DATAGRAMS = 4096
MAX_SIDE = 4096
MAX_IMAGES = 255
#: Bytes asked of the socket per read: a whole stereo FRAME (2 × 320 × 240 grey) in one.
RECV_CHUNK = 1 << 20
#: Kernel buffer of each end of the video stream: a FRAME fits whole, so writing one does
#: not wait for the reader (a kernel may give less: it is a request).
SOCKET_BUFFER = 4 << 20


def tune_stream(sock: socket.socket) -> None:
    """A video stream's socket: no Nagle delay (a DONE or TICK goes at once), buffers that
    hold a whole FRAME. Call before connect on the connecting side."""
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    for opt in (socket.SO_SNDBUF, socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER)
        except OSError:  # pragma: no cover - a kernel that refuses: its default then
            pass


class VideoLinkError(ConnectionError):
    """The peer closed the stream or sent something that is not a video-link record."""


@dataclass
class VideoFrame:
    """One exposure of the rig: its images and their cameras' ids, in the same order."""

    seq: int
    exposure_us: int
    arrival_us: int
    images: tuple[np.ndarray, ...]
    camera_ids: tuple[int, ...]

    @property
    def left(self) -> np.ndarray:
        """A stereo pair's left image (camera 0)."""
        return self.images[0]

    @property
    def right(self) -> np.ndarray:
        """A stereo pair's right image (camera 1)."""
        return self.images[1]


def _image_header(img: np.ndarray, camera_id: int) -> bytes:
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3)):
        raise ValueError(f"camera {camera_id}: an image is HxW or HxWx1/3, not {img.shape}")
    h, w = img.shape[:2]
    if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE):
        raise ValueError(f"camera {camera_id}: image {w}x{h} beyond {MAX_SIDE} px")
    return _IMAGE_HDR.pack(camera_id, 1 if img.ndim == 2 else img.shape[2], w, h)


def frame_buffers(seq: int, exposure_us: int, arrival_us: int,
                  images: tuple[np.ndarray, ...] | list[np.ndarray],
                  camera_ids: tuple[int, ...] | None = None) -> list[bytes | memoryview]:
    """One FRAME record as buffers to write in order: the headers, then each image's own
    bytes (no copy of a C-contiguous uint8 image)."""
    ids = tuple(range(len(images))) if camera_ids is None else tuple(camera_ids)
    if not 0 < len(images) <= MAX_IMAGES or len(ids) != len(images):
        raise ValueError(f"a FRAME holds 1..{MAX_IMAGES} images, one id each "
                         f"({len(images)} images, {len(ids)} ids)")
    if any(not 0 <= i <= 255 for i in ids):
        raise ValueError(f"camera ids are one byte: {ids}")
    hdr = _FRAME_HDR.pack(FRAME, seq & 0xFFFFFFFF, exposure_us, arrival_us, len(images))
    heads = b"".join(_image_header(img, i) for img, i in zip(images, ids, strict=True))
    return [hdr + heads, *(memoryview(np.ascontiguousarray(img, np.uint8)).cast("B")
                           for img in images)]


def encode_frame(seq: int, exposure_us: int, arrival_us: int,
                 images: tuple[np.ndarray, ...] | list[np.ndarray],
                 camera_ids: tuple[int, ...] | None = None) -> bytes:
    """One FRAME record: every camera's image of one exposure (ids: 0..n−1 by default)."""
    return b"".join(frame_buffers(seq, exposure_us, arrival_us, images, camera_ids))


def send_buffers(sock: socket.socket, buffers: list[bytes | memoryview]) -> None:
    """Write `buffers` in order, whole (`sendmsg` gathers them: one copy, into the kernel)."""
    views = [memoryview(b) for b in buffers]
    while views:
        sent = sock.sendmsg(views)
        while views and sent >= views[0].nbytes:
            sent -= views[0].nbytes
            views.pop(0)
        if sent:
            views[0] = views[0][sent:]


def send_frame(sock: socket.socket, seq: int, exposure_us: int, arrival_us: int,
               images: tuple[np.ndarray, ...] | list[np.ndarray],
               camera_ids: tuple[int, ...] | None = None) -> None:
    """Write one FRAME record on `sock` (the bytes of `encode_frame`, without building them)."""
    send_buffers(sock, frame_buffers(seq, exposure_us, arrival_us, images, camera_ids))


Layout = list[tuple[int, tuple[int, ...], int]]


def _image_layout(heads: bytes, n: int) -> Layout | None:
    """[(camera id, array shape, bytes)] of a FRAME's n image headers; None if one is out of
    range."""
    out = []
    for k in range(n):
        cid, c, w, h = _IMAGE_HDR.unpack_from(heads, k * _IMAGE_HDR.size)
        if not (0 < w <= MAX_SIDE and 0 < h <= MAX_SIDE and c in (1, 3)):
            return None
        out.append((cid, (h, w) if c == 1 else (h, w, c), w * h * c))
    return out


def _images(layout: Layout, body: bytes) -> tuple[tuple[np.ndarray, ...], tuple[int, ...]]:
    images, off = [], 0
    for _, shape, size in layout:
        images.append(np.frombuffer(body, np.uint8, size, off).reshape(shape))
        off += size
    return tuple(images), tuple(cid for cid, _, _ in layout)


@dataclass
class Done:
    """The station's answer to a FRAME or TICK: its modem sender's starts and next wake, and
    its lead (see the module doc; None: no promise)."""

    seq: int
    starts_us: tuple[int, ...]
    next_us: int | None
    lead_us: int | None = None


@dataclass
class Tick:
    """The vehicle telling the station the session time (lockstep)."""

    seq: int
    t_us: int


def encode_done(seq: int, starts_us: list[int], next_us: int | None,
                lead_us: int | None = None) -> bytes:
    """One DONE record: the start times of the datagrams sent for record `seq`."""
    if len(starts_us) > MAX_DONE_DATAGRAMS:
        raise ValueError(f"{len(starts_us)} datagrams in one DONE (at most "
                         f"{MAX_DONE_DATAGRAMS})")
    return _DONE.pack(DONE, seq & 0xFFFFFFFF, len(starts_us),
                      -1 if next_us is None else next_us,
                      -1 if lead_us is None else lead_us) + \
        b"".join(_START.pack(t) for t in starts_us)


def encode_tick(seq: int, t_us: int) -> bytes:
    return _TICK.pack(TICK, seq & 0xFFFFFFFF, t_us)


def _done(seq: int, n: int, next_us: int, lead_us: int, body: bytes) -> Done:
    starts = struct.unpack_from(f"<{n}q", body) if n else ()
    return Done(seq, starts, None if next_us < 0 else next_us,
                None if lead_us < 0 else lead_us)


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


Record = VideoFrame | Done | Tick | None


def read_record(sock: socket.socket) -> Record:
    """Next record: a VideoFrame, a Done, a Tick, or None for END."""
    magic = _recv_exact(sock, 4)
    if magic == FRAME:
        rest = _recv_exact(sock, _FRAME_HDR.size - 4)
        _, seq, exp, arr, n = _FRAME_HDR.unpack(magic + rest)
        layout = _image_layout(_recv_exact(sock, n * _IMAGE_HDR.size), n) if n else None
        if layout is None:
            raise VideoLinkError(f"bad frame header ({n} images)")
        images, ids = _images(layout, _recv_exact(sock, sum(sz for _, _, sz in layout)))
        return VideoFrame(seq, exp, arr, images, ids)
    if magic == DONE:
        _, seq, n, next_us, lead_us = _DONE.unpack(magic + _recv_exact(sock, _DONE.size - 4))
        if n > MAX_DONE_DATAGRAMS:
            raise VideoLinkError(f"DONE for {n} datagrams")
        return _done(seq, n, next_us, lead_us, _recv_exact(sock, 8 * n))
    if magic == TICK:
        _, seq, t_us = _TICK.unpack(magic + _recv_exact(sock, _TICK.size - 4))
        return Tick(seq, t_us)
    if magic == END:
        _recv_exact(sock, _END.size - 4)
        return None
    raise VideoLinkError(f"unknown video-link record {magic!r}")


class VideoStreamDecoder:
    """Bytes of the video stream in, records out — resynchronising, never raising.

    `read_record` trusts the stream; this decoder is for a receiver that must survive a
    corrupted or hostile one (the ground station): an unknown record, a FRAME with no image,
    an image whose size is not `image_size` (w, h) (when given) or out of range, or a frame
    stamped before the previous one is counted in `ledger` (``video.bad_frame``,
    ``video.out_of_range``, ``video.stale_timestamp``) and skipped; after a bad record the
    decoder scans forward byte by byte for the next record marker. A frame is one input; so
    is each bad record.
    """

    def __init__(self, ledger: IngressLedger | None = None,
                 image_size: tuple[int, int] | None = None) -> None:
        self.ledger = ledger if ledger is not None else IngressLedger("video")
        self.image_size = image_size
        self._buf = bytearray()
        self._resyncing = False
        self._last_exposure: int | None = None
        self._need = 0  # bytes the FRAME at the buffer's start needs (its header parsed)

    def _bad(self, cause: str) -> None:
        if not self._resyncing:
            self.ledger.reject(cause)
        self._resyncing = True
        i = self._buf.find(b"SV", 1)  # every record marker starts "SV"
        del self._buf[:i if i > 0 else max(1, len(self._buf) - 1)]

    def _frame(self, buf: bytearray) -> VideoFrame | None | bool:
        """The FRAME at the start of `buf`, taken off it: the frame, None (a bad or refused
        one, counted), or False (incomplete: wait for more bytes)."""
        if len(buf) < _FRAME_HDR.size:
            return False
        _, seq, exp, arr, n = _FRAME_HDR.unpack_from(buf)
        heads_end = _FRAME_HDR.size + n * _IMAGE_HDR.size
        if len(buf) < heads_end:
            return False
        layout = _image_layout(bytes(buf[_FRAME_HDR.size:heads_end]), n) if n else None
        if layout is None or (self.image_size is not None and any(
                (shape[1], shape[0]) != tuple(self.image_size) for _, shape, _ in layout)):
            self._bad("bad_frame")
            return None
        end = heads_end + sum(size for _, _, size in layout)
        if len(buf) < end:
            self._need = end  # the header is good: wait for the whole body
            return False
        self._need = 0
        body = bytes(memoryview(buf)[heads_end:end])  # one copy (a bytearray slice is two)
        del buf[:end]
        self._resyncing = False
        if exp < 0 or arr < exp:
            self.ledger.reject("out_of_range")
            return None
        if self._last_exposure is not None and exp <= self._last_exposure:
            self.ledger.reject("stale_timestamp")
            return None
        self._last_exposure = exp
        self.ledger.accept()
        images, ids = _images(layout, body)
        return VideoFrame(seq, exp, arr, images, ids)

    def feed(self, data: bytes) -> list[Record]:
        """Append stream bytes; return the complete records (None = END) in order."""
        buf = self._buf
        buf += data
        out: list[Record] = []
        if len(buf) < self._need:  # the body of a FRAME still coming: nothing to parse
            return out
        while len(buf) >= 4:
            magic = bytes(buf[:4])
            if magic == FRAME:
                rec = self._frame(buf)
                if rec is False:
                    break
                if rec is not None:
                    out.append(rec)
            elif magic == DONE:
                if len(buf) < _DONE.size:
                    break
                _, seq, n_dg, next_us, lead_us = _DONE.unpack_from(buf)
                if n_dg > MAX_DONE_DATAGRAMS:
                    self._bad("bad_frame")
                    continue
                size = _DONE.size + 8 * n_dg
                if len(buf) < size:
                    break
                rec = _done(seq, n_dg, next_us, lead_us, bytes(buf[_DONE.size:size]))
                del buf[:size]
                self._resyncing = False
                self.ledger.accept()
                out.append(rec)
            elif magic == TICK:
                if len(buf) < _TICK.size:
                    break
                _, seq, t_us = _TICK.unpack_from(buf)
                del buf[:_TICK.size]
                self._resyncing = False
                if t_us < 0:
                    self.ledger.reject("out_of_range")
                    continue
                self.ledger.accept()
                out.append(Tick(seq, t_us))
            elif magic == END:
                if len(buf) < _END.size:
                    break
                del buf[:_END.size]
                self._resyncing = False
                self.ledger.accept()
                out.append(None)
            else:
                self._bad("bad_frame")
        return out


def read_record_resync(sock: socket.socket, decoder: VideoStreamDecoder,
                       pending: list) -> Record:
    """Like `read_record`, through `decoder` (bad records counted and skipped); `pending`
    holds records decoded but not yet returned (keep one list per stream)."""
    while not pending:
        chunk = sock.recv(RECV_CHUNK)
        if not chunk:
            raise VideoLinkError("video link closed by the peer")
        pending.extend(decoder.feed(chunk))
    return pending.pop(0)
