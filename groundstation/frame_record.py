"""Frame recordings: the frames the ground station received, as it received them.

`sitl run --record-frames` writes, on the ground station's side of the video link (so what is
kept is what vision saw, and the vehicle's timing is untouched), a directory `DIR/frames/`:

    frames/index.csv              one row per pair, in arrival order: index, exposure_us
                                  (integer session µs), located (0/1), what the station
                                  sent x_m, y_m, z_m, yaw_rad (float64 as `repr`, empty if
                                  not located: with `vision.pose = "centroid"` the target
                                  centre in the body frame, else the aircraft's position in
                                  the scenario frame, paper axes), reason, and the attitude
                                  prior prior_psi_rad, prior_theta_rad, prior_phi_rad the
                                  pose fit used (empty unless `vision.pose = "attitude_prior"`)
    frames/000123_<exposure_us>_L.png, …_R.png
                                  a stereo pair (camera ids 0, 1); any other frame is one
                                  file per camera, …_c<id>.png (one camera looking down:
                                  …_c0.png). Lossless 8-bit PNG (OpenCV; SUB filter, zlib
                                  Huffman-only: the cameras' per-pixel sensor noise leaves
                                  nothing for LZ matching, so this is within 5 % of the
                                  smallest deflate and 2–4× faster)
    frames/meta.json              format version, the inlier threshold and `pose` method the
                                  station used, the image size, the camera ids of a frame,
                                  counts and bytes written

Size: a 320×240 pair with the default 2-grey-level sensor noise is ≈ 0.22 MB (the noise's
entropy alone is ≈ 0.18 MB per pair); 30 s at 18 FPS (546 pairs) ≈ 120 MB, against 250 MB raw.
PNG encoding (≈ 4 ms per image, SUB filter + Huffman) runs, in the two-process station, on a
writer thread — OpenCV releases the GIL, and the station mostly waits on its sockets — behind a
bounded queue, so the station's answers do not wait for the disk unless it falls more than
`QUEUE_PAIRS` pairs behind (counted in meta.json `writer_stalls`). The in-process session
writes synchronously (`threaded=False`): there simulated time does not care, and a writer
thread contending for the GIL with the CPU-bound simulation would be slower, not faster.
Reading: `load_recording`.
"""

from __future__ import annotations

import csv
import json
import math
import queue
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

FORMAT = "octo-sitl frames v1"
INDEX = "index.csv"
META = "meta.json"
INDEX_COLUMNS = ["index", "exposure_us", "located", "x_m", "y_m", "z_m", "yaw_rad", "reason",
                 "prior_psi_rad", "prior_theta_rad", "prior_phi_rad"]
QUEUE_PAIRS = 64  # ≈ 30 MB of frames, 3.5 s at 18 FPS
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB,
               cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY]


class RecordingError(ValueError):
    """A frame recording cannot be written or read (the message says which file and why)."""


STEREO_TAGS = ("L", "R")


def camera_tags(camera_ids: tuple[int, ...]) -> tuple[str, ...]:
    """The file-name tag of each camera of a frame: L, R for a stereo pair (ids 0, 1), else
    c<id>."""
    if tuple(camera_ids) == (0, 1):
        return STEREO_TAGS
    return tuple(f"c{i}" for i in camera_ids)


def frame_names(index: int, exposure_us: int, camera_ids: tuple[int, ...] = (0, 1)
                ) -> tuple[str, ...]:
    """File names of frame `index`, one per camera (a stereo pair: left, right)."""
    stem = f"{index:06d}_{exposure_us}"
    return tuple(f"{stem}_{tag}.png" for tag in camera_tags(camera_ids))


@dataclass(frozen=True)
class RecordedFrame:
    """One row of index.csv: a pair and what the station made of it."""

    index: int
    exposure_us: int
    position_m: tuple[float, float, float] | None  # None: not located
    yaw_rad: float | None
    reason: str
    attitude_prior: tuple[float, float, float] | None  # (ψ, θ, φ) rad the fit used

    def paths(self, frames_dir: Path, camera_ids: tuple[int, ...] = (0, 1)
              ) -> tuple[Path, ...]:
        return tuple(frames_dir / n for n in frame_names(self.index, self.exposure_us,
                                                        camera_ids))


def _num(v: float | None) -> str:
    return "" if v is None else repr(float(v))


class FrameRecorder:
    """Writes frames (a stereo pair, or each camera's image) and the station's estimates to a
    frames directory.

    Threaded (default), `record` copies the images and returns at once and a writer thread
    encodes them; `close` waits for the queue to drain and writes meta.json. An error while
    writing (disk full, say) is raised as RecordingError by the next `record` or by `close`.
    With `threaded=False` `record` writes before it returns.
    """

    def __init__(self, frames_dir: str | Path, inlier_threshold_px: float,
                 image_size: tuple[int, int] | None = None, threaded: bool = True) -> None:
        self.dir = Path(frames_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in [*self.dir.glob("*_L.png"), *self.dir.glob("*_R.png"),
                      *self.dir.glob("*_c[0-9]*.png")]:
            stale.unlink()
        self.meta: dict = {"format": FORMAT, "inlier_threshold_px": float(inlier_threshold_px),
                           "image_size": list(image_size) if image_size else None,
                           "camera_ids": None,
                           "pairs": 0, "located": 0, "bytes": 0, "writer_stalls": 0,
                           "complete": False}
        self._write_meta()
        self._index = open(self.dir / INDEX, "w", encoding="ascii", newline="")
        self._csv = csv.writer(self._index)
        self._csv.writerow(INDEX_COLUMNS)
        self._q: queue.Queue = queue.Queue(maxsize=QUEUE_PAIRS)
        self._error: BaseException | None = None
        self._n = 0
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._work, name="frame-recorder",
                                            daemon=True)
            self._thread.start()

    def record(self, exposure_us: int, images: tuple[np.ndarray, ...],
               camera_ids: tuple[int, ...], position_m: tuple[float, float, float] | None,
               yaw_rad: float | None, reason: str,
               attitude_prior: tuple[float, float, float] | None = None) -> None:
        """Queue one frame (and the station's result for it) for writing."""
        self._raise_pending()
        item = (self._n, int(exposure_us), tuple(np.array(im, np.uint8, copy=True)
                                                  for im in images),
                tuple(int(i) for i in camera_ids), position_m, yaw_rad, reason,
                attitude_prior)
        self._n += 1
        if self._thread is None:
            try:
                self._write(*item)
            except Exception as exc:  # noqa: BLE001 — reported like a writer-thread error
                self._error = exc
            self._raise_pending()
            return
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.meta["writer_stalls"] += 1
            self._q.put(item)

    def _work(self) -> None:
        while (item := self._q.get()) is not None:
            if self._error is not None:
                continue  # drain; the error is reported by record()/close()
            try:
                self._write(*item)
            except BaseException as exc:  # noqa: BLE001 — handed to the caller's thread
                self._error = exc

    def _write(self, n: int, exposure_us: int, images: tuple[np.ndarray, ...],
               camera_ids: tuple[int, ...], position_m: tuple[float, float, float] | None,
               yaw_rad: float | None, reason: str,
               prior: tuple[float, float, float] | None) -> None:
        if self.meta["camera_ids"] is None:
            self.meta["camera_ids"] = list(camera_ids)
        elif tuple(self.meta["camera_ids"]) != camera_ids:
            raise RecordingError(f"frame {n}: cameras {camera_ids}, but the recording holds "
                                 f"{tuple(self.meta['camera_ids'])}")
        for name, img in zip(frame_names(n, exposure_us, camera_ids), images, strict=True):
            ok, buf = cv2.imencode(".png", img, _PNG_PARAMS)
            if not ok:
                raise RecordingError(f"cannot encode {name} as PNG")
            (self.dir / name).write_bytes(buf.tobytes())
            self.meta["bytes"] += len(buf)
        if self.meta["image_size"] is None:
            self.meta["image_size"] = [int(images[0].shape[1]), int(images[0].shape[0])]
        p = position_m if position_m is not None else (None, None, None)
        q = prior if prior is not None else (None, None, None)
        self._csv.writerow([n, exposure_us, int(position_m is not None), *map(_num, p),
                            _num(yaw_rad), reason, *map(_num, q)])
        self.meta["pairs"] += 1
        self.meta["located"] += int(position_m is not None)
        if n % 18 == 0:
            self._index.flush()

    def _raise_pending(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise RecordingError(f"frame recording in {self.dir} failed: {exc}") from exc

    def _write_meta(self) -> None:
        (self.dir / META).write_text(json.dumps(self.meta, indent=2) + "\n", encoding="utf-8")

    def close(self) -> None:
        """Write what is queued, close index.csv, finish meta.json (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        if not self._index.closed:
            self._index.close()
            self.meta["complete"] = self._error is None
            self._write_meta()
        self._raise_pending()


@dataclass(frozen=True)
class Recording:
    """A frames directory read back: its meta.json and index rows (images are read lazily)."""

    dir: Path
    meta: dict
    frames: list[RecordedFrame]

    @property
    def camera_ids(self) -> tuple[int, ...]:
        """The cameras of every frame (recordings before camera ids: the stereo pair)."""
        ids = self.meta.get("camera_ids")
        return (0, 1) if ids is None else tuple(int(i) for i in ids)

    def read_frame(self, frame: RecordedFrame) -> tuple[np.ndarray, ...]:
        """Each camera's image as the station received it; RecordingError if unreadable."""
        out = []
        for p in frame.paths(self.dir, self.camera_ids):
            if not p.is_file():
                raise RecordingError(f"frame image missing: {p}")
            data = np.fromfile(str(p), dtype=np.uint8)
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
            if img is None or img.dtype != np.uint8 or img.ndim not in (2, 3):
                raise RecordingError(f"cannot decode frame image (corrupt or not a PNG): {p}")
            out.append(img)
        return tuple(out)

    def read_pair(self, frame: RecordedFrame) -> tuple[np.ndarray, np.ndarray]:
        """A stereo pair as the station received it (BGR uint8); RecordingError if
        unreadable or not a pair."""
        images = self.read_frame(frame)
        if len(images) != 2:
            raise RecordingError(f"frame {frame.index}: {len(images)} image(s), not a pair")
        if images[0].shape != images[1].shape:
            raise RecordingError(f"pair {frame.index}: left and right images differ in size")
        return images[0], images[1]


def _opt(row: dict, key: str, where: str) -> float | None:
    text = row.get(key, "")
    if text in ("", None):
        return None
    try:
        v = float(text)
    except ValueError:
        raise RecordingError(f"{where}: column {key} is not a number: {text!r}") from None
    if not math.isfinite(v):
        raise RecordingError(f"{where}: column {key} is not finite: {text!r}")
    return v


def load_recording(frames_dir: str | Path) -> Recording:
    """Read frames/index.csv and meta.json; RecordingError (naming the file) if unusable."""
    d = Path(frames_dir)
    index = d / INDEX
    if not index.is_file():
        raise RecordingError(f"no frame recording in {d} ({INDEX} missing; record one with "
                             "`sitl run --record-frames`)")
    try:
        meta = json.loads((d / META).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RecordingError(f"{d / META} missing") from None
    except (OSError, ValueError) as exc:
        raise RecordingError(f"{d / META} unreadable: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise RecordingError(f"{d / META}: not a '{FORMAT}' recording")
    frames: list[RecordedFrame] = []
    try:
        with open(index, encoding="ascii", newline="") as f:
            reader = csv.DictReader(f)
            missing = set(INDEX_COLUMNS) - set(reader.fieldnames or [])
            if missing:
                raise RecordingError(f"{index}: columns missing: {', '.join(sorted(missing))}")
            for line, row in enumerate(reader, start=2):
                where = f"{index} line {line}"
                try:
                    n, exp = int(row["index"]), int(row["exposure_us"])
                except (TypeError, ValueError):
                    raise RecordingError(f"{where}: index/exposure_us not integers") from None
                xyz = [_opt(row, k, where) for k in ("x_m", "y_m", "z_m")]
                prior = [_opt(row, k, where) for k in INDEX_COLUMNS[8:]]
                frames.append(RecordedFrame(
                    n, exp,
                    None if row["located"] != "1" or None in xyz else
                    (xyz[0], xyz[1], xyz[2]),  # type: ignore[arg-type]
                    _opt(row, "yaw_rad", where), row["reason"] or "",
                    None if None in prior else (prior[0], prior[1], prior[2])))  # type: ignore[arg-type]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise RecordingError(f"{index} unreadable: {exc}") from None
    if not frames:
        raise RecordingError(f"{index} lists no frames")
    return Recording(d, meta, frames)
