"""The quadrotor session's probe: truth (the vehicle's and the target's), scoring and logs.

It observes only — the on-board computer never sees what it keeps (except, with
`estimator = "truth"`, the true relative state it is told to fly on):

- `truth.csv` (`QUAD_TRUTH_COLUMNS`, at `truth_rate_hz`): the plant's NED state, the ground
  robot's position and heading, the four motor commands δ;
- `ekf.csv`: the estimate x̂, its σ = √diag(P) and the true relative state (the EKF's nine
  states from truth, `true_relative_state`), at the same rate — `sitl report --plots` draws the
  ±3σ bands from it;
- the tracking error |vehicle − target| in the horizontal plane, its RMS after
  `converged_after_s`, and the EKF's NEES (summary.json `tracking`, `ekf`);
- the log_flush task that hands every log to the OS every 100 ms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_sim.csv_log import CsvLog
from firmware_sim.estimation.quadrotor_ekf import QuadrotorEKF
from firmware_sim.quadrotor.parts import GroundRobot
from firmware_sim.session_probe import LOG_FLUSH_PERIOD_US
from firmware_sim.vehicle.ground_robot import RobotState
from firmware_sim.vehicle.quadrotor import Quadrotor
from protocol.frames import ned_to_v1, wrap_pi
from protocol.scheduler import PRIO_LOG, TaskSpec
from protocol.stats import FoldingFloats

QUAD_TRUTH_COLUMNS = ["t_s", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s", "vd_m_s",
                      "phi_rad", "theta_rad", "psi_rad", "p_rad_s", "q_rad_s", "r_rad_s",
                      "target_north_m", "target_east_m", "target_heading_rad",
                      "delta1", "delta2", "delta3", "delta4"]
EKF_STATES = ["px_m", "py_m", "pz_m", "vx_m_s", "vy_m_s", "vz_m_s", "phi_rad", "theta_rad",
              "psi_rel_rad"]
EKF_COLUMNS = ["t_s", *(f"{s}_hat" for s in EKF_STATES), *(f"{s}_sigma" for s in EKF_STATES),
               *(f"{s}_true" for s in EKF_STATES), "nees"]


def true_relative_state(position_ned: tuple[float, ...], velocity_ned: tuple[float, ...],
                        euler: tuple[float, float, float], robot: RobotState) -> np.ndarray:
    """The EKF's nine states from the truth: p = vehicle − target and ṗ in v1, φ, θ, ψ̃."""
    phi, theta, psi = euler
    n, e = robot.position_ne_m
    px, py = ned_to_v1(position_ned[0] - n, position_ned[1] - e, psi)
    vx, vy = ned_to_v1(velocity_ned[0], velocity_ned[1], psi)
    return np.array([px, py, position_ned[2], vx, vy, velocity_ned[2], phi, theta,
                     wrap_pi(psi - robot.heading_rad)])


class QuadrotorProbe:
    """Truth, scoring and logs of one quadrotor flight (module docstring)."""

    def __init__(self, plant: Quadrotor, robot: GroundRobot, out_dir: Path | None,
                 truth_rate_hz: float, converged_after_s: float, setpoint_down_m: float,
                 flush_others: Callable[[], None] = lambda: None) -> None:
        self.plant = plant
        self.robot = robot
        self.period_us = int(round(1e6 / truth_rate_hz))
        self.converged_after_us = int(round(converged_after_s * 1e6))
        self.setpoint_down_m = setpoint_down_m
        self._flush_others = flush_others
        self.truth = CsvLog(out_dir / "truth.csv" if out_dir else None, QUAD_TRUTH_COLUMNS)
        self.ekf_csv = CsvLog(out_dir / "ekf.csv" if out_dir else None, EKF_COLUMNS)
        # The on-board estimator, observed (set by the vehicle; None: not running).
        self.ekf: QuadrotorEKF | None = None
        self.rows = 0
        self.horizontal = FoldingFloats()  # m, after convergence
        self.vertical = FoldingFloats()  # m, height error vs the setpoint, after convergence
        self.nees = FoldingFloats()
        self.max_horizontal_m = 0.0  # over the whole flight
        self.max_tilt_rad = 0.0  # over the whole flight: acos(cos φ cos θ)
        self.last_error_m = math.nan
        self.exposures = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("truth_log", lambda t: self.row(self.plant.t_us), self.period_us,
                         priority=PRIO_LOG, computer="simulator", record=False),
                TaskSpec("log_flush", lambda t: self.flush(), LOG_FLUSH_PERIOD_US,
                         phase_us=LOG_FLUSH_PERIOD_US, priority=PRIO_LOG,
                         computer="simulator", record=False)]

    def true_state(self) -> tuple[np.ndarray, tuple[float, float, float]]:
        """The true relative state now and the body rates (for `estimator = "truth"`)."""
        tr = self.plant.truth()
        rs = self.robot.state(self.plant.t_us)
        return (true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, rs),
                tr.body_rates_rad_s)

    def on_exposure(self, t_us: int) -> None:
        self.exposures += 1

    def row(self, t_us: int) -> None:
        """One truth.csv (and ekf.csv) row at the plant's own time, and the scores."""
        tr = self.plant.truth()
        rs = self.robot.state(t_us)
        n, e = rs.position_ne_m
        self.truth.row([t_us / 1e6, *tr.position_ned_m, *tr.velocity_ned_m_s, *tr.euler_rad,
                        *tr.body_rates_rad_s, n, e, rs.heading_rad, *self.plant.delta_cmd])
        self.rows += 1
        err = math.hypot(tr.position_ned_m[0] - n, tr.position_ned_m[1] - e)
        self.max_horizontal_m = max(self.max_horizontal_m, err)
        self.last_error_m = err
        phi, theta = tr.euler_rad[0], tr.euler_rad[1]
        self.max_tilt_rad = max(self.max_tilt_rad,
                                math.acos(max(-1.0, min(1.0, math.cos(phi) * math.cos(theta)))))
        x_true = true_relative_state(tr.position_ned_m, tr.velocity_ned_m_s, tr.euler_rad, rs)
        nees = math.nan
        if self.ekf is not None:
            nees = self.ekf.nees(x_true)
            self.ekf_csv.row([t_us / 1e6, *self.ekf.x, *np.sqrt(np.diag(self.ekf.P)), *x_true,
                              nees])
        if t_us >= self.converged_after_us:
            self.horizontal.append(err)
            self.vertical.append(tr.position_ned_m[2] - self.setpoint_down_m)
            if not math.isnan(nees):
                self.nees.append(nees)

    def figures(self) -> dict:
        """summary.json's `tracking` block."""
        h, v = self.horizontal.figures(), self.vertical.figures()
        return {"converged_after_s": self.converged_after_us / 1e6, "samples": h["n"],
                "rms_horizontal_m": h["rms"], "p99_horizontal_m": h["p99"],
                "max_horizontal_m_after": h["max"],
                "max_horizontal_m": self.max_horizontal_m,
                "max_tilt_deg": math.degrees(self.max_tilt_rad),
                "rms_vertical_m": v["rms"], "final_horizontal_m": self.last_error_m}

    def ekf_figures(self) -> dict:
        """summary.json's `ekf` block: the NEES after convergence (χ²₉: mean 9)."""
        n = self.nees.figures()
        return {"anees": n["mean"], "nees_p99": n["p99"], "samples": n["n"]}

    def flush(self) -> None:
        self.truth.flush()
        self.ekf_csv.flush()
        self._flush_others()

    def close(self) -> None:
        self.truth.close()
        self.ekf_csv.close()
