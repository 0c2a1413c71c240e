"""The plant part of seed 001: the shared quadrotor, stepped at the physics rate, driven by a
commanded wrench and observed in the paper's frames.

Ozawa & Chaumette's law (56) outputs the collective thrust τ1 and the body torque τ2 (the
input u of (14)); `apply` hands them to the quadrotor's mixer (`Quadrotor.set_wrench`: exactly
by default, or through the motors' [0, 1] limits). The plant integrates NED / body FRD (seed
002's model, `firmware_sim.vehicle.quadrotor`); the law and the cases use the paper's z-up
world and body (x forward, y left, z up), so this part is where the two meet — positions map
by diag(1, −1, −1) (`protocol.frames`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from firmware_sim.vehicle.quadrotor import Quadrotor
from protocol.frames import euler_zyx_to_R, ned_to_paper, zup_rotation_to_ned
from protocol.scheduler import PRIO_PHYSICS, TaskSpec

Array = np.ndarray


class WrenchQuadrotor:
    """The airframe of a seed-001 run: `Quadrotor` plus its paper-frame read-outs."""

    def __init__(self, plant: Quadrotor, *, ideal: bool = True,
                 on_error: Callable[[str], None] | None = None) -> None:
        """`ideal`: the wrench exactly (δ unsaturated); `on_error(reason)`: told when the
        body leaves the model's domain (pitch ±90°), instead of raising in the scheduler."""
        self.plant = plant
        self.ideal = ideal
        self.on_error = on_error

    def task_table(self) -> list[TaskSpec]:
        dt = self.plant.dt_us
        return [TaskSpec("physics", self.step, dt, phase_us=dt, priority=PRIO_PHYSICS,
                         computer="simulator", batch=True)]

    def step(self, t_us: int) -> None:
        """Advance from t − dt to t."""
        try:
            self.plant.step()
        except ValueError as e:
            if self.on_error is None:
                raise
            self.on_error(f"plant left its domain at t = {t_us * 1e-6:.3f} s: {e}")

    def apply(self, thrust_n: float, torque_nm: Array) -> None:
        """τ1 (N, along the body's +z) and τ2 (N·m, paper body frame) through the mixer."""
        t = torque_nm
        self.plant.set_wrench(thrust_n, float(t[0]), -float(t[1]), -float(t[2]),
                              ideal=self.ideal)

    # -- what the sensors and the probe read (paper frames) --------------------------------
    def R_WB(self) -> Array:
        """Body → world rotation, both z up."""
        x = self.plant.x
        return zup_rotation_to_ned(euler_zyx_to_R(x[8], x[7], x[6]))

    def p_WB(self) -> Array:
        """Position of the centre of mass, world z up (m)."""
        x = self.plant.x
        return np.array(ned_to_paper((x[0], x[1], x[2])))

    def omega_body(self) -> Array:
        """ʳω, the body rates in the paper's body frame (rad/s)."""
        x = self.plant.x
        return np.array([x[9], -x[10], -x[11]])

    def rates_frd(self) -> list[float]:
        x = self.plant.x
        return [x[9], x[10], x[11]]

    def specific_force_frd(self) -> list[float]:
        return list(self.plant.specific_force)

    @staticmethod
    def euler(R_WB: Array) -> tuple[float, float, float]:
        """(θ1, θ2, θ3) = (roll, pitch, yaw) of R_WB = R_z(θ3) R_y(θ2) R_x(θ1), paper frame."""
        pitch = math.asin(max(-1.0, min(1.0, -float(R_WB[2, 0]))))
        return (math.atan2(float(R_WB[2, 1]), float(R_WB[2, 2])), pitch,
                math.atan2(float(R_WB[1, 0]), float(R_WB[0, 0])))
