"""The quadrotor plant part (seed 002's model): integrated at the physics rate, with touchdown.

The plant steps by fixed increments on demand (`TaskSpec.batch`, as the octorotor's plant
part). It also watches for **touchdown** — the step at which the vehicle first meets the
ground (p_d reaches 0, `Quadrotor._ground_contact`): it records the instant, the position and
the vertical speed of the step before contact, and closes the landing gear's switch
(`on_contact`), which the on-board program reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from firmware_sim.vehicle.quadrotor import Quadrotor
from protocol.scheduler import PRIO_PHYSICS, TaskSpec


@dataclass(frozen=True)
class Touchdown:
    """The first ground contact: session µs, NED position (m), speeds just before (m/s)."""

    t_us: int
    position_ned_m: tuple[float, float, float]
    vertical_speed_m_s: float  # > 0: downwards
    horizontal_speed_m_s: float


class QuadrotorPlant:
    """The true airframe, its fixed step and its contact with the ground."""

    def __init__(self, plant: Quadrotor,
                 on_contact: Callable[[int], None] | None = None) -> None:
        self.plant = plant
        self.on_contact = on_contact
        self.touchdown: Touchdown | None = None

    def task_table(self) -> list[TaskSpec]:
        dt = self.plant.dt_us
        return [TaskSpec("physics", self.step, dt, phase_us=dt, priority=PRIO_PHYSICS,
                         computer="simulator", batch=True)]

    def step(self, t_us: int) -> None:
        q = self.plant
        if self.touchdown is not None:
            q.step(t_us)
            return
        vn, ve, vd = q.velocity_ned()
        q.step(t_us)
        if q.x[2] >= 0.0:
            self.touchdown = Touchdown(t_us, (q.x[0], q.x[1], q.x[2]), vd, math.hypot(vn, ve))
            if self.on_contact is not None:
                self.on_contact(t_us)
