"""`groundstation run`: the ground-station process of a two-process session.

Connects to the vehicle's video stream (TCP), receives telemetry on its modem port (UDP) and
sends VISION_POSITION_ESTIMATE, its HEARTBEAT and what it admits from the GCS port up the
modem, each datagram when its modem sender (`groundstation.uplink_scheduler`) starts it.
In lockstep the vehicle owns simulated time: each FRAME (session time = its arrival + the
modelled processing time) and each TICK (the time the sender asked to be woken at) is
answered by a DONE record on the video stream, after that record's datagrams, with each
datagram's start time and the next wake-up — so the vehicle knows exactly what the station
sent and when. In realtime the sender runs on the ground PC's clock and the loop wakes for
its next release. At the end it writes `groundstation.json` (vision figures, what it saw of
the telemetry, the sender's per-class figures).
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from pathlib import Path

import numpy as np

from groundstation.config import UplinkParams, VisionParams
from groundstation.frame_record import FrameRecorder
from groundstation.station import GroundStation
from protocol.link import LinkConfig
from protocol.plausibility import PlausibilityLimits
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from protocol.transports import open_transport
from protocol.video_link import (
    Tick,
    VideoFrame,
    VideoStreamDecoder,
    encode_done,
    read_record_resync,
)

SIGNING_OFF_WARNING = ("MAVLink signing is OFF: the vehicle acts on uplink commands from "
                       "anyone who can reach its modem (start both sides with --signing-key)")


def connect_video(host: str, port: int, timeout_s: float = 30.0) -> socket.socket:
    """Connect to the vehicle's video stream, retrying while the vehicle starts."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            s = socket.create_connection((host, port), timeout=2.0)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(None)
            return s
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


class ModemLoad:
    """The modem's load for the live view: bytes/s each way over the last interval, as a
    share of the capacity (what the station's sender started; what telemetry arrived)."""

    def __init__(self, station: GroundStation) -> None:
        self.station = station
        self._last: tuple[float, int, int] | None = None
        self.figures: dict = {}

    def update(self, now_s: float, downlink_bytes: int) -> dict:
        up = self.station.uplink.report()
        cap = up["capacity_Bps"]
        sent = sum(c["sent_bytes"] for c in up["classes"].values())
        if self._last is not None and now_s > self._last[0] and cap:
            dt = now_s - self._last[0]
            self.figures = {
                "up": (sent - self._last[1]) / dt / cap,
                "down": (downlink_bytes - self._last[2]) / dt / cap,
            }
        self._last = (now_s, sent, downlink_bytes)
        self.figures["queued"] = {n: c["queued_at_end"] for n, c in up["classes"].items()}
        self.figures["dropped"] = sum(sum(c["dropped"].values())
                                      for c in up["classes"].values())
        return self.figures


def _write_status(path: Path, station: GroundStation, t0: float, gcs_in: int,
                  gcs_out: int, uplink: int, modem: dict) -> None:
    st = station.status
    v = station.vision
    snap = {
        "wall_s": time.perf_counter() - t0, "frames": v.frames, "located": v.located,
        "last_fix_m": st.last_fix, "attitude_rad": st.attitude, "position_m": st.position,
        "servo_pwm": list(st.servo_pwm), "armed": st.armed,
        "vehicle_heartbeats": st.vehicle_heartbeats,
        "downlink_messages": sum(st.downlink_messages.values()),
        "downlink_bad_frames": station.downlink.bad_frames,
        "downlink_lost": station.downlink.lost,
        "uplink_datagrams": uplink, "gcs_in": gcs_in, "gcs_out": gcs_out,
        "processing_ms": station.results[-1].cpu_ms if station.results else None,
        "signing": station.ingress.signing,
        "rejected": sum(station.ingress.report()["rejected"].values()),
        "modem": modem,
    }
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(snap))
    tmp.replace(path)


def _timesync_report(samples: list[tuple[int, int]]) -> dict:
    """Offset (vehicle MCU2 clock − ground PC clock) and round trip measured by TIMESYNC."""
    if not samples:
        return {"samples": 0}
    a = np.array(samples, dtype=float)
    return {"samples": len(samples), "offset_us_median": float(np.median(a[:, 0])),
            "offset_us_spread": float(a[:, 0].max() - a[:, 0].min()),
            "rtt_us_median": float(np.median(a[:, 1]))}


def run_station(calib: StereoCalibration, params: VisionParams, video: tuple[str, int],
                downlink: str, uplink: str, lockstep: bool, out: Path | None,
                target: TargetGeometry | None = None, gcs: str = "",
                host_delay_ms: float = 0.0, record_frames: Path | None = None,
                limits: PlausibilityLimits | None = None,
                signing_key: bytes | None = None, modem: LinkConfig | None = None,
                uplink_params: UplinkParams | None = None) -> dict:
    """Serve one session; returns (and writes) the station's report.

    `gcs` (e.g. "udpout:127.0.0.1:14550") is a MAVLink router port for QGroundControl or
    MAVProxy: every downlink datagram is forwarded there unchanged and what a GCS sends is
    admitted (`groundstation.ingress`) and goes up the modem through the station's sender
    (in lockstep, with the next frame's datagrams, so simulated time still decides when it
    arrives). `host_delay_ms` makes the station artificially slow (a sleep
    per frame) — for the speed-invariance test: in lockstep the flight must not change.
    `record_frames`: a directory to keep every pair received in, with the station's fixes
    (`groundstation.frame_record`; written on a thread, so answers are not delayed).
    `limits`, `signing_key`: see `GroundStation`; what the GCS sends is framed and checked
    first and only valid frames go up (`groundstation.ingress`). Without a key, a warning
    goes to the log and the status view. `modem`, `uplink_params`: the modem's wire and the
    sender's limits (`[modem]`, `[uplink]`).
    """
    ground_clock = lambda: time.monotonic_ns() // 1000  # noqa: E731
    clock = None if lockstep else ground_clock
    station = GroundStation(calib, target or TargetGeometry(), params, clock, limits,
                            signing_key, modem, uplink_params)
    processing_us = int(round(params.processing_ms * 1000))
    if signing_key is None:
        print(f"groundstation: WARNING: {SIGNING_OFF_WARNING}", file=sys.stderr, flush=True)
    decoder = VideoStreamDecoder(station.ingress.video, calib.image_size)
    pending_video: list = []
    if record_frames is not None:
        station.recorder = FrameRecorder(record_frames, station.vision.inlier_threshold_px,
                                         calib.image_size)
    rx = open_transport(downlink)
    tx = open_transport(uplink)
    gcs_t = open_transport(gcs) if gcs else None
    sock = connect_video(*video)
    uplink_datagrams = gcs_in = gcs_out = downlink_bytes = 0
    pending_gcs: list[bytes] = []  # lockstep: raw GCS datagrams, judged at the next frame
    # Realtime: the session time of the last frame's arrival and the ground clock then (the
    # station's estimate of session time, for the checks of time stamps at the GCS port).
    last_frame: tuple[int, int] | None = None
    load = ModemLoad(station)
    t0 = time.perf_counter()
    next_status = 0.0
    waitables = [sock, rx] + ([gcs_t] if gcs_t is not None else [])

    def send_released() -> list[int]:
        """Write what the sender started; return their start times."""
        nonlocal uplink_datagrams
        starts = []
        for t, d in station.uplink.take():
            tx.write(d)
            starts.append(t)
        uplink_datagrams += len(starts)
        return starts

    def session_now() -> int | None:
        if last_frame is None:
            return None
        return last_frame[0] + (ground_clock() - last_frame[1])

    try:
        while True:
            timeout = 0.5
            if not lockstep:
                station.uplink.advance(ground_clock())
                send_released()
                nxt = station.uplink.next_release_us()
                if nxt is not None:
                    timeout = min(timeout, max(0.0, (nxt - ground_clock()) / 1e6))
            ready, _, _ = select.select(waitables, [], [], timeout)
            if out is not None and time.perf_counter() >= next_status:
                next_status = time.perf_counter() + 0.5
                _write_status(out / "status.json", station, t0, gcs_in, gcs_out,
                              uplink_datagrams, load.update(time.perf_counter(),
                                                            downlink_bytes))
            if rx in ready:
                while (d := rx.read_datagram()) is not None:  # type: ignore[attr-defined]
                    downlink_bytes += len(d)
                    station.on_downlink(d)
                    if gcs_t is not None:
                        gcs_t.write(d)
                        gcs_out += 1
            if gcs_t is not None and gcs_t in ready:
                while (d := gcs_t.read_datagram()) is not None:  # type: ignore[attr-defined]
                    gcs_in += 1
                    if lockstep:
                        pending_gcs.append(d)
                    else:  # admitted frames go to the sender at once
                        station.gcs_input(ground_clock(), d, session_now())
            if sock not in ready and not pending_video:
                continue
            rec = read_record_resync(sock, decoder, pending_video)
            if rec is None:
                break
            if isinstance(rec, Tick) and lockstep:  # the vehicle: "it is t_us now"
                station.uplink.advance(rec.t_us)
                sock.sendall(encode_done(rec.seq, send_released(),
                                         station.uplink.next_release_us()))
                continue
            if not isinstance(rec, VideoFrame):  # a DONE from the vehicle: not ours to take
                station.ingress.video.reject("unsupported")
                continue
            if not lockstep:
                last_frame = (rec.arrival_us, ground_clock())
            if host_delay_ms > 0:
                time.sleep(host_delay_ms / 1000.0)
            own = station.on_frame(rec.exposure_us, rec.left, rec.right)
            if lockstep:
                send_at = rec.arrival_us + processing_us  # simulated time, as in-process
                station.queue_own(send_at, own)
                for d in pending_gcs:
                    station.gcs_input(send_at, d, send_at)
                pending_gcs = []
                sock.sendall(encode_done(rec.seq, send_released(),
                                         station.uplink.next_release_us()))
            else:
                station.queue_own(ground_clock(), own)
                send_released()
    finally:
        sock.close()
        rx.close()
        tx.close()
        if gcs_t is not None:
            gcs_t.close()
        if station.recorder is not None:
            station.recorder.close()
    cpu = station.cpu_ms.figures() if station.cpu_ms.count else {"p50": 0.0, "p99": 0.0}
    v = station.vision
    report = {
        "frames": v.frames,
        "located": v.located,
        "not_found": dict(v.not_found),
        "processing_ms": {"median": cpu["p50"], "p99": cpu["p99"]},
        "uplink_datagrams": uplink_datagrams,
        "downlink_messages": dict(station.status.downlink_messages),
        "vehicle_heartbeats": station.status.vehicle_heartbeats,
        "timesync": _timesync_report(station.timesync),
        "gcs_in": gcs_in,
        "gcs_out": gcs_out,
        "uplink": station.uplink.report(),
        "wall_time_s": time.perf_counter() - t0,
        **station.ingress.report(),
    }
    if out is not None:
        with open(out / "groundstation.json", "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    print(f"groundstation: {v.frames} frames, {v.located} located", file=sys.stderr, flush=True)
    return report
