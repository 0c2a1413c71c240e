"""MCU1 as a computer: its program on its own clock, its inputs and its task table.

The program (`firmware_sim.mcu1.program.Mcu1`) sees only *local* times (a `ClockView` with
offset and drift: a drifting crystal really changes its loop rate). Its inputs arrive here in
session time and are handed on in MCU1's: the IMU's serial bytes, CAN frames from MCU2, the
pilot's RC throttle. Its task table is one row: the 50 Hz attitude/altitude loop, phased after
the IMU frame has crossed the serial line. After each release it publishes its attitude
estimate (`attitude_estimate`, a typed record) to whoever observes it.
"""

from __future__ import annotations

from collections.abc import Callable

import can

from firmware_sim.config import Mcu1Params
from firmware_sim.mcu1.program import Mcu1
from firmware_sim.parts import released_on_time
from protocol.clock import ClockView, SimClock
from protocol.records import AttitudeEstimate
from protocol.scheduler import PRIO_CONTROL, Task, TaskSpec

#: Host time (µs) one loop may take on a wall clock — a tenth of its 20 ms period — before
#: the PWM it writes comes noticeably late: an overrun.
BUDGET_US = 2000


class Mcu1Computer:
    """MCU1: the attitude/altitude controller fed by the IMU; drives M1..M4."""

    name = "mcu1"

    def __init__(self, program: Mcu1, params: Mcu1Params, clock: ClockView, now_us: SimClock,
                 on_estimate: Callable[[AttitudeEstimate | None], None] | None = None) -> None:
        """`now_us`: the session clock (for inputs that carry no time); `on_estimate`: told
        MCU1's estimate after every loop (the probe scores it against truth)."""
        self.program = program
        self.params = params
        self.clock = clock
        self.session_clock = now_us
        self.on_estimate = on_estimate
        self._task: Task | None = None

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("attitude_loop", self._loop, int(round(1e6 / self.params.loop_rate_hz)),
                         phase_us=self.params.loop_phase_us, budget_us=BUDGET_US,
                         priority=PRIO_CONTROL, view=self.clock, computer=self.name)]

    def bind(self, tasks: dict[str, Task]) -> None:
        self._task = tasks["attitude_loop"]

    def _loop(self, t_us: int) -> None:
        assert self._task is not None
        local = self.clock.local_us(t_us)
        self.program.attitude_loop(local, released_on_time(self._task, local))
        if self.on_estimate is not None:
            self.on_estimate(self.program.attitude_estimate())

    # -- inputs, in session time -----------------------------------------------------------
    def on_imu_bytes(self, t_us: int, data: bytes) -> None:
        self.program.on_imu_bytes(self.clock.local_us(t_us), data)

    def on_can(self, t_us: int, msg: can.Message) -> None:
        self.program.on_can(self.clock.local_us(t_us), msg)

    def on_rc_throttle(self, thrust_n: float) -> None:
        self.program.on_rc_throttle(self.clock.local_us(self.session_clock.now_us()), thrust_n)
