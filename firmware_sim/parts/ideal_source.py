"""The IDEAL POSITION SENSOR part (not vision): truth + Gaussian noise every period.

`session.position_source = "ideal"`: a stand-in for the whole vision path, at the cameras'
period and a fixed latency (`[ideal_sensor]`), each fix delivered to MCU2's lateral loop. A
camera blackout (`[faults] camera_blackout_s`) silences it too.
"""

from __future__ import annotations

from collections.abc import Callable

from firmware_sim.config import IdealSensorParams
from firmware_sim.faults import FaultParams, in_windows, windows_us
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.ideal_position_sensor import IdealPositionSensor
from protocol.link import Link
from protocol.records import PositionMeasurement
from protocol.scheduler import PRIO_SENSOR, TaskSpec

BUDGET_US = 1000


class IdealPositionSource:
    """Truth + noise → a link with a fixed latency → `deliver(t_us, fix)`."""

    def __init__(self, params: IdealSensorParams, sensor: IdealPositionSensor,
                 plant: Aircraft, link: Link, faults: FaultParams,
                 deliver: Callable[[int, PositionMeasurement], None]) -> None:
        self.params = params
        self.sensor = sensor
        self.plant = plant
        self.link = link
        self.deliver = deliver
        self._blackout = windows_us(faults.camera_blackout_s)
        self.measurements = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("position_source", self.measure, self.params.period_us,
                         phase_us=self.params.phase_us, budget_us=BUDGET_US,
                         priority=PRIO_SENSOR, computer="ideal_sensor")]

    def measure(self, t_us: int) -> None:
        meas = self.sensor.measure(t_us, self.plant.pos)
        if self._blackout and in_windows(t_us, self._blackout):
            return  # injected fault: no fix
        self.measurements += 1
        for t in self.link.send(t_us, 0):
            self.deliver(t, meas)
