"""The landing vehicle's inertial sensors: the IMU (seed 002's, 200 Hz) and an attitude reference.

The IMU (`firmware_sim.vehicle.imu.Imu`, `quadrotor_imu_params`: gyro and accelerometer noise,
residual biases, scale errors, seeded) samples the plant at its rate. A multirotor's
accelerometer does not see its tilt (the specific force is along body z), so its attitude comes
from an AHRS; that filter is not simulated here: the attitude handed on is the true one plus
white Gaussian noise of σ `attitude_noise_rad` per angle (seeded), stated in the config. Each
sample reaches the on-board program at once (the IMU's own bus is not the subject here).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.quadrotor import Quadrotor
from protocol.frames import euler_zyx_to_R
from protocol.scheduler import PRIO_SENSOR, TaskSpec

ImuSink = Callable[[int, tuple, tuple, tuple], None]


class LandingImu:
    """IMU + attitude reference on the quadrotor, feeding `sink(t, gyro, accel, attitude)`."""

    def __init__(self, imu: Imu, plant: Quadrotor, attitude_noise_rad: float,
                 rng: np.random.Generator, sink: ImuSink) -> None:
        if not attitude_noise_rad >= 0:
            raise ValueError(f"attitude_noise_rad must be ≥ 0, got {attitude_noise_rad}")
        self.imu = imu
        self.plant = plant
        self.attitude_noise_rad = attitude_noise_rad
        self.rng = rng
        self.sink = sink

    def task_table(self) -> list[TaskSpec]:
        p = self.imu.p
        return [TaskSpec("imu", self.sample, p.period_us, phase_us=p.phase_us,
                         priority=PRIO_SENSOR, computer="imu")]

    def sample(self, t_us: int) -> None:
        q = self.plant
        phi, theta, psi = q.x[6], q.x[7], q.x[8]
        R = euler_zyx_to_R(psi, theta, phi)
        s = self.imu.sample(t_us, [q.x[9], q.x[10], q.x[11]], list(q.specific_force),
                            tuple(map(tuple, R)))  # type: ignore[arg-type]
        n = self.rng.normal(0.0, self.attitude_noise_rad, 3)
        attitude = (phi + float(n[0]), theta + float(n[1]), psi + float(n[2]))
        self.sink(t_us, tuple(s.gyro_rad_s), tuple(s.accel_m_s2), attitude)
