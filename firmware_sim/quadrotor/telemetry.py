"""What the quadrotor sends down the modem: the octorotor's streams where they apply.

A 10 Hz tick on the on-board computer's clock, thinned by the radio's telemetry plan
(`firmware_sim.telemetry_plan`, the same budget as the octorotor's): HEARTBEAT with
MAV_TYPE_QUADROTOR (armed, active, guided — the vehicle flies its target-relative setpoint),
ATTITUDE (the EKF's φ, θ and the relative heading ψ̃ as yaw — the seed's estimator has no
absolute heading — with the gyro's body rates), LOCAL_POSITION_NED (the EKF's relative
position p = vehicle − target and its velocity, in the vehicle-1 frame: north along the
vehicle's heading), SERVO_OUTPUT_RAW (δ ∈ [0, 1] as 1000–2000 µs on four outputs), and
SYS_STATUS (gyro, accelerometer, the camera as vision_position — unhealthy when no measurement
reached the filter for 0.5 s — and the control loops) with EXTENDED_SYS_STATE (in the air by
the altimeter) at 1 Hz and on a change.
Every message is built by `protocol.mavlink_mapping` and packed by pymavlink in the radio.
"""

from __future__ import annotations

from firmware_sim.mcu2.radio import Radio
from firmware_sim.quadrotor.onboard import OnboardComputer
from protocol import mavlink_mapping as mm
from protocol.clock import ClockView
from protocol.modem_traffic import MCU1_COMPID
from protocol.scheduler import PRIO_CONTROL, TaskSpec
from protocol.telemetry_records import ExtendedSysState, Heartbeat, MotorOutputs, SystemStatus

TELEMETRY_PERIOD_US = 100_000
BUDGET_US = 2000
#: SYS_STATUS: the sensors and controls this vehicle has (all enabled in flight).
PRESENT = mm.sensor_mask("3d_gyro", "3d_accel", "vision_position", "ahrs",
                         "angular_rate_control", "attitude_stabilization", "yaw_position",
                         "z_altitude_control", "xy_position_control", "motor_outputs")
_VISION = mm.sensor_mask("vision_position", "xy_position_control", "yaw_position")
#: The camera counts as healthy while a measurement reached the filter this recently.
VISION_FRESH_US = 500_000
AIRBORNE_M = 0.3  # the altimeter's reading above which the vehicle is in the air


def delta_to_pwm_us(delta: float) -> int:
    """A motor command δ ∈ [0, 1] as the pulse width an ESC would take (1000–2000 µs)."""
    return int(round(1000 + 1000 * min(1.0, max(0.0, delta))))


class QuadrotorTelemetry:
    """The downlink tick (module docstring); its reads of the vehicle are methods."""

    def __init__(self, radio: Radio, computer: OnboardComputer | object, clock: ClockView,
                 motors: object) -> None:
        """`motors`: the plant, for the commanded δ (`delta_cmd`). Another vehicle (seed 001's,
        `firmware_sim.ozawa_vehicle`) reuses the tick with its own `attitude`,
        `local_position`, `heartbeat`, `vision_fresh` and `height_m`."""
        self.radio = radio
        self.computer = computer
        self.clock = clock
        self.motors = motors
        self.tick = 0
        self._sent: tuple[int, str] | None = None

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
        att = self.attitude()
        if att is not None and k % every["ATTITUDE"] == 0:
            send(t_us, MCU1_COMPID, mm.ned_attitude_to_msg(t_us, *att))
        if k % every["LOCAL_POSITION_NED"] == 0:
            send(t_us, MCU1_COMPID, mm.ned_local_position_to_msg(t_us, *self.local_position()))
        if k % every["SERVO_OUTPUT_RAW"] == 0:
            pwm = tuple(delta_to_pwm_us(d) for d in self.motors.delta_cmd)  # type: ignore[attr-defined]
            send(t_us, MCU1_COMPID, mm.motor_outputs_to_msg(MotorOutputs(t_us, pwm)))
        if k % every["HEARTBEAT"] == 0:
            send(t_us, MCU1_COMPID, mm.heartbeat_to_msg(self.heartbeat()))
        for rec in self.health(t_us, k % every["SYS_STATUS"] == 0):
            send(t_us, MCU1_COMPID, mm.record_to_msg(rec))

    # -- what the streams say: the EKF's estimate (another vehicle overrides these) ----------
    def attitude(self) -> tuple[tuple[float, float, float], object] | None:
        """(φ, θ, ψ) and the body rates for ATTITUDE, or None before the first IMU sample."""
        x, imu = self.computer.ekf.x, self.computer.imu
        if imu is None:
            return None
        return (float(x[6]), float(x[7]), float(x[8])), imu.gyro_rad_s

    def local_position(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Position and velocity (NED) for LOCAL_POSITION_NED."""
        x = self.computer.ekf.x
        return (float(x[0]), float(x[1]), float(x[2])), (float(x[3]), float(x[4]), float(x[5]))

    def heartbeat(self) -> Heartbeat:
        return Heartbeat("quadrotor", armed=True, state="active", flight_mode="guided")

    def vision_fresh(self, t_us: int) -> bool:
        """Did a camera measurement reach the on-board computer within `VISION_FRESH_US`?"""
        return self.computer.vision_fresh(t_us, VISION_FRESH_US)

    def height_m(self) -> float | None:
        """The height above ground the vehicle knows (None before it knows one)."""
        return self.computer.last_height_m

    def health(self, t_us: int, every_second: bool) -> list[object]:
        """SYS_STATUS and EXTENDED_SYS_STATE: at the 1 Hz tick, or when the camera's health
        or the landed state changed (as the octorotor's `firmware_sim.health`)."""
        health = PRESENT if self.vision_fresh(t_us) else PRESENT & ~_VISION
        h = self.height_m()
        landed = "undefined" if h is None else "in_air" if h > AIRBORNE_M else "on_ground"
        if not every_second and (health, landed) == self._sent:
            return []
        self._sent = (health, landed)
        ln = self.radio.link_health()
        lost, received = ln.lost_frames, ln.received_frames
        return [SystemStatus(sensors_present=PRESENT, sensors_enabled=PRESENT,
                             sensors_health=health,
                             drop_rate_comm=lost / (lost + received) if lost + received else 0.0,
                             errors_comm=ln.bad_frames),
                ExtendedSysState(landed)]
