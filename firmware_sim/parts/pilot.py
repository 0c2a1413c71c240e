"""The pilot part (`scenario.altitude = "manual"`): a human on the throttle, over RC.

The paper's flight: vision for x–y only, the altitude flown by a pilot who watches the
aircraft (`firmware_sim.vehicle.pilot.HumanPilot`) and whose stick reaches MCU1 through the
RC link's latency (`[pilot]`).
"""

from __future__ import annotations

from collections.abc import Callable

from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle.pilot import HumanPilot
from protocol.link import Link
from protocol.scheduler import PRIO_DELIVERY, PRIO_SENSOR, Scheduler, TaskSpec


class Pilot:
    """Looks at the aircraft, moves the stick; the RC frame reaches `deliver(thrust_n)`."""

    def __init__(self, pilot: HumanPilot, rate_hz: float, plant: Aircraft, rc_link: Link,
                 sched: Scheduler, deliver: Callable[[float], None]) -> None:
        self.pilot = pilot
        self.period_us = int(round(1e6 / rate_hz))
        self.plant = plant
        self.rc_link = rc_link
        self.sched = sched
        self.deliver = deliver

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("pilot", self.look, self.period_us, priority=PRIO_SENSOR,
                         computer="pilot", record=False)]

    def look(self, t_us: int) -> None:
        u = self.pilot.throttle(t_us, self.plant.pos[2], self.plant.vel[2])
        if u is None:
            return
        for t in self.rc_link.send(t_us, 0):
            self.sched.at(t, self.deliver, u, priority=PRIO_DELIVERY)
