"""MCU1's program: the 50 Hz IMU attitude/altitude loop of seed 000 (section VI).

Every release (50 Hz on MCU1's own clock, phased after the IMU sample has crossed the serial
line): fold the newest IMU sample into the attitude filter, then
- the attitude sPD (57)–(59) with Table I gains a1..a6 and σ_a, turned into body torques by the
  linearising law (48): τ = J·W_η·τ̃ + Ω × JΩ + k_f Ω (the Coriolis/gyroscopic and friction
  terms), with the lateral rotors' Δτ removed by the mixer;
- the altitude sPD (69) with b5, b6 and σ_b on MCU2's filtered z (over CAN), divided by
  cos θ cos φ so the vertical component is what (69) asks for;
- mixing to PWM for M1–M4, and the attitude frame to MCU2 on the CAN bus.
The −b·u_x, −b·u_y terms of (58)–(59) and the −b·ū of (69) need u_x, u_y: MCU2 sends them.
With `remix_on_lateral` (default) MCU1's CAN receive interrupt re-runs the mixer at once with
the last wanted wrench, so the lateral rotors' extra lift is compensated within the CAN latency
instead of up to one 20 ms period later — with Table I's slow attitude gains (a4 = 0.3 s⁻²)
that delay alone tilts the aircraft by degrees.
Failsafes: implausible IMU frames are refused and a stale IMU makes MCU1 land without attitude
feedback (`imu_failsafe.py`); MCU2's landing request (vision lost) and MAV_CMD_NAV_LAND land
on MCU2's altitude, or blind on the accelerometer (`blind_descent.py`) when it is stale.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import can

from firmware_sim import can_frames
from firmware_sim.config import ControlGains, FailsafeParams, Mcu1Params
from firmware_sim.control.lateral_thrust import lateral_thrusts
from firmware_sim.control.trim import Trim
from firmware_sim.events import EventSink
from firmware_sim.imu_frame import ImuFrameDecoder, ImuScales
from firmware_sim.mcu1.altitude_loop import altitude_thrust
from firmware_sim.mcu1.attitude_estimator import AttitudeEstimator
from firmware_sim.mcu1.attitude_loop import attitude_spd, linearising_torque
from firmware_sim.mcu1.blind_descent import BlindDescent
from firmware_sim.mcu1.imu_failsafe import ImuFailsafe
from firmware_sim.mcu1.mixer import MainRotorMixer
from firmware_sim.vehicle.params import VehicleParams
from protocol.frames import wrap_pi
from protocol.records import (
    AccelerationEstimate,
    AltitudeEstimate,
    AttitudeEstimate,
    FailsafeCommand,
    ImuSample,
    LateralCommand,
    Mcu1Status,
)


class Mcu1(can_frames.CanNode):
    """Attitude and altitude controller fed by the IMU; drives M1..M4."""

    def __init__(self, params: Mcu1Params, gains: ControlGains, vehicle: VehicleParams,
                 mixer: MainRotorMixer, scales: ImuScales,
                 set_pwm: Callable[[int, int], None],
                 send_can: Callable[[int, can.Message], None],
                 setpoint: tuple[float, float, float], setpoint_yaw: float,
                 field_yaw_rad: float = 0.0, failsafe: FailsafeParams | None = None,
                 on_event: EventSink | None = None) -> None:
        fs = failsafe or FailsafeParams()
        self.p = params
        self.gains = gains
        self.mass = vehicle.mass_kg
        self.g = vehicle.gravity_m_s2
        self.J = vehicle.inertia()
        self.kf = vehicle.friction_nm_per_rad_s
        self.kdz = vehicle.drag_n_per_m_s[2]
        self.mixer = mixer
        self.set_pwm = set_pwm
        self.send_can = send_can
        self.decoder = ImuFrameDecoder(scales)
        self.estimator = AttitudeEstimator(params.estimator, self.g, field_yaw_rad)
        self.z_d = setpoint[2]
        self.psi_d = setpoint_yaw
        self.latest_imu: ImuSample | None = None
        self._used_imu_t: int | None = None
        self.lateral = LateralCommand(0, 0.0, 0.0)
        self.altitude: AltitudeEstimate | None = None
        self.stale_imu = 0
        self.can_inbox = can_frames.CanInbox()  # rejections by cause (summary rejected{})
        self.seq = 0
        self.last_pwm: list[int] = []
        self.last_tilt_comp = 1.0
        self._last_wrench: tuple[float, tuple[float, float, float]] | None = None
        self.armed = True  # the paper's hover starts in the air
        self.landing = False
        self.descent_rate_m_s = fs.descent_rate_m_s
        self.land_timeout_s = 3.0
        self.altitude_stale_s = 0.3  # older MCU2 altitude is not extrapolated further
        self.blind_descent_thrust = 0.9  # × weight, while landing without fresh altitude
        self.airborne_m = 0.05  # a fresh altitude above this vetoes the land timeout
        self.touchdown_push_m = 0.2
        self._ground_since_us: int | None = None
        self._last_loop_us: int | None = None
        self.imu_fs = ImuFailsafe(int(round(fs.imu_stale_s * params.loop_rate_hz)),
                                  fs.gyro_limit_dps, fs.accel_limit_g, fs.enabled)
        self.blind = BlindDescent(self.mass, self.g)
        # Trim of the attitude (ψ, θ, φ) and altitude loops (control/trim.py); the integral
        # times and limits are set from the gains at each release (they may change in flight).
        # Limits: 5 rad/s² (≈ 0.1 N·m, a sixth of the pitch/roll authority) and 0.2 g. The
        # attitude trims learn only near a steady state (rates ≤ 0.05 rad/s); the altitude's
        # always (a mass or thrust error holds the aircraft off z_d from the first second).
        self.attitude_trim = [Trim(0.0, 5.0, rate_gate=0.05) for _ in range(3)]
        self.altitude_trim = Trim(0.0, 0.2 * self.g)
        # The pilot's collective over RC (manual altitude), (receive time, N); stale after
        # `rc_stale_s` (the receiver's failsafe): MCU1 then flies its own law again.
        self.rc_throttle: tuple[int, float] | None = None
        self.rc_stale_s = 0.5
        self.on_event: EventSink = on_event or (lambda cause, action, latency=None: None)

    # -- what MCU1 tells the others (typed records, never its objects) ---------------------
    def attitude_estimate(self) -> AttitudeEstimate | None:
        """The filter's latest estimate, stamped with its IMU sample's time (None before
        the filter has started)."""
        est = self.estimator
        if not est.initialised:
            return None
        return AttitudeEstimate(est.t_us, est.euler, est.euler_rates)  # type: ignore[arg-type]

    def status(self, now_us: int) -> Mcu1Status:
        """Armed, landing and the health of its inputs at `now_us` (MCU1's clock)."""
        alt = self.altitude
        fresh = alt is not None and now_us - alt.t_us <= self.altitude_stale_s * 1e6
        return Mcu1Status(now_us, self.armed, self.landing, not self.imu_fs.failed,
                          self.estimator.initialised, fresh)

    # -- inputs ----------------------------------------------------------------------------
    def on_imu_bytes(self, now_us: int, data: bytes) -> None:
        """Serial-port receive: parse frames, keep the newest sample."""
        for s in self.decoder.feed(data):
            if self.imu_fs.accept(now_us, s):
                self.latest_imu = s

    def _trim_gains(self) -> tuple[float, float, float]:
        """The proportional gains (a2, a4, a6) the attitude trims are scaled by."""
        a, _ = self.gains.attitude_law()
        return a[1], a[3], a[5]

    def on_rc_throttle(self, now_us: int, thrust_n: float) -> None:
        """RC receiver (input capture): the pilot's collective, calibrated in newtons. Once
        one has arrived, MCU1 flies the altitude by it (`scenario.altitude = "manual"`)."""
        if math.isfinite(thrust_n):
            self.rc_throttle = (now_us, thrust_n)

    def align(self, samples: list[ImuSample]) -> None:
        """Ground alignment before the flight on IMU samples taken at rest (attitude, gyro
        bias: `AttitudeEstimator.align`)."""
        self.estimator.align(samples)

    def on_can(self, now_us: int, msg: can.Message) -> None:
        """CAN receive from MCU2: lateral forces, altitude and acceleration estimates."""
        rec = self.can_inbox.decode(msg, now_us)
        if rec is None:
            return
        if isinstance(rec, LateralCommand):
            self.lateral = rec
            if self.p.remix_on_lateral and self._last_wrench is not None:
                self._mix(*self._last_wrench)
        elif isinstance(rec, AltitudeEstimate):
            self.altitude = rec
        elif isinstance(rec, AccelerationEstimate):
            self.estimator.set_acceleration(now_us, rec.accel_m_s2, rec.std_m_s2)
        elif isinstance(rec, FailsafeCommand) and rec.action == "land":
            if self.armed and not self.landing:
                self.land()  # MCU2's vision failsafe: no fixes for too long
        else:
            self.can_inbox.refuse("wrong_target")  # a frame meant for the other MCU

    def apply_params(self, table: object) -> None:
        """A MAVLink PARAM_SET changed MCU1's table: take the new gains and setpoint at once
        (the next loop uses them; swapping the frozen gains object is atomic)."""
        self.gains = table.apply_to_gains(self.gains)  # type: ignore[attr-defined]
        (_, _, self.z_d), self.psi_d = table.apply_to_setpoint(  # type: ignore[attr-defined]
            (0.0, 0.0, self.z_d), self.psi_d)

    def set_armed(self, armed: bool) -> None:
        """Arm or disarm (COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM): disarmed = motors off."""
        self.armed = armed
        if not armed:
            self.landing = False
            self._ground_since_us = None
            for tr in (*self.attitude_trim, self.altitude_trim):
                tr.reset()
            for i in range(4):
                self.set_pwm(i, self.mixer.maps[i].pwm_min)

    def land(self) -> None:
        """MAV_CMD_NAV_LAND: lower z_d at `descent_rate_m_s`, disarm on the ground."""
        self.landing = True

    def _mix(self, fz: float, tau: tuple[float, float, float]) -> None:
        if not self.armed:
            return
        lat = lateral_thrusts(self.lateral.u_x, self.lateral.u_y)
        pwm = self.mixer.pwm(self.mixer.thrusts(fz, tau, lat))
        for i, v in enumerate(pwm):
            self.set_pwm(i, v)
        self.last_pwm = pwm

    # -- the 50 Hz loop --------------------------------------------------------------------
    def attitude_loop(self, now_us: int, on_time: bool = True) -> None:
        """One release of the attitude/altitude loop (`now_us` is session time).

        `on_time` False: a release run late by a stalled host (WallClock), which the IMU
        watchdog does not count."""
        failed = self.imu_fs.check(now_us) if on_time else None
        if failed is not None and self.armed:
            self.on_event(failed, "descend without attitude feedback",
                          self.imu_fs.age_s(now_us))
            self.land()
        s = self.latest_imu
        if s is None or not self.armed:
            return
        if self.landing and self._last_loop_us is not None and self._landing_step(now_us):
            return
        dt = 0.0 if self._last_loop_us is None else \
            min(0.1, max(0.0, (now_us - self._last_loop_us) * 1e-6))
        self._last_loop_us = now_us
        imu_ok = not self.imu_fs.failed
        if not imu_ok:
            pass
        elif s.t_us == self._used_imu_t:
            self.stale_imu += 1
        else:
            self.estimator.update(s)
            self._used_imu_t = s.t_us
        euler = self.estimator.euler
        _, theta, phi = euler
        tau = self._attitude_torque(euler, dt, imu_ok)
        u = self._altitude_thrust(now_us, dt, euler, s, imu_ok)
        tilt = max(math.cos(theta) * math.cos(phi), 0.5)
        self.last_tilt_comp = tilt
        fz = u / tilt
        self._last_wrench = (fz, tau)
        self._mix(fz, tau)
        self.seq += 1
        self.send_can(now_us, can_frames.attitude_frame(euler[0], theta, phi, self.seq))
        # What the thrust asks of the vertical motion (drag cancelled by (69)'s +k_dz ż):
        # MCU2's filter predicts z with it over the fixes' latency (its acceleration bias
        # takes what the nominal mass and thrust get wrong).
        alt = self.altitude
        self.send_can(now_us, can_frames.vertical_frame(
            u / self.mass - self.g
            - (self.kdz * alt.vz_m_s / self.mass if alt is not None else 0.0)))

    def _landing_step(self, now_us: int) -> bool:
        """Lower the setpoint and run the land detector; True when it disarmed."""
        # z_d ramps on below the ground (to −touchdown_push_m) so the aircraft really sets
        # down instead of creeping towards z = 0 on the altitude law's tail.
        self.z_d = max(-self.touchdown_push_m, self.z_d - self.descent_rate_m_s
                       * (now_us - self._last_loop_us) * 1e-6)
        if self.z_d <= 0.0 and self._ground_since_us is None:
            self._ground_since_us = now_us
        alt = self.altitude
        # Land detector: the altitude estimate says ground, or the setpoint has been on
        # the ground for `land_timeout_s` (near the ground the target can leave the
        # cameras' view and the vision altitude go stale).
        # The timeout never disarms while a fresh altitude still says "in the air" (a
        # landing without attitude feedback lags its setpoint).
        fresh = alt is not None and now_us - alt.t_us <= self.altitude_stale_s * 1e6
        if self._ground_since_us is not None and (
                (fresh and alt.z_m < 0.03)
                or (now_us - self._ground_since_us >= self.land_timeout_s * 1e6
                    and not (fresh and alt.z_m > self.airborne_m))):
            self.set_armed(False)
            self.send_can(now_us, can_frames.failsafe_frame("disarm"))
            self.on_event("landed", "disarm", None)
            return True
        return False

    def _attitude_torque(self, euler: tuple[float, float, float], dt: float,
                         imu_ok: bool) -> tuple[float, float, float]:
        """The attitude law (linearising torque of the SPD law with its trims), or with no
        attitude feedback the trims' learnt torques open loop."""
        g = self.gains
        t_att, _ = g.integral_times()
        if not imu_ok:
            # No attitude feedback: only the trims' learnt torques, open loop — the constant
            # disturbances (centre of mass, motor spread) they cancelled still act, and
            # without them the aircraft tips within seconds; rotor friction damps the rates.
            trim = tuple(tr.value(k) for tr, k in zip(
                self.attitude_trim, self._trim_gains(), strict=True))
            return linearising_torque(trim, euler, (0.0, 0.0, 0.0), self.J, self.kf)
        _, theta, phi = euler
        a, sigma_a = g.attitude_law()
        kp = self._trim_gains()
        for tr in self.attitude_trim:
            tr.integral_time_s = t_att
        trim = tuple(tr.value(k) for tr, k in zip(self.attitude_trim, kp, strict=True))
        t_tilde = attitude_spd(euler, self.estimator.euler_rates, self.psi_d, a, sigma_a,
                               trim)  # type: ignore[arg-type]
        errors = (wrap_pi(euler[0] - self.psi_d), theta, phi)
        for tr, e, rate, k, out in zip(self.attitude_trim, errors, self.estimator.euler_rates,
                                       kp, t_tilde, strict=True):
            tr.update(e, dt, k, abs(out) >= sigma_a, rate)
        return linearising_torque(t_tilde, euler, self.estimator.rates, self.J, self.kf)

    def _altitude_thrust(self, now_us: int, dt: float, euler: tuple[float, float, float],
                         s: ImuSample, imu_ok: bool) -> float:
        """The collective thrust: the pilot's throttle, the altitude law (69) on MCU2's
        estimate extrapolated to now, the blind hold on the accelerometer when it went
        stale, or hover thrust until an estimate exists."""
        g = self.gains
        _, t_pos = g.integral_times()
        u = self.mass * self.g
        alt = self.altitude
        age = (now_us - alt.t_us) * 1e-6 if alt is not None else math.inf
        rc = self.rc_throttle
        if rc is not None and not self.landing and now_us - rc[0] <= self.rc_stale_s * 1e6:
            u = rc[1]  # the pilot flies the altitude (the paper's experiment)
        elif alt is not None and age <= self.altitude_stale_s:
            z_now, sigma_b = alt.z_m + alt.vz_m_s * age, g.position_saturation()
            tr = self.altitude_trim
            tr.integral_time_s = 0.0 if self.landing else t_pos  # a landing is not trimmed
            u = altitude_thrust(z_now, alt.vz_m_s, self.z_d, g.b5, g.b6, sigma_b, self.mass,
                                self.g, self.kdz, tr.value(g.b6))
            tr.update(z_now - self.z_d, dt, g.b6,
                      abs(g.b5 * alt.vz_m_s + g.b6 * (z_now - self.z_d)) >= sigma_b, alt.vz_m_s)
            if self.blind.running:
                self.blind.stop()
            if imu_ok:
                self.blind.learn(now_us, euler, s.accel_m_s2)
        elif imu_ok and (alt is not None or self.landing):
            # The altitude went stale (the fixes stopped; near the ground the target leaves
            # the cameras' view): hold the vertical speed at zero — or at the descent rate
            # while landing, until the land detector fires — on the accelerometer.
            if not self.blind.running:
                self.blind.start(now_us, alt.vz_m_s if alt is not None else 0.0)
            u = self.blind.update(now_us, euler, s.accel_m_s2,
                                  self.descent_rate_m_s if self.landing else 0.0,
                                  self.altitude_trim.value(g.b6))
        elif self.landing:
            # Neither altitude nor IMU: sink on open-loop thrust.
            u = self.mass * self.g * self.blind_descent_thrust
        return u
