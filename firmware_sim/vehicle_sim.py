"""The vehicle side of a session: plant, IMU, MCU1, MCU2, stereo rig and MCU2's modem radio.

Everything on the aircraft as tasks of one rate scheduler: IMU → serial line → MCU1 (50 Hz),
MCU1 ↔ MCU2 over the CAN bus, the MCUs' PWM outputs → motors, the cameras exposing every 55 ms
and their frames leaving on the USB video link, and the radio on MCU2 — the vehicle's end of
the modem — that carries MCU2's traffic and MCU1's telemetry as MAVLink 2 bytes through the
modem link model in both directions, logging every frame that crosses it (`modem.tlog`,
stamped with session µs: downlink frames when they leave, uplink frames when they arrive).

The vehicle never knows how the ground station is reached: frames go to `frame_sink`,
downlink bytes to `downlink_sink`, and uplink bytes come in through `radio_receive`. The
session wires these to an in-process ground station or to sockets. The radio is paired with
the ground station's radio (`modem_up`, whose transmit queue the station paces); frames from
any other transmitter on the channel (`radio_receive(..., paired=False)`) have their own
airtime and transmit buffer (`modem_up_unpaired`) and their own ledger. What the radio sends
down is queued by class in `downlink_queue` (`firmware_sim.downlink_scheduler`), at the
telemetry rates `telemetry_plan` fitted to the modem.

`cfg` is the session's configuration tree (`tools.config.SessionConfig`), used by attribute:
firmware_sim does not import tools.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.downlink_scheduler import DownlinkScheduler
from firmware_sim.events import EventLog, FailsafeEvent
from firmware_sim.faults import in_windows, windows_us
from firmware_sim.health import VehicleHealth
from firmware_sim.imu_frame import ImuFrameDecoder, ImuScales, encode
from firmware_sim.mavlink_commands import CommandHandler
from firmware_sim.mavlink_params import ParamServer, ParamTable
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.rng import child_rng  # noqa: F401 - re-exported: sessions import it here
from firmware_sim.telemetry_plan import telemetry_plan
from firmware_sim.vehicle.airframe import draw_airframe
from firmware_sim.vehicle.camera_rig import build_rig
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.ideal_position_sensor import IdealPositionSensor
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.pilot import HumanPilot
from firmware_sim.vehicle.rotors import motor_maps, wrench_matrix
from protocol import mavlink_mapping as mm
from protocol import signing as mavsign
from protocol.clock import ClockView, SimClock
from protocol.frames import wrap_pi
from protocol.link import Channel, Link, LinkConfig
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.modem_sender import WakeTimer
from protocol.modem_traffic import MCU1_COMPID, MCU2_COMPID, VEHICLE_SYSID
from protocol.plausibility import check_uplink
from protocol.records import AttitudeEstimate, PositionMeasurement, TargetSighting
from protocol.rejections import IngressLedger, Rejected
from protocol.scheduler import (
    PRIO_CAMERA,
    PRIO_CONTROL,
    PRIO_DELIVERY,
    PRIO_LOG,
    PRIO_PHYSICS,
    PRIO_SENSOR,
    Scheduler,
)
from protocol.stats import AxisErrors, FoldingFloats, FoldingRows, HoverAccumulator
from protocol.target import TargetGeometry
from protocol.telemetry_records import (
    LocalPosition,
    MotorOutputs,
    StatusText,
    VehicleTruth,
)
from protocol.tlog import TlogWriter
from protocol.transports import InMemoryPair
from protocol.wire import CanWire, SerialWire

# VEHICLE_SYSID = 1; MCU1_COMPID = 1 (MAV_COMP_ID_AUTOPILOT1: attitude/altitude controller);
# MCU2_COMPID = 2 (the lateral controller, owner of the radio): protocol/modem_traffic.py.

TRUTH_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "psi_rad",
                 "theta_rad", "phi_rad", "p_rad_s", "q_rad_s", "r_rad_s"] + [
                     f"pwm{i}_us" for i in range(1, 9)]

# A watchdog release later than this (a stalled host, WallClock) does not judge staleness.
STALL_US = 10_000
# Downlink schedule, in 10 Hz telemetry ticks: (message, every n-th tick).
TELEMETRY_PERIOD_US = 100_000
#: Every log file is flushed to the OS at least this often (session µs).
LOG_FLUSH_PERIOD_US = 100_000


def _end_to_end_series(rows: np.ndarray) -> list[np.ndarray]:
    """What folding keeps of end-to-end rows (exposure, arrival, sent, delivered, start,
    end): the 5 stage durations and the total, in µs (tools.timing_report.STAGES order)."""
    return [*(rows[:, i + 1] - rows[:, i] for i in range(5)), rows[:, 5] - rows[:, 0]]


class TruthLog:
    """truth.csv writer plus the flight's running hover figures (bounded memory).

    The file is handed to the OS at least every 100 ms of session time (the vehicle's
    `log_flush` task, and here by row time), so a killed process leaves every row but the last
    ≤ 100 ms (the last line may be cut short). The hover figures of summary.json are
    accumulated row by row (`protocol.stats.HoverAccumulator`): a 1-hour flight keeps no
    per-row lists in memory.
    """

    def __init__(self, path: Path | None, flush_every_us: int = 100_000,
                 hover: HoverAccumulator | None = None) -> None:
        self.f = open(path, "w", encoding="ascii", newline="") if path else None
        if self.f:
            self.f.write(",".join(TRUTH_COLUMNS) + "\n")
        self.flush_every_us = flush_every_us
        self._last_flush = 0
        self.hover = hover
        self.rows = 0

    def row(self, t_us: int, plant: Aircraft) -> None:
        psi, th, ph = plant.euler()
        vals = [t_us / 1e6, *plant.pos, *plant.vel, psi, th, ph, *plant.rates]
        self.rows += 1
        if self.hover is not None:
            self.hover.add(t_us / 1e6, plant.pos, th, ph)
        if self.f:
            self.f.write(",".join(repr(float(v)) for v in vals) + ","
                         + ",".join(str(p) for p in plant.pwm) + "\n")
            if t_us - self._last_flush >= self.flush_every_us:
                self.flush()
                self._last_flush = t_us

    def flush(self) -> None:
        """Hand the buffered rows to the OS (no fsync: a killed process loses nothing
        the OS has; see docs/durable_logs.md)."""
        if self.f:
            self.f.flush()

    def close(self) -> None:
        if self.f:
            self.f.close()
            self.f = None


class VehicleSim:
    """The aircraft and its two microcontrollers on one scheduler."""

    def __init__(self, cfg: Any, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[[int, int, tuple, tuple], None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None,
                 signing_key: bytes | None = None) -> None:
        """`signing_key` (32 bytes, `protocol.signing`): the radio refuses uplink frames
        that are unsigned, wrongly signed or replayed (counted in `uplink_ledger`)."""
        self.cfg = cfg
        self.sched = sched
        self.clock = sched.clock
        self.out = out_dir
        self.frame_sink = frame_sink
        # exposure_sink(exposure_us, R_world_body, p_world_body, blank, arrivals_us): set by
        # a realtime vehicle process that renders in a separate process (render_worker), so
        # that rendering never holds up the MCU tasks; None renders here, in line.
        self.exposure_sink: Callable[..., None] | None = None
        self.downlink_sink = downlink_sink
        seed = cfg.session.seed
        s = sched

        # Plant.
        dt_us = int(round(1e6 / cfg.session.physics_rate_hz))
        # The true airframe ([plant]) is not the nominal model ([vehicle], [rotors]) the
        # MCUs are built on: seeded draws within tolerances, and fixed offsets.
        self.airframe = draw_airframe(cfg.vehicle, cfg.rotors, cfg.plant,
                                      child_rng(seed, "plant"))
        self.plant = Aircraft(cfg.vehicle, cfg.rotors, dt_us, self.airframe)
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
        # Failsafe events (summary.json events[]), each also a STATUSTEXT down the modem.
        self.events = EventLog(self.clock.now_us, self._event_downlink)
        fs = cfg.failsafe
        self.mcu1 = Mcu1(cfg.mcu1, cfg.control, cfg.vehicle,
                         MainRotorMixer(wrench_matrix(cfg.vehicle, cfg.rotors), maps), scales,
                         self.plant.set_pwm,
                         self.can_1to2.send, sc.setpoint_m, math.radians(sc.setpoint_yaw_deg),
                         math.atan2(field[1], field[0]), failsafe=fs,
                         on_event=self.events.sink("mcu1"))
        # Where the target's gravity centre stands in the scenario (both sides know the
        # target, as the paper's team did): MCU2 turns sightings into positions with it.
        self.target_centre = np.asarray(TargetGeometry().centre_m, dtype=float)
        self.mcu2 = Mcu2(cfg.mcu2, cfg.control, cfg.vehicle, maps, self.plant.set_pwm,
                         self.can_2to1.send, sc.setpoint_m, failsafe=fs,
                         on_event=self.events.sink("mcu2"),
                         target_centre_m=tuple(self.target_centre.tolist()))
        self.link_monitor = LinkMonitor(int(round(fs.link_lost_s * 1e6)), fs.enabled)
        self._radio_event = self.events.sink("radio")
        # Injected faults ([faults]), as µs windows of session time.
        fl = cfg.faults
        self._camera_blackout = windows_us(fl.camera_blackout_s)
        self._imu_dropout = windows_us(fl.imu_dropout_s)
        self._imu_implausible = windows_us(fl.imu_implausible_s)
        self.imu = Imu(cfg.imu, child_rng(seed, "imu"))
        self.imu_scales = scales
        if cfg.mcu1.alignment_s > 0:
            self.mcu1.align(self._alignment_samples(cfg.mcu1.alignment_s))
        self.imu_wire = SerialWire(self._link("imu_serial", cfg.imu_link), s,
                                   lambda t, b: self.mcu1.on_imu_bytes(
                                       self.mcu1_clock.local_us(t), b),
                                   url=cfg.imu.serial_url)

        self.mav1 = mavlink2.MAVLink(None, VEHICLE_SYSID, MCU1_COMPID)
        self.mav2 = mavlink2.MAVLink(None, VEHICLE_SYSID, MCU2_COMPID)
        # The radio on MCU2: the vehicle's end of the modem.
        self.modem_up = self._link("modem_up", cfg.modem)
        self.modem_down = self._link("modem_down", cfg.modem)
        # Another transmitter heard on the channel: its own airtime and transmit buffer
        # (made when the first one is heard).
        self.modem_up_unpaired: Link | None = None
        self.downlink_queue = DownlinkScheduler(cfg.modem, cfg.downlink)
        self._downlink_wake = WakeTimer(s, self._downlink_tick)
        self.telemetry_plan = telemetry_plan(cfg.modem.baud, cfg.modem.bits_per_byte,
                                             cfg.downlink.telemetry_share)
        self.tlog = TlogWriter(self.out / "modem.tlog") if self.out else None
        # The fixes MCU2 received (what the paper's Fig. 8 plots), flushed like truth.csv.
        self.fixes_csv = open(self.out / "fixes.csv", "w", encoding="ascii") if self.out \
            else None
        if self.fixes_csv:
            self.fixes_csv.write("exposure_s,received_s,x_m,y_m,z_m,source\n")
        self._rx_side, self._rx_feed = InMemoryPair("radio")
        self.radio = MavlinkEndpoint(self._rx_side, VEHICLE_SYSID, MCU2_COMPID)
        self.signing = signing_key is not None
        if signing_key is not None:
            # SimClock sessions start at a fixed timestamp (bit-identical logs); realtime at
            # the wall clock, so frames recorded in an earlier session are stale.
            ts = mavsign.LOCKSTEP_TIMESTAMP if isinstance(self.clock, SimClock) else \
                mavsign.wallclock_timestamp()
            mavsign.enable(self.radio.mav, signing_key, timestamp=ts, sign_outgoing=False)
        self.uplink_counts: dict[str, int] = {}
        # Every uplink input judged once: accepted, or rejected by cause (summary rejected{}).
        self.uplink_ledger = IngressLedger("modem_up")
        self.unpaired_ledger = IngressLedger("modem_up_unpaired")
        self.uplink_internal_errors = 0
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
        # What a GCS sees of the vehicle's health, mode and landed state (SYS_STATUS, …).
        self.health = VehicleHealth(self.mcu1, self.mcu2, self.link_monitor, self.radio,
                                    cfg.session.position_source)
        self.commands = CommandHandler(VEHICLE_SYSID, MCU1_COMPID, on_arm=self._on_arm,
                                       on_land=self._on_land, on_setpoint=self._on_setpoint,
                                       armed=True, can_arm=self.health.can_arm)
        self._sender = ""  # "sysid:compid" of the uplink message being handled (events)
        # Bounded: the oldest entries fold into statistics (protocol.stats) in long sessions.
        self.vision_errors = FoldingFloats()  # m; percentiles to 0.1 % once folded
        self.attitude_errors = AxisErrors(("psi", "theta", "phi"))  # rad
        self._truth_at_imu: tuple[int, tuple[float, float, float]] | None = None
        self.sighting_errors = FoldingFloats()  # m, body frame (LANDING_TARGET fixes)
        self._fixes_flushed_us = 0
        # End-to-end timing of each fix (timing.json): see `_lateral`.
        self.frame_arrival_us: dict[int, int] = {}
        self._fix_path: dict[int, tuple[int, int, int, int]] = {}
        self.end_to_end = FoldingRows(_end_to_end_series)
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
        if cfg.video_streams:
            cam = cfg.camera
            self.rig = build_rig(cfg.cameras, cam.render_options())
            self.render_rng = child_rng(seed, "camera")
            self.video_link = self._link("video", cfg.video_link)
            self.frame_bytes = self.rig.frame_bytes(cam.bytes_per_pixel)
            self.truth_at_exposure: dict[int, tuple[tuple[float, float, float],
                                                    np.ndarray]] = {}

        # The task table.
        self.truth = TruthLog(self.out / "truth.csv" if self.out else None,
                              hover=HoverAccumulator(sc.setpoint_m, cfg.session.settle_window_s,
                                                     cfg.session.settle_tolerance_m))
        s.add_periodic("physics", dt_us, self.plant.step, phase_us=dt_us, priority=PRIO_PHYSICS,
                       batch=True)
        s.add_periodic("imu", cfg.imu.period_us, self._imu_sample, phase_us=cfg.imu.phase_us,
                       priority=PRIO_SENSOR)
        if sc.altitude == "manual":
            # The paper's flight: a pilot on the throttle by radio, vision for x–y only.
            self.pilot = HumanPilot(cfg.pilot, sc.setpoint_m[2],
                                    cfg.vehicle.mass_kg * cfg.vehicle.gravity_m_s2)
            self.rc_link = self._link("rc", LinkConfig(propagation_us=cfg.pilot.rc_latency_us))
            s.add_periodic("pilot", int(round(1e6 / cfg.pilot.rate_hz)), self._pilot,
                           priority=PRIO_SENSOR, record=False)
        self._attitude_task = s.add_periodic(
            "attitude_loop", int(round(1e6 / cfg.mcu1.loop_rate_hz)), self._attitude,
            phase_us=cfg.mcu1.loop_phase_us, view=self.mcu1_clock, priority=PRIO_CONTROL)
        if self.position_source == "ideal":
            s.add_periodic("position_source", cfg.ideal_sensor.period_us, self._ideal_fix,
                           phase_us=cfg.ideal_sensor.phase_us, priority=PRIO_SENSOR)
        if cfg.video_streams:
            s.add_periodic("camera", cfg.camera.period_us, self._expose,
                           phase_us=cfg.camera.phase_us, priority=PRIO_CAMERA)
        self.lateral_task = s.add_triggered("lateral_loop", self._lateral, priority=PRIO_CONTROL)
        s.add_periodic("telemetry", TELEMETRY_PERIOD_US, self._telemetry, view=self.mcu2_clock,
                       phase_us=TELEMETRY_PERIOD_US // 2, priority=PRIO_CONTROL)
        # MCU2's failsafe timer: vision staleness and the modem-link monitor. It changes
        # nothing until a failsafe fires, so a flight without one is unchanged by it.
        self._watchdog_task = s.add_periodic(
            "failsafe_watchdog", fs.watchdog_period_us, self._watchdog, view=self.mcu2_clock,
            phase_us=fs.watchdog_period_us // 2, priority=PRIO_CONTROL, record=False)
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
        # Durable logs: every log file is handed to the OS at least every 100 ms of session
        # time, so a killed session leaves all but its last ≤ 100 ms (docs/durable_logs.md).
        # Not recorded, and it touches no flight state: the flight is the same without it.
        s.add_periodic("log_flush", LOG_FLUSH_PERIOD_US, lambda t: self.flush_logs(),
                       phase_us=LOG_FLUSH_PERIOD_US, priority=PRIO_LOG, record=False)

    # -- wiring ----------------------------------------------------------------------------
    def _link(self, name: str, config: LinkConfig, channel: Channel | None = None) -> Link:
        link = Link(name, config, seed=self.cfg.session.seed, channel=channel)
        self.links[name] = link
        return link

    def _to_mcu1_can(self, t_us: int, msg: Any) -> None:
        self.mcu1.on_can(self.mcu1_clock.local_us(t_us), msg)

    def _to_mcu2_can(self, t_us: int, msg: Any) -> None:
        self.mcu2.on_can(self.mcu2_clock.local_us(t_us), msg)

    def _alignment_samples(self, seconds: float) -> list:
        """The IMU's frames while the aircraft stands still at its start pose before the
        flight (session times < 0), as MCU1 decodes them: the ground alignment's input."""
        p = self.plant
        R = p.rotation()
        g = p.g
        at_rest = [R[2][0] * g, R[2][1] * g, R[2][2] * g]  # Rᵀ (0, 0, g)
        period = self.cfg.imu.period_us
        n = max(2, int(round(seconds * 1e6 / period)))
        decoder = ImuFrameDecoder(self.imu_scales)
        out = []
        for k in range(n):
            s = self.imu.sample(-(n - k) * period, [0.0, 0.0, 0.0], at_rest, R)
            out += decoder.feed(encode(s, self.imu_scales))
        return out

    def _imu_sample(self, t_us: int) -> None:
        p = self.plant
        self._truth_at_imu = (t_us & 0xFFFFFFFF, p.euler())  # for `attitude_errors` only
        sample = self.imu.sample(t_us, p.rates, p.specific_force, p.rotation())
        if self._imu_dropout and in_windows(t_us, self._imu_dropout):
            return  # injected fault: the IMU is silent
        if self._imu_implausible and in_windows(t_us, self._imu_implausible):
            spin = math.radians(self.cfg.faults.imu_fault_gyro_dps)
            sample = type(sample)(sample.t_us, (spin, *sample.gyro_rad_s[1:]),
                                  sample.accel_m_s2, sample.mag_gauss)
        self.imu_wire.write(t_us, encode(sample, self.imu_scales))

    def _pilot(self, t_us: int) -> None:
        """The pilot looks at the aircraft and moves the stick; the RC frame reaches MCU1."""
        u = self.pilot.throttle(t_us, self.plant.pos[2], self.plant.vel[2])
        if u is None:
            return
        for t in self.rc_link.send(t_us, 0):
            self.sched.at(t, self._rc_arrives, u, priority=PRIO_DELIVERY)

    def _rc_arrives(self, thrust_n: float) -> None:
        self.mcu1.on_rc_throttle(self.mcu1_clock.local_us(self.clock.now_us()), thrust_n)

    def _ideal_fix(self, t_us: int) -> None:
        meas = self.ideal.measure(t_us, self.plant.pos)
        if self._camera_blackout and in_windows(t_us, self._camera_blackout):
            return  # injected fault: no fix
        self.ideal_measurements += 1
        for t in self.position_link.send(t_us, 0):
            self.sched.trigger(self.lateral_task, t, meas)

    def _expose(self, t_us: int) -> None:
        """Camera exposure: render the pair the aircraft's cameras see now (or, with an
        `exposure_sink`, hand the pose to whatever renders and delivers it elsewhere)."""
        p = self.plant
        blank = bool(self._camera_blackout and in_windows(t_us, self._camera_blackout))
        self.truth_at_exposure[t_us] = (tuple(p.pos), np.array(p.rotation()))
        if len(self.truth_at_exposure) > 1000:  # fixes that never came back
            del self.truth_at_exposure[min(self.truth_at_exposure)]
        arrivals = self.video_link.send(t_us, self.frame_bytes)
        images: tuple[np.ndarray, ...] | None = None
        if self.exposure_sink is not None:
            # bookkeeping only below: the images travel on their own
            self.exposure_sink(t_us, p.rotation(), tuple(p.pos), blank, arrivals)
        else:
            images = self.rig.render(np.array(p.rotation()), np.array(p.pos), self.render_rng)
            if blank:  # injected: lens covered
                images = tuple(np.zeros_like(im) for im in images)
        for t in arrivals:
            self.sched.at(t, self._frame_arrives, t_us, images, priority=PRIO_DELIVERY)

    def _frame_arrives(self, exposure_us: int, images: tuple[np.ndarray, ...] | None) -> None:
        self.frame_arrival_us[exposure_us] = self.clock.now_us()
        if len(self.frame_arrival_us) > 1000:
            del self.frame_arrival_us[min(self.frame_arrival_us)]
        if self.frame_sink is not None and images is not None:
            self.frame_sink(exposure_us, self.clock.now_us(), images, self.rig.camera_ids)

    def _log_fix(self, now_us: int, meas: PositionMeasurement) -> None:
        if self.fixes_csv:
            x, y, z = meas.position_m
            self.fixes_csv.write(f"{meas.exposure_us / 1e6!r},{now_us / 1e6!r},{x!r},{y!r},"
                                 f"{z!r},{meas.source}\n")
            if now_us - self._fixes_flushed_us >= 100_000:
                self.fixes_csv.flush()
                self._fixes_flushed_us = now_us

    def _lateral(self, t_us: int, meas: PositionMeasurement | TargetSighting) -> None:
        local = self.mcu2_clock.local_us
        stamped = dataclasses.replace(meas, exposure_us=local(meas.exposure_us))
        used = self.mcu2.lateral_loop(local(t_us), stamped)
        if used is not None:
            self._log_fix(t_us, dataclasses.replace(used, exposure_us=meas.exposure_us))
            self._score_fix(meas, used)
        path = self._fix_path.pop(meas.exposure_us, None)
        if path is not None:
            # exposure, frame at the ground PC, fix sent, fix delivered, loop start, PWM written
            self.end_to_end.append((*path, t_us, self.clock.now_us()))

    def _score_fix(self, rec: PositionMeasurement | TargetSighting,
                   used: PositionMeasurement) -> None:
        """Vision's error against truth at the exposure — for the summary only (the MCUs
        never see truth): of the position MCU2 flew on and, for a sighting, of the body-frame
        measurement itself (vision alone, without the attitude's share)."""
        truth = self.truth_at_exposure.pop(rec.exposure_us, None) \
            if self.position_source == "stereo" else None
        if truth is None:
            return
        pos, R = truth
        self.vision_errors.append(math.dist(used.position_m, pos))
        if isinstance(rec, TargetSighting):
            rel = self.target_centre - np.asarray(pos)
            body = R.T @ rel  # the centre in the true body frame
            self.sighting_errors.append(math.dist(rec.position_body_m, body.tolist()))

    def _truth_out(self, t_us: int) -> None:
        p = self.plant
        rec = VehicleTruth(t_us, tuple(p.pos), tuple(p.vel), tuple(p.q), tuple(p.rates),
                           tuple(p.specific_force))
        assert self.truth_sink is not None
        self.truth_sink(bytes(mm.truth_to_msg(rec).pack(self.mav_truth)))

    # -- the radio -------------------------------------------------------------------------
    def radio_receive(self, send_us: int, frame: bytes, paired: bool = True) -> None:
        """Uplink: a datagram sent at `send_us` enters the modem model — from the paired
        ground radio (the station, which paces its sends to the wire), or, `paired=False`,
        from another transmitter on the channel (own airtime, own buffer, own ledger)."""
        link = self.modem_up
        if not paired:
            if self.modem_up_unpaired is None:
                self.modem_up_unpaired = self._link("modem_up_unpaired", self.cfg.modem,
                                                    Channel())
            link = self.modem_up_unpaired
        for t in link.send(send_us, len(frame)):
            self.sched.at(t, self._uplink_guarded, frame, send_us, paired,
                          priority=PRIO_DELIVERY)

    def _uplink_guarded(self, frame: bytes, send_us: int = 0, paired: bool = True) -> None:
        """Hostile input must never stop the vehicle: a handler that still raises on a
        message that passed the checks is counted (`uplink_internal_errors`), not fatal."""
        try:
            self._uplink_arrives(frame, send_us, paired)
        except Exception:  # noqa: BLE001 - counted and reported in summary.json
            self.uplink_internal_errors += 1

    def _uplink_plausible(self, msg: Any, now_us: int, ledger: IngressLedger) -> bool:
        """Source, target and plausibility checks (`protocol.plausibility`), counted."""
        try:
            check_uplink(msg, now_us, self.cfg.plausibility, VEHICLE_SYSID,
                         (MCU1_COMPID, MCU2_COMPID))
        except Rejected as rej:
            ledger.reject(rej.cause)
            return False
        ledger.accept()
        return True

    def _uplink_arrives(self, frame: bytes, send_us: int = 0, paired: bool = True) -> None:
        now = self.clock.now_us()
        ledger = self.uplink_ledger if paired else self.unpaired_ledger
        if self.tlog is not None:
            self.tlog.write(now, frame)
        msgs = self.radio.feed(frame, end_of_datagram=True)
        if not msgs:  # nothing decodable: one rejection, for the datagram's first failure
            ledger.reject(self.radio.last_datagram_cause or "junk")
        for msg in msgs:
            if not self._uplink_plausible(msg, now, ledger):
                continue
            silence = self.link_monitor.on_message(now)
            if silence is not None:
                self._radio_event("modem_restored", "resume", silence)
            kind = msg.get_type()
            self._sender = f"{msg.get_srcSystem()}:{msg.get_srcComponent()}"
            self.uplink_counts[kind] = self.uplink_counts.get(kind, 0) + 1
            if kind in ("VISION_POSITION_ESTIMATE", "LANDING_TARGET"):
                try:
                    meas = (mm.msg_to_vision_position(msg) if kind == "VISION_POSITION_ESTIMATE"
                            else mm.msg_to_target_sighting(msg))
                except ValueError:  # unreachable after the checks; kept as a guard
                    self.uplink_internal_errors += 1
                    continue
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
                for (server, mav), source in zip(self.param_servers, ("mcu1", "mcu2"),
                                                 strict=True):
                    before = server.table.as_dict()
                    for reply in server.handle(msg):
                        self._downlink(now, mav, reply)
                    self._command_event(source, "param_set", before, server.table)
            elif kind in ("COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"):
                for reply in self.commands.handle(msg):
                    self._downlink(now, self.mav1, reply)

    def _on_arm(self, armed: bool) -> None:
        self.mcu1.set_armed(armed)
        self.mcu2.set_armed(armed)
        self.events.command("mcu1", "arm" if armed else "disarm", {"from": self._sender})

    def _on_land(self) -> None:
        if not self.mcu1.landing:
            self.events.command("mcu1", "land", {"from": self._sender})
        self.mcu1.land()

    def _command_event(self, source: str, action: str, before: dict, *tables: Any) -> None:
        """summary.json events[]: the parameters an accepted command changed, if any."""
        changed = {n: v for t in tables for n, v in t.as_dict().items() if before.get(n) != v}
        if changed:
            self.events.command(source, action, {**changed, "from": self._sender})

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
        before = {**self.params1.as_dict(), **self.params2.as_dict()}
        for name, v in values.items():
            (self.params2 if name in self.params2 else self.params1).set(name, v)
        self._command_event("mcu1", "setpoint", before, self.params1, self.params2)

    @staticmethod
    def _on_time(task: Any, local_us: int) -> bool:
        """False for a release the host ran more than `STALL_US` late (WallClock only): a
        catch-up after the emulator's own process stalled, when every input is late too —
        the failsafe watchdogs skip it rather than mistake the host for a failed sensor."""
        return local_us - task.local_deadline(task.k) <= STALL_US

    def _attitude(self, t_us: int) -> None:
        local = self.mcu1_clock.local_us(t_us)
        self.mcu1.attitude_loop(local, self._on_time(self._attitude_task, local))
        est = self.mcu1.estimator
        if est.initialised and self._truth_at_imu is not None and \
                est.t_us == self._truth_at_imu[0]:
            # MCU1's estimate for this IMU sample against the truth at the sample's instant
            # (summary.json attitude_error_deg; the MCUs never see truth).
            self.attitude_errors.add([wrap_pi(e - t) for e, t in
                                      zip(est.euler, self._truth_at_imu[1], strict=True)])

    def _watchdog(self, t_us: int) -> None:
        """MCU2's failsafe timer (session `t_us`; MCU2 sees its local time)."""
        local = self.mcu2_clock.local_us(t_us)
        if not self._on_time(self._watchdog_task, local):
            return
        self.mcu2.watchdog(local)
        silence = self.link_monitor.check(t_us)
        if silence is not None:
            self._radio_event("modem_lost", "failsafe: no ground station (vision failsafe "
                              "holds or lands)", silence)

    def _event_downlink(self, ev: FailsafeEvent) -> None:
        """Each failsafe event as a STATUSTEXT (a GCS shows it; modem.tlog keeps it)."""
        if ev.cause == "command":
            return  # acknowledged by COMMAND_ACK / PARAM_VALUE already
        text = f"FS {ev.cause}: {ev.action}"[:50]
        mav = self.mav1 if ev.source == "mcu1" else self.mav2
        self._downlink(ev.t_us, mav, mm.status_text_to_msg(StatusText("warning", text)))

    def _downlink(self, t_us: int, mav: mavlink2.MAVLink, msg: Any) -> None:
        """Queue one message for the modem (`downlink_queue` decides when it starts)."""
        self.downlink_queue.offer(t_us, bytes(msg.pack(mav)), msg.get_type(), mav.srcComponent)
        self._downlink_release()

    def _downlink_tick(self, t_us: int) -> None:
        self.downlink_queue.advance(t_us)
        self._downlink_release()

    def _downlink_release(self) -> None:
        """Frames the queue released: logged as they leave, into the modem model."""
        for t_us, frame in self.downlink_queue.take():
            if self.tlog is not None:
                self.tlog.write(t_us, frame)
            for t in self.modem_down.send(t_us, len(frame)):
                if self.downlink_sink is not None:
                    self.sched.at(t, self.downlink_sink, t, frame, priority=PRIO_DELIVERY)
        self._downlink_wake.request(self.downlink_queue.next_release_us())

    def _telemetry(self, t_us: int) -> None:
        """10 Hz downlink tick: each stream every n-th tick (`telemetry_plan`: by default
        ATTITUDE 10 Hz, LOCAL_POSITION_NED 5 Hz, SERVO_OUTPUT_RAW 2 Hz, both MCUs'
        HEARTBEATs, SYS_STATUS and EXTENDED_SYS_STATE 1 Hz — the latter two also at once when
        the health changes — thinned on a slower modem)."""
        k = self._telemetry_tick
        self._telemetry_tick += 1
        every = self.telemetry_plan.every
        est = self.mcu1.estimator
        if est.initialised and k % every["ATTITUDE"] == 0:
            att = AttitudeEstimate(t_us, est.euler, est.euler_rates)
            self._downlink(t_us, self.mav1, mm.attitude_to_msg(att))
        if k % every["LOCAL_POSITION_NED"] == 0 and self.mcu2.last_estimate is not None:
            e = self.mcu2.last_estimate
            lp = LocalPosition(t_us, e.position, e.velocity)
            self._downlink(t_us, self.mav2, mm.local_position_to_msg(lp))
        if k % every["SERVO_OUTPUT_RAW"] == 0:
            self._downlink(t_us, self.mav1, mm.motor_outputs_to_msg(
                MotorOutputs(t_us, tuple(self.plant.pwm))))
        if k % every["HEARTBEAT"] == 0:
            hb = self.health.heartbeat()  # armed, MAV_STATE, flight mode (firmware_sim/health)
            self._downlink(t_us, self.mav1, mm.heartbeat_to_msg(hb))
            self._downlink(t_us, self.mav2, mm.heartbeat_to_msg(hb))
        # SYS_STATUS + EXTENDED_SYS_STATE (MCU1, the autopilot): 1 Hz and on a change.
        for rec in self.health.messages(self.mcu1_clock.local_us(t_us),
                                        k % every["SYS_STATUS"] == 0):
            self._downlink(t_us, self.mav1, mm.record_to_msg(rec))

    def flush_logs(self) -> None:
        """Hand every log's buffered records to the OS (truth.csv, fixes.csv, modem.tlog)."""
        self.truth.flush()
        if self.fixes_csv:
            self.fixes_csv.flush()
        if self.tlog is not None:
            self.tlog.flush()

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
