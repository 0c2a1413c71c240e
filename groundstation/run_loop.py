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
from groundstation.station import GroundStation
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from protocol.transports import open_transport
from protocol.video_link import VideoFrame, VideoLinkError, encode_done, read_record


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


def run_station(calib: StereoCalibration, params: VisionParams, video: tuple[str, int],
                downlink: str, uplink: str, lockstep: bool, out: Path | None,
                target: TargetGeometry | None = None) -> dict:
    """Serve one session; returns (and writes) the station's report."""
    station = GroundStation(calib, target or TargetGeometry(), params)
    rx = open_transport(downlink)
    tx = open_transport(uplink)
    sock = connect_video(*video)
    uplink_datagrams = 0
    t0 = time.perf_counter()
    try:
        while True:
            ready, _, _ = select.select([sock, rx], [], [], 1.0)
            if rx in ready:
                while (d := rx.read_datagram()) is not None:  # type: ignore[attr-defined]
                    station.on_downlink(d)
            if sock not in ready:
                continue
            rec = read_record(sock)
            if rec is None:
                break
            if not isinstance(rec, VideoFrame):
                raise VideoLinkError(f"unexpected record {rec!r} from the vehicle")
            datagrams = station.on_frame(rec.exposure_us, rec.left, rec.right)
            for d in datagrams:
                tx.write(d)
            uplink_datagrams += len(datagrams)
            if lockstep:
                sock.sendall(encode_done(rec.seq, len(datagrams)))
    finally:
        sock.close()
        rx.close()
        tx.close()
    cpu = np.array([r.cpu_ms for r in station.results]) if station.results else np.array([0.0])
    v = station.vision
    report = {
        "frames": v.frames,
        "located": v.located,
        "not_found": dict(v.not_found),
        "processing_ms": {"median": float(np.median(cpu)), "p99": float(np.percentile(cpu, 99))},
        "uplink_datagrams": uplink_datagrams,
        "downlink_messages": dict(station.status.downlink_messages),
        "vehicle_heartbeats": station.status.vehicle_heartbeats,
        "wall_time_s": time.perf_counter() - t0,
    }
    if out is not None:
        with open(out / "groundstation.json", "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    print(f"groundstation: {v.frames} frames, {v.located} located", file=sys.stderr, flush=True)
    return report
