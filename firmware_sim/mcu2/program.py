"""MCU2's program: the vision-rate lateral loop of seed 000 (section VI-B).

On each position measurement (one per camera frame, ~18 FPS / 55 ms, arriving by modem) —
the ground PC's sighting of the target relative to the aircraft, turned into a position with
MCU1's attitude at the exposure (`target_fix.py`), or, with the 6-DoF option or the ideal
sensor, a position already — the latency-aware Kalman filter estimates position and velocity
*now*; the position sPD
(67)–(68) with b1..b4 and σ_b gives the horizontal forces in the scenario frame, with the drag
term compensated; they are rotated into the body frame by MCU1's yaw (received over CAN) and
realised by the lateral rotors, each pair pushing one way (u_x = f5 − f7, u_y = f8 − f6).
MCU2 then tells MCU1 the forces it applied (for (58)–(59), (69)) and the filtered altitude.
A watchdog task (`watchdog`) runs the vision failsafe (`vision_failsafe.py`): no fresh fix →
zero lateral thrust, then a landing request to MCU1.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import can

from firmware_sim import can_frames
from firmware_sim.config import ControlGains, FailsafeParams, Mcu2Params
from firmware_sim.control.lateral_thrust import lateral_thrusts
from firmware_sim.control.trim import Trim
from firmware_sim.events import EventSink
from firmware_sim.mcu2.acceleration_observer import AccelerationObserver
from firmware_sim.mcu2.command_history import CommandHistory
from firmware_sim.mcu2.lateral_loop import position_spd
from firmware_sim.mcu2.position_estimator import LatencyAwarePositionFilter, PositionEstimate
from firmware_sim.mcu2.target_fix import AttitudeHistory, position_from_sighting
from firmware_sim.mcu2.vision_failsafe import VisionFailsafe
from firmware_sim.vehicle.params import VehicleParams
from firmware_sim.vehicle.rotors import LATERAL, MotorMap
from protocol.frames import euler_zyx_to_R
from protocol.records import (
    AttitudeEstimate,
    FailsafeCommand,
    Mcu2Status,
    PositionMeasurement,
    TargetSighting,
    VerticalCommand,
)
from protocol.telemetry_records import LocalPosition


class Mcu2(can_frames.CanNode):
    """Lateral position controller fed by position fixes; drives M5..M8."""

    def __init__(self, params: Mcu2Params, gains: ControlGains, vehicle: VehicleParams,
                 maps: list[MotorMap], set_pwm: Callable[[int, int], None],
                 send_can: Callable[[int, can.Message], None],
                 setpoint: tuple[float, float, float],
                 failsafe: FailsafeParams | None = None,
                 on_event: EventSink | None = None,
                 target_centre_m: tuple[float, float, float] = (0.0, 0.0, 0.6)) -> None:
        self.p = params
        self.gains = gains
        self.mass = vehicle.mass_kg
        self.kd = vehicle.drag_n_per_m_s
        self.maps = {i: maps[i] for i in LATERAL}
        self.set_pwm = set_pwm
        self.send_can = send_can
        self.setpoint = setpoint
        self.commands = CommandHistory(params.command_lag_us)
        self.filter = LatencyAwarePositionFilter(params.accel_noise_m_s2,
                                                 params.measurement_noise_m, self.commands,
                                                 params.accel_bias_walk_m_s2)
        # Vision-only acceleration for MCU1's accelerometer (CAN 0x113).
        self.accel_observer = AccelerationObserver(params.jerk_noise_m_s3,
                                                   params.measurement_noise_m)
        self.euler = (0.0, 0.0, 0.0)  # MCU1's (ψ, θ, φ), over CAN
        self.attitude_history = AttitudeHistory(int(params.attitude_history_s * 1e6),
                                                params.attitude_age_us)
        self.target_centre_m = target_centre_m
        self.sightings_without_attitude = 0  # no attitude at the exposure: fix not used
        self.g = vehicle.gravity_m_s2
        self.accel_cmd = (0.0, 0.0, 0.0)
        self.az_cmd = 0.0  # MCU1's commanded vertical acceleration (CAN 0x122)
        self.u = (0.0, 0.0)
        self.last_estimate: PositionEstimate | None = None
        self.last_pwm: list[int] = []
        self.can_inbox = can_frames.CanInbox()  # rejections by cause (summary rejected{})
        self.armed = True
        self.used_fixes = 0
        # Trim of the x and y loops (control/trim.py), integrated between fixes.
        # Learns only near a steady state: |ẋ| ≤ 2 cm/s (control/trim.py).
        self.position_trim = [Trim(0.0, 1.0, rate_gate=0.02) for _ in range(2)]
        self._last_fix_us: int | None = None
        fs = failsafe or FailsafeParams()
        self.vision_fs = VisionFailsafe(int(round(fs.vision_stale_s * 1e6)),
                                        int(round(fs.vision_descend_s * 1e6)), fs.enabled)
        self.on_event: EventSink = on_event or (lambda cause, action, latency=None: None)

    # -- what MCU2 tells the others (typed records) --------------------------------------
    def status(self) -> Mcu2Status:
        """Lateral servoing on fresh fixes, and whether a fix has come yet."""
        fs = self.vision_fs
        return Mcu2Status(fs.lateral_servo, fs.last_fix_us is not None)

    def local_position(self, t_us: int) -> LocalPosition | None:
        """The filter's latest estimate (position, velocity), stamped `t_us`; None before
        any fix."""
        e = self.last_estimate
        return None if e is None else LocalPosition(t_us, e.position, e.velocity)

    def on_can(self, now_us: int, msg: can.Message) -> None:
        """CAN receive from MCU1: its attitude (for the yaw rotation)."""
        rec = self.can_inbox.decode(msg, now_us)
        if rec is None:
            return
        if isinstance(rec, AttitudeEstimate):
            self.euler = rec.euler_rad
            self.attitude_history.add(now_us, rec.euler_rad)
        elif isinstance(rec, VerticalCommand):
            self.az_cmd = rec.az_m_s2
            ax, ay, _ = self.accel_cmd
            self.accel_cmd = (ax, ay, rec.az_m_s2)
            ex, ey, _ = self.commands.current
            self.commands.set(now_us, (ex, ey, rec.az_m_s2))
        elif isinstance(rec, FailsafeCommand) and rec.action == "disarm":
            self.set_armed(False)  # MCU1 landed: all motors off
        else:
            self.can_inbox.refuse("wrong_target")  # a frame meant for the other MCU

    def body_forces(self, fx: float, fy: float) -> tuple[float, float]:
        """Body-frame (u_x, u_y) whose inertial horizontal force, together with the main
        thrust's, is (fx, fy) — eqs. (51)–(52) solved for u_x, u_y.

        The paper's simplification (64)–(65) drops the main thrust's horizontal part u·sin θ
        ("for T large enough the angles are small"); with the slow attitude gains of Table I a
        1° tilt would then push the aircraft by g·sin 1° ≈ 0.17 m/s², a 14 cm offset at
        b2 = 1.2. The aircraft is fully actuated, so MCU2 cancels that part with MCU1's attitude
        (received over CAN) and the thrust MCU1 commands (m g / cos θ cos φ).
        """
        psi, theta, phi = self.euler
        if not self.p.rotate_by_yaw:
            psi = 0.0
        if not self.p.compensate_tilt:
            c, s = math.cos(psi), math.sin(psi)
            return c * fx + s * fy, -s * fx + c * fy
        R = euler_zyx_to_R(psi, theta, phi)
        u_z = self.mass * self.g / max(math.cos(theta) * math.cos(phi), 0.5)
        bx, by = fx - R[0, 2] * u_z, fy - R[1, 2] * u_z
        a, b, c, d = R[0, 0], R[0, 1], R[1, 0], R[1, 1]
        det = a * d - b * c
        return (d * bx - b * by) / det, (-c * bx + a * by) / det

    def apply_params(self, table: object) -> None:
        """A MAVLink PARAM_SET changed MCU2's table: new gains and horizontal setpoint."""
        self.gains = table.apply_to_gains(self.gains)  # type: ignore[attr-defined]
        self.setpoint, _ = table.apply_to_setpoint(self.setpoint, 0.0)  # type: ignore[attr-defined]

    def set_armed(self, armed: bool) -> None:
        """Disarmed: lateral motors off (the filter keeps running on the fixes)."""
        self.armed = armed
        if not armed:
            for tr in self.position_trim:
                tr.reset()
            for i in LATERAL:
                self.set_pwm(i, self.maps[i].pwm_min)
            self.u = (0.0, 0.0)

    def fix_from(self, rec: PositionMeasurement | TargetSighting
                 ) -> PositionMeasurement | None:
        """The position a received measurement gives: a sighting through MCU1's attitude at
        its exposure (None, counted, when the history does not cover it)."""
        if isinstance(rec, PositionMeasurement):
            return rec
        euler = self.attitude_history.at(rec.exposure_us)
        if euler is None:
            self.sightings_without_attitude += 1
            return None
        return position_from_sighting(rec, euler, self.target_centre_m)

    def lateral_loop(self, now_us: int, rec: PositionMeasurement | TargetSighting
                     ) -> PositionMeasurement | None:
        """One release, triggered by a position fix or a sighting; returns the position it
        gave (None when a sighting had no attitude at its exposure)."""
        meas = self.fix_from(rec)
        if meas is None:
            return None
        if not self.filter.update(meas.exposure_us, meas.position_m):
            return meas  # older than the filter (reordered): received, not used
        self.used_fixes += 1
        if self.accel_observer.update(meas.exposure_us, meas.position_m):
            ax, ay, az = self.accel_observer.acceleration
            self.send_can(now_us, can_frames.acceleration_frame(
                ax, ay, az, self.accel_observer.acceleration_std))
        change = self.vision_fs.on_fix(now_us)
        if change is not None:
            self.on_event("vision_recovered", "servo" if change == "recovered"
                          else "servo, landing continues", None)
        est = self.filter.estimate_at(now_us if self.p.predict_to_now else self.filter.t_us)
        self.last_estimate = est
        g = self.gains
        (x, y, z), (vx, vy, vz) = est.position, est.velocity
        xd, yd, _ = self.setpoint
        # (67)–(68): sPD in the scenario frame, accelerations then forces (drag compensated),
        # with the trim (control/trim.py) integrated over the time between fixes.
        sigma_b = g.position_saturation()
        _, t_pos = g.integral_times()
        trim = []
        for tr, kp in zip(self.position_trim, (g.b2, g.b4), strict=True):
            tr.integral_time_s = t_pos
            trim.append(tr.value(kp))
        ax, ay = position_spd((x, y), (vx, vy), (xd, yd), (g.b1, g.b2, g.b3, g.b4), sigma_b,
                              (trim[0], trim[1]))
        dt = 0.0 if self._last_fix_us is None else \
            min(0.5, max(0.0, (meas.exposure_us - self._last_fix_us) * 1e-6))
        self._last_fix_us = meas.exposure_us
        for tr, e, v, kp, out in zip(self.position_trim, (x - xd, y - yd), (vx, vy),
                                     (g.b2, g.b4), (ax, ay), strict=True):
            tr.update(e, dt, kp, abs(out) >= sigma_b, v)
        fx = self.mass * ax + self.kd[0] * vx
        fy = self.mass * ay + self.kd[1] * vy
        u_x, u_y = self.body_forces(fx, fy)
        self.accel_cmd = (ax, ay, self.az_cmd)
        # The filter predicts with what was commanded, trims included (their slow swings are
        # the loop's own dynamics); its acceleration bias takes the constant rest.
        self.commands.set(now_us, self.accel_cmd)
        if not self.armed:
            self.send_can(now_us, can_frames.altitude_frame(z, vz))
            return meas
        self._apply_lateral(now_us, u_x, u_y)
        self.send_can(now_us, can_frames.altitude_frame(z, vz))
        return meas

    def _apply_lateral(self, now_us: int, u_x: float, u_y: float) -> None:
        """Body forces (u_x, u_y) onto M5..M8, and MCU1 told what they really push."""
        f = lateral_thrusts(u_x, u_y)
        pwm = [self.maps[i].pwm_for_thrust(fi) for i, fi in zip(LATERAL, f, strict=True)]
        for i, v in zip(LATERAL, pwm, strict=True):
            self.set_pwm(i, v)
        self.last_pwm = pwm
        # What the rotors will actually push (after saturation) is what MCU1 must compensate.
        fa = [min(fi, self.maps[i].max_thrust_n) for i, fi in zip(LATERAL, f, strict=True)]
        self.u = (fa[0] - fa[2], fa[3] - fa[1])
        self.send_can(now_us, can_frames.lateral_frame(*self.u))

    def hold(self, now_us: int) -> None:
        """No position feedback: hold the learned trim as a scenario-frame force, with the
        main thrust's horizontal part cancelled by MCU1's current attitude (51)–(52) — so
        the aircraft drifts only by what the attitude estimate and the trim get wrong."""
        g = self.gains
        ax, ay = (tr.value(kp) for tr, kp in zip(self.position_trim, (g.b2, g.b4),
                                                 strict=True))
        self.accel_cmd = (ax, ay, self.az_cmd)
        self.commands.set(now_us, self.accel_cmd)
        if not self.armed:
            return
        self._apply_lateral(now_us, *self.body_forces(self.mass * ax, self.mass * ay))

    def watchdog(self, now_us: int) -> None:
        """Periodic failsafe check (MCU2's timer): vision stale → hold, then → descend.
        While no fix comes, every check re-applies the hold with MCU1's latest attitude."""
        change = self.vision_fs.check(now_us)
        if not self.vision_fs.lateral_servo:
            self.hold(now_us)
        if change is None:
            return
        age = self.vision_fs.age_s(now_us)
        if change == "stale":
            self.on_event("vision_stale", "hold: trim and tilt compensation on M5-M8, "
                          "attitude and altitude held", age)
        else:
            self.send_can(now_us, can_frames.failsafe_frame("land"))
            self.on_event("vision_lost", "descend", age)
