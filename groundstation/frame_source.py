"""Where the ground station's stereo frames come from: files, two webcams, or a simulator.

The paper's ground PC received both webcams' frames over USB (seed 000, section IV); the
ground station here accepts the same thing from three sources behind one small interface
(iterate to get `CameraFrame`s — a stereo pair is one of two images — `close()` when done),
the way python-can hides its backends:

* `FileFrameSource` — recorded pairs (left_*.png / right_*.png), for offline runs and tests;
* `CameraFrameSource` — two cameras through cv2.VideoCapture, for hardware in the loop;
* `CallableFrameSource` — any function producing frames, e.g. the simulator's stereo rig in
  an in-process session (the ground station never imports the simulator: the session hands
  it a callable).

Every frame carries its exposure time in integer µs of the session clock (ARCHITECTURE.md:
every sample carries the time it was taken).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

FRAME_PERIOD_US = 55_000  # "around 55 ms" between frames (seed 000, section IV)


class FrameSourceError(RuntimeError):
    """A frame source cannot deliver: files missing or unreadable, cameras not opened."""


@dataclass(frozen=True)
class CameraFrame:
    """One exposure of a rig: each camera's BGR uint8 image and its id (0..n−1 unless
    given), stamped with the exposure time. A stereo pair is cameras 0 (left) and 1 (right).
    """

    exposure_us: int
    images: tuple[np.ndarray, ...]
    camera_ids: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(self.images))
        if not self.camera_ids:
            object.__setattr__(self, "camera_ids", tuple(range(len(self.images))))
        if len(self.camera_ids) != len(self.images):
            raise ValueError("one camera id per image")

    @property
    def left(self) -> np.ndarray:
        return self.images[0]

    @property
    def right(self) -> np.ndarray:
        return self.images[1]


def stereo_frame(exposure_us: int, left: np.ndarray, right: np.ndarray) -> CameraFrame:
    """A stereo pair as a frame (cameras 0 and 1)."""
    return CameraFrame(exposure_us, (left, right))


def read_image(path: str | Path) -> np.ndarray:
    """A BGR uint8 image from a file; FrameSourceError if missing, unreadable or not an image.

    Grey images are expanded to three channels, 16-bit ones scaled to 8 bits.
    """
    p = Path(path)
    if not p.is_file():
        raise FrameSourceError(f"image file not found: {p}")
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise FrameSourceError(f"cannot decode image file (corrupt or not an image): {p}")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise FrameSourceError(f"unsupported pixel type {img.dtype} in {p}")
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.shape[2] != 3:
        raise FrameSourceError(f"unsupported channel count {img.shape[2]} in {p}")
    return img


class FileFrameSource:
    """Stereo pairs from image files, stamped start_us + k·period_us.

    Construct from two equal-length path lists, or with `from_directory(dir)`, which pairs
    left_<key>.png with right_<key>.png (any image extension; keys sorted, numerically when they
    are numbers) — or, in a `sitl run --record-frames` recording, NNNNNN_<exposure_us>_L.png
    with its _R.png (in recorded order).
    """

    def __init__(
        self,
        left_paths: Sequence[str | Path],
        right_paths: Sequence[str | Path],
        period_us: int = FRAME_PERIOD_US,
        start_us: int = 0,
    ) -> None:
        if len(left_paths) != len(right_paths):
            raise FrameSourceError(
                f"{len(left_paths)} left images but {len(right_paths)} right images"
            )
        self.left_paths = [Path(p) for p in left_paths]
        self.right_paths = [Path(p) for p in right_paths]
        self.period_us = int(period_us)
        self.start_us = int(start_us)

    @classmethod
    def from_directory(cls, directory: str | Path, period_us: int = FRAME_PERIOD_US,
                       start_us: int = 0) -> FileFrameSource:
        """Pair left_*.ext / right_*.ext files of a directory by their common suffix."""
        d = Path(directory)
        if not d.is_dir():
            raise FrameSourceError(f"not a directory: {d}")
        exts = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm"}
        pat = re.compile(r"^(left|right)_(.+)$")
        recorded = re.compile(r"^(\d+)_\d+_(L|R)$")  # groundstation/frame_record.py
        found: dict[str, dict[str, Path]] = {}
        for f in d.iterdir():
            if f.suffix.lower() not in exts:
                continue
            m = pat.match(f.stem)
            if m:
                found.setdefault(m.group(2), {})[m.group(1)] = f
            elif m := recorded.match(f.stem):
                side = "left" if m.group(2) == "L" else "right"
                found.setdefault(m.group(1), {})[side] = f
        unpaired = sorted(k for k, v in found.items() if len(v) != 2)
        if unpaired:
            raise FrameSourceError(f"{d}: no matching left/right image for key(s) {unpaired}")
        if not found:
            raise FrameSourceError(f"{d}: no left_*/right_* images (nor a recording's "
                                   "NNNNNN_<exposure>_L/_R pairs)")

        def sort_key(k: str) -> tuple[int, float, str]:
            try:
                return (0, float(k), k)
            except ValueError:
                return (1, 0.0, k)

        keys = sorted(found, key=sort_key)
        return cls([found[k]["left"] for k in keys], [found[k]["right"] for k in keys],
                   period_us=period_us, start_us=start_us)

    def __len__(self) -> int:
        return len(self.left_paths)

    def __iter__(self) -> Iterator[CameraFrame]:
        for k, (lp, rp) in enumerate(zip(self.left_paths, self.right_paths, strict=True)):
            left, right = read_image(lp), read_image(rp)
            if left.shape != right.shape:
                raise FrameSourceError(
                    f"image sizes differ: {lp} is {left.shape[1]}×{left.shape[0]}, "
                    f"{rp} is {right.shape[1]}×{right.shape[0]}"
                )
            yield stereo_frame(self.start_us + k * self.period_us, left, right)

    def close(self) -> None:
        """Nothing to release (files are read one pair at a time)."""


class CameraFrameSource:
    """Two cameras through cv2.VideoCapture, stamped by `clock_us` at the grab.

    Both cameras are grabbed first and decoded afterwards (grab/retrieve), so the two
    exposures are as close together as the drivers allow. `clock_us` is the session clock
    (e.g. WallClock().now_us); by default a monotonic µs counter. `indices` are what
    cv2.VideoCapture opens: device indices, device paths or video files; with `end_at_eof`
    (files) the iteration ends at the first pair that cannot be grabbed instead of raising.
    """

    def __init__(
        self,
        indices: tuple[int | str, int | str] = (0, 1),
        width: int = 320,
        height: int = 240,
        clock_us: Callable[[], int] | None = None,
        end_at_eof: bool = False,
    ) -> None:
        import time

        self._clock = clock_us if clock_us is not None else (lambda: time.monotonic_ns() // 1000)
        self.end_at_eof = end_at_eof
        self._caps: list[cv2.VideoCapture] = []
        for idx in indices:
            cap = _open_quietly(idx)
            if not cap.isOpened():
                self.close()
                raise FrameSourceError(
                    f"cannot open camera {idx!r} (is it connected, and not in use by another "
                    "program?)"
                )
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
            self._caps.append(cap)

    def __iter__(self) -> Iterator[CameraFrame]:
        while True:
            t_us = int(self._clock())
            if not all([cap.grab() for cap in self._caps]):  # both, even if one fails
                if self.end_at_eof:
                    return
                raise FrameSourceError("a camera stopped delivering frames")
            imgs = []
            for cap in self._caps:
                ok, img = cap.retrieve()
                if not ok or img is None:
                    raise FrameSourceError("a camera returned an empty frame")
                imgs.append(img)
            yield stereo_frame(t_us, imgs[0], imgs[1])

    def close(self) -> None:
        """Release the cameras."""
        for cap in self._caps:
            cap.release()
        self._caps = []


def _open_quietly(index: int | str) -> cv2.VideoCapture:
    """cv2.VideoCapture(index) without OpenCV's backend warnings on stderr (a failure is
    reported by CameraFrameSource itself, in one clear line)."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:
        return cv2.VideoCapture(index)
    level = log.getLogLevel()
    log.setLogLevel(min(level, log.LOG_LEVEL_ERROR))
    try:
        return cv2.VideoCapture(index)
    finally:
        log.setLogLevel(level)


FrameLike = CameraFrame | tuple[int, np.ndarray, np.ndarray]


class CallableFrameSource:
    """Frames from a function: fn(k) → CameraFrame, (exposure_us, left, right) or None (end).

    For in-process simulation: the session wraps the vehicle's stereo rig in a closure, so the
    ground station receives frames without knowing the simulator. `count` limits the frames.
    """

    def __init__(self, fn: Callable[[int], FrameLike | None], count: int | None = None) -> None:
        self._fn = fn
        self._count = count

    def __iter__(self) -> Iterator[CameraFrame]:
        k = 0
        while self._count is None or k < self._count:
            out = self._fn(k)
            if out is None:
                return
            if not isinstance(out, CameraFrame):
                t_us, left, right = out
                out = stereo_frame(int(t_us), left, right)
            yield out
            k += 1

    def close(self) -> None:
        """Nothing to release."""
