"""The quadrotor's on-board computer: the EKF of Algorithm 2 and the successive loops.

One task at the IMU's output period T_out (its own clock): propagate the estimate over the
last period with that period's inputs — the gyro and a_z held, the robot's V_t and ψ̇_t as
feed-forward (Algorithm 2, lines 4–8) — then fold in every measurement that reached the
computer since (lines 9–13: the altimeter, and each camera measurement once the on-board
image processing has finished with it; each keeps its exposure stamp), then run the loops
(§7: outer position PIDs → (66)–(68) → inner attitude PIDs → mixing) and write the four motor
commands. `estimator = "truth"` flies on the true relative state instead (control without
estimation error; the truth comes from the session probe, which the EKF path never reads).

The PID gains are parameters (`gain_params`: ROLL_KP … Z_KI) a GCS may set over MAVLink; a
change applies at the next period, the integrators kept.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from firmware_sim.control.successive_loops import (
    ControlOutput,
    Pid,
    SuccessiveLoopController,
    VisionAltitudeHold,
    relative_estimate,
)
from firmware_sim.estimation.quadrotor_ekf import QuadrotorEKF
from firmware_sim.mavlink_params import ParamSpec, ParamTable
from firmware_sim.quadrotor.config import QuadrotorConfig
from firmware_sim.quadrotor.parts import GroundRobot
from firmware_sim.vehicle.ground_robot import RobotState
from firmware_sim.vehicle.quadrotor_sensors import AltimeterReading, VisionMeasurement
from protocol.clock import ClockView
from protocol.records import ImuSample
from protocol.scheduler import PRIO_CONTROL, TaskSpec
from protocol.stats import FoldingFloats, FoldingRows

#: Host time (µs) one period may take on a wall clock (a pixel update is ~0.1 ms, a period
#: with every update ~0.5 ms on the reference machine).
BUDGET_US = 3000
LOOPS = ("roll", "pitch", "yaw", "x", "y", "z")
GAIN_FIELDS = ("kp", "kd", "ki")
_GAIN_MAX = 1000.0

#: (exposure, ready for the EKF, folded in at the period starting, command written) in µs.
VisionPath = tuple[int, int, int, int]


def vision_path_series(rows: np.ndarray) -> list[np.ndarray]:
    """What folding keeps of the camera → command rows: the 3 stage durations and the
    total, µs (`firmware_sim.quadrotor.report.QUAD_STAGES`)."""
    return [*(rows[:, i + 1] - rows[:, i] for i in range(3)), rows[:, 3] - rows[:, 0]]
TrueState = tuple[np.ndarray, tuple[float, float, float]]


def gain_params(ctrl: SuccessiveLoopController) -> ParamTable:
    """The loops' PID gains as MAVLink parameters (ROLL_KP, …, Z_KI), their design values."""
    table = ParamTable()
    for loop in LOOPS:
        g = getattr(ctrl, loop).g
        for k in GAIN_FIELDS:
            table.add(ParamSpec(f"{loop.upper()}_{k.upper()}", 0.0, _GAIN_MAX,
                                description=f"{k} of the {loop} PID (seed 002 §7)"),
                      getattr(g, k))
    return table


class OnboardComputer:
    """EKF + successive loops on the autopilot board (module docstring)."""

    name = "onboard"

    def __init__(self, qc: QuadrotorConfig, robot: GroundRobot, clock: ClockView,
                 now_us: Callable[[], int], set_motors: Callable[[tuple[float, ...]], None],
                 x0: np.ndarray, true_state: Callable[[], TrueState]) -> None:
        """`x0`: the estimate's start (the truth plus a draw from P₀, seeded by the
        vehicle); `true_state()`: the true relative state and body rates (the probe's),
        read only with `estimator = "truth"`."""
        self.qc = qc
        self.robot = robot
        self.clock = clock
        self.now_us = now_us
        self.set_motors = set_motors
        self.true_state = true_state
        self.period_us = qc.imu.period_us
        self.T_out = self.period_us * 1e-6
        prm, gains = qc.params(), qc.gains()
        self.ctrl = SuccessiveLoopController(prm, gains)
        self.params = gain_params(self.ctrl)
        self.params.subscribe(self._gain_changed)
        self.vision_alt = VisionAltitudeHold.from_altitude_gains(
            gains.z, qc.camera.f_px, qc.target.patch_side_m)
        P0 = np.diag(np.square(qc.ekf.initial_sigma))
        self.ekf = QuadrotorEKF(qc.ekf_params(), x0, P0)
        c = qc.control
        self._lpf_a = (1.0 - math.exp(-2 * math.pi * c.gyro_lpf_hz * self.T_out)
                       if c.gyro_lpf_hz > 0 else 1.0)
        self.rates_f = [0.0, 0.0, 0.0]
        self.imu: ImuSample | None = None
        self._u_prev: tuple[tuple[float, float, float], float, float, float] | None = None
        self._altimeter: list[AltimeterReading] = []
        self._vision: list[tuple[int, VisionMeasurement]] = []
        self._last_frame_us: int | None = None
        self.last_height_m: float | None = None  # the altimeter's latest reading
        # Bounded in long sessions: the oldest entries fold into statistics (protocol.stats).
        self.nis = {k: FoldingFloats() for k in ("altimeter", "pixels", "heading")}
        self.vision_paths = FoldingRows(vision_path_series)
        self.output: ControlOutput | None = None
        self.periods = 0

    # -- inputs (the sensors' deliveries) --------------------------------------------------
    def on_imu(self, sample: ImuSample) -> None:
        self.imu = sample

    def on_altimeter(self, reading: AltimeterReading) -> None:
        self._altimeter.append(reading)

    def on_vision(self, ready_us: int, vm: VisionMeasurement) -> None:
        self._vision.append((ready_us, vm))

    def _gain_changed(self, name: str, value: float) -> None:
        loop, k = name.lower().rsplit("_", 1)
        pid: Pid = getattr(self.ctrl, loop)
        pid.g = dataclasses.replace(pid.g, **{k: float(value)})

    # -- the period ------------------------------------------------------------------------
    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("control_loop", self._period, self.period_us,
                         phase_us=self.qc.imu.phase_us, budget_us=BUDGET_US,
                         priority=PRIO_CONTROL, view=self.clock, computer=self.name)]

    def _period(self, t_local: int) -> None:
        t_us = self.now_us()
        if self.imu is None:
            return
        rs = self.robot.state(t_us)
        ff = self.qc.control.feedforward
        if self._u_prev is not None:  # Algorithm 2, lines 4–8, with last period's inputs
            self.ekf.propagate(self.T_out, *self._u_prev)
        folded = self._measurements(t_us)
        imu = self.imu
        self._u_prev = (imu.gyro_rad_s, imu.accel_m_s2[2],
                        rs.speed_m_s if ff else 0.0, rs.turn_rate_rad_s if ff else 0.0)
        for i in range(3):
            self.rates_f[i] += self._lpf_a * (imu.gyro_rad_s[i] - self.rates_f[i])  # (45)
        self.output = self._control(t_us, rs)
        self.set_motors(self.output.delta)
        self.periods += 1
        end = self.now_us()
        for ready, vm in folded:
            self.vision_paths.append((vm.t_us, ready, t_us, end))

    def _measurements(self, t_us: int) -> list[tuple[int, VisionMeasurement]]:
        """Algorithm 2, lines 9–13: every reading that has reached the computer."""
        ekf = self.ekf
        for a in self._altimeter:
            self.nis["altimeter"].append(ekf.update_altimeter(a.height_m))
            self.last_height_m = a.height_m
        self._altimeter = []
        ready = [(r, vm) for r, vm in self._vision if r <= t_us]
        self._vision = [(r, vm) for r, vm in self._vision if r > t_us]
        for _r, vm in ready:
            self.nis["pixels"].append(ekf.update_pixels(vm.eps_x_px, vm.eps_y_px))
            self.nis["heading"].append(ekf.update_heading(vm.heading_rad))
            dt = 0.0 if self._last_frame_us is None else (vm.t_us - self._last_frame_us) * 1e-6
            self.vision_alt.frame(vm.eps_s_px, dt)
            self._last_frame_us = vm.t_us
        return ready

    def vision_fresh(self, t_us: int, within_us: int) -> bool:
        """Did a camera measurement reach the filter within `within_us` before `t_us`?"""
        return self._last_frame_us is not None and t_us - self._last_frame_us <= within_us

    def _control(self, t_us: int, rs: RobotState) -> ControlOutput:
        """The loops on the estimate (or the truth): §7 with the feed-forward of §7.6."""
        c = self.qc.control
        if self.qc.ekf.estimator == "truth":
            src, rates = self.true_state()
        else:
            src, rates = self.ekf.x, tuple(self.rates_f)
        est, at_v1 = relative_estimate(src, rates, rs.speed_m_s, rs.accel_m_s2,  # type: ignore[arg-type]
                                       rs.turn_rate_rad_s, c.feedforward)
        u_z = None
        if c.altitude_source == "image":  # ε_s^d = fS/h_d, (72)
            eps_des = self.qc.camera.f_px * self.qc.target.patch_side_m / -c.setpoint_m[2]
            u_z = self.vision_alt.u_z(eps_des, float(src[5]), self.T_out)
        turn = rs.turn_rate_rad_s if c.feedforward else 0.0
        return self.ctrl.update(self.T_out, est, c.setpoint_m, at_v1, turn,
                                psi_rel_des=c.heading_rad, u_z=u_z)

