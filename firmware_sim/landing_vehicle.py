"""Seed 003's landing vehicle as a composition of parts (the `[vehicle] kind = "landing"`).

Parts, in task-table order: the quadrotor plant (seed 002's model, 1 kHz, with touchdown),
the IMU + attitude reference (200 Hz), the downward pad camera (rendered, over the video link)
and the on-board program (filter + flatness control, 100 Hz). The vehicle's radio is
`uplink(t_us, bytes)`: what the modem delivers from the ground station. The ground station's
side (pad vision, `groundstation.landing_station`) needs the camera's intrinsics and mount
(`camera_K`, `R_BC`) and the reference image at the desired pose (`reference_image`).

What carries over from the seed's single-rotor helicopter, and what does not, is in
docs/seed003_landing.md ("What carries over" and "Closed loop").
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.control.flatness_landing import FlatnessGains
from firmware_sim.estimation.pad_landing_filter import PadFilterParams
from firmware_sim.landing_config import LandingConfig, LinkSection
from firmware_sim.landing_program import LandingProgram, LandingProgramParams
from firmware_sim.parts import task_table
from firmware_sim.parts.landing_imu import LandingImu
from firmware_sim.parts.pad_camera import FrameSink, PadCameraPart
from firmware_sim.parts.quadrotor_plant import QuadrotorPlant
from firmware_sim.rng import child_rng
from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.imu import Imu, ImuParams
from firmware_sim.vehicle.pad_scene import R_BODY_DOWN_CAMERA, PadCamera, PadScene
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_params import hummingbird
from firmware_sim.vehicle.quadrotor_sensors import quadrotor_imu_params
from protocol.link import Link, LinkConfig
from protocol.scheduler import Scheduler, TaskSpec

#: "forward": image x = body front, image y = body right, optical axis = body down.
R_BODY_FORWARD_CAMERA = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def pad_camera_model(cfg: LandingConfig) -> PinholeCamera:
    """The downward camera of `[pad_camera]`: distortion-free, principal point at the centre."""
    c = cfg.pad_camera
    f = (c.width / 2.0) / math.tan(math.radians(c.hfov_deg) / 2.0)
    R_BC = R_BODY_FORWARD_CAMERA if c.mount == "forward" else R_BODY_DOWN_CAMERA
    return PinholeCamera(width=c.width, height=c.height, fx=f, fy=f, cx=(c.width - 1) / 2.0,
                         cy=(c.height - 1) / 2.0, R_BC=np.array(R_BC))


def link_config(section: LinkSection) -> LinkConfig:
    """A `[video_link]`/`[modem]` section as the link model's configuration."""
    return LinkConfig(baud=section.baud, bits_per_byte=section.bits_per_byte,
                      propagation_us=section.propagation_us,
                      tx_buffer_bytes=section.tx_buffer_bytes)


def program_params(cfg: LandingConfig) -> LandingProgramParams:
    """The flight computer's parameters from `[controller]`, `[descent]`, `[noise]`, `[landing]`."""
    k, d, n = cfg.controller, cfg.descent, cfg.noise
    re0, re1 = k.attitude_poles_real
    gains = FlatnessGains(outer_poles=tuple(k.outer_poles),  # type: ignore[arg-type]
                          attitude_poles=(re0, complex(re1, k.attitude_poles_imag),
                                          complex(re1, -k.attitude_poles_imag)),
                          thrust_pole=k.thrust_pole)
    filt = PadFilterParams(correspondence_noise_px=n.correspondence_px,
                           velocity_noise_px_s=n.image_velocity_px_s,
                           attitude_noise_rad=n.attitude_rad
                           if cfg.landing.fix_attitude == "ahrs" else 0.0)
    return LandingProgramParams(rate_hz=k.rate_hz, gains=gains, feedforward=k.feedforward,
                                hover_height_m=d.hover_height_m, t_approach_s=d.t_approach_s,
                                t_hold_s=d.t_hold_s, t_descent_s=d.t_descent_s,
                                touchdown_speed_m_s=d.touchdown_speed_m_s,
                                fix_attitude=cfg.landing.fix_attitude, filter=filt)


class LandingVehicle:
    """Plant, IMU, pad camera and flight computer of the landing (module notes)."""

    def __init__(self, cfg: LandingConfig, sched: Scheduler, frame_sink: FrameSink) -> None:
        self.cfg = cfg
        seed = cfg.session.seed
        self.airframe = hummingbird()
        dt_us = int(round(1e6 / cfg.session.physics_rate_hz))
        self.quad = Quadrotor(self.airframe, dt_us)
        L = cfg.landing
        start = (L.start_offset_m[0], L.start_offset_m[1],
                 L.start_offset_m[2] - L.reference_height_m)
        self.start_ned = start
        self.quad.reset(0, start, tuple(L.start_euler_rad))  # type: ignore[arg-type]
        self.program = LandingProgram(program_params(cfg), self.airframe,
                                      self.quad.set_motor_commands)
        self.plant = QuadrotorPlant(self.quad, on_contact=self.program.on_contact)
        imu_p = quadrotor_imu_params() if cfg.noise.imu == "quadrotor" else ImuParams(
            rate_hz=200.0, gyro_noise_dps=0.0, gyro_bias_dps=0.0, gyro_scale_error=0.0,
            accel_noise_m_s2=0.0, accel_bias_m_s2=0.0, accel_scale_error=0.0,
            mag_noise_gauss=0.0)
        self.imu = LandingImu(Imu(imu_p, child_rng(seed, "landing.imu")), self.quad,
                              cfg.noise.attitude_rad, child_rng(seed, "landing.ahrs"),
                              self.program.on_imu)
        self.camera_model = pad_camera_model(cfg)
        self.scene = PadScene()
        pc = PadCamera(camera=self.camera_model, scene=self.scene,
                       noise_grey=cfg.pad_camera.sensor_noise_grey, corner_noise_px=0.0,
                       seed=seed)
        self.video_link = Link("video", link_config(cfg.video_link), seed)
        self.camera = PadCameraPart(pc, self.quad, int(round(1e6 / cfg.pad_camera.rate_hz)),
                                    cfg.pad_camera.phase_us, self.video_link, sched,
                                    frame_sink)
        self.parts = [self.plant, self.imu, self.camera, self.program]

    def task_table(self) -> list[TaskSpec]:
        return task_table(self.parts)

    def uplink(self, t_us: int, data: bytes) -> None:
        """The vehicle's radio: bytes the modem delivered."""
        self.program.receive(t_us, data)

    @property
    def camera_K(self) -> np.ndarray:
        return np.asarray(self.camera_model.K, dtype=float)

    @property
    def R_BC(self) -> np.ndarray:
        return np.asarray(self.camera_model.R_BC, dtype=float)

    def reference_image(self) -> np.ndarray:
        """The image at the desired pose (d0 above the pad, level, heading 0): §6.1's frame 0,
        taken before the flight with the same camera (its own sensor-noise stream)."""
        cam = PadCamera(camera=self.camera_model, scene=self.scene,
                        noise_grey=self.cfg.pad_camera.sensor_noise_grey,
                        seed=self.cfg.session.seed + 1_000_003)
        return cam.render(np.eye(3), np.array([0.0, 0.0, -self.cfg.landing.reference_height_m])
                          ).image
