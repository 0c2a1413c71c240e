"""The plant part: the true airframe, integrated at the physics rate.

The plant is not a computer: nothing observes it between events, so on a wall clock its
fixed steps run on demand, just before each event (`TaskSpec.batch`, `protocol.scheduler`).
It integrates the *true* airframe (`[plant]`: seeded draws within tolerances, fixed offsets)
while the MCUs keep the nominal model (`[vehicle]`, `[rotors]`).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.vehicle.airframe import TrueAirframe, draw_airframe
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle_config import VehicleConfig
from protocol.scheduler import PRIO_PHYSICS, TaskSpec


def build_plant(cfg: VehicleConfig, rng: np.random.Generator) -> tuple[TrueAirframe, Aircraft]:
    """The true airframe drawn from the nominal one, and the rigid body at its start pose
    (the setpoint plus the scenario's airborne offset, the initial yaw)."""
    airframe = draw_airframe(cfg.vehicle, cfg.rotors, cfg.plant, rng)
    plant = Aircraft(cfg.vehicle, cfg.rotors, physics_period_us(cfg), airframe)
    sc = cfg.scenario
    start = tuple(p + o for p, o in zip(sc.setpoint_m, sc.initial_offset_m, strict=True))
    plant.reset(0, start, (math.radians(sc.initial_yaw_deg), 0.0, 0.0))
    return airframe, plant


def physics_period_us(cfg: VehicleConfig) -> int:
    return int(round(1e6 / cfg.session.physics_rate_hz))


def physics_task(plant: Aircraft, period_us: int) -> TaskSpec:
    """One step advances the plant from t − dt to t (released at dt, 2·dt, …)."""
    return TaskSpec("physics", plant.step, period_us, phase_us=period_us,
                    priority=PRIO_PHYSICS, computer="simulator", batch=True)
