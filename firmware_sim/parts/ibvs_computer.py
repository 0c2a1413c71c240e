"""The on-board computer of seed 001: the image-moment law (56) with the virtual spring.

Two rows in its task table, on its own clock (`ClockView`):

- `ibvs_frame` (triggered by each camera frame): pixels → normalised points through the
  intrinsics ("the camera internal parameters used in (56)") → the image terms (features,
  errors, interaction blocks), held until the next frame (`SpringIbvsController.frame`);
- `ibvs_law` (every control period, 1 ms): (τ1, τ2) of (56) from the held terms and the IMU's
  fresh ʳy and ʳω, handed to the actuators (`SpringIbvsController.command`).

It stops the flight (`on_error`) when the law leaves its domain (the body not upright) or the
landmarks have been lost for `lost_limit_us` (or are not all in the first frame); before the
first frame the law waits.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.control.ibvs_controller import SpringIbvsController
from firmware_sim.control.ibvs_spring import SpringIbvsCommand
from firmware_sim.parts.gravity_imu import GravityImu
from firmware_sim.parts.landmark_camera import PRIO_LANDMARK_CAMERA
from firmware_sim.vehicle.camera import PinholeCamera
from firmware_sim.vehicle.landmarks import normalised_points
from protocol.clock import ClockView
from protocol.scheduler import PRIO_CONTROL, Task, TaskSpec

Array = np.ndarray
#: Host time a release may take on a wall clock before it counts as an overrun.
BUDGET_US = 1000


class IbvsComputer:
    """The program: `on_frame` per image (its triggered task), `control` per period."""

    def __init__(self, controller: SpringIbvsController, camera: PinholeCamera,
                 imu: GravityImu, actuate: Callable[[float, Array], None], period_us: int,
                 frame_period_us: int, *, name: str = "ibvs", clock: ClockView | None = None,
                 lost_limit_us: int = 1_000_000,
                 on_error: Callable[[str], None] | None = None) -> None:
        if period_us <= 0:
            raise ValueError("period_us must be > 0")
        self.controller = controller
        self.camera = camera
        self.imu = imu
        self.actuate = actuate
        self.period_us = int(period_us)
        self.name = name
        self.clock = clock or ClockView()
        self.frame_period_us = int(frame_period_us)
        self.lost_limit_us = int(lost_limit_us)
        self.on_error = on_error
        self.last: SpringIbvsCommand | None = None
        self.frames_used = 0
        self.frames_lost = 0
        self._lost_us = 0  # the frames lost in a row, as time
        self.frame_task: Task | None = None

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("ibvs_frame", self.on_frame, None, budget_us=BUDGET_US,
                         priority=PRIO_LANDMARK_CAMERA + 1, computer=self.name),
                TaskSpec("ibvs_law", self.control, self.period_us, budget_us=BUDGET_US,
                         priority=PRIO_CONTROL, view=self.clock, computer=self.name)]

    def bind(self, tasks: dict[str, Task]) -> None:
        self.frame_task = tasks["ibvs_frame"]

    @property
    def lost_us(self) -> int:
        """How long the landmarks have been missing from the frames (0 after a full one)."""
        return self._lost_us

    def _fail(self, reason: str) -> None:
        if self.on_error is None:
            raise RuntimeError(reason)
        self.on_error(reason)

    def on_frame(self, t_us: int, uv: Array | None) -> None:
        """A frame: the pixels of every landmark, or None (not all of them found)."""
        if uv is None:
            self.frames_lost += 1
            self._lost_us += self.frame_period_us
            if self.controller.terms is None or self._lost_us >= self.lost_limit_us:
                self._fail(f"landmarks out of the image at t = {t_us * 1e-6:.3f} s")
            return
        self._lost_us = 0
        sample = self.imu.latest
        if sample is None:
            self._fail("a frame before the first IMU sample")
            return
        self.controller.frame(t_us, normalised_points(self.camera, uv), sample.y)
        self.frames_used += 1

    def control(self, t_us: int) -> None:
        if self.controller.terms is None:
            # Before the first frame's terms the law has nothing to servo on: it waits (the
            # start's hover thrust holds). On SimClock the frame at t = 0 comes first; on a
            # wall clock the first law release may run before the first frame's task. A
            # flight that never sees the landmarks ends at its first frame (`on_frame`).
            return
        sample = self.imu.latest
        if sample is None:
            self._fail("no IMU sample yet")
            return
        try:
            cmd = self.controller.command(sample.y, sample.omega)
        except (ValueError, RuntimeError) as e:
            self._fail(f"law left its domain at t = {t_us * 1e-6:.3f} s: {e}")
            return
        self.last = cmd
        self.actuate(cmd.thrust_n, cmd.torque_nm)
