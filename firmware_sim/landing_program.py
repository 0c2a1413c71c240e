"""The landing vehicle's on-board program: seed 003's flatness controller on a quadrotor.

Inputs: the pad fixes from the ground station (MAVLink bytes from the modem, decoded by
pymavlink: LANDING_TARGET and VISION_SPEED_ESTIMATE, `protocol.mavlink_mapping`), the IMU
(gyro, accelerometer) and the attitude reference (AHRS) at the IMU's rate, and the landing
gear's contact switch. Output: the four motor commands.

Control (docs/seed003_landing.md, "Closed loop"):

* (p, ṗ) from the latency-aware filter (`firmware_sim.estimation.pad_landing_filter`),
  Θ from the AHRS, Θ̇ from the gyro (body rates → Euler rates);
* the flat reference: the seed's smooth descent (`DescentPlan`), started at the first fix from
  where that fix puts the vehicle, to a hover point over the pad, a hold, and down;
* `landing_control` (5.6), Φ (5.7) with the feed-forward jets, and the seed's inner laws
  Θ⁽³⁾ = V_Θ (poles −10, −7 ± 7.1414i) and Ṫ_M = Ṫ_Md − 5(T_M − T_Md). A multirotor's attitude
  is of relative degree 2 (torque → Θ̈), so the program realises the seed's third-order chain
  by a dynamic extension: it integrates V_Θ into a commanded Θ̈ (and Ṫ_M into T_M), and turns
  Θ̈ into the body torque by the rigid-body inverse τ = J ω̇ + ω × Jω with ω̇ = W Θ̈ + Ẇ Θ̇. The
  rotors' 5 ms lag is left to the loop (its pole at −200 is far beyond the design's);
* before the first fix: level hover at the hover thrust; on contact: motors off.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from firmware_sim.control.flatness_landing import (
    DescentPlan,
    FlatnessGains,
    InnerOuterState,
    descent_reference,
    landing_control,
)
from firmware_sim.estimation.pad_landing_filter import PadFilterParams, PadLandingFilter
from firmware_sim.vehicle.quadrotor_mixing import mix
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams
from protocol.clock import ClockView
from protocol.frames import body_rates_to_euler_rates, euler_zyx_to_R
from protocol.landing_fix import PadFix
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.mavlink_mapping import msg_to_pad_fix, msg_to_pad_velocity
from protocol.scheduler import PRIO_CONTROL, TaskSpec
from protocol.transports.memory import InMemoryPair


@dataclass(frozen=True)
class LandingProgramParams:
    """The program's rate, its controller and its descent (times s, lengths m)."""

    rate_hz: float = 100.0
    phase_us: int = 0
    gains: FlatnessGains = field(default_factory=FlatnessGains)
    feedforward: bool = True
    hover_height_m: float = 1.0
    t_approach_s: float = 10.0
    t_hold_s: float = 2.0
    t_descent_s: float = 6.0
    touchdown_speed_m_s: float = 0.2
    # how a fix becomes a position: "ahrs" turns LANDING_TARGET's body-frame pad vector by the
    # vehicle's own attitude at the exposure (p = −R_PB c_B, as precision landing uses the
    # message); "vision" takes the homography's pose as it is (p of §6.1, R_est included)
    fix_attitude: str = "ahrs"
    filter: PadFilterParams = field(default_factory=PadFilterParams)

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and round(1e6 / self.rate_hz) >= 1):
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        if self.fix_attitude not in ("ahrs", "vision"):
            raise ValueError(f"fix_attitude must be \"ahrs\" or \"vision\", got "
                             f"{self.fix_attitude!r}")

    @property
    def period_us(self) -> int:
        return int(round(1e6 / self.rate_hz))


def euler_accel_to_body(theta: np.ndarray, theta_dot: np.ndarray,
                        theta_ddot: np.ndarray) -> np.ndarray:
    """ω̇ = W(Θ) Θ̈ + Ẇ Θ̇ for Z–Y–X angles Θ = (φ, θ, ψ): the derivative of
    p = φ̇ − ψ̇ sθ, q = θ̇ cφ + ψ̇ cθ sφ, r = ψ̇ cθ cφ − θ̇ sφ (`euler_rates_to_body_rates`)."""
    ph, th, _ = theta
    dph, dth, dps = theta_dot
    aph, ath, aps = theta_ddot
    sf, cf, st, ct = math.sin(ph), math.cos(ph), math.sin(th), math.cos(th)
    return np.array([
        aph - aps * st - dps * dth * ct,
        ath * cf - dth * dph * sf + aps * ct * sf - dps * dth * st * sf + dps * dph * ct * cf,
        aps * ct * cf - dps * dth * st * cf - dps * dph * ct * sf - ath * sf - dth * dph * cf,
    ])


class LandingProgram:
    """The on-board computer (a `firmware_sim.parts.Computer`): filter + flatness control."""

    name = "flight_computer"

    def __init__(self, params: LandingProgramParams, airframe: QuadrotorParams,
                 set_motors: Callable[[tuple[float, float, float, float]], None],
                 clock: ClockView | None = None) -> None:
        """`set_motors(δ)`: the four motor commands to the ESCs (the plant's input)."""
        self.p = params
        self.airframe = airframe
        self.set_motors = set_motors
        self.clock = clock or ClockView()
        self.filter = PadLandingFilter(params.filter)
        # the radio's bytes are handed in (`receive`); the endpoint parses and counts them
        self._radio = InMemoryPair("uplink")
        self.endpoint = MavlinkEndpoint(self._radio.b, sysid=1, compid=1)
        self.plan: DescentPlan | None = None
        self.t_plan0_us = 0
        self.theta = np.zeros(3)  # AHRS (φ, θ, ψ)
        self.rates = np.zeros(3)  # gyro (p, q, r)
        self.theta_ddot_c = np.zeros(3)  # the dynamic extension's states
        self.thrust_c = airframe.mass_kg * airframe.gravity_m_s2
        self.last_distance_m = 5.0
        self.landed = False
        self._attitude: deque[tuple[int, np.ndarray]] = deque(maxlen=400)  # (t, R_PB), 2 s
        self.fix_log: list[tuple] = []  # (exposure µs, p used (3))
        self.bad_messages = 0
        self.log: list[tuple] = []  # (t, p_est, pdot_est, p_ref, thrust) per release

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("landing_control", self.control, self.p.period_us,
                         phase_us=self.p.phase_us, priority=PRIO_CONTROL, view=self.clock,
                         computer=self.name)]

    # -- inputs ----------------------------------------------------------------------------
    def on_imu(self, t_us: int, gyro: tuple[float, float, float],
               accel: tuple[float, float, float], attitude: tuple[float, float, float]) -> None:
        """An IMU sample (body FRD) with the AHRS's attitude (φ, θ, ψ) at the same instant."""
        self.theta = np.array(attitude, dtype=float)
        self.rates = np.array(gyro, dtype=float)
        R = euler_zyx_to_R(attitude[2], attitude[1], attitude[0])
        self._attitude.append((t_us, R))
        a = R @ np.asarray(accel, dtype=float)
        a[2] += self.airframe.gravity_m_s2
        self.filter.add_acceleration(t_us, a)

    def on_contact(self, t_us: int) -> None:
        """The landing gear's switch closed: touchdown — motors off from now on."""
        self.landed = True
        self.set_motors((0.0, 0.0, 0.0, 0.0))

    def receive(self, t_us: int, data: bytes) -> None:
        """Bytes from the modem: every valid message used, bad frames counted (endpoint)."""
        for msg in self.endpoint.feed(data):
            try:
                if msg.get_type() == "LANDING_TARGET":
                    fix = msg_to_pad_fix(msg)
                    self.last_distance_m = fix.distance_m
                    pos = self._fix_position(fix)
                    if pos is None:
                        continue
                    self.fix_log.append((fix.exposure_us, *pos))
                    self.filter.add_fix(fix.exposure_us, pos, fix.distance_m)
                    if self.plan is None:
                        self._start_plan(t_us, tuple(pos))
                elif msg.get_type() == "VISION_SPEED_ESTIMATE":
                    v = msg_to_pad_velocity(msg)
                    self.filter.add_velocity(v.t_us, np.array(v.velocity_m_s),
                                             self.last_distance_m)
            except ValueError:
                self.bad_messages += 1

    def attitude_at(self, t_us: int) -> np.ndarray | None:
        """The AHRS's R_PB at the latest sample at or before t_us (None if none kept)."""
        best = None
        for t, R in self._attitude:
            if t > t_us:
                break
            best = R
        return best

    def _fix_position(self, fix: PadFix) -> np.ndarray | None:
        if self.p.fix_attitude == "vision" or fix.pad_centre_body_m is None:
            return np.array(fix.position_m)
        R = self.attitude_at(fix.exposure_us)
        if R is None:
            return None
        return -(R @ np.array(fix.pad_centre_body_m))

    def _start_plan(self, t_us: int, position: tuple[float, float, float]) -> None:
        p = self.p
        self.plan = DescentPlan(start=tuple(map(float, position)), psi_start=float(self.theta[2]),
                                psi_pad=0.0, hover_height=p.hover_height_m,
                                t_approach=p.t_approach_s, t_hold=p.t_hold_s,
                                t_descent=p.t_descent_s,
                                touchdown_speed=p.touchdown_speed_m_s)
        self.t_plan0_us = t_us

    # -- the loop --------------------------------------------------------------------------
    def control(self, t_us: int) -> None:
        if self.landed:
            self.set_motors((0.0, 0.0, 0.0, 0.0))
            return
        af = self.airframe
        dt = self.p.period_us * 1e-6
        th = self.theta
        psi_dot, theta_dot, phi_dot = body_rates_to_euler_rates(*self.rates, th[1], th[0])
        thd = np.array([phi_dot, theta_dot, psi_dot])
        if self.plan is None or not self.filter.initialised:
            # no fix yet: hold level at the hover thrust (Θ_d = (0, 0, ψ))
            c0, c1, c2 = self.p.gains.attitude_coeffs
            e = th - np.array([0.0, 0.0, th[2]])
            V = -c2 * self.theta_ddot_c - c1 * thd - c0 * e
            Tdot = self.p.gains.thrust_pole * (self.thrust_c - af.mass_kg * af.gravity_m_s2)
            p_log = (math.nan,) * 3
        else:
            pos, vel = self.filter.estimate_at(t_us)
            ref = descent_reference(self.plan, (t_us - self.t_plan0_us) * 1e-6)
            state = InnerOuterState(p=pos, p_dot=vel, theta=th, theta_dot=thd,
                                    theta_ddot=self.theta_ddot_c, thrust=self.thrust_c)
            cmd = landing_control(state, ref, af.mass_kg, self.p.gains, self.p.feedforward,
                                  af.gravity_m_s2)
            V, Tdot = cmd.theta_jerk, cmd.thrust_rate
            p_log = tuple(ref.p[0])
            self.log.append((t_us, *pos, *vel, *p_log, self.thrust_c))
        self.theta_ddot_c = self.theta_ddot_c + np.asarray(V) * dt
        t_max = 4 * af.k1_n
        self.thrust_c = min(t_max, max(0.0, self.thrust_c + float(Tdot) * dt))
        # Θ̈ → body torque (rigid-body inverse), then the + mixer
        w = np.asarray(self.rates)
        J = np.asarray(af.inertia_kg_m2)
        wdot = euler_accel_to_body(th, thd, self.theta_ddot_c)
        tau = J * wdot + np.cross(w, J * w)
        self.set_motors(mix(self.thrust_c, float(tau[0]), float(tau[1]), float(tau[2]), af))
