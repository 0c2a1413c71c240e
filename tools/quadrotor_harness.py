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
    ControlEstimate,
    SuccessiveLoopController,
    SuccessiveLoopGains,
    VisionAltitudeHold,
    design_gains,
    target_feedforward_v1,
)
from firmware_sim.estimation.quadrotor_ekf import N_STATES, PSI, QuadrotorEKF, QuadrotorEkfParams
from firmware_sim.vehicle.ground_robot import RobotState, Unicycle, straight
from firmware_sim.vehicle.imu import Imu, ImuParams
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams, hummingbird
from firmware_sim.vehicle.quadrotor_sensors import (
    AltimeterParams,
    DownCamera,
    DownCameraParams,
    TargetPatch,
    UltrasonicAltimeter,
    quadrotor_imu_params,
)
from protocol.frames import euler_zyx_to_R, ned_to_v1, wrap_pi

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


def true_relative_state(position_ned: tuple[float, ...], velocity_ned: tuple[float, ...],
                        euler: tuple[float, float, float], robot: RobotState) -> np.ndarray:
    """The EKF's nine states from the truth: p and ṗ in v1, φ, θ, ψ̃."""
    phi, theta, psi = euler
    n, e = robot.position_ne_m
    px, py = ned_to_v1(position_ned[0] - n, position_ned[1] - e, psi)
    vx, vy = ned_to_v1(velocity_ned[0], velocity_ned[1], psi)
    return np.array([px, py, position_ned[2], vx, vy, velocity_ned[2], phi, theta,
                     wrap_pi(psi - robot.heading_rad)])


def run(config: HarnessConfig, duration_s: float, seed: int,
        robot: Unicycle | None = None, setpoint: Setpoint | None = None,
        heading_setpoint: Callable[[float], float] | None = None,
        start_offset_ned: tuple[float, float, float] = (0.0, 0.0, -6.0),
        start_euler: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> HarnessLog:
    """Fly `duration_s` seconds; `setpoint(t)` is the desired p = vehicle − target (v1) and
    `heading_setpoint(t)` the desired relative heading ψ̃ (default 0)."""
    robot = robot if robot is not None else straight(0.0)
    setpoint = setpoint if setpoint is not None else (lambda _t: (0.0, 0.0, start_offset_ned[2]))
    rng = np.random.default_rng(seed)
    r_imu, r_alt, r_cam, r_init = rng.spawn(4)
    prm = config.params
    plant = Quadrotor(prm, config.physics_dt_us)
    r0 = robot.state(0.0)
    # The vehicle starts moving with the robot (hovering relative to it).
    v0_b = euler_zyx_to_R(start_euler[2], start_euler[1], start_euler[0]).T @ np.array(
        [*r0.velocity_ne_m_s, 0.0])
    plant.reset(0, (r0.position_ne_m[0] + start_offset_ned[0],
                    r0.position_ne_m[1] + start_offset_ned[1], start_offset_ned[2]),
                start_euler, tuple(v0_b.tolist()))  # type: ignore[arg-type]
    imu = Imu(config.imu, r_imu)
    alt = UltrasonicAltimeter(config.altimeter, r_alt)
    cam = DownCamera(config.camera, config.patch, r_cam)
    gains = config.gains if config.gains is not None else design_gains(prm)
    ctrl = SuccessiveLoopController(prm, gains)
    vision_alt = VisionAltitudeHold.from_altitude_gains(gains.z, config.camera.f_px,
                                                        config.patch.side_m)
    last_frame_us: int | None = None

    tr = plant.truth()
    x_true0 = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, r0)
    P0 = np.diag(np.square(config.initial_sigma))
    x0 = x_true0 + r_init.multivariate_normal(np.zeros(N_STATES), P0)
    ekf = QuadrotorEKF(config.ekf_params(), x0, P0)

    dt_ctrl_us = config.imu.period_us
    T_out = dt_ctrl_us * 1e-6
    steps_per_tick = dt_ctrl_us // config.physics_dt_us
    n_ticks = int(round(duration_s * 1e6)) // dt_ctrl_us + 1
    log = {k: [] for k in ("t", "pos", "vel", "eul", "tgt", "xt", "xh", "Pd", "nees", "delta")}
    nis: dict[str, list[float]] = {"altimeter": [], "pixels": [], "heading": []}
    frames = missed = 0
    lpf_a = (1.0 - math.exp(-2 * math.pi * config.gyro_lpf_hz * T_out)
             if config.gyro_lpf_hz > 0 else 1.0)
    rates_f = [0.0, 0.0, 0.0]
    u_prev: tuple[tuple[float, float, float], float] | None = None
    ff_prev = (0.0, 0.0)
    for k in range(n_ticks):
        t_us = k * dt_ctrl_us
        t = t_us * 1e-6
        tr = plant.truth()
        rs = robot.state(t)
        x_true = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, rs)
        R = euler_zyx_to_R(tr.euler_rad[2], tr.euler_rad[1], tr.euler_rad[0])
        imu_s = imu.sample(t_us, list(tr.body_rates_rad_s), list(plant.specific_force),
                           tuple(map(tuple, R)))  # type: ignore[arg-type]
        # EKF: predict over the last period with its inputs, then this instant's measurements.
        if u_prev is not None:
            ekf.propagate(T_out, u_prev[0], u_prev[1], *ff_prev)
        if t_us % config.altimeter.period_us == 0:
            a = alt.sample(t_us, -tr.position_ned_m[2])
            if a is not None:
                nis["altimeter"].append(ekf.update_altimeter(a.height_m))
        if t_us % config.camera.period_us == 0:
            vm = cam.sample(t_us, tr.position_ned_m, tr.euler_rad, rs.position_ne_m,
                            rs.heading_rad)
            if vm is None:
                missed += 1
            else:
                frames += 1
                nis["pixels"].append(ekf.update_pixels(vm.eps_x_px, vm.eps_y_px))
                nis["heading"].append(ekf.update_heading(vm.heading_rad))
                vision_alt.frame(vm.eps_s_px, 0.0 if last_frame_us is None
                                 else (t_us - last_frame_us) * 1e-6)
                last_frame_us = t_us
        u_prev = (imu_s.gyro_rad_s, imu_s.accel_m_s2[2])
        ff_prev = (rs.speed_m_s, rs.turn_rate_rad_s) if config.feedforward else (0.0, 0.0)
        xh = ekf.x
        for i in range(3):
            rates_f[i] += lpf_a * (imu_s.gyro_rad_s[i] - rates_f[i])  # (45)
        # Controller input: the estimate (or the truth), relative velocity ṗ − ṁ in v1.
        src = xh if config.estimator == "ekf" else x_true
        psi_hat = wrap_pi(float(src[PSI]))
        if config.feedforward:
            vt_v1, at_v1 = target_feedforward_v1(rs.speed_m_s, rs.accel_m_s2,
                                                 rs.turn_rate_rad_s, psi_hat)
        else:
            vt_v1, at_v1 = (0.0, 0.0), (0.0, 0.0)
        est = ControlEstimate((float(src[0]), float(src[1]), float(src[2])),
                              (float(src[3]) - vt_v1[0], float(src[4]) - vt_v1[1],
                               float(src[5])),
                              float(src[6]), float(src[7]), psi_hat,
                              tuple(rates_f) if config.estimator == "ekf"
                              else tr.body_rates_rad_s)  # type: ignore[arg-type]
        p_des = setpoint(t)
        u_z = None
        if config.altitude_source == "image":  # ε_s^d = fS/h_d, (72)
            eps_des = config.camera.f_px * config.patch.side_m / -p_des[2]
            u_z = vision_alt.u_z(eps_des, float(src[5]), T_out)
        out = ctrl.update(T_out, est, p_des, at_v1,
                          rs.turn_rate_rad_s if config.feedforward else 0.0,
                          psi_rel_des=heading_setpoint(t) if heading_setpoint else 0.0,
                          u_z=u_z)
        plant.set_motor_commands(out.delta)
        log["t"].append(t)
        log["pos"].append(tr.position_ned_m)
        log["vel"].append(tr.velocity_ned_m_s)
        log["eul"].append(tr.euler_rad)
        log["tgt"].append(rs.position_ne_m)
        log["xt"].append(x_true)
        log["xh"].append(xh)
        log["Pd"].append(np.diag(ekf.P).copy())
        log["nees"].append(ekf.nees(x_true))
        log["delta"].append(plant.delta_cmd[:])
        if k + 1 < n_ticks:
            for _ in range(steps_per_tick):
                plant.step()
    return HarnessLog(np.array(log["t"]), np.array(log["pos"]), np.array(log["vel"]),
                      np.array(log["eul"]), np.array(log["tgt"]), np.array(log["xt"]),
                      np.array(log["xh"]), np.array(log["Pd"]), np.array(log["nees"]),
                      np.array(log["delta"]), nis, frames, missed)
