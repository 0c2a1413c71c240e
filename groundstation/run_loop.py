"""`groundstation run`: the ground PC as a process — frames in, fixes up the modem, a GCS port.

Frames come from the simulator's video stream, from two cameras (or video files) on this
PC, or from a directory of recorded pairs (`groundstation.frame_feed`); the modem is any
connection string — UDP as `sitl` wires it, or a serial radio (`/dev/ttyUSB0,57600`), whose
byte stream is cut into whole frames (`protocol.frame_port`). Each pair goes through vision;
its fix (stamped with the exposure, on the vehicle's clock), the station's HEARTBEAT and what
it admits from the GCS port go up the modem, each frame when the station's modem sender
(`groundstation.uplink_scheduler`) starts it; telemetry coming down feeds the status and is
forwarded to the GCS port. In lockstep the vehicle owns simulated time: each FRAME (session
time = its arrival + the modelled processing time) and each TICK (the time the sender asked
to be woken at) is answered by a DONE record on the video stream, after that record's
datagrams, with each datagram's start time, the next wake-up and the modelled processing time
(the lead: the vehicle flies on that long after a frame before it needs the DONE) — so the
vehicle knows exactly what the station sent and when. In realtime the sender runs on the
ground PC's clock and the loop wakes for its next release. At the end it writes
`groundstation.json` (vision figures, what it saw of the telemetry, the sender's per-class
figures, how it ended).

SIGINT/SIGTERM (`protocol.shutdown`) end the loop: the report is written with ``"ended":
"interrupted"`` and the process exits 130/143; started by `sitl`, it also stops when `sitl`
dies.
"""

from __future__ import annotations

import json
import select
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.config import UplinkParams, VisionParams
from groundstation.frame_feed import LocalFrameFeed, SimVideoFeed
from groundstation.frame_record import FrameRecorder
from groundstation.station import GroundStation
from protocol.frame_port import POLL_S, FramePort
from protocol.link import LinkConfig
from protocol.plausibility import PlausibilityLimits
from protocol.shutdown import StopRequest
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from protocol.transports import open_transport
from protocol.video_link import Tick, VideoStreamDecoder

SIGNING_OFF_WARNING = ("MAVLink signing is OFF: the vehicle acts on uplink commands from "
                       "anyone who can reach its modem (start both sides with --signing-key)")
STATUS_PERIOD_S = 0.5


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


def status_snapshot(station: GroundStation, gcs_in: int, gcs_out: int,
                    uplink: int, modem: dict | None = None) -> dict:
    """What status.json holds (and the live view shows); `modem`: `ModemLoad`'s figures."""
    st = station.status
    v = station.vision
    return {
        "session_s": None if st.session_us is None else st.session_us / 1e6,
        "frames": v.frames, "located": v.located, "fps": st.fps(),
        "last_fix_m": st.last_fix, "attitude_rad": st.attitude, "position_m": st.position,
        "servo_pwm": list(st.servo_pwm), "armed": st.armed, "flight_mode": st.flight_mode,
        "state": st.state, "landed_state": st.landed_state,
        "sensors_unhealthy": list(st.sensors_unhealthy),
        "vehicle_heartbeats": st.vehicle_heartbeats,
        "downlink_messages": sum(st.downlink_messages.values()),
        "downlink_bad_frames": station.downlink.bad_frames,
        "downlink_lost": station.downlink.lost,
        "uplink_datagrams": uplink, "gcs_in": gcs_in, "gcs_out": gcs_out,
        "fixes_unsynced": station.fixes_unsynced,
        "processing_ms": station.results[-1].cpu_ms if station.results else None,
        "signing": station.ingress.signing,
        "rejected": sum(station.ingress.report()["rejected"].values()),
        "modem": modem or {},
    }


def _write_status(path: Path, snap: dict) -> None:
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


def host_clock_us() -> int:
    """The ground PC's clock: host monotonic µs."""
    return time.monotonic_ns() // 1000


def run_station(calib: StereoCalibration | None, params: VisionParams,
                video: tuple[str, int] | None, modem: FramePort, lockstep: bool,
                out: Path | None, target: TargetGeometry | None = None, gcs: str = "",
                host_delay_ms: float = 0.0, record_frames: Path | None = None,
                limits: PlausibilityLimits | None = None,
                signing_key: bytes | None = None, local_feed: Any = None,
                stop: StopRequest | None = None, duration_s: float | None = None,
                live: Any = None, modem_config: LinkConfig | None = None,
                uplink_params: UplinkParams | None = None) -> dict:
    """Serve one session; returns (and writes) the station's report.

    `calib` None: a rig that is not a stereo pair — its frames are counted and recorded,
    nothing is located. Frames: `video` (HOST, PORT) of the simulator's stream, or `local_feed`, a
    `LocalFrameFeed` built by the caller (cameras or files; started here). `modem`: the
    ground end of the modem; `modem_config`, `uplink_params`: the modem's wire and the
    sender's limits (`[modem]`, `[uplink]`). `gcs` (e.g. "udpout:127.0.0.1:14550") is a
    MAVLink router port for QGroundControl or MAVProxy: every downlink frame is forwarded
    there unchanged and what a GCS sends is admitted (`groundstation.ingress`) and goes up
    the modem through the station's sender (in lockstep, with the next frame's datagrams, so
    simulated time still decides when it arrives). `host_delay_ms` makes the station
    artificially slow (a sleep per frame) — for the speed-invariance test: in lockstep the
    flight must not change. `record_frames`: a directory to keep every pair received in,
    with the station's fixes (`groundstation.frame_record`; written on a thread, so answers
    are not delayed). `limits`, `signing_key`: see `GroundStation`. Without a key, a warning
    goes to the log and the status view. `stop`: SIGINT/SIGTERM end the loop;
    `duration_s` ends it after that long; `live(snapshot)` is called with each status
    snapshot (the live view).
    """
    stop = stop or StopRequest()
    local = local_feed is not None
    clock = None if lockstep else host_clock_us
    station = GroundStation(calib, target or TargetGeometry(), params, clock, limits,
                            signing_key, ground_clock_frames=local, modem=modem_config,
                            uplink=uplink_params)
    processing_us = int(round(params.processing_ms * 1000))
    if signing_key is None:
        print(f"groundstation: WARNING: {SIGNING_OFF_WARNING}", file=sys.stderr, flush=True)
    if record_frames is not None:
        station.recorder = FrameRecorder(record_frames, station.vision.inlier_threshold_px,
                                         calib.image_size if calib is not None else None)
    gcs_t = open_transport(gcs) if gcs else None
    feed: Any = local_feed
    if not local:
        assert video is not None
        decoder = VideoStreamDecoder(station.ingress.video,
                                     calib.image_size if calib is not None else None)
        feed = SimVideoFeed.connect(*video, decoder,
                                    lambda: station.ingress.video.reject("unsupported"),
                                    stopped=lambda: stop.requested)
    uplink_datagrams = gcs_in = gcs_out = downlink_bytes = 0
    pending_gcs: list[bytes] = []  # lockstep: raw GCS datagrams, judged at the next frame
    # Realtime: the session time of the last simulator frame's arrival and the ground clock
    # then (the station's estimate of session time, for the checks of time stamps).
    last_frame: tuple[int, int] | None = None
    load = ModemLoad(station)
    t0 = time.perf_counter()
    next_status = 0.0
    ended = "interrupted"
    feed_error = None
    modem_fd = modem.fileno()

    def send_released() -> list[int]:
        """Write what the sender started; return their start times."""
        nonlocal uplink_datagrams
        starts = []
        for t, d in station.uplink.take():
            modem.write(d)
            starts.append(t)
        uplink_datagrams += len(starts)
        return starts

    def session_now() -> int | None:
        if last_frame is None:
            return None
        return last_frame[0] + (host_clock_us() - last_frame[1])

    try:
        while feed is not None and not stop.requested:
            if duration_s is not None and time.perf_counter() - t0 >= duration_s:
                ended = "completed"
                break
            timeout = 0.0 if feed.ready() else STATUS_PERIOD_S if modem_fd is not None \
                else POLL_S
            if not lockstep:
                station.uplink.advance(host_clock_us())
                send_released()
                nxt = station.uplink.next_release_us()
                if nxt is not None:
                    timeout = min(timeout, max(0.0, (nxt - host_clock_us()) / 1e6))
            waitables = [feed] + ([modem_fd] if modem_fd is not None else []) + \
                ([gcs_t] if gcs_t is not None else [])
            ready, _, _ = select.select(waitables, [], [], timeout)
            if time.perf_counter() >= next_status:
                next_status = time.perf_counter() + STATUS_PERIOD_S
                snap = status_snapshot(station, gcs_in, gcs_out, uplink_datagrams,
                                       load.update(time.perf_counter(), downlink_bytes))
                if out is not None:
                    _write_status(out / "status.json", snap)
                if live is not None:
                    live(snap)
            for d in modem.read_frames():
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
                        station.gcs_input(host_clock_us(), d, session_now())
            if feed not in ready and not feed.ready():
                continue
            items = feed.poll()
            if None in items:
                items = items[:items.index(None)]
                ended = "completed"
                feed_error = getattr(feed, "error", None)
            for rec in items:
                if isinstance(rec, Tick):  # lockstep: the vehicle says "it is t_us now"
                    if lockstep:
                        if station.vision.frames == 0:
                            # A vehicle that sends no frames (seed 002's quadrotor processes
                            # its camera on board): its TICKs are the only times there are,
                            # so what the GCS sent rides with the next one.
                            for d in pending_gcs:
                                station.gcs_input(rec.t_us, d, rec.t_us)
                            pending_gcs = []
                        station.uplink.advance(rec.t_us)
                        feed.done(rec.seq, send_released(), station.uplink.next_release_us(),
                                  processing_us)
                    continue
                if not lockstep and rec.vehicle_clock:
                    last_frame = (rec.arrival_us, host_clock_us())
                if host_delay_ms > 0:
                    time.sleep(host_delay_ms / 1000.0)
                own = station.on_frame(rec.exposure_us, rec.images, rec.camera_ids)
                if lockstep:
                    send_at = rec.arrival_us + processing_us  # simulated time, as in-process
                    station.queue_own(send_at, own)
                    for d in pending_gcs:
                        station.gcs_input(send_at, d, send_at)
                    pending_gcs = []
                    # lead = processing_us: nothing of this frame starts before send_at, and
                    # what was queued before starts no earlier than the last next_us given.
                    feed.done(rec.seq, send_released(), station.uplink.next_release_us(),
                              processing_us)
                else:
                    station.queue_own(host_clock_us(), own)
                    send_released()
            if ended == "completed":
                break
    finally:
        if feed is not None:
            feed.close()
        modem.close()
        if gcs_t is not None:
            gcs_t.close()
        if station.recorder is not None:
            station.recorder.close()
    if feed is None or stop.requested:
        ended = "interrupted"  # (also when the signal came while the END was read)
    if out is not None:  # the last state, not the one half a second before the end
        _write_status(out / "status.json",
                      status_snapshot(station, gcs_in, gcs_out, uplink_datagrams,
                                      load.update(time.perf_counter(), downlink_bytes)))
    cpu = station.cpu_ms.figures() if station.cpu_ms.count else {"p50": 0.0, "p99": 0.0}
    v = station.vision
    report = {
        "ended": ended,
        **({"interrupted_by": stop.reason} if stop.requested else {}),
        **({"frame_source_error": feed_error} if feed_error else {}),
        "frames": v.frames,
        "located": v.located,
        "not_found": dict(v.not_found),
        "processing_ms": {"median": cpu["p50"], "p99": cpu["p99"]},
        "modelled_processing_ms": params.processing_ms,
        "uplink_datagrams": uplink_datagrams,
        "fixes_unsynced": station.fixes_unsynced,
        "downlink_messages": dict(station.status.downlink_messages),
        "vehicle_heartbeats": station.status.vehicle_heartbeats,
        "timesync": _timesync_report(station.timesync),
        "gcs_in": gcs_in,
        "gcs_out": gcs_out,
        "modem": modem.stats(),
        "uplink": station.uplink.report(),
        "wall_time_s": time.perf_counter() - t0,
        **station.ingress.report(),
    }
    if isinstance(feed, LocalFrameFeed):
        report["frames_dropped_slow"] = feed.dropped
    if out is not None:
        with open(out / "groundstation.json", "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    how = f"interrupted ({stop.reason})" if stop.requested else ended
    print(f"groundstation: {how}: {v.frames} frames, {v.located} located"
          + (f"; frame source: {feed_error}" if feed_error else ""),
          file=sys.stderr, flush=True)
    return report
