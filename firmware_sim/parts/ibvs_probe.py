"""The observer of a seed-001 flight: the paper's four panels' data at every control period.

`IbvsProbe` only reads (the plant's truth, the on-board program's last command, the camera's
frames) and never drives anything; it runs last at each instant (PRIO_LOG), after the law.
`IbvsLog` is what `tools.ibvs_harness.run_case` returns and what `firmware_sim.ozawa_outcomes`
measures and `tools.ozawa_figures` draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.control.ibvs_spring import gravity_direction
from firmware_sim.ozawa_config import Pose
from firmware_sim.parts.ibvs_computer import IbvsComputer
from firmware_sim.parts.wrench_plant import WrenchQuadrotor
from protocol.scheduler import PRIO_LOG, TaskSpec


@dataclass
class IbvsLog:
    """Arrays at every control period (paper frame), the frames' image points, the outcome."""

    t_s: np.ndarray
    position_m: np.ndarray  # (n, 3), world z up
    euler_rad: np.ndarray  # (n, 3): θ1 roll, θ2 pitch, θ3 yaw (paper's Z–Y–X)
    tilt_rad: np.ndarray  # (n,)
    ds: np.ndarray  # (n, 4): Δx_n, Δy_n, Δa_n, Δα held from the last frame
    thrust_n: np.ndarray  # (n,)
    torque_nm: np.ndarray  # (n, 3), body (paper)
    frame_t_s: np.ndarray  # (k,)
    frame_uv: np.ndarray  # (k, n_landmarks, 2) pixels
    goal: Pose
    outcome: str  # "completed", or why the run stopped
    frames_missed: int

    @property
    def position_error_m(self) -> np.ndarray:
        """p − p_goal, (n, 3)."""
        return self.position_m - np.asarray(self.goal.position_m)

    @property
    def orientation_error_rad(self) -> np.ndarray:
        """(θ1, θ2, θ3 − θ3*) with the yaw error wrapped to (−π, π]."""
        e = self.euler_rad.copy()
        e[:, 2] = np.angle(np.exp(1j * (e[:, 2] - self.goal.yaw_rad)))
        return e


class IbvsProbe:
    """Records the flight every `period_us` (the control period) and every camera frame."""

    def __init__(self, plant: WrenchQuadrotor, computer: IbvsComputer, period_us: int,
                 goal: Pose) -> None:
        self.plant = plant
        self.computer = computer
        self.period_us = int(period_us)
        self.goal = goal
        self._rows: list[tuple] = []
        self._frame_t: list[float] = []
        self._frame_uv: list[np.ndarray] = []

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("probe", self.record, self.period_us, priority=PRIO_LOG,
                         computer="simulator", record=False)]

    def on_frame(self, t_us: int, uv: np.ndarray) -> None:
        self._frame_t.append(t_us * 1e-6)
        self._frame_uv.append(uv)

    def record(self, t_us: int) -> None:
        cmd = self.computer.last
        if cmd is None:
            return
        R = self.plant.R_WB()
        y = gravity_direction(R)
        self._rows.append((t_us * 1e-6, self.plant.p_WB(), WrenchQuadrotor.euler(R),
                           math.acos(max(-1.0, min(1.0, -float(y[2])))),
                           (*cmd.ds_h, *cmd.ds_v), cmd.thrust_n, cmd.torque_nm))

    def latest(self) -> tuple | None:
        """The last row recorded: (t_s, p, euler, tilt, Δs, τ1, τ2), or None before one."""
        return self._rows[-1] if self._rows else None

    def log(self, outcome: str, n_landmarks: int) -> IbvsLog:
        rows = self._rows
        n = len(rows)

        def col(i: int, width: int | None = None) -> np.ndarray:
            if n == 0:
                return np.zeros((0,) if width is None else (0, width))
            return np.array([r[i] for r in rows], dtype=float)

        uv = np.array(self._frame_uv) if self._frame_uv else np.zeros((0, n_landmarks, 2))
        return IbvsLog(col(0), col(1, 3), col(2, 3), col(3), col(4, 4), col(5), col(6, 3),
                       np.array(self._frame_t), uv, self.goal, outcome,
                       self.computer.frames_lost)
