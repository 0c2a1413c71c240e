"""The IMU part of seed 001: the gravity direction ʳy and the body rates ʳω at the control rate.

The law (56) needs only ʳy and ʳω from the IMU (§1). "true" gives them from the plant;
"noisy" samples `firmware_sim.vehicle.imu`'s MEMS model (seed 002's numbers) and predicts ʳy
with the gyro, pulled toward the accelerometer's direction (`GravityDirectionFilter`). The
on-board program reads `latest`, sampled at the same instant before it (PRIO_SENSOR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_sim.control.ibvs_spring import gravity_direction
from firmware_sim.estimation.gravity_direction import GravityDirectionFilter
from firmware_sim.parts.wrench_plant import WrenchQuadrotor
from firmware_sim.vehicle.imu import Imu
from protocol.scheduler import PRIO_SENSOR, TaskSpec

Array = np.ndarray
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class GravitySample:
    """One IMU reading as the law uses it (paper body frame)."""

    t_us: int
    y: Array  # unit gravity direction ʳy (43)
    omega: Array  # ʳω, rad/s


class GravityImu:
    """ʳy and ʳω every `period_us`: true, or through an `Imu` and a `GravityDirectionFilter`."""

    def __init__(self, plant: WrenchQuadrotor, period_us: int, imu: Imu | None = None,
                 gravity_filter: GravityDirectionFilter | None = None) -> None:
        if period_us <= 0:
            raise ValueError("period_us must be > 0")
        self.plant = plant
        self.period_us = int(period_us)
        self.imu = imu
        self.filter = gravity_filter or GravityDirectionFilter()
        self.latest: GravitySample | None = None

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("imu", self.sample, self.period_us, priority=PRIO_SENSOR,
                         computer="imu")]

    def sample(self, t_us: int) -> GravitySample:
        p = self.plant
        if self.imu is None:
            s = GravitySample(t_us, gravity_direction(p.R_WB()), p.omega_body())
        else:
            r = self.imu.sample(t_us, p.rates_frd(), p.specific_force_frd(), _IDENTITY)
            gyro = np.array([r.gyro_rad_s[0], -r.gyro_rad_s[1], -r.gyro_rad_s[2]])  # FRD → paper
            accel = np.array([r.accel_m_s2[0], -r.accel_m_s2[1], -r.accel_m_s2[2]])
            y = self.filter.update(self.period_us * 1e-6, gyro, accel)
            s = GravitySample(t_us, y, gyro)
        self.latest = s
        return s
