"""The paper's eight-rotor aircraft (`[vehicle] kind = "octorotor"`) as a composition of parts.

Seed 000's vehicle: the true airframe (`parts.plant`), an IMU on a serial line to MCU1
(`parts.imu_sensor`), MCU1 — attitude and altitude on M1..M4 — and MCU2 — the lateral loop on
M5..M8, owner of the radio — on one CAN bus (`mcu1.computer`, `mcu2.computer`), a position
source (the camera rig and its USB video link, `parts.cameras`, or the ideal sensor,
`parts.ideal_source`), optionally a pilot on the throttle (`parts.pilot`), the GCS services
(`gcs_services`) and the session probe that observes it all (`session_probe`).

The parts meet only through what real hardware would pass: bytes on the IMU line and the
modem, CAN frames, pulse widths to the motors, typed records (`protocol.records`) — the
telemetry and the health a GCS sees read the MCUs' status records, never their objects. Each
part declares its rows of the task table; `task_table()` is theirs in order (physics, IMU,
pilot, MCU1, position source, cameras, MCU2, probe), which also orders the ties at one
instant (docs/architecture.md, generated from it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_sim.events import EventLog, FailsafeEvent
from firmware_sim.gcs_services import GcsServices
from firmware_sim.health import VehicleHealth
from firmware_sim.imu_frame import ImuScales
from firmware_sim.mcu1.computer import Mcu1Computer
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.mcu2.computer import Mcu2Computer
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.program import Mcu2
from firmware_sim.mcu2.radio import Radio
from firmware_sim.mcu2.telemetry import Telemetry
from firmware_sim.parts import bind, task_table
from firmware_sim.parts.cameras import Cameras
from firmware_sim.parts.ideal_source import IdealPositionSource
from firmware_sim.parts.imu_sensor import ImuSensor
from firmware_sim.parts.pilot import Pilot
from firmware_sim.parts.plant import build_plant, physics_period_us, physics_task
from firmware_sim.rng import child_rng
from firmware_sim.session_probe import SessionProbe
from firmware_sim.vehicle.camera_rig import CameraRig, build_rig
from firmware_sim.vehicle.ideal_position_sensor import IdealPositionSensor
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.pilot import HumanPilot
from firmware_sim.vehicle.rotors import motor_maps, wrench_matrix
from firmware_sim.vehicle_config import VehicleConfig
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView
from protocol.link import Channel, Link, LinkConfig
from protocol.modem_traffic import MCU1_COMPID, MCU2_COMPID
from protocol.scheduler import Scheduler, Task, TaskSpec
from protocol.target import TargetGeometry
from protocol.telemetry_records import MotorOutputs, StatusText
from protocol.wire import CanWire, SerialWire


class Octorotor:
    """The aircraft, its two microcontrollers, its sensors and radio (module docstring)."""

    kind = "octorotor"

    def __init__(self, cfg: VehicleConfig, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[..., None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None,
                 signing_key: bytes | None = None) -> None:
        self.cfg = cfg
        self.sched = sched
        self.clock = sched.clock
        self.position_source = cfg.session.position_source
        self.links: dict[str, Link] = {}
        seed = cfg.session.seed
        self.airframe, self.plant = build_plant(cfg, child_rng(seed, "plant"))
        self.mcu1_clock = ClockView(cfg.mcu1.clock_offset_us, cfg.mcu1.clock_drift_ppm)
        self.mcu2_clock = ClockView(cfg.mcu2.clock_offset_us, cfg.mcu2.clock_drift_ppm)
        # Failsafe events (summary.json events[]), each also a STATUSTEXT down the modem.
        self.events = EventLog(self.clock.now_us, self._event_downlink)
        self._build_programs(cfg)
        link_monitor = LinkMonitor(int(round(cfg.failsafe.link_lost_s * 1e6)),
                                   cfg.failsafe.enabled)
        self.radio = Radio(cfg.modem, cfg.downlink, cfg.plausibility, sched, self._link,
                           link_monitor, self.events.sink("radio"),
                           out_dir / "modem.tlog" if out_dir else None, signing_key,
                           downlink_sink)
        self.probe = SessionProbe(cfg, self.plant, self.clock.now_us, out_dir,
                                  TargetGeometry().centre_m, truth_sink, self.radio.flush)
        imu_wire = SerialWire(self._link("imu_serial", cfg.imu_link), sched,
                              lambda t, b: self.mcu1_computer.on_imu_bytes(t, b),
                              url=cfg.imu.serial_url)
        self.imu = ImuSensor(Imu(cfg.imu, child_rng(seed, "imu")), self.imu_scales,
                             self.plant, imu_wire, cfg.faults, self.probe.on_imu_sample)
        if cfg.mcu1.alignment_s > 0:
            self.mcu1.align(self.imu.frames_at_rest(cfg.mcu1.alignment_s))
        self._build_computers(cfg, link_monitor)
        self.ideal = self._ideal_source(cfg) if self.position_source == "ideal" else None
        self.cameras = self._cameras(cfg, frame_sink) if cfg.video_streams else None
        self.pilot = self._pilot(cfg) if cfg.scenario.altitude == "manual" else None
        self.parts = [p for p in (self.imu, self.pilot, self.mcu1_computer, self.ideal,
                                  self.cameras, self.mcu2_computer, self.probe) if p is not None]

    # -- building --------------------------------------------------------------------------
    def _link(self, name: str, config: LinkConfig, channel: Channel | None = None) -> Link:
        link = Link(name, config, seed=self.cfg.session.seed, channel=channel)
        self.links[name] = link
        return link

    def _build_programs(self, cfg: VehicleConfig) -> None:
        """MCU1 and MCU2 on one CAN bus (a CAN bus is one medium: both directions share a
        `Channel`); their programs."""
        sched, sc, fs = self.sched, cfg.scenario, cfg.failsafe
        can_bus = Channel()
        self.can_1to2 = CanWire(self._link("can_mcu1_to_mcu2", cfg.can, can_bus), sched,
                                lambda t, m: self.mcu2_computer.on_can(t, m))
        self.can_2to1 = CanWire(self._link("can_mcu2_to_mcu1", cfg.can, can_bus), sched,
                                lambda t, m: self.mcu1_computer.on_can(t, m))
        maps = motor_maps(cfg.rotors)
        self.imu_scales = ImuScales(cfg.imu.gyro_range_dps, cfg.imu.accel_range_g,
                                    cfg.imu.mag_range_gauss)
        field = cfg.imu.earth_field_gauss
        self.mcu1 = Mcu1(cfg.mcu1, cfg.control, cfg.vehicle,
                         MainRotorMixer(wrench_matrix(cfg.vehicle, cfg.rotors), maps),
                         self.imu_scales, self.plant.set_pwm, self.can_1to2.send,
                         sc.setpoint_m, math.radians(sc.setpoint_yaw_deg),
                         math.atan2(field[1], field[0]), failsafe=fs,
                         on_event=self.events.sink("mcu1"))
        # Where the target's gravity centre stands in the scenario (both sides know the
        # target, as the paper's team did): MCU2 turns sightings into positions with it.
        centre = tuple(np.asarray(TargetGeometry().centre_m, dtype=float).tolist())
        self.mcu2 = Mcu2(cfg.mcu2, cfg.control, cfg.vehicle, maps, self.plant.set_pwm,
                         self.can_2to1.send, sc.setpoint_m, failsafe=fs,
                         on_event=self.events.sink("mcu2"),
                         target_centre_m=centre)  # type: ignore[arg-type]

    def _build_computers(self, cfg: VehicleConfig, link_monitor: LinkMonitor) -> None:
        """The two computers, the health and telemetry their radio sends, the GCS services."""
        self.mcu1_computer = Mcu1Computer(self.mcu1, cfg.mcu1, self.mcu1_clock, self.clock,
                                          self.probe.on_attitude_estimate)
        # What a GCS sees of the vehicle's health, mode and landed state (SYS_STATUS, …).
        self.health = VehicleHealth(self.mcu1.status, self.mcu2.status,
                                    self.radio.link_health, self.position_source)
        plant = self.plant
        self.telemetry = Telemetry(self.radio, self.health, self.mcu1_clock,
                                   self.mcu1.attitude_estimate, self.mcu2.local_position,
                                   lambda t: MotorOutputs(t, tuple(plant.pwm)))
        self.mcu2_computer = Mcu2Computer(self.mcu2, self.mcu2_clock, self.sched, self.radio,
                                          self.telemetry, link_monitor, cfg.failsafe,
                                          self.events.sink("radio"), self.probe)
        sc = cfg.scenario
        self.services = GcsServices(cfg.control, sc.setpoint_m, sc.setpoint_yaw_deg,
                                    self.radio, self.events, self.mcu1, self.mcu2,
                                    self.health.can_arm)

    def _ideal_source(self, cfg: VehicleConfig) -> IdealPositionSource:
        p = cfg.ideal_sensor
        return IdealPositionSource(
            p, IdealPositionSensor(p.noise_m, child_rng(cfg.session.seed, "ideal_sensor")),
            self.plant, self._link("position_source", LinkConfig(propagation_us=p.latency_us)),
            cfg.faults, self.mcu2_computer.deliver_fix)

    def _cameras(self, cfg: VehicleConfig, frame_sink: Callable[..., None] | None) -> Cameras:
        rig = build_rig(cfg.cameras, cfg.camera.render_options())
        return Cameras(cfg.camera, rig, child_rng(cfg.session.seed, "camera"), self.plant,
                       self._link("video", cfg.video_link), self.sched, cfg.faults,
                       frame_sink, self.probe.on_exposure, self.probe.on_frame_arrival)

    def _pilot(self, cfg: VehicleConfig) -> Pilot:
        """The paper's flight: a pilot on the throttle by radio, vision for x–y only."""
        pilot = HumanPilot(cfg.pilot, cfg.scenario.setpoint_m[2],
                           cfg.vehicle.mass_kg * cfg.vehicle.gravity_m_s2)
        return Pilot(pilot, cfg.pilot.rate_hz, self.plant,
                     self._link("rc", LinkConfig(propagation_us=cfg.pilot.rc_latency_us)),
                     self.sched, self.mcu1_computer.on_rc_throttle)

    # -- the task table --------------------------------------------------------------------
    def task_table(self) -> list[TaskSpec]:
        """Every part's rows, in the parts' order (ties at one instant keep it)."""
        return [physics_task(self.plant, physics_period_us(self.cfg)), *task_table(self.parts)]

    def bind(self, tasks: dict[str, Task]) -> None:
        bind(self.parts, tasks)

    # -- the session's side ----------------------------------------------------------------
    @property
    def rig(self) -> CameraRig | None:
        return self.cameras.rig if self.cameras is not None else None

    @property
    def exposure_sink(self) -> Callable[..., None] | None:
        return self.cameras.exposure_sink if self.cameras is not None else None

    @exposure_sink.setter
    def exposure_sink(self, sink: Callable[..., None] | None) -> None:
        """A realtime vehicle process's camera process (`firmware_sim.render_worker`), or a
        sink that renders nothing (no simulated cameras served)."""
        if self.cameras is not None:
            self.cameras.exposure_sink = sink

    def radio_receive(self, send_us: int, frame: bytes, paired: bool = True) -> None:
        """Uplink: a datagram sent at `send_us` enters the modem model (`mcu2.radio`)."""
        self.radio.receive(send_us, frame, paired)

    def _event_downlink(self, ev: FailsafeEvent) -> None:
        """Each failsafe event as a STATUSTEXT (a GCS shows it; modem.tlog keeps it)."""
        if ev.cause == "command":
            return  # acknowledged by COMMAND_ACK / PARAM_VALUE already
        text = f"FS {ev.cause}: {ev.action}"[:50]
        compid = MCU1_COMPID if ev.source == "mcu1" else MCU2_COMPID
        self.radio.send(ev.t_us, compid, mm.status_text_to_msg(StatusText("warning", text)))

    def flush_logs(self) -> None:
        """Hand every log's buffered records to the OS (truth.csv, fixes.csv, modem.tlog)."""
        self.probe.flush()

    def close(self) -> None:
        """Close logs and buses (idempotent)."""
        self.probe.close()
        self.radio.close()
        self.imu.close()
        self.can_1to2.close()
        self.can_2to1.close()
