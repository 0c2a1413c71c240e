"""Where `groundstation run` takes its frames from: the simulator, cameras, or files.

Three feeds behind one small interface — `fileno()` to wait on, `poll()` for what has
arrived (a list of `FeedFrame`s; `None` in it marks the end of the input) and `close()`:

* `SimVideoFeed` — the vehicle simulator's TCP video stream (`--video HOST:PORT`): frames
  stamped with their exposure time on the *vehicle's* session clock; in lockstep the station
  answers each one — and each TICK — with DONE (`done`);
* `LocalFrameFeed` over `CameraFrameSource` (`--cameras 0,1`, device paths, or two video
  files — anything `cv2.VideoCapture` opens) or `FileFrameSource` (`--pairs DIR`: left_*/
  right_* images or a `--record-frames` recording): the paper's rig, two webcams on the
  ground PC. A reader thread grabs each pair and stamps it on the *ground PC's* clock at the
  grab; files are paced at `period_us` (cameras pace themselves). A slow consumer loses the
  oldest pair, as a camera driver's ring buffer does: vision always works on a recent pair.
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.frame_source import (
    FRAME_PERIOD_US,
    CameraFrame,
    CameraFrameSource,
    FileFrameSource,
    FrameSourceError,
)
from protocol.video_link import (
    Tick,
    VideoFrame,
    VideoLinkError,
    VideoStreamDecoder,
    encode_done,
    read_record_resync,
    tune_stream,
)

QUEUE_PAIRS = 2  # pairs a LocalFrameFeed holds before it drops the oldest


@dataclass(frozen=True)
class FeedFrame:
    """A frame for vision — every camera's image with its id — and its exposure stamp, on
    the vehicle's clock (`vehicle_clock`) or the ground PC's; `seq` for a lockstep answer."""

    exposure_us: int
    images: tuple[np.ndarray, ...]
    camera_ids: tuple[int, ...]
    vehicle_clock: bool
    seq: int = 0
    arrival_us: int = 0  # the simulator's modelled arrival at the ground PC (vehicle clock)

    @property
    def left(self) -> np.ndarray:
        return self.images[0]

    @property
    def right(self) -> np.ndarray:
        return self.images[1]


class SimVideoFeed:
    """The simulator's video stream (TCP), records decoded with resynchronisation."""

    vehicle_clock = True

    def __init__(self, sock: socket.socket, decoder: VideoStreamDecoder,
                 on_foreign: Callable[[], None]) -> None:
        self.sock = sock
        self.decoder = decoder
        self._pending: list = []
        self._on_foreign = on_foreign  # a record that is not a frame (e.g. a DONE)
        self.error: str | None = None  # why the stream ended without END, if it did

    @classmethod
    def connect(cls, host: str, port: int, decoder: VideoStreamDecoder,
                on_foreign: Callable[[], None], timeout_s: float = 30.0,
                stopped: Callable[[], bool] = lambda: False) -> SimVideoFeed | None:
        """Connect, retrying while the vehicle starts; None if `stopped()` first."""
        deadline = time.monotonic() + timeout_s
        while not stopped():
            try:
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                tune_stream(s)  # before connect: the receive window is set up by it
                s.settimeout(2.0)
                try:
                    s.connect((host, port))
                except OSError:
                    s.close()
                    raise
                s.settimeout(None)
                return cls(s, decoder, on_foreign)
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        return None

    def fileno(self) -> int:
        return self.sock.fileno()

    def ready(self) -> bool:
        """Records decoded but not yet returned (no need to wait on the socket)."""
        return bool(self._pending)

    def poll(self) -> list[FeedFrame | Tick | None]:
        """The next record (call when the socket is readable): a frame, a lockstep TICK (the
        vehicle: "it is t_us now", for the station's modem sender), or None at END."""
        try:
            rec = read_record_resync(self.sock, self.decoder, self._pending)
        except (VideoLinkError, OSError) as e:  # the vehicle went away without its END
            self.error = f"video link lost before the vehicle's END ({e})"
            return [None]
        if rec is None:
            return [None]
        if isinstance(rec, Tick):
            return [rec]
        if not isinstance(rec, VideoFrame):
            self._on_foreign()
            return []
        return [FeedFrame(rec.exposure_us, rec.images, rec.camera_ids, True, rec.seq,
                          rec.arrival_us)]

    def done(self, seq: int, starts_us: list[int], next_us: int | None,
             lead_us: int | None = None) -> None:
        """Lockstep: tell the vehicle when each datagram record `seq` caused starts on the
        modem, and when the sender wants the time again; `lead_us`: the station's promise
        that what it starts for a frame starts no earlier than its arrival + lead_us (or
        than the last `next_us`) — the vehicle flies on that long (protocol.video_link)."""
        self.sock.sendall(encode_done(seq, starts_us, next_us, lead_us))

    def close(self) -> None:
        self.sock.close()


class LocalFrameFeed:
    """Pairs from a source on this computer, on a reader thread (see the module doc)."""

    vehicle_clock = False

    def __init__(self, source: Iterable[CameraFrame], clock_us: Callable[[], int],
                 period_us: int | None = None, name: str = "frames") -> None:
        """`period_us`: pace the source at this period (files); None: as fast as it comes
        (cameras block in grab until their next frame)."""
        self.source = source
        self.clock_us = clock_us
        self.period_us = period_us
        self.name = name
        self.dropped = 0
        self.delivered = 0
        self.error: str | None = None  # why the source ended early, if it did
        self._q: queue.Queue = queue.Queue()
        self._count = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._r, self._w = socket.socketpair()
        self._r.setblocking(False)
        self._thread = threading.Thread(target=self._read, name=f"feed-{name}", daemon=True)
        self._thread.start()

    def _put(self, item: FeedFrame | None) -> None:
        with self._lock:
            if item is not None and self._count >= QUEUE_PAIRS:
                try:
                    self._q.get_nowait()
                    self._count -= 1
                    self.dropped += 1
                except queue.Empty:
                    pass
            self._q.put(item)
            self._count += item is not None
        try:
            self._w.send(b"\0")
        except OSError:
            pass

    def _read(self) -> None:
        next_us = None
        try:
            for f in self.source:
                if self._stop.is_set():
                    break
                if self.period_us is not None:
                    now = self.clock_us()
                    next_us = now if next_us is None else next_us + self.period_us
                    if next_us > now:
                        if self._stop.wait((next_us - now) / 1e6):
                            break
                    else:
                        next_us = now  # late: do not try to catch up
                t = int(self.clock_us()) if self.period_us is not None else int(f.exposure_us)
                self._put(FeedFrame(t, f.images, f.camera_ids, False))
        except FrameSourceError as exc:
            self.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - reported by the station, never a traceback
            self.error = f"{type(exc).__name__}: {exc}"
        self._put(None)

    def fileno(self) -> int:
        return self._r.fileno()

    def ready(self) -> bool:
        return not self._q.empty()

    def poll(self) -> list[FeedFrame | None]:
        try:
            while self._r.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass
        out: list[FeedFrame | None] = []
        with self._lock:
            while True:
                try:
                    item = self._q.get_nowait()
                except queue.Empty:
                    break
                self._count -= item is not None
                out.append(item)
        self.delivered += sum(1 for f in out if f is not None)
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        close = getattr(self.source, "close", None)
        if close is not None:
            close()
        self._r.close()
        self._w.close()


def camera_specs(text: str) -> tuple[tuple[int | str, int | str], bool]:
    """`--cameras` → (left, right) for cv2.VideoCapture, and whether they are files.

    "0,1" → device indices; "/dev/video0,/dev/video2" → devices; two paths to video files
    → files (paced by the station, ended at their last frame). ValueError with the reason.
    """
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"--cameras needs two cameras LEFT,RIGHT (indices, device paths or "
                         f"video files), not {text!r}")
    specs: list[int | str] = []
    files = []
    for p in parts:
        if p.isdigit():
            specs.append(int(p))
            files.append(False)
        elif p.startswith("/dev/"):
            specs.append(p)
            files.append(False)
        else:
            if not Path(p).is_file():
                raise ValueError(f"--cameras: {p!r} is neither a camera index, a device path "
                                 "nor an existing video file")
            specs.append(p)
            files.append(True)
    if files[0] != files[1]:
        raise ValueError("--cameras: give two cameras or two video files, not one of each")
    return (specs[0], specs[1]), files[0]


def open_local_feed(cameras: str | None, pairs: str | None, image_size: tuple[int, int],
                    clock_us: Callable[[], int], fps: float | None) -> LocalFrameFeed:
    """The feed for `--cameras` or `--pairs` (FrameSourceError/ValueError with the reason)."""
    period = int(round(1e6 / fps)) if fps else FRAME_PERIOD_US
    w, h = image_size
    if cameras is not None:
        (left, right), files = camera_specs(cameras)
        src = CameraFrameSource((left, right), width=w, height=h, clock_us=clock_us,
                                end_at_eof=files)
        return LocalFrameFeed(_checked(src, image_size), clock_us,
                              period if files else None, name="cameras")
    assert pairs is not None
    src = FileFrameSource.from_directory(pairs, period_us=period)
    return LocalFrameFeed(_checked(src, image_size), clock_us, period, name="pairs")


def _checked(source: Iterable[CameraFrame], image_size: tuple[int, int]
             ) -> Iterable[CameraFrame]:
    """The frames, refused (FrameSourceError) if they are not the calibration's size."""
    w, h = image_size
    for f in source:
        if f.left.shape[1] != w or f.left.shape[0] != h or f.right.shape != f.left.shape:
            raise FrameSourceError(f"frames are {f.left.shape[1]}×{f.left.shape[0]} (right "
                                   f"{f.right.shape[1]}×{f.right.shape[0]}) but the "
                                   f"calibration is for {w}×{h}")
        yield f
