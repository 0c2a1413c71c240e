"""Seed 003's landing as a session vehicle (`[vehicle] kind = "landing"`).

The landing's parts (`firmware_sim.landing_vehicle.LandingVehicle`: plant with touchdown, IMU
+ AHRS, pad camera over the video link, the on-board program) with the session's side of a
vehicle (`firmware_sim.vehicle_sim.Vehicle`): its radio models the modem (the station's bytes
enter `radio_receive` when its sender starts them and reach the program at their arrival, as
MCU2's radio does), `modem.tlog` logs every frame received, the probe writes `truth.csv` and
ends the session half a second after touchdown (or at divergence), and the blocks of
summary.json (`landing`: touchdown error, vertical speed, time, outcome) and timing.json
(exposure → LANDING_TARGET at the vehicle). The ground side is the pad vision
(`ground_side = "pad_vision"`: `tools.landing_ground`), fed the camera's frames as one-image
frames (camera id 0). docs/seed003_landing.md, "As a session".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.csv_log import CsvLog
from firmware_sim.landing_config import landing_config_of
from firmware_sim.landing_vehicle import LandingVehicle
from firmware_sim.parts.pad_camera import PadFrameRenderer
from firmware_sim.timing_report import dist, records_rate_hz
from firmware_sim.vehicle_config import VehicleConfig
from protocol.link import Link
from protocol.scheduler import PRIO_DELIVERY, PRIO_LOG, Scheduler, Task, TaskSpec
from protocol.tlog import TlogWriter

#: The harness's limits (tools.landing_harness): farther from the pad, or tilted past 60°.
DIVERGED_M = 10.0
DIVERGED_TILT_RAD = math.radians(60.0)
SETTLE_S = 0.5  # the session ends this long after touchdown
LANDING_TRUTH_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                         "phi_rad", "theta_rad", "psi_rad", "on_ground")


class LandingProbe:
    """truth.csv (pad frame NED) at `truth_rate_hz`, and the end of the landing."""

    def __init__(self, vehicle: LandingVehicle, sched: Scheduler, out_dir: Path | None,
                 rate_hz: float) -> None:
        self.v = vehicle
        self.sched = sched
        self.period_us = int(round(1e6 / rate_hz))
        self.truth = CsvLog(out_dir / "truth.csv" if out_dir else None, LANDING_TRUTH_COLUMNS)
        self.outcome = "not landed (duration reached)"

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("probe", self.sample, self.period_us, priority=PRIO_LOG,
                         computer="probe", record=False)]

    def sample(self, t_us: int) -> None:
        q = self.v.quad
        td = self.v.plant.touchdown
        self.truth.row((t_us * 1e-6, *q.x[0:3], *q.velocity_ned(), *q.x[6:9],
                        float(td is not None)))
        if td is not None:
            self.outcome = "landed"
            if t_us >= td.t_us + int(SETTLE_S * 1e6):
                self.sched.stop()
            return
        tilt = math.acos(max(-1.0, min(1.0, math.cos(q.x[6]) * math.cos(q.x[7]))))
        if math.dist(q.x[0:3], (0.0, 0.0, 0.0)) > DIVERGED_M or tilt > DIVERGED_TILT_RAD:
            self.outcome = "diverged"
            self.sched.stop()


class LandingSessionVehicle:
    """The landing vehicle on a session's scheduler (module docstring)."""

    kind = "landing"
    truth_port = False  # the simulator-truth port is the octorotor's (its paper frame)
    position_source = "pad_camera"
    rig = None  # one camera, not a stereo rig: its frames go to the pad vision
    station_on_video = True
    ground_side = "pad_vision"  # tools.landing_ground: the station's side in a session

    def __init__(self, cfg: VehicleConfig, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[..., None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None,
                 signing_key: bytes | None = None) -> None:
        if signing_key is not None:
            raise ValueError("--signing-key: the landing's program reads LANDING_TARGET "
                             "unsigned (its endpoint has no signing); not for the landing")
        self.cfg = cfg
        self.landing_cfg = landing_config_of(cfg)
        self.sched = sched
        self._frame_sink = frame_sink
        self.landing = LandingVehicle(self.landing_cfg, sched, self._frame,
                                      video_link=cfg.video_link)
        self.quad = self.landing.quad
        self.plant = self.landing.quad  # the session reads its time (`t_us`)
        self.modem = Link("modem", cfg.modem, cfg.session.seed)
        self.links: dict[str, Link] = {"video": self.landing.video_link, "modem": self.modem}
        self.probe = LandingProbe(self.landing, sched, out_dir, cfg.session.truth_rate_hz)
        self.tlog = TlogWriter(out_dir / "modem.tlog") if out_dir else None
        self._split = mavlink2.MAVLink(None)
        self._split.robust_parsing = True
        self.fix_latency_us: list[int] = []  # exposure → LANDING_TARGET used on board

    # -- realtime: the pad camera in the camera process (firmware_sim.render_worker) --------
    @property
    def frame_renderer(self) -> PadFrameRenderer:
        return PadFrameRenderer(self.landing.pad_camera())

    @property
    def exposure_sink(self) -> Callable[..., None] | None:
        return self.landing.camera.exposure_sink

    @exposure_sink.setter
    def exposure_sink(self, sink: Callable[..., None] | None) -> None:
        self.landing.camera.exposure_sink = sink

    # -- the ground station's knowledge (tools.landing_ground) ------------------------------
    def reference_image(self) -> np.ndarray:
        return self.landing.reference_image()

    # -- the task table --------------------------------------------------------------------
    def task_table(self) -> list[TaskSpec]:
        return [*self.landing.task_table(), *self.probe.task_table()]

    def bind(self, tasks: dict[str, Task]) -> None:
        pass  # no part of the landing asks for its tasks

    # -- the radio -------------------------------------------------------------------------
    def _frame(self, exposure_us: int, arrival_us: int, image: np.ndarray) -> None:
        if self._frame_sink is not None:
            self._frame_sink(exposure_us, arrival_us, (image,), (0,))

    def radio_receive(self, send_us: int, frame: bytes, paired: bool = True) -> None:
        """Bytes the station's sender started at `send_us`: through the modem model."""
        for t in self.modem.send(send_us, len(frame)):
            self.sched.at(t, self._deliver, t, frame, priority=PRIO_DELIVERY)

    def _deliver(self, t_us: int, data: bytes) -> None:
        if self.tlog is not None:
            for msg in self._split.parse_buffer(data) or []:
                self.tlog.write(t_us, bytes(msg.get_msgbuf()))
        prog = self.landing.program
        n = len(prog.fix_log)
        self.landing.uplink(t_us, data)
        self.fix_latency_us.extend(t_us - r[0] for r in prog.fix_log[n:])

    # -- logs ------------------------------------------------------------------------------
    def flush_logs(self) -> None:
        self.probe.truth.flush()

    def close(self) -> None:
        self.probe.truth.close()
        if self.tlog is not None:
            self.tlog.close()

    # -- summary.json, timing.json ---------------------------------------------------------
    def summary_blocks(self, sched: Scheduler) -> dict:
        return {"position_source": self.position_source, "landing": self.landing_block(),
                "counters": {"camera_exposures": self.landing.camera.exposures},
                "rates_hz": {n: records_rate_hz(sched.tasks[n].records)
                             for n in ("physics", "pad_camera") if n in sched.tasks
                             and sched.tasks[n].records is not None},
                "links": {name: {"sent": lk.stats.sent, "delivered": lk.stats.delivered,
                                 "lost": lk.stats.lost, "bytes": lk.stats.bytes,
                                 "overflow": lk.stats.overflow}
                          for name, lk in self.links.items()},
                # no transmit queues: the station sends each fix as it is made, the vehicle
                # sends nothing (timing.json and tools read ``modem``)
                "modem": {"up": None, "down": None},
                "latency_ms": {"modem": _ms(list(self.modem.latencies_us())),
                               "fix": _ms(self.fix_latency_us)}}

    def landing_block(self) -> dict:
        """The landing's outcome and its touchdown (pad frame; error = horizontal distance
        of the touchdown point from the pad centre)."""
        td, prog, L = self.landing.plant.touchdown, self.landing.program, self.landing_cfg
        touchdown = None if td is None else {
            "t_s": td.t_us * 1e-6, "position_error_m": math.hypot(*td.position_ned_m[:2]),
            "vertical_speed_m_s": td.vertical_speed_m_s,
            "horizontal_speed_m_s": td.horizontal_speed_m_s,
            "position_ned_m": list(td.position_ned_m)}
        return {"outcome": self.probe.outcome, "touchdown": touchdown,
                "start_offset_m": list(L.landing.start_offset_m),
                "noise_px": L.noise.correspondence_px, "fix_attitude": L.landing.fix_attitude,
                "fixes_used": len(prog.fix_log), "filter_fixes": prog.filter.fixes,
                "filter_velocities": prog.filter.velocities,
                "filter_gated": prog.filter.gated, "bad_messages": prog.bad_messages,
                "camera_exposures": self.landing.camera.exposures}

    def triggered_period_us(self) -> int:
        return self.landing.camera.period_us  # (the vision runs on the ground, untriggered)

    def timing_blocks(self, tasks: dict) -> dict:
        return {"end_to_end_ms": {
            "path": "pad camera exposure → LANDING_TARGET used on board", "stages": {},
            "total": dist(np.asarray(self.fix_latency_us, dtype=float) / 1000.0)},
            "computers": {}}  # one clock: the session's (no MCU clock views)

    def timing_arrays(self) -> dict[str, np.ndarray]:
        return {"end_to_end_us/total": np.asarray(self.fix_latency_us, dtype=np.int64)}


def _ms(values_us: list[int]) -> dict:
    if not values_us:
        return {"p50": None, "p99": None, "max": None}
    a = np.asarray(values_us, dtype=float) / 1000.0
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}
