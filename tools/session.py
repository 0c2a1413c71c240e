"""The in-process session: the vehicle and the ground station on one `SimClock`.

`VehicleSim` (plant, IMU, MCU1, MCU2, stereo rig, MCU2's radio) and `GroundStation` (vision,
MAVLink) are the same objects the two-process sessions run; here the USB video link hands
frames to the station at their modelled arrival time, the station's uplink frames go to its
modem sender after the modelled processing time and enter the modem model when the sender
starts them (a `WakeTimer` brings the sender back at its next release, as the lockstep
vehicle's TICK does), and downlink datagrams reach the station at their delivery time.
`gcs_send` plays a GCS on the station's router port: its datagrams ride with the next frame,
as in lockstep. The session directory gets `truth.csv`, `modem.tlog` (vehicle side) and
`summary.json` (the contract other tools read; extend, do not rename).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from firmware_sim.ingress_report import ingress_block, vehicle_ledgers
from firmware_sim.vehicle.stereo_rig import StereoRig
from firmware_sim.vehicle_sim import TRUTH_COLUMNS, Vehicle, build_vehicle, child_rng
from groundstation.frame_record import FrameRecorder
from groundstation.station import GroundStation
from groundstation.vision.calibration import save_calibration
from protocol.clock import SimClock, s_to_us
from protocol.modem_sender import WakeTimer
from protocol.scheduler import Scheduler
from protocol.shutdown import StopRequest
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from tools.config import SessionConfig
from tools.timing_report import build_timing, records_rate_hz, timing_samples

__all__ = ["InProcessSession", "TRUTH_COLUMNS", "build_summary", "child_rng", "write_timing"]


def stereo_calibration(rig: object) -> StereoCalibration | None:
    """The exact calibration a stereo rig gives the ground station (None for another rig)."""
    return rig.calibration() if isinstance(rig, StereoRig) else None


def latency_stats_ms(lat_us: np.ndarray) -> dict:
    """mean, p50, p99, max of latencies given in µs, in ms (None when empty)."""
    if len(lat_us) == 0:
        return {"mean": None, "p50": None, "p99": None, "max": None}
    ms = lat_us / 1000.0
    return {"mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


class InProcessSession:
    """One flight of the configured scenario in a single process on `SimClock`."""

    mode = "inprocess"

    def __init__(self, cfg: SessionConfig, out_dir: str | Path | None = None,
                 record_frames: bool = False, signing_key: bytes | None = None) -> None:
        """`record_frames`: keep every pair the station receives in DIR/frames/
        (`groundstation.frame_record`; needs `out_dir` and the stereo position source).
        `signing_key` (32 bytes): MAVLink 2 signing on the uplink (protocol/signing.py)."""
        self.cfg = cfg
        self.out = Path(out_dir) if out_dir is not None else None
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
        self.clock = SimClock()
        self.sched = Scheduler(self.clock)
        self.station: GroundStation | None = None
        self.vehicle = build_vehicle(cfg, self.sched, self.out,
                                     frame_sink=self._frame_to_station,
                                     downlink_sink=self._downlink_to_station,
                                     signing_key=signing_key)
        if cfg.video_streams:
            # The ground PC receives the rig's frames; with a stereo pair it locates the
            # target (a rig of another shape is recorded and counted, its fixes come from
            # the ideal sensor).
            calib = stereo_calibration(self.vehicle.rig)
            self.station = GroundStation(calib, TargetGeometry(), cfg.vision,
                                         limits=cfg.plausibility, signing_key=signing_key,
                                         modem=cfg.modem, uplink=cfg.uplink)
            self.vision_task = self.sched.add_triggered("vision", self._vision,
                                                        computer="ground_pc")
            self._uplink_wake = WakeTimer(self.sched, self._uplink_tick)
            if self.out and calib is not None:  # what the station used, for replay
                save_calibration(self.out / "calibration.yaml", calib)
        self._gcs_pending: list[bytes] = []
        if record_frames:
            if self.station is None or self.out is None:
                raise ValueError("recording frames needs a session directory and the cameras "
                                 "(session.position_source = \"stereo\" or camera.video = "
                                 "\"on\")")
            self.station.recorder = FrameRecorder(self.out / "frames",
                                                  self.station.vision.inlier_threshold_px,
                                                  threaded=False)

    # Kept for callers that reach into the parts directly.
    @property
    def plant(self):  # noqa: ANN201 - convenience alias
        return self.vehicle.plant

    @property
    def mcu1(self):  # noqa: ANN201
        return self.vehicle.mcu1

    @property
    def mcu2(self):  # noqa: ANN201
        return self.vehicle.mcu2

    @property
    def links(self):  # noqa: ANN201
        return self.vehicle.links

    # -- the ground side in this process ---------------------------------------------------
    def _frame_to_station(self, exposure_us: int, arrival_us: int,
                          images: tuple[np.ndarray, ...], camera_ids: tuple[int, ...]) -> None:
        self.sched.trigger(self.vision_task, arrival_us, (exposure_us, images, camera_ids))

    def gcs_send(self, datagram: bytes) -> None:
        """A datagram from a GCS on the station's router port (it rides with the next
        frame, as in lockstep); in-process sessions have no GCS socket."""
        self._gcs_pending.append(datagram)

    def _vision(self, t_us: int, frame: tuple[int, tuple, tuple[int, ...]]) -> None:
        """Ground PC: locate; after the modelled processing time the frames go to the
        station's modem sender, with what the GCS sent since the last frame."""
        assert self.station is not None
        exposure, images, camera_ids = frame
        own = self.station.on_frame(exposure, images, camera_ids)
        send_at = t_us + int(round(self.cfg.vision.processing_ms * 1000))
        self.station.queue_own(send_at, own)
        for d in self._gcs_pending:
            self.station.gcs_input(send_at, d, send_at)
        self._gcs_pending = []
        self._uplink_release()

    def _uplink_tick(self, t_us: int) -> None:
        assert self.station is not None
        self.station.uplink.advance(t_us)
        self._uplink_release()

    def _uplink_release(self) -> None:
        """What the station's sender started goes into the modem model at its start."""
        assert self.station is not None
        for t, d in self.station.uplink.take():
            self.vehicle.radio_receive(t, d)
        self._uplink_wake.request(self.station.uplink.next_release_us())

    def _downlink_to_station(self, t_us: int, frame: bytes) -> None:
        if self.station is not None:
            self.station.on_downlink(frame)

    # -- running ---------------------------------------------------------------------------
    def run(self, stop: StopRequest | None = None) -> dict:
        """Fly the scenario; write the session directory; return the summary.

        `stop` (SIGINT/SIGTERM, `protocol.shutdown`): end at the next event instead of the
        configured duration; the summary then says ``"ended": "interrupted"`` and the time
        reached."""
        wall0 = time.perf_counter()
        if stop is not None:
            stop.on_stop(self.sched.stop)
        try:
            self.sched.run_until(s_to_us(self.cfg.session.duration_s))
        finally:
            self.vehicle.close()
            if self.station is not None and self.station.recorder is not None:
                self.station.recorder.close()
        self.ended = (stop or StopRequest()).summary_block(self.cfg.session.duration_s)
        summary = self.summary(time.perf_counter() - wall0)
        if self.out:
            with open(self.out / "summary.json", "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=2)
                f.write("\n")
            write_timing(self.out, self.mode, self.cfg, self.vehicle, self.sched,
                         summary.get("modem"))
        return summary

    def summary(self, wall_s: float) -> dict:
        report = station_report(self.station) if self.station is not None else None
        return build_summary(self.mode, self.cfg, self.vehicle, self.sched, wall_s, report,
                             ended=getattr(self, "ended", None))


def write_timing(out: Path, mode: str, cfg: SessionConfig, vehicle: Vehicle,
                 sched: Scheduler, modem: dict | None = None) -> dict:
    """Write DIR/timing.json (see tools/timing_report.py); returns it. `modem`: the
    summary's ``modem`` block (the transmit queues), copied into it."""
    timing = build_timing(mode, cfg, vehicle, sched)
    timing["modem"] = modem if modem is not None else modem_block(vehicle)
    with open(out / "timing.json", "w", encoding="utf-8") as f:
        json.dump(timing, f, indent=2)
        f.write("\n")
    np.savez_compressed(out / "timing_samples.npz", **timing_samples(vehicle, sched))
    return timing


def station_report(station: GroundStation) -> dict:
    """The ground station's own figures (what `groundstation run` writes to a file)."""
    v = station.vision
    cpu = station.cpu_ms.figures()  # every frame's processing time (nan when none)
    return {"frames": v.frames, "located": v.located, "not_found": dict(v.not_found),
            "processing_ms": {"median": cpu["p50"], "p99": cpu["p99"]},
            "uplink": station.uplink.report(), **station.ingress.report()}


def rejection_blocks(vehicle: Vehicle, station: dict | None = None) -> dict:
    """summary.json's ``rejected{"<ingress>.<cause>": n}`` (protocol/rejections.py),
    ``ingress{name: {inputs, accepted, rejected}}`` and whether uplink signing was on.

    ``mcu2_filter.too_old`` is not an ingress: a fix that passed the checks but is older than
    the position filter's time (out of order) and was not folded in.
    """
    from protocol.rejections import merged

    ledgers = vehicle_ledgers(vehicle)
    rejected = merged(ledgers)
    if vehicle.mcu2.filter.rejected_old:
        rejected["mcu2_filter.too_old"] = vehicle.mcu2.filter.rejected_old
    ingress = ingress_block(ledgers)
    if station is not None:
        rejected.update(station.get("rejected", {}))
        ingress.update(station.get("ingress", {}))
    return {"rejected": dict(sorted(rejected.items())), "ingress": ingress,
            "signing": vehicle.radio.signing}


def modem_block(vehicle: Vehicle, station: dict | None = None) -> dict:
    """summary.json / timing.json ``modem``: the two ends' transmit queues per class —
    frames and bytes offered / sent / dropped by cause, queueing delay p50/p99
    (`protocol.modem_sender.ModemSender.report`) — and the downlink's telemetry budget.
    ``up`` is the ground station's (None without one, e.g. the ideal position source)."""
    return {"up": station.get("uplink") if station is not None else None,
            "down": vehicle.radio.downlink_queue.report(),
            "telemetry_plan": vehicle.radio.telemetry_plan.report()}


def build_summary(mode: str, cfg: SessionConfig, vehicle: Vehicle, sched: Scheduler,
                  wall_s: float, station: dict | None = None, ended: dict | None = None) -> dict:
    """summary.json for any mode, from the vehicle's records and the station's report.

    `ended`: how the session ended (`StopRequest.summary_block`: "completed" or
    "interrupted", by what, and the planned duration; `sim_time_s` is the time reached)."""
    # Session time flown = the plant's own time: on a wall clock the clock reads a little
    # more by the time the summary is built.
    sim = vehicle.plant.t_us / 1e6
    hover = vehicle.probe.truth.hover.figures()  # accumulated row by row (bounded memory)
    def rate(name: str) -> float:
        rec = sched.tasks[name].records
        return records_rate_hz(rec) if rec is not None else 0.0

    m1, m2 = vehicle.mcu1, vehicle.mcu2
    out: dict = {
        "mode": mode,
        "seed": cfg.session.seed,
        "sim_time_s": sim,
        "wall_time_s": wall_s,
        "real_time_factor": sim / wall_s if wall_s > 0 else math.inf,
        **(ended or {"ended": "completed", "planned_duration_s": cfg.session.duration_s}),
        "setpoint_m": list(cfg.scenario.setpoint_m),
        "position_source": vehicle.position_source,
        "hover": hover,
        # MCU1's attitude estimate against truth at each IMU sample it used (deg, per axis).
        "attitude_error_deg": vehicle.probe.attitude_errors.figures(180.0 / math.pi),
        # How the true airframe differs from the MCUs' nominal model ([plant]).
        "plant": vehicle.airframe.deviations(cfg.vehicle),
        "rates_hz": {
            "physics": rate("physics"),
            "imu": rate("imu"),
            "attitude_loop": rate("attitude_loop"),
            "lateral_loop": rate("lateral_loop"),
        },
        "counters": {
            "imu_frames": m1.decoder.frames,
            "imu_crc_errors": m1.decoder.crc_errors,
            "imu_stale_releases": m1.stale_imu,
            "can_rejected": m1.can_rejected + m2.can_rejected,
            "position_fixes_used": m2.used_fixes,
            "position_fixes_too_old": m2.filter.rejected_old,
            "uplink_messages": dict(vehicle.radio.uplink_counts),
            "uplink_internal_errors": vehicle.radio.internal_errors,
            "imu_implausible": m1.imu_fs.implausible,
        },
        # Failsafe transitions in order: {time_s, source, cause, action[, detection_latency_s]}
        # (docs/failsafes.md); empty when nothing failed.
        "events": vehicle.events.to_json(),
        "armed_at_end": m1.armed,
        **rejection_blocks(vehicle, station),
        "links": {name: {"sent": lk.stats.sent, "delivered": lk.stats.delivered,
                         "lost": lk.stats.lost, "duplicated": lk.stats.duplicated,
                         "bytes": lk.stats.bytes, "overflow": lk.stats.overflow}
                  for name, lk in vehicle.links.items()},
        "modem": modem_block(vehicle, station),
        "latency_ms": {"modem": latency_stats_ms(vehicle.radio.modem_up.latencies_us()),
                       "modem_down": latency_stats_ms(vehicle.radio.modem_down.latencies_us())},
    }
    rates = out["rates_hz"]
    if vehicle.position_source == "ideal":
        rates["position_source"] = rate("position_source")
        return out
    rates["position_source"] = rate("camera")
    rates["camera"] = rate("camera")
    if "vision" in sched.tasks:
        rates["vision"] = rate("vision")
    err = vehicle.probe.vision_errors.figures()  # every fix's error, folded or raw
    vis = {"frames": None, "located": None, "not_found": {}, "processing_ms": None}
    if station is not None:
        vis.update({k: station[k] for k in ("frames", "located", "not_found",
                                             "processing_ms")})
    vis.update({"rms_error_m": err["rms"],
                "p99_error_m": err["p99"],
                "modelled_processing_ms": cfg.vision.processing_ms})
    out["vision"] = vis
    return out
