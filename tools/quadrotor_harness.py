"""A closed-loop harness for seed 002 without a session: plant, sensors, EKF and PID in one loop.

A plain Python loop in integer microseconds: the plant steps at its physics rate; at every IMU
sample (T_out) the EKF propagates over the last period with the inputs of its start (Algorithm 2,
lines 4–8), takes the altimeter and camera measurements that were sampled at this instant
(lines 9–13), and the successive-loop controller turns the estimate into motor commands. With
`estimator="truth"` the controller sees the true relative state instead (control tests without
estimation error). This is the library's proving ground before the session integration; it
uses only pure models and seeded generators, so a run repeats bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from firmware_sim.control.successive_loops import (
    SuccessiveLoopController,
    SuccessiveLoopGains,
    VisionAltitudeHold,
    design_gains,
    relative_estimate,
)
from firmware_sim.estimation.quadrotor_ekf import N_STATES, QuadrotorEKF, QuadrotorEkfParams
from firmware_sim.quadrotor.probe import true_relative_state
from firmware_sim.vehicle.ground_robot import RobotState, Unicycle, straight
from firmware_sim.vehicle.imu import Imu, ImuParams
from firmware_sim.vehicle.quadrotor import Quadrotor, QuadrotorTruth
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams, hummingbird
from firmware_sim.vehicle.quadrotor_sensors import (
    AltimeterParams,
    DownCamera,
    DownCameraParams,
    TargetPatch,
    UltrasonicAltimeter,
    quadrotor_imu_params,
)
from protocol.frames import euler_zyx_to_R
from protocol.records import ImuSample

Setpoint = Callable[[float], tuple[float, float, float]]


@dataclass(frozen=True)
class HarnessConfig:
    """Everything a run needs; defaults are seed 002 on the Hummingbird."""

    params: QuadrotorParams = field(default_factory=hummingbird)
    physics_dt_us: int = 1000
    imu: ImuParams = field(default_factory=quadrotor_imu_params)
    altimeter: AltimeterParams = field(default_factory=AltimeterParams)
    camera: DownCameraParams = field(default_factory=DownCameraParams)
    patch: TargetPatch = field(default_factory=TargetPatch)
    n_substeps: int = 5
    estimator: str = "ekf"  # or "truth"
    feedforward: bool = True  # the robot tells V_t, u₁, u₂ (§7.6)
    rotating_frame: bool = True  # the EKF's v1-rotation terms
    gyro_lpf_hz: float = 0.0  # LPF (45) on the rates for the inner loops; 0 = none
    altitude_source: str = "estimate"  # or "image": u_z from the patch's size, (72)
    q_position: float = 1e-4
    q_velocity: float = 1e-3
    q_attitude: float = 1e-6
    q_heading: float = 1e-6
    initial_sigma: tuple[float, ...] = (0.2, 0.2, 0.1, 0.1, 0.1, 0.1, 0.02, 0.02, 0.05)
    gains: SuccessiveLoopGains | None = None

    def __post_init__(self) -> None:
        if self.estimator not in ("ekf", "truth"):
            raise ValueError("estimator must be 'ekf' or 'truth'")
        if self.altitude_source not in ("estimate", "image"):
            raise ValueError("altitude_source must be 'estimate' or 'image'")
        if self.imu.period_us % self.physics_dt_us:
            raise ValueError("the IMU period must be a multiple of the physics step")
        for name, period in (("altimeter", self.altimeter.period_us),
                             ("camera", self.camera.period_us)):
            if period % self.imu.period_us:
                raise ValueError(f"the {name} period must be a multiple of the IMU period")
        if len(self.initial_sigma) != N_STATES:
            raise ValueError(f"initial_sigma needs {N_STATES} values")

    def ekf_params(self) -> QuadrotorEkfParams:
        imu = self.imu
        return QuadrotorEkfParams(
            n_substeps=self.n_substeps, imu_period_s=imu.period_us * 1e-6,
            gyro_noise_rad_s=math.radians(imu.gyro_noise_dps),
            accel_noise_m_s2=imu.accel_noise_m_s2, q_position=self.q_position,
            q_velocity=self.q_velocity, q_attitude=self.q_attitude, q_heading=self.q_heading,
            altimeter_noise_m=self.altimeter.noise_m,
            pixel_noise_px=self.camera.pixel_noise_px,
            heading_noise_rad=self.camera.heading_noise_rad, f_px=self.camera.f_px,
            gravity_m_s2=self.params.gravity_m_s2, rotating_frame=self.rotating_frame)


@dataclass
class HarnessLog:
    """Arrays sampled at every control period, and the NIS of every update."""

    t_s: np.ndarray
    position_ned: np.ndarray  # (n, 3)
    velocity_ned: np.ndarray
    euler: np.ndarray  # (φ, θ, ψ)
    target_ne: np.ndarray  # (n, 2)
    x_true: np.ndarray  # (n, 9): the EKF's states, true
    x_hat: np.ndarray  # (n, 9)
    P_diag: np.ndarray  # (n, 9)
    nees: np.ndarray  # (n,)
    delta: np.ndarray  # (n, 4)
    nis: dict[str, list[float]]
    vision_frames: int
    vision_missed: int

    def horizontal_error(self) -> np.ndarray:
        """|vehicle − target| in the horizontal plane, m (truth)."""
        return np.hypot(self.position_ned[:, 0] - self.target_ne[:, 0],
                        self.position_ned[:, 1] - self.target_ne[:, 1])


class _Flight:
    """One harness flight's state: the plant, the samplers, the filter, the loops, the log."""

    def __init__(self, config: HarnessConfig, seed: int, robot: Unicycle,
                 start_offset_ned: tuple[float, float, float],
                 start_euler: tuple[float, float, float]) -> None:
        self.config = config
        self.robot = robot
        rng = np.random.default_rng(seed)
        r_imu, r_alt, r_cam, r_init = rng.spawn(4)
        prm = config.params
        self.plant = plant = Quadrotor(prm, config.physics_dt_us)
        r0 = robot.state(0.0)
        # The vehicle starts moving with the robot (hovering relative to it).
        v0_b = euler_zyx_to_R(start_euler[2], start_euler[1], start_euler[0]).T @ np.array(
            [*r0.velocity_ne_m_s, 0.0])
        plant.reset(0, (r0.position_ne_m[0] + start_offset_ned[0],
                        r0.position_ne_m[1] + start_offset_ned[1], start_offset_ned[2]),
                    start_euler, tuple(v0_b.tolist()))  # type: ignore[arg-type]
        self.imu = Imu(config.imu, r_imu)
        self.alt = UltrasonicAltimeter(config.altimeter, r_alt)
        self.cam = DownCamera(config.camera, config.patch, r_cam)
        gains = config.gains if config.gains is not None else design_gains(prm)
        self.ctrl = SuccessiveLoopController(prm, gains)
        self.vision_alt = VisionAltitudeHold.from_altitude_gains(gains.z, config.camera.f_px,
                                                                 config.patch.side_m)
        self.last_frame_us: int | None = None
        tr = plant.truth()
        x_true0 = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, r0)
        P0 = np.diag(np.square(config.initial_sigma))
        x0 = x_true0 + r_init.multivariate_normal(np.zeros(N_STATES), P0)
        self.ekf = QuadrotorEKF(config.ekf_params(), x0, P0)
        self.T_out = config.imu.period_us * 1e-6
        self.log: dict[str, list] = {k: [] for k in ("t", "pos", "vel", "eul", "tgt", "xt", "xh",
                                                     "Pd", "nees", "delta")}
        self.nis: dict[str, list[float]] = {"altimeter": [], "pixels": [], "heading": []}
        self.frames = self.missed = 0
        self.lpf_a = (1.0 - math.exp(-2 * math.pi * config.gyro_lpf_hz * self.T_out)
                      if config.gyro_lpf_hz > 0 else 1.0)
        self.rates_f = [0.0, 0.0, 0.0]
        self.u_prev: tuple[tuple[float, float, float], float] | None = None
        self.ff_prev = (0.0, 0.0)

    def estimate(self, t_us: int, tr: QuadrotorTruth, rs: RobotState) -> ImuSample:
        """Sample the IMU; EKF: predict over the last period with its inputs, then this
        instant's measurements (Algorithm 2)."""
        config, ekf = self.config, self.ekf
        R = euler_zyx_to_R(tr.euler_rad[2], tr.euler_rad[1], tr.euler_rad[0])
        imu_s = self.imu.sample(t_us, list(tr.body_rates_rad_s), list(self.plant.specific_force),
                                tuple(map(tuple, R)))  # type: ignore[arg-type]
        if self.u_prev is not None:
            ekf.propagate(self.T_out, self.u_prev[0], self.u_prev[1], *self.ff_prev)
        if t_us % config.altimeter.period_us == 0:
            a = self.alt.sample(t_us, -tr.position_ned_m[2])
            if a is not None:
                self.nis["altimeter"].append(ekf.update_altimeter(a.height_m))
        if t_us % config.camera.period_us == 0:
            self._frame(t_us, tr, rs)
        self.u_prev = (imu_s.gyro_rad_s, imu_s.accel_m_s2[2])
        self.ff_prev = (rs.speed_m_s, rs.turn_rate_rad_s) if config.feedforward else (0.0, 0.0)
        return imu_s

    def _frame(self, t_us: int, tr: QuadrotorTruth, rs: RobotState) -> None:
        vm = self.cam.sample(t_us, tr.position_ned_m, tr.euler_rad, rs.position_ne_m,
                             rs.heading_rad)
        if vm is None:
            self.missed += 1
            return
        self.frames += 1
        self.nis["pixels"].append(self.ekf.update_pixels(vm.eps_x_px, vm.eps_y_px))
        self.nis["heading"].append(self.ekf.update_heading(vm.heading_rad))
        self.vision_alt.frame(vm.eps_s_px, 0.0 if self.last_frame_us is None
                              else (t_us - self.last_frame_us) * 1e-6)
        self.last_frame_us = t_us

    def control(self, imu_s: ImuSample, tr: QuadrotorTruth, rs: RobotState,
                x_true: np.ndarray, p_des: tuple[float, float, float],
                psi_rel_des: float) -> None:
        """The loops on the estimate (or the truth); the motor commands to the plant."""
        config = self.config
        for i in range(3):
            self.rates_f[i] += self.lpf_a * (imu_s.gyro_rad_s[i] - self.rates_f[i])  # (45)
        # Controller input: the estimate (or the truth), relative velocity ṗ − ṁ in v1.
        src = self.ekf.x if config.estimator == "ekf" else x_true
        rates = tuple(self.rates_f) if config.estimator == "ekf" else tr.body_rates_rad_s
        est, at_v1 = relative_estimate(src, rates, rs.speed_m_s, rs.accel_m_s2,  # type: ignore[arg-type]
                                       rs.turn_rate_rad_s, config.feedforward)
        u_z = None
        if config.altitude_source == "image":  # ε_s^d = fS/h_d, (72)
            eps_des = config.camera.f_px * config.patch.side_m / -p_des[2]
            u_z = self.vision_alt.u_z(eps_des, float(src[5]), self.T_out)
        out = self.ctrl.update(self.T_out, est, p_des, at_v1,
                               rs.turn_rate_rad_s if config.feedforward else 0.0,
                               psi_rel_des=psi_rel_des, u_z=u_z)
        self.plant.set_motor_commands(out.delta)

    def record(self, t: float, tr: QuadrotorTruth, rs: RobotState, x_true: np.ndarray,
               x_hat: np.ndarray) -> None:
        log = self.log
        log["t"].append(t)
        log["pos"].append(tr.position_ned_m)
        log["vel"].append(tr.velocity_ned_m_s)
        log["eul"].append(tr.euler_rad)
        log["tgt"].append(rs.position_ne_m)
        log["xt"].append(x_true)
        log["xh"].append(x_hat)
        log["Pd"].append(np.diag(self.ekf.P).copy())
        log["nees"].append(self.ekf.nees(x_true))
        log["delta"].append(self.plant.delta_cmd[:])

    def result(self) -> HarnessLog:
        a = {k: np.array(v) for k, v in self.log.items()}
        return HarnessLog(a["t"], a["pos"], a["vel"], a["eul"], a["tgt"], a["xt"], a["xh"],
                          a["Pd"], a["nees"], a["delta"], self.nis, self.frames, self.missed)


def run(config: HarnessConfig, duration_s: float, seed: int,
        robot: Unicycle | None = None, setpoint: Setpoint | None = None,
        heading_setpoint: Callable[[float], float] | None = None,
        start_offset_ned: tuple[float, float, float] = (0.0, 0.0, -6.0),
        start_euler: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> HarnessLog:
    """Fly `duration_s` seconds; `setpoint(t)` is the desired p = vehicle − target (v1) and
    `heading_setpoint(t)` the desired relative heading ψ̃ (default 0)."""
    robot = robot if robot is not None else straight(0.0)
    setpoint = setpoint if setpoint is not None else (lambda _t: (0.0, 0.0, start_offset_ned[2]))
    fl = _Flight(config, seed, robot, start_offset_ned, start_euler)
    dt_ctrl_us = config.imu.period_us
    steps_per_tick = dt_ctrl_us // config.physics_dt_us
    n_ticks = int(round(duration_s * 1e6)) // dt_ctrl_us + 1
    for k in range(n_ticks):
        t_us = k * dt_ctrl_us
        t = t_us * 1e-6
        tr = fl.plant.truth()
        rs = robot.state(t)
        x_true = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, rs)
        imu_s = fl.estimate(t_us, tr, rs)
        xh = fl.ekf.x
        fl.control(imu_s, tr, rs, x_true, setpoint(t),
                   heading_setpoint(t) if heading_setpoint else 0.0)
        fl.record(t, tr, rs, x_true, xh)
        if k + 1 < n_ticks:
            for _ in range(steps_per_tick):
                fl.plant.step()
    return fl.result()
