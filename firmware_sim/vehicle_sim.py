"""The vehicle side of a session: plant, IMU, MCU1, MCU2, stereo rig and MCU2's modem radio.

Everything on the aircraft as tasks of one rate scheduler: IMU → serial line → MCU1 (50 Hz),
MCU1 ↔ MCU2 over the CAN bus, the MCUs' PWM outputs → motors, the cameras exposing every 55 ms
and their frames leaving on the USB video link, and the radio on MCU2 — the vehicle's end of
the modem — that carries MCU2's traffic and MCU1's telemetry as MAVLink 2 bytes through the
modem link model in both directions, logging every frame that crosses it (`modem.tlog`,
stamped with session µs: downlink frames when they leave, uplink frames when they arrive).

The vehicle never knows how the ground station is reached: frames go to `frame_sink`,
downlink bytes to `downlink_sink`, and uplink bytes come in through `radio_receive`. The
session wires these to an in-process ground station or to sockets.

`cfg` is the session's configuration tree (`tools.config.SessionConfig`), used by attribute:
firmware_sim does not import tools.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.imu_frame import ImuScales, encode
from firmware_sim.mavlink_commands import CommandHandler
from firmware_sim.mavlink_params import ParamServer, ParamTable
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.ideal_position_sensor import IdealPositionSensor
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.rotors import motor_maps
from firmware_sim.vehicle.stereo_rig import RenderOptions, StereoRig
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView
from protocol.link import Channel, Link, LinkConfig
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.records import AttitudeEstimate, PositionMeasurement
from protocol.scheduler import (
    PRIO_CONTROL,
    PRIO_DELIVERY,
    PRIO_LOG,
    PRIO_PHYSICS,
    PRIO_SENSOR,
    Scheduler,
)
from protocol.telemetry_records import Heartbeat, LocalPosition, MotorOutputs, VehicleTruth
from protocol.tlog import TlogWriter
from protocol.transports import InMemoryPair
from protocol.wire import CanWire, SerialWire

VEHICLE_SYSID = 1
MCU1_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1: attitude/altitude controller
MCU2_COMPID = 2  # the lateral controller, owner of the radio

TRUTH_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "psi_rad",
                 "theta_rad", "phi_rad", "p_rad_s", "q_rad_s", "r_rad_s"] + [
                     f"pwm{i}_us" for i in range(1, 9)]

# Downlink schedule, in 10 Hz telemetry ticks: (message, every n-th tick).
TELEMETRY_PERIOD_US = 100_000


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


class VehicleSim:
    """The aircraft and its two microcontrollers on one scheduler."""

    def __init__(self, cfg: Any, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[[int, int, np.ndarray, np.ndarray], None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None) -> None:
        self.cfg = cfg
        self.sched = sched
        self.clock = sched.clock
        self.out = out_dir
        self.frame_sink = frame_sink
        self.downlink_sink = downlink_sink
        seed = cfg.session.seed
        s = sched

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

        self.mav1 = mavlink2.MAVLink(None, VEHICLE_SYSID, MCU1_COMPID)
        self.mav2 = mavlink2.MAVLink(None, VEHICLE_SYSID, MCU2_COMPID)
        # The radio on MCU2: the vehicle's end of the modem.
        self.modem_up = self._link("modem_up", cfg.modem)
        self.modem_down = self._link("modem_down", cfg.modem)
        self.tlog = TlogWriter(self.out / "modem.tlog") if self.out else None
        # The fixes MCU2 received (what the paper's Fig. 8 plots), flushed like truth.csv.
        self.fixes_csv = open(self.out / "fixes.csv", "w", encoding="ascii") if self.out \
            else None
        if self.fixes_csv:
            self.fixes_csv.write("exposure_s,received_s,x_m,y_m,z_m,source\n")
        self._rx_side, self._rx_feed = InMemoryPair("radio")
        self.radio = MavlinkEndpoint(self._rx_side, VEHICLE_SYSID, MCU2_COMPID)
        self.uplink_counts: dict[str, int] = {}
        # Parameters (each MCU owns its own) and commands (MCU1 is the autopilot component).
        yaw_d = math.radians(sc.setpoint_yaw_deg)
        self.params1 = ParamTable.from_gains(cfg.control, "mcu1", setpoint_m=sc.setpoint_m,
                                             setpoint_yaw_rad=yaw_d)
        self.params2 = ParamTable.from_gains(cfg.control, "mcu2", setpoint_m=sc.setpoint_m,
                                             setpoint_yaw_rad=yaw_d)
        self.params1.subscribe(lambda name, value: self.mcu1.apply_params(self.params1))
        self.params2.subscribe(lambda name, value: self.mcu2.apply_params(self.params2))
        self.param_servers = [(ParamServer(self.params1, VEHICLE_SYSID, MCU1_COMPID), self.mav1),
                              (ParamServer(self.params2, VEHICLE_SYSID, MCU2_COMPID), self.mav2)]
        self.commands = CommandHandler(VEHICLE_SYSID, MCU1_COMPID, on_arm=self._on_arm,
                                       on_land=self.mcu1.land, on_setpoint=self._on_setpoint,
                                       armed=True)
        self.vision_errors: list[float] = []
        self._fixes_flushed_us = 0
        # End-to-end timing of each fix (timing.json): see `_lateral`.
        self.frame_arrival_us: dict[int, int] = {}
        self._fix_path: dict[int, tuple[int, int, int, int]] = {}
        self.end_to_end: list[tuple[int, int, int, int, int, int]] = []
        self.gcs_heartbeats = 0
        self._telemetry_tick = 0

        # Position source → MCU2.
        self.position_source = cfg.session.position_source
        self.ideal_measurements = 0
        if self.position_source == "ideal":
            ideal = cfg.ideal_sensor
            self.ideal = IdealPositionSensor(ideal.noise_m, child_rng(seed, "ideal_sensor"))
            self.position_link = self._link("position_source",
                                            LinkConfig(propagation_us=ideal.latency_us))
        else:
            cam = cfg.camera
            opts = RenderOptions(pixel_noise_px=cam.pixel_noise_px, image_noise=cam.image_noise,
                                 blur_sigma_px=cam.blur_sigma_px,
                                 brightness_gain=cam.brightness_gain,
                                 brightness_offset=cam.brightness_offset)
            self.rig = StereoRig.paper_default(options=opts)
            self.render_rng = child_rng(seed, "camera")
            self.video_link = self._link("video", cfg.video_link)
            w, h = self.rig.left.width, self.rig.left.height
            self.frame_bytes = 2 * w * h * cam.bytes_per_pixel
            self.truth_at_exposure: dict[int, tuple[float, float, float]] = {}

        # The task table.
        self.truth = TruthLog(self.out / "truth.csv" if self.out else None)
        s.add_periodic("physics", dt_us, self.plant.step, phase_us=dt_us, priority=PRIO_PHYSICS,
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
        self.lateral_task = s.add_triggered("lateral_loop", self._lateral, priority=PRIO_CONTROL)
        s.add_periodic("telemetry", TELEMETRY_PERIOD_US, self._telemetry, view=self.mcu2_clock,
                       phase_us=TELEMETRY_PERIOD_US // 2, priority=PRIO_CONTROL)
        self.truth_sink = truth_sink
        if truth_sink is not None:
            # Simulator-truth port for analysis tools: HIL_STATE_QUATERNION at 50 Hz — a
            # separate port, never the modem (the vehicle's controllers never see it).
            self.mav_truth = mavlink2.MAVLink(None, VEHICLE_SYSID, 200)
            s.add_periodic("truth_port", 20_000, self._truth_out, priority=PRIO_LOG,
                           record=False)
        truth_period = int(round(1e6 / cfg.session.truth_rate_hz))
        # Rows are stamped with the plant's own time: on WallClock a late release still
        # labels the state with the instant it describes.
        s.add_periodic("truth_log", truth_period,
                       lambda t: self.truth.row(self.plant.t_us, self.plant),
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

    def _imu_sample(self, t_us: int) -> None:
        p = self.plant
        sample = self.imu.sample(t_us, p.rates, p.specific_force, p.rotation())
        self.imu_wire.write(t_us, encode(sample, self.imu_scales))

    def _ideal_fix(self, t_us: int) -> None:
        meas = self.ideal.measure(t_us, self.plant.pos)
        self.ideal_measurements += 1
        for t in self.position_link.send(t_us, 0):
            self.sched.trigger(self.lateral_task, t, meas)

    def _expose(self, t_us: int) -> None:
        """Camera exposure: render the pair the aircraft's cameras see now."""
        p = self.plant
        left, right = self.rig.render_pair(np.array(p.rotation()), np.array(p.pos),
                                           self.render_rng)
        self.truth_at_exposure[t_us] = tuple(p.pos)
        if len(self.truth_at_exposure) > 1000:  # fixes that never came back
            del self.truth_at_exposure[min(self.truth_at_exposure)]
        for t in self.video_link.send(t_us, self.frame_bytes):
            self.sched.at(t, self._frame_arrives, t_us, left, right, priority=PRIO_DELIVERY)

    def _frame_arrives(self, exposure_us: int, left: np.ndarray, right: np.ndarray) -> None:
        self.frame_arrival_us[exposure_us] = self.clock.now_us()
        if len(self.frame_arrival_us) > 1000:
            del self.frame_arrival_us[min(self.frame_arrival_us)]
        if self.frame_sink is not None:
            self.frame_sink(exposure_us, self.clock.now_us(), left, right)

    def _log_fix(self, now_us: int, meas: PositionMeasurement) -> None:
        if self.fixes_csv:
            x, y, z = meas.position_m
            self.fixes_csv.write(f"{meas.exposure_us / 1e6!r},{now_us / 1e6!r},{x!r},{y!r},"
                                 f"{z!r},{meas.source}\n")
            if now_us - self._fixes_flushed_us >= 100_000:
                self.fixes_csv.flush()
                self._fixes_flushed_us = now_us

    def _lateral(self, t_us: int, meas: PositionMeasurement) -> None:
        self._log_fix(t_us, meas)
        local = self.mcu2_clock.local_us
        stamped = PositionMeasurement(local(meas.exposure_us), meas.position_m, meas.yaw_rad,
                                      meas.source)
        self.mcu2.lateral_loop(local(t_us), stamped)
        path = self._fix_path.pop(meas.exposure_us, None)
        if path is not None:
            # exposure, frame at the ground PC, fix sent, fix delivered, loop start, PWM written
            self.end_to_end.append((*path, t_us, self.clock.now_us()))

    def _truth_out(self, t_us: int) -> None:
        p = self.plant
        rec = VehicleTruth(t_us, tuple(p.pos), tuple(p.vel), tuple(p.q), tuple(p.rates),
                           tuple(p.specific_force))
        assert self.truth_sink is not None
        self.truth_sink(bytes(mm.truth_to_msg(rec).pack(self.mav_truth)))

    # -- the radio -------------------------------------------------------------------------
    def radio_receive(self, send_us: int, frame: bytes) -> None:
        """Uplink: a datagram the ground station sent at `send_us` enters the modem model."""
        for t in self.modem_up.send(send_us, len(frame)):
            self.sched.at(t, self._uplink_arrives, frame, send_us, priority=PRIO_DELIVERY)

    def _uplink_arrives(self, frame: bytes, send_us: int = 0) -> None:
        now = self.clock.now_us()
        if self.tlog is not None:
            self.tlog.write(now, frame)
        for msg in self.radio.feed(frame, end_of_datagram=True):
            kind = msg.get_type()
            self.uplink_counts[kind] = self.uplink_counts.get(kind, 0) + 1
            if kind == "VISION_POSITION_ESTIMATE":
                try:
                    meas = mm.msg_to_vision_position(msg)
                except ValueError:
                    self.uplink_counts["rejected"] = self.uplink_counts.get("rejected", 0) + 1
                    continue
                truth = self.truth_at_exposure.pop(meas.exposure_us, None) \
                    if self.position_source == "stereo" else None
                if truth is not None:  # for the summary only: the MCUs never see truth
                    self.vision_errors.append(math.dist(meas.position_m, truth))
                arrival = self.frame_arrival_us.pop(meas.exposure_us, None)
                if arrival is not None:
                    self._fix_path[meas.exposure_us] = (meas.exposure_us, arrival, send_us, now)
                self.sched.trigger(self.lateral_task, now, meas)
            elif kind == "HEARTBEAT":
                self.gcs_heartbeats += 1
            elif kind == "TIMESYNC":
                req = mm.msg_to_timesync(msg)
                reply = mm.timesync_reply(req, self.mcu2_clock.local_us(now))
                if reply is not None:
                    self._downlink(now, self.mav2, mm.timesync_to_msg(reply))
            elif kind.startswith("PARAM_"):
                for server, mav in self.param_servers:
                    for reply in server.handle(msg):
                        self._downlink(now, mav, reply)
            elif kind in ("COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"):
                for reply in self.commands.handle(msg):
                    self._downlink(now, self.mav1, reply)

    def _on_arm(self, armed: bool) -> None:
        self.mcu1.set_armed(armed)
        self.mcu2.set_armed(armed)

    def _on_setpoint(self, target: Any) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: the new setpoint becomes the SP_* parameters, so
        what a GCS reads back is what the MCUs fly."""
        pos, yaw = target.merged((self.params2["SP_X"], self.params2["SP_Y"],
                                  self.params1["SP_Z"]), self.params1["SP_YAW"])
        values = {"SP_X": pos[0], "SP_Y": pos[1], "SP_Z": pos[2], "SP_YAW": yaw}
        for name, v in values.items():
            table = self.params2 if name in self.params2 else self.params1
            reason = table.check(name, v)
            if reason:
                raise ValueError(f"{name}: {reason}")
        for name, v in values.items():
            (self.params2 if name in self.params2 else self.params1).set(name, v)

    def _downlink(self, t_us: int, mav: mavlink2.MAVLink, msg: Any) -> None:
        frame = bytes(msg.pack(mav))
        if self.tlog is not None:
            self.tlog.write(t_us, frame)
        for t in self.modem_down.send(t_us, len(frame)):
            if self.downlink_sink is not None:
                self.sched.at(t, self.downlink_sink, t, frame, priority=PRIO_DELIVERY)

    def _telemetry(self, t_us: int) -> None:
        """10 Hz downlink: ATTITUDE every tick, LOCAL_POSITION_NED at 5 Hz, SERVO_OUTPUT_RAW
        at 2 Hz, HEARTBEAT of both MCUs at 1 Hz — about 1 kB/s, a fifth of a 57 600-baud
        modem."""
        k = self._telemetry_tick
        self._telemetry_tick += 1
        est = self.mcu1.estimator
        if est.initialised:
            att = AttitudeEstimate(t_us, est.euler, est.euler_rates)
            self._downlink(t_us, self.mav1, mm.attitude_to_msg(att))
        if k % 2 == 0 and self.mcu2.last_estimate is not None:
            e = self.mcu2.last_estimate
            lp = LocalPosition(t_us, e.position, e.velocity)
            self._downlink(t_us, self.mav2, mm.local_position_to_msg(lp))
        if k % 5 == 0:
            self._downlink(t_us, self.mav1, mm.motor_outputs_to_msg(
                MotorOutputs(t_us, tuple(self.plant.pwm))))
        if k % 10 == 0:
            armed = self.mcu1.armed
            hb = Heartbeat("octorotor", armed=armed, state="active" if armed else "standby")
            self._downlink(t_us, self.mav1, mm.heartbeat_to_msg(hb))
            self._downlink(t_us, self.mav2, mm.heartbeat_to_msg(hb))

    def close(self) -> None:
        """Close logs and buses (idempotent)."""
        self.truth.close()
        if self.fixes_csv:
            self.fixes_csv.close()
            self.fixes_csv = None
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
        self.imu_wire.close()
        self.can_1to2.close()
        self.can_2to1.close()
