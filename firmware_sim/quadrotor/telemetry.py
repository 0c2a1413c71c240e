"""What the quadrotor sends down the modem: the octorotor's streams where they apply.

A 10 Hz tick on the on-board computer's clock, thinned by the radio's telemetry plan
(`firmware_sim.telemetry_plan`, the same budget as the octorotor's): HEARTBEAT with
MAV_TYPE_QUADROTOR (armed, active, guided — the vehicle flies its target-relative setpoint),
ATTITUDE (the EKF's φ, θ and the relative heading ψ̃ as yaw — the seed's estimator has no
absolute heading — with the gyro's body rates), LOCAL_POSITION_NED (the EKF's relative
position p = vehicle − target and its velocity, in the vehicle-1 frame: north along the
vehicle's heading) and SERVO_OUTPUT_RAW (δ ∈ [0, 1] as 1000–2000 µs on four outputs).
Every message is built by `protocol.mavlink_mapping` and packed by pymavlink in the radio.
"""

from __future__ import annotations

from firmware_sim.mcu2.radio import Radio
from firmware_sim.quadrotor.onboard import OnboardComputer
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView
from protocol.modem_traffic import MCU1_COMPID
from protocol.scheduler import PRIO_CONTROL, TaskSpec
from protocol.telemetry_records import Heartbeat, MotorOutputs

TELEMETRY_PERIOD_US = 100_000
BUDGET_US = 2000


def delta_to_pwm_us(delta: float) -> int:
    """A motor command δ ∈ [0, 1] as the pulse width an ESC would take (1000–2000 µs)."""
    return int(round(1000 + 1000 * min(1.0, max(0.0, delta))))


class QuadrotorTelemetry:
    """The downlink tick (module docstring)."""

    def __init__(self, radio: Radio, computer: OnboardComputer, clock: ClockView,
                 motors: object) -> None:
        """`motors`: the plant, for the commanded δ (`delta_cmd`)."""
        self.radio = radio
        self.computer = computer
        self.clock = clock
        self.motors = motors
        self.tick = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("telemetry", self, TELEMETRY_PERIOD_US,
                         phase_us=TELEMETRY_PERIOD_US // 2, budget_us=BUDGET_US,
                         priority=PRIO_CONTROL, view=self.clock, computer="onboard")]

    def __call__(self, t_local: int) -> None:
        t_us = self.radio.clock.now_us()
        k = self.tick
        self.tick += 1
        every = self.radio.telemetry_plan.every
        send = self.radio.send
        x = self.computer.ekf.x
        imu = self.computer.imu
        if imu is not None and k % every["ATTITUDE"] == 0:
            send(t_us, MCU1_COMPID, mm.ned_attitude_to_msg(
                t_us, (float(x[6]), float(x[7]), float(x[8])), imu.gyro_rad_s))
        if k % every["LOCAL_POSITION_NED"] == 0:
            send(t_us, MCU1_COMPID, mm.ned_local_position_to_msg(
                t_us, (float(x[0]), float(x[1]), float(x[2])),
                (float(x[3]), float(x[4]), float(x[5]))))
        if k % every["SERVO_OUTPUT_RAW"] == 0:
            pwm = tuple(delta_to_pwm_us(d) for d in self.motors.delta_cmd)  # type: ignore[attr-defined]
            send(t_us, MCU1_COMPID, mm.motor_outputs_to_msg(MotorOutputs(t_us, pwm)))
        if k % every["HEARTBEAT"] == 0:
            hb = Heartbeat("quadrotor", armed=True, state="active", flight_mode="guided")
            send(t_us, MCU1_COMPID, mm.heartbeat_to_msg(hb))
