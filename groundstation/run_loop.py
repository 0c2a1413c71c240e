"""`groundstation run`: the ground-station process of a two-process session.

Connects to the vehicle's video stream (TCP), receives telemetry on its modem port (UDP) and
sends VISION_POSITION_ESTIMATE and its HEARTBEAT up the modem. In lockstep it answers each
frame with a DONE record on the video stream after sending that frame's datagrams, so the
vehicle (owner of simulated time) knows exactly what the station sent for it. At the end it
writes `groundstation.json` (vision figures and what it saw of the telemetry).
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from pathlib import Path

import numpy as np

from groundstation.config import VisionParams
from groundstation.frame_record import FrameRecorder
from groundstation.station import GroundStation
from protocol.plausibility import PlausibilityLimits
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from protocol.transports import open_transport
from protocol.video_link import (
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


def _write_status(path: Path, station: GroundStation, t0: float, gcs_in: int,
                  gcs_out: int, uplink: int) -> None:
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
                signing_key: bytes | None = None) -> dict:
    """Serve one session; returns (and writes) the station's report.

    `gcs` (e.g. "udpout:127.0.0.1:14550") is a MAVLink router port for QGroundControl or
    MAVProxy: every downlink datagram is forwarded there unchanged and everything a GCS sends
    goes up the modem (in lockstep, with the next frame's datagrams, so simulated time still
    decides when it arrives). `host_delay_ms` makes the station artificially slow (a sleep
    per frame) — for the speed-invariance test: in lockstep the flight must not change.
    `record_frames`: a directory to keep every pair received in, with the station's fixes
    (`groundstation.frame_record`; written on a thread, so answers are not delayed).
    `limits`, `signing_key`: see `GroundStation`; what the GCS sends is framed and checked
    first and only valid frames go up (`groundstation.ingress`). Without a key, a warning
    goes to the log and the status view.
    """
    clock = None if lockstep else (lambda: time.monotonic_ns() // 1000)
    station = GroundStation(calib, target or TargetGeometry(), params, clock, limits,
                            signing_key)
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
    uplink_datagrams = gcs_in = gcs_out = 0
    pending_gcs: list[bytes] = []
    t0 = time.perf_counter()
    next_status = 0.0
    waitables = [sock, rx] + ([gcs_t] if gcs_t is not None else [])
    try:
        while True:
            ready, _, _ = select.select(waitables, [], [], 0.5)
            if out is not None and time.perf_counter() >= next_status:
                next_status = time.perf_counter() + 0.5
                _write_status(out / "status.json", station, t0, gcs_in, gcs_out,
                              uplink_datagrams)
            if rx in ready:
                while (d := rx.read_datagram()) is not None:  # type: ignore[attr-defined]
                    station.on_downlink(d)
                    if gcs_t is not None:
                        gcs_t.write(d)
                        gcs_out += 1
            if gcs_t is not None and gcs_t in ready:
                while (d := gcs_t.read_datagram()) is not None:  # type: ignore[attr-defined]
                    gcs_in += 1
                    for f in station.ingress.gcs_frames(d):  # valid frames only, as sent
                        if lockstep:
                            pending_gcs.append(f)
                        else:
                            tx.write(f)
                            uplink_datagrams += 1
            if sock not in ready and not pending_video:
                continue
            rec = read_record_resync(sock, decoder, pending_video)
            if rec is None:
                break
            if not isinstance(rec, VideoFrame):  # a DONE from the vehicle: not ours to take
                station.ingress.video.reject("unsupported")
                continue
            if host_delay_ms > 0:
                time.sleep(host_delay_ms / 1000.0)
            datagrams = station.on_frame(rec.exposure_us, rec.left, rec.right) + pending_gcs
            pending_gcs = []
            for d in datagrams:
                tx.write(d)
            uplink_datagrams += len(datagrams)
            if lockstep:
                sock.sendall(encode_done(rec.seq, len(datagrams)))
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
        "wall_time_s": time.perf_counter() - t0,
        **station.ingress.report(),
    }
    if out is not None:
        with open(out / "groundstation.json", "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    print(f"groundstation: {v.frames} frames, {v.located} located", file=sys.stderr, flush=True)
    return report
