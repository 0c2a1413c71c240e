"""Seed 002's quadrotor (`[vehicle] kind = "quadrotor"`) as a composition of parts.

The true 12-state plant (`firmware_sim.vehicle.quadrotor`, the physics task), its IMU,
ultrasonic altimeter and downward camera at their own rates (`parts`), the ground robot that
carries the target, the on-board computer — EKF of Algorithm 2 and successive loops, with the
camera's image processing on board as in the seed (`onboard`) — its radio (MCU2's `Radio`,
reused: the modem model, tlog, signing, ingress ledgers, the downlink queue), the telemetry it
sends (`telemetry`), the PID gains as MAVLink parameters and the probe that observes it all
(`probe`). Nothing of the vision path crosses the modem: the ground station sees telemetry
and sends parameters (docs/seed002_quadrotor.md, "The session vehicle").

Its side of the session interface is the octorotor's (`firmware_sim.vehicle_sim.Vehicle`):
the task table, the radio's input, the logs, and the blocks of summary.json and timing.json.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.events import EventLog
from firmware_sim.gcs_services import PARAM_TYPES
from firmware_sim.mavlink_params import ParamServer
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.mcu2.radio import Radio
from firmware_sim.parts import bind, task_table
from firmware_sim.parts.plant import physics_period_us, physics_task
from firmware_sim.quadrotor.image_camera import ImageDownCamera, ImageNoise
from firmware_sim.quadrotor.onboard import OnboardComputer
from firmware_sim.quadrotor.parts import AltimeterPart, DownCameraPart, GroundRobot, ImuPart
from firmware_sim.quadrotor.probe import QuadrotorProbe, true_relative_state
from firmware_sim.quadrotor.telemetry import QuadrotorTelemetry
from firmware_sim.radio_vehicle import RadioVehicle
from firmware_sim.rng import child_rng
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_sensors import DownCamera, TargetPatch, UltrasonicAltimeter
from firmware_sim.vehicle_config import VehicleConfig
from protocol.clock import ClockView
from protocol.frames import euler_zyx_to_R
from protocol.link import Link, LinkConfig
from protocol.modem_traffic import MCU1_COMPID, VEHICLE_SYSID
from protocol.scheduler import Scheduler, Task, TaskSpec


class QuadrotorVehicle(RadioVehicle):
    """The quadrotor, its sensors, on-board computer and radio (module docstring)."""

    kind = "quadrotor"
    truth_port = False  # the simulator-truth port is the octorotor's (its paper frame)
    position_source = "down_camera"
    rig = None  # no camera rig streams frames to the ground
    # The ground station follows the session on the video stream all the same (lockstep
    # TICKs, the END): `firmware_sim.process`.
    station_on_video = True

    def __init__(self, cfg: VehicleConfig, sched: Scheduler, out_dir: Path | None,
                 frame_sink: Callable[..., None] | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None,
                 truth_sink: Callable[[bytes], None] | None = None,
                 signing_key: bytes | None = None) -> None:
        self.cfg = cfg
        self.qc = qc = cfg.quadrotor
        self.sched = sched
        self.clock = sched.clock
        self.links: dict[str, Link] = {}
        self.exposure_sink: Callable[..., None] | None = None
        seed = cfg.session.seed
        self.robot = GroundRobot(qc.target.robot())
        self.plant = self._build_plant()
        self.board_clock = ClockView(0, 0.0)
        self.events = EventLog(self.clock.now_us, self._event_downlink)
        self.radio = Radio(cfg.modem, cfg.downlink, cfg.plausibility, sched, self._link,
                           LinkMonitor(int(round(cfg.failsafe.link_lost_s * 1e6)), False),
                           self.events.sink("radio"),
                           out_dir / "modem.tlog" if out_dir else None, signing_key,
                           downlink_sink)
        self.probe = QuadrotorProbe(self.plant, self.robot, out_dir, cfg.session.truth_rate_hz,
                                    qc.converged_after_s, qc.control.setpoint_m[2],
                                    self.radio.flush)
        self.computer = OnboardComputer(qc, self.robot, self.board_clock, self.clock.now_us,
                                        self.plant.set_motor_commands,
                                        self._initial_estimate(child_rng(seed, "ekf_init")),
                                        self.probe.true_state)
        if qc.ekf.estimator == "ekf":
            self.probe.ekf = self.computer.ekf
        self._build_sensors(seed)
        self.telemetry = QuadrotorTelemetry(self.radio, self.computer, self.board_clock,
                                            self.plant)
        self.param_server = ParamServer(self.computer.params, VEHICLE_SYSID, MCU1_COMPID)
        self.radio.on(PARAM_TYPES, self._param)
        self.parts = [self.imu, self.altimeter, self.camera, self.computer, self.telemetry,
                      self.probe]

    # -- building --------------------------------------------------------------------------
    def _link(self, name: str, config: LinkConfig, channel: Any = None) -> Link:
        link = Link(name, config, seed=self.cfg.session.seed, channel=channel)
        self.links[name] = link
        return link

    def _build_plant(self) -> Quadrotor:
        """The plant at its start: `start_offset_m` from the target, moving with it."""
        qc = self.qc
        plant = Quadrotor(qc.params(), physics_period_us(self.cfg))
        r0 = self.robot.state(0)
        v0_b = euler_zyx_to_R(0.0, 0.0, 0.0).T @ np.array([*r0.velocity_ne_m_s, 0.0])
        off = qc.start_offset_m
        plant.reset(0, (r0.position_ne_m[0] + off[0], r0.position_ne_m[1] + off[1], off[2]),
                    (0.0, 0.0, 0.0), tuple(v0_b.tolist()))  # type: ignore[arg-type]
        return plant

    def _initial_estimate(self, rng: np.random.Generator) -> np.ndarray:
        """The EKF's x̂(0): the true relative state plus a draw from P₀ (seeded)."""
        tr = self.plant.truth()
        x = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad,
                                self.robot.state(0))
        P0 = np.diag(np.square(self.qc.ekf.initial_sigma))
        return x + rng.multivariate_normal(np.zeros(len(x)), P0)

    def _build_sensors(self, seed: int) -> None:
        qc, c = self.qc, self.computer
        self.imu = ImuPart(Imu(qc.imu, child_rng(seed, "imu")), self.plant, c.on_imu)
        self.altimeter = AltimeterPart(
            UltrasonicAltimeter(qc.altimeter, child_rng(seed, "altimeter")), self.plant,
            c.on_altimeter)
        patch, rng = TargetPatch(qc.target.patch_side_m), child_rng(seed, "camera")
        camera = ImageDownCamera(qc.camera, patch, rng, ImageNoise(qc.image_noise_grey)) \
            if qc.camera_images else DownCamera(qc.camera, patch, rng)
        self.camera = DownCameraPart(
            camera,  # type: ignore[arg-type]
            self.plant, self.robot, self.sched, qc.vision_processing_us, c.on_vision,
            self.probe.on_exposure)

    # -- the task table --------------------------------------------------------------------
    def task_table(self) -> list[TaskSpec]:
        """Physics, then every part's rows in the parts' order (ties keep it)."""
        return [physics_task(self.plant, physics_period_us(self.cfg)),  # type: ignore[arg-type]
                *task_table(self.parts)]

    def bind(self, tasks: dict[str, Task]) -> None:
        bind(self.parts, tasks)

    # -- MAVLink (firmware_sim.radio_vehicle) ------------------------------------------------
    param_source = "onboard"

    def gain_table(self) -> Any:
        """The table of the PID's gains the GCS tunes."""
        return self.computer.params

    def summary_blocks(self, sched: Scheduler) -> dict:
        from firmware_sim.quadrotor.report import summary_blocks

        return summary_blocks(self, sched)

    def triggered_period_us(self) -> int:
        return self.qc.camera.period_us  # (no triggered task: vision runs in the camera's)

    def timing_blocks(self, tasks: dict) -> dict:
        from firmware_sim.quadrotor.report import timing_blocks

        return timing_blocks(self, tasks)

    def timing_arrays(self) -> dict[str, np.ndarray]:
        from firmware_sim.quadrotor.report import timing_arrays

        return timing_arrays(self)
