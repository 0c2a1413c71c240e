"""The IMU part: samples the plant at its rate and writes each frame on the serial line.

Seed 000's Microbotics IMU (50 Hz): body rates, specific force and magnetic field, encoded
as 26-byte frames (`firmware_sim.imu_frame`) on the IMU → MCU1 serial wire. Injected faults
(`[faults]`): a silent IMU (`imu_dropout_s`) and a failed gyro (`imu_implausible_s`). Before
the flight it gives the frames of the aircraft at rest, for MCU1's ground alignment.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from firmware_sim.faults import FaultParams, in_windows, windows_us
from firmware_sim.imu_frame import ImuFrameDecoder, ImuScales, encode
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.imu import Imu
from protocol.records import ImuSample
from protocol.scheduler import PRIO_SENSOR, TaskSpec
from protocol.wire import SerialWire

#: Host time (µs) an IMU release may take on a wall clock before it counts as an overrun.
BUDGET_US = 1000


class ImuSensor:
    """The IMU on the airframe, its serial line, its faults."""

    def __init__(self, imu: Imu, scales: ImuScales, plant: Aircraft, wire: SerialWire,
                 faults: FaultParams,
                 on_sample: Callable[[int, Aircraft], None] | None = None) -> None:
        """`on_sample(t_us, plant)`: an observer told of each sampling instant (the probe's
        truth at the IMU sample), before any fault silences the sample."""
        self.imu = imu
        self.scales = scales
        self.plant = plant
        self.wire = wire
        self.on_sample = on_sample
        self.fault_gyro_rad_s = math.radians(faults.imu_fault_gyro_dps)
        self._dropout = windows_us(faults.imu_dropout_s)
        self._implausible = windows_us(faults.imu_implausible_s)

    def task_table(self) -> list[TaskSpec]:
        p = self.imu.p
        return [TaskSpec("imu", self.sample, p.period_us, phase_us=p.phase_us,
                         budget_us=BUDGET_US, priority=PRIO_SENSOR, computer="imu")]

    def sample(self, t_us: int) -> None:
        p = self.plant
        if self.on_sample is not None:
            self.on_sample(t_us, p)
        sample = self.imu.sample(t_us, p.rates, p.specific_force, p.rotation())
        if self._dropout and in_windows(t_us, self._dropout):
            return  # injected fault: the IMU is silent
        if self._implausible and in_windows(t_us, self._implausible):
            sample = type(sample)(sample.t_us, (self.fault_gyro_rad_s, *sample.gyro_rad_s[1:]),
                                  sample.accel_m_s2, sample.mag_gauss)
        self.wire.write(t_us, encode(sample, self.scales))

    def frames_at_rest(self, seconds: float) -> list[ImuSample]:
        """The IMU's frames while the aircraft stands still at its start pose before the
        flight (session times < 0), as MCU1 decodes them: the ground alignment's input."""
        p = self.plant
        R = p.rotation()
        g = p.g
        at_rest = [R[2][0] * g, R[2][1] * g, R[2][2] * g]  # Rᵀ (0, 0, g)
        period = self.imu.p.period_us
        n = max(2, int(round(seconds * 1e6 / period)))
        decoder = ImuFrameDecoder(self.scales)
        out = []
        for k in range(n):
            s = self.imu.sample(-(n - k) * period, [0.0, 0.0, 0.0], at_rest, R)
            out += decoder.feed(encode(s, self.scales))
        return out

    def close(self) -> None:
        self.wire.close()
