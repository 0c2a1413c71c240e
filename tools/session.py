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

import time
from pathlib import Path

import numpy as np

from firmware_sim.summary import vehicle_summary, write_summary, write_timing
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
from tools.landing_ground import ground_side

__all__ = ["InProcessSession", "TRUTH_COLUMNS", "build_summary", "child_rng", "write_timing"]


def stereo_calibration(rig: object) -> StereoCalibration | None:
    """The exact calibration a stereo rig gives the ground station (None for another rig)."""
    return rig.calibration() if isinstance(rig, StereoRig) else None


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
        # The downlink's datagrams reach a ground station only when there is one (the
        # cameras' frames travel): without, no delivery events are queued for nobody.
        self.vehicle = build_vehicle(cfg, self.sched, self.out,
                                     frame_sink=self._frame_to_station,
                                     downlink_sink=self._downlink_to_station
                                     if cfg.video_streams else None,
                                     signing_key=signing_key)
        # A vehicle that names its own ground side (the landing's pad vision) gets it here.
        self.ground = ground_side(self.vehicle, self.sched)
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
        if self.ground is not None:  # its processing time is its own model
            self.ground.on_frame(exposure_us, arrival_us, images, camera_ids)
            return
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
            write_summary(self.out, summary)
            write_timing(self.out, self.mode, self.cfg, self.vehicle, self.sched,
                         summary.get("modem"))
        return summary

    def summary(self, wall_s: float) -> dict:
        report = station_report(self.station, self.cfg.vision.processing_ms) \
            if self.station is not None else None
        summary = build_summary(self.mode, self.cfg, self.vehicle, self.sched, wall_s, report,
                                ended=getattr(self, "ended", None))
        if self.ground is not None:
            summary["vision"] = self.ground.report()
        return summary


def station_report(station: GroundStation, processing_ms: float) -> dict:
    """The ground station's own figures (what `groundstation run` writes to a file)."""
    v = station.vision
    cpu = station.cpu_ms.figures()  # every frame's processing time (nan when none)
    return {"frames": v.frames, "located": v.located, "not_found": dict(v.not_found),
            "processing_ms": {"median": cpu["p50"], "p99": cpu["p99"]},
            "modelled_processing_ms": processing_ms,
            "uplink": station.uplink.report(), **station.ingress.report()}


VISION_KEYS = ("frames", "located", "not_found", "processing_ms", "modelled_processing_ms")


def merge_station(summary: dict, station: dict) -> dict:
    """The vehicle's summary with the station's report merged in: vision's figures (into
    ``vision``, where the vehicle scored the fixes), the station's ingresses into
    ``rejected`` and ``ingress``, its modem sender as ``modem.up``."""
    if "vision" in summary:
        summary["vision"].update({k: station.get(k) for k in VISION_KEYS if k in station})
    rejected = dict(summary.get("rejected", {}))
    rejected.update(station.get("rejected", {}))
    summary["rejected"] = dict(sorted(rejected.items()))
    summary.setdefault("ingress", {}).update(station.get("ingress", {}))
    summary.setdefault("modem", {})["up"] = station.get("uplink")
    return summary


def build_summary(mode: str, cfg: SessionConfig, vehicle: Vehicle, sched: Scheduler,
                  wall_s: float, station: dict | None = None, ended: dict | None = None) -> dict:
    """summary.json of a session: the vehicle's (`firmware_sim.summary.vehicle_summary`)
    with the station's report merged in when there is one."""
    summary = vehicle_summary(mode, cfg, vehicle, sched, wall_s, ended)
    return merge_station(summary, station) if station is not None else summary
