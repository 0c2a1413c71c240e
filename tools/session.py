"""The in-process session: plant, IMU, MCU1, MCU2 and the position source on one `SimClock`.

It wires the paper's system as it was built — IMU → serial line → MCU1 (50 Hz), position fixes
→ link → MCU2 (one release per fix), MCU1 ↔ MCU2 over a CAN bus, MCU PWM outputs → motors —
as tasks of one rate scheduler, runs it for the configured duration and writes the session
directory: `truth.csv` (flushed every 100 ms of flight, so a killed run leaves a readable log)
and `summary.json` (the contract other tools read; extend, do not rename).
"""

from __future__ import annotations

import json
import math
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.imu_frame import ImuScales, encode
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.ideal_position_sensor import IdealPositionSensor
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.rotors import motor_maps
from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from groundstation.vision_processor import VisionProcessor
from protocol.clock import ClockView, SimClock, s_to_us
from protocol.frames import euler_zyx_to_R
from protocol.link import Channel, Link, LinkConfig
from protocol.records import PositionMeasurement
from protocol.scheduler import (
    PRIO_CONTROL,
    PRIO_LOG,
    PRIO_PHYSICS,
    PRIO_SENSOR,
    Scheduler,
)
from protocol.target import TargetGeometry
from protocol.wire import CanWire, SerialWire
from tools.config import SessionConfig
from tools.hover_figures import hover_figures

# MAVLink 2 VISION_POSITION_ESTIMATE without its extension fields: 10-byte header, 32-byte
# payload (usec, x, y, z, roll, pitch, yaw), 2-byte CRC.
VISION_POSITION_ESTIMATE_BYTES = 44

TRUTH_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "psi_rad",
                 "theta_rad", "phi_rad", "p_rad_s", "q_rad_s", "r_rad_s"] + [
                     f"pwm{i}_us" for i in range(1, 9)]


def child_rng(seed: int, name: str) -> np.random.Generator:
    """An independent, reproducible random stream per named source."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


class TruthLog:
    """truth.csv writer, flushed at least every 100 ms of simulated time."""

    def __init__(self, path: Path | None, flush_every_us: int = 100_000) -> None:
        self.f = open(path, "w", encoding="ascii", newline="") if path else None
        if self.f:
            self.f.write(",".join(TRUTH_COLUMNS) + "\n")
        self.flush_every_us = flush_every_us
        self._last_flush = 0
        self.t: list[float] = []
        self.pos: list[tuple[float, ...]] = []
        self.euler: list[tuple[float, ...]] = []

    def row(self, t_us: int, plant: Aircraft) -> None:
        psi, th, ph = plant.euler()
        vals = [t_us / 1e6, *plant.pos, *plant.vel, psi, th, ph, *plant.rates]
        self.t.append(t_us / 1e6)
        self.pos.append(tuple(plant.pos))
        self.euler.append((psi, th, ph))
        if self.f:
            self.f.write(",".join(repr(float(v)) for v in vals) + ","
                         + ",".join(str(p) for p in plant.pwm) + "\n")
            if t_us - self._last_flush >= self.flush_every_us:
                self.f.flush()
                self._last_flush = t_us

    def close(self) -> None:
        if self.f:
            self.f.close()
            self.f = None


class InProcessSession:
    """One flight of the configured scenario in a single process on `SimClock`."""

    mode = "inprocess"

    def __init__(self, cfg: SessionConfig, out_dir: str | Path | None = None) -> None:
        self.cfg = cfg
        self.out = Path(out_dir) if out_dir is not None else None
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
        seed = cfg.session.seed
        self.clock = SimClock()
        self.sched = Scheduler(self.clock)
        s = self.sched

        # Plant.
        dt_us = int(round(1e6 / cfg.session.physics_rate_hz))
        self.plant = Aircraft(cfg.vehicle, cfg.rotors, dt_us)
        sc = cfg.scenario
        start = tuple(p + o for p, o in zip(sc.setpoint_m, sc.initial_offset_m, strict=True))
        self.plant.reset(0, start, (math.radians(sc.initial_yaw_deg), 0.0, 0.0))

        # Computers' clocks.
        self.mcu1_clock = ClockView(cfg.mcu1.clock_offset_us, cfg.mcu1.clock_drift_ppm)
        self.mcu2_clock = ClockView(cfg.mcu2.clock_offset_us, cfg.mcu2.clock_drift_ppm)

        # MCU1, fed by the IMU over a serial line; MCU1 ↔ MCU2 over one CAN bus (shared).
        maps = motor_maps(cfg.rotors)
        scales = ImuScales(cfg.imu.gyro_range_dps, cfg.imu.accel_range_g,
                           cfg.imu.mag_range_gauss)
        can_bus = Channel()
        self.links: dict[str, Link] = {}
        self.can_1to2 = CanWire(self._link("can_mcu1_to_mcu2", cfg.can, can_bus), s,
                                self._to_mcu2_can)
        self.can_2to1 = CanWire(self._link("can_mcu2_to_mcu1", cfg.can, can_bus), s,
                                self._to_mcu1_can)
        field = cfg.imu.earth_field_gauss
        self.mcu1 = Mcu1(cfg.mcu1, cfg.control, cfg.vehicle,
                         MainRotorMixer(self.plant.W, maps), scales, self.plant.set_pwm,
                         self.can_1to2.send, sc.setpoint_m, math.radians(sc.setpoint_yaw_deg),
                         math.atan2(field[1], field[0]))
        self.mcu2 = Mcu2(cfg.mcu2, cfg.control, cfg.vehicle, maps, self.plant.set_pwm,
                         self.can_2to1.send, sc.setpoint_m)
        self.imu = Imu(cfg.imu, child_rng(seed, "imu"))
        self.imu_scales = scales
        self.imu_wire = SerialWire(self._link("imu_serial", cfg.imu_link), s,
                                   lambda t, b: self.mcu1.on_imu_bytes(
                                       self.mcu1_clock.local_us(t), b),
                                   url=cfg.imu.serial_url)

        # Position source → MCU2.
        self.position_source = cfg.session.position_source
        self.measurements: list[PositionMeasurement] = []
        self.vision_errors: list[float] = []
        self.vision_cpu_ms: list[float] = []
        if self.position_source == "ideal":
            ideal = cfg.ideal_sensor
            self.ideal = IdealPositionSensor(ideal.noise_m, child_rng(seed, "ideal_sensor"))
            self.position_link = self._link("position_source",
                                            LinkConfig(propagation_us=ideal.latency_us))
        else:
            self._build_stereo_path()

        # The task table.
        self.truth = TruthLog(self.out / "truth.csv" if self.out else None)
        s.add_periodic("physics", dt_us, self._physics, phase_us=dt_us, priority=PRIO_PHYSICS,
                       batch=True)
        s.add_periodic("imu", cfg.imu.period_us, self._imu_sample, phase_us=cfg.imu.phase_us,
                       priority=PRIO_SENSOR)
        s.add_periodic("attitude_loop", int(round(1e6 / cfg.mcu1.loop_rate_hz)),
                       lambda t: self.mcu1.attitude_loop(self.mcu1_clock.local_us(t)),
                       phase_us=cfg.mcu1.loop_phase_us, view=self.mcu1_clock,
                       priority=PRIO_CONTROL)
        if self.position_source == "ideal":
            s.add_periodic("position_source", cfg.ideal_sensor.period_us, self._ideal_fix,
                           phase_us=cfg.ideal_sensor.phase_us, priority=PRIO_SENSOR)
        else:
            s.add_periodic("camera", cfg.camera.period_us, self._expose,
                           phase_us=cfg.camera.phase_us, priority=PRIO_SENSOR)
            self.vision_task = s.add_triggered("vision", self._vision, priority=PRIO_CONTROL)
        self.lateral_task = s.add_triggered("lateral_loop", self._lateral, priority=PRIO_CONTROL)
        truth_period = int(round(1e6 / cfg.session.truth_rate_hz))
        s.add_periodic("truth_log", truth_period, lambda t: self.truth.row(t, self.plant),
                       priority=PRIO_LOG, record=False)

    # -- wiring ----------------------------------------------------------------------------
    def _link(self, name: str, config: LinkConfig, channel: Channel | None = None) -> Link:
        link = Link(name, config, seed=self.cfg.session.seed, channel=channel)
        self.links[name] = link
        return link

    def _to_mcu1_can(self, t_us: int, msg: Any) -> None:
        self.mcu1.on_can(self.mcu1_clock.local_us(t_us), msg)

    def _to_mcu2_can(self, t_us: int, msg: Any) -> None:
        self.mcu2.on_can(self.mcu2_clock.local_us(t_us), msg)

    def _physics(self, t_us: int) -> None:
        self.plant.step()

    def _imu_sample(self, t_us: int) -> None:
        p = self.plant
        sample = self.imu.sample(t_us, p.rates, p.specific_force, p.rotation())
        self.imu_wire.write(t_us, encode(sample, self.imu_scales))

    def _ideal_fix(self, t_us: int) -> None:
        meas = self.ideal.measure(t_us, self.plant.pos)
        self.measurements.append(meas)
        for t in self.position_link.send(t_us, 0):
            self.sched.trigger(self.lateral_task, t, meas)

    def _build_stereo_path(self) -> None:
        """Stereo rig on the aircraft → USB video link → ground PC vision → modem → MCU2."""
        cfg = self.cfg
        cam = cfg.camera
        opts = RenderOptions(pixel_noise_px=cam.pixel_noise_px, image_noise=cam.image_noise,
                             blur_sigma_px=cam.blur_sigma_px,
                             brightness_gain=cam.brightness_gain,
                             brightness_offset=cam.brightness_offset)
        self.rig = StereoRig.paper_default(options=opts)
        self.render_rng = child_rng(cfg.session.seed, "camera")
        self.vision = VisionProcessor(self.rig.calibration(), TargetGeometry(),
                                      cfg.vision.inlier_threshold_px)
        self.video_link = self._link("video", cfg.video_link)
        self.modem_link = self._link("modem_up", cfg.modem)
        w, h = self.rig.left.width, self.rig.left.height
        self.frame_bytes = 2 * w * h * cam.bytes_per_pixel
        self.truth_at_exposure: dict[int, tuple[float, float, float]] = {}

    def _expose(self, t_us: int) -> None:
        """Camera exposure: render the pair the aircraft's cameras see now."""
        p = self.plant
        R = np.array(p.rotation())
        left, right = self.rig.render_pair(R, np.array(p.pos), self.render_rng)
        self.truth_at_exposure[t_us] = tuple(p.pos)
        for t in self.video_link.send(t_us, self.frame_bytes):
            self.sched.trigger(self.vision_task, t, (t_us, left, right))

    def _vision(self, t_us: int, frame: tuple[int, np.ndarray, np.ndarray]) -> None:
        """Ground PC: locate the aircraft; after the modelled processing time, send the fix."""
        exposure, left, right = frame
        # With `vision.use_attitude_prior` the ground PC takes the attitude from the vehicle's
        # ATTITUDE telemetry (MCU1's estimate), never from the simulator's truth.
        est = self.mcu1.estimator
        prior = (euler_zyx_to_R(*est.euler)
                 if est.initialised and self.cfg.vision.use_attitude_prior else None)
        res = self.vision.process(exposure, left, right, prior)
        self.vision_cpu_ms.append(res.cpu_ms)
        truth = self.truth_at_exposure.pop(exposure, None)
        if res.measurement is None:
            return
        if truth is not None:
            self.vision_errors.append(float(np.linalg.norm(
                np.asarray(res.measurement.position_m) - np.asarray(truth))))
        self.measurements.append(res.measurement)
        send_at = t_us + int(round(self.cfg.vision.processing_ms * 1000))
        self.sched.at(send_at, self._modem_send, res.measurement)

    def _modem_send(self, meas: PositionMeasurement) -> None:
        now = self.clock.now_us()
        for t in self.modem_link.send(now, VISION_POSITION_ESTIMATE_BYTES):
            self.sched.trigger(self.lateral_task, t, meas)

    def _lateral(self, t_us: int, meas: PositionMeasurement) -> None:
        local = self.mcu2_clock.local_us
        stamped = PositionMeasurement(local(meas.exposure_us), meas.position_m, meas.yaw_rad,
                                      meas.source)
        self.mcu2.lateral_loop(local(t_us), stamped)

    # -- running ---------------------------------------------------------------------------
    def run(self) -> dict:
        """Fly the scenario; write the session directory; return the summary."""
        cfg = self.cfg
        wall0 = time.perf_counter()
        try:
            self.sched.run_until(s_to_us(cfg.session.duration_s))
        finally:
            self.truth.close()
            self.imu_wire.close()
            self.can_1to2.close()
            self.can_2to1.close()
        wall = time.perf_counter() - wall0
        summary = self.summary(wall)
        if self.out:
            with open(self.out / "summary.json", "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=2)
                f.write("\n")
        return summary

    def summary(self, wall_s: float) -> dict:
        cfg = self.cfg
        sim = self.clock.now_us() / 1e6
        hover = hover_figures(np.array(self.truth.t), np.array(self.truth.pos),
                              np.array(self.truth.euler), cfg.scenario.setpoint_m,
                              cfg.session.settle_window_s, cfg.session.settle_tolerance_m)
        rate = self.sched.achieved_rate_hz
        out = {
            "mode": self.mode,
            "seed": cfg.session.seed,
            "sim_time_s": sim,
            "wall_time_s": wall_s,
            "real_time_factor": sim / wall_s if wall_s > 0 else math.inf,
            "setpoint_m": list(cfg.scenario.setpoint_m),
            "position_source": self.position_source,
            "hover": hover,
            "rates_hz": {
                "physics": rate("physics"),
                "imu": rate("imu"),
                "attitude_loop": rate("attitude_loop"),
                "lateral_loop": rate("lateral_loop"),
            },
            "counters": {
                "imu_frames": self.mcu1.decoder.frames,
                "imu_crc_errors": self.mcu1.decoder.crc_errors,
                "imu_stale_releases": self.mcu1.stale_imu,
                "can_rejected": self.mcu1.can_rejected + self.mcu2.can_rejected,
                "position_fixes_used": self.mcu2.used_fixes,
                "position_fixes_too_old": self.mcu2.filter.rejected_old,
            },
        }
        rates = out["rates_hz"]
        if self.position_source == "ideal":
            rates["position_source"] = rate("position_source")
        else:
            rates["position_source"] = rate("camera")
            rates["camera"] = rate("camera")
            rates["vision"] = rate("vision")
            err = np.array(self.vision_errors) if self.vision_errors else np.array([np.nan])
            cpu = np.array(self.vision_cpu_ms) if self.vision_cpu_ms else np.array([np.nan])
            out["vision"] = {
                "frames": self.vision.frames,
                "located": self.vision.located,
                "not_found": dict(self.vision.not_found),
                "rms_error_m": float(np.sqrt(np.mean(err**2))),
                "p99_error_m": float(np.percentile(err, 99)),
                "processing_ms": {"median": float(np.median(cpu)),
                                  "p99": float(np.percentile(cpu, 99))},
                "modelled_processing_ms": self.cfg.vision.processing_ms,
            }
        return out
