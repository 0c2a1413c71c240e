"""PID control by successive loop closure (seed 002, §7): attitude inside, position outside.

Outer loops (63)–(65) treat p̈ = u as double integrators: u_x, u_y, u_z from PID on the relative
position p = vehicle − target (v1 frame) plus the target's acceleration as feed-forward (§7.6).
The virtual inputs are inverted into a thrust and attitude commands (66)–(68):
F/m = (g − u_z)/(cφ cθ), φ_c = atan(u_y cθ/(g − u_z)), θ_c = atan(u_x/(u_z − g)).
Inner loops (38)–(40) are PID on roll, pitch and the relative heading (§7.2, 7.3, 7.5) with the
body rates as the derivative; the wrench is mixed into motor commands (`quadrotor_mixing.mix`).

Gain rules (§7.2), for a plant ÿ = b·u: k_p = M/A so that a step of size A just saturates the
actuator limit M; k_d sets the damping ratio of s² + b k_d s + b k_p to ζ = 0.9 (k_d = 2ζω_n/b,
ω_n = √(b k_p)); k_i is small — the integrator's zero a decade below ω_n (k_i = k_p ω_n/10),
which leaves the dominant damping above 0.85 (`dominant_damping`) — and it is protected by
anti-windup: the integrator holds while the output is saturated in the error's direction and
its contribution is clamped.

[erratum] The seed writes the integral terms of the lateral, longitudinal and heading PIDs
(§7.4–7.5) with a + sign after −k_p p − k_d ṗ, which is positive feedback; they are −k_i ∫p here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_sim.vehicle.quadrotor_mixing import mix
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams
from protocol.frames import wrap_pi

ZETA = 0.9


@dataclass(frozen=True)
class PidGains:
    """u = sat(−k_p e − k_d ė − k_i ∫e) with |u| ≤ limit, |k_i ∫e| ≤ i_limit, and ∫e running
    only while |e| ≤ i_zone."""

    kp: float
    kd: float
    ki: float
    limit: float
    i_limit: float
    i_zone: float = math.inf

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "limit", "i_limit", "i_zone"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be ≥ 0")


def double_integrator_gains(b: float, M: float, A: float, zeta: float = ZETA,
                            ki_decade: float = 10.0, i_share: float = 0.3,
                            i_zone_share: float = 0.1) -> PidGains:
    """The gain rules of §7.2 for ÿ = b·u with actuator limit M and design step A."""
    if b <= 0 or M <= 0 or A <= 0:
        raise ValueError("b, M and A must be > 0")
    kp = M / A
    wn = math.sqrt(b * kp)
    return PidGains(kp=kp, kd=2.0 * zeta * wn / b, ki=kp * wn / ki_decade, limit=M,
                    i_limit=i_share * M, i_zone=i_zone_share * A)


def dominant_damping(gains: PidGains, b: float) -> float:
    """ζ of the dominant complex pair of s³ + b k_d s² + b k_p s + b k_i (1.0 if all real)."""
    roots = np.roots([1.0, b * gains.kd, b * gains.kp, b * gains.ki])
    cplx = [z for z in roots if abs(z.imag) > 1e-9]
    if not cplx:
        return 1.0
    z = max(cplx, key=lambda r: abs(r))
    return float(-z.real / abs(z))


class Pid:
    """One loop: u = sat(−k_p e − k_d ė − k_i ∫e + u_ff), conditional-integration anti-windup."""

    def __init__(self, gains: PidGains) -> None:
        self.g = gains
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, error: float, error_rate: float, dt: float, feedforward: float = 0.0) -> float:
        g = self.g
        u_pd = -g.kp * error - g.kd * error_rate + feedforward
        u = u_pd - g.ki * self.integral
        lim = g.limit
        saturated_same_way = (u > lim and error < 0) or (u < -lim and error > 0)
        if not saturated_same_way and g.ki > 0 and abs(error) <= g.i_zone:
            integral = self.integral + error * dt
            cap = g.i_limit / g.ki
            self.integral = cap if integral > cap else -cap if integral < -cap else integral
            u = u_pd - g.ki * self.integral
        return lim if u > lim else -lim if u < -lim else u


def invert_virtual_inputs(u_x: float, u_y: float, u_z: float, phi: float, theta: float,
                          mass_kg: float, g: float) -> tuple[float, float, float]:
    """(φ_c, θ_c, F) from (u_x, u_y, u_z), eqs. (66)–(68)."""
    if u_z >= g:
        raise ValueError("u_z must be < g (the thrust cannot pull downwards)")
    F = mass_kg * (g - u_z) / (math.cos(phi) * math.cos(theta))  # (66)
    phi_c = math.atan(u_y * math.cos(theta) / (g - u_z))  # (67)
    theta_c = math.atan(u_x / (u_z - g))  # (68)
    return phi_c, theta_c, F


def vision_altitude_uz(eps_s: float, eps_s_dot: float, eps_s_des: float, w: float,
                       integral: float, khat_p: float, khat_d: float, khat_i: float) -> float:
    """u_z from the target's image size ε_s, eq. (72) (k̂ = fS·k; w the vertical velocity)."""
    e2 = eps_s * eps_s
    return (khat_p * (eps_s_des - eps_s) / e2 - (khat_d / e2 + 2.0 * w / eps_s) * eps_s_dot
            + khat_i / e2 * integral)


def target_feedforward_v1(V_t: float, u1: float, u2: float,
                          psi_rel: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """(ṁ, m̈) of the robot resolved in v1 from what it tells (§7.6): V_t, u₁ = V̇_t, u₂ = ψ̇_t.

    In the robot's own axes its velocity is (V_t, 0) and its acceleration (u₁, V_t u₂); v1 is
    those axes turned by ψ̃ = ψ − ψ_t, so ṁ^{v1} = V_t (cos ψ̃, −sin ψ̃) and m̈^{v1} follows
    likewise. (The seed's version resolves them with the inverse rotation and drops the V_t of
    the normal acceleration.)
    """
    c, s = math.cos(psi_rel), math.sin(psi_rel)
    a_n = V_t * u2
    return (V_t * c, -V_t * s), (c * u1 + s * a_n, -s * u1 + c * a_n)


class VisionAltitudeHold:
    """Altitude from the target's image size, (72): a PID on ε_s → ε_s^d, gains k̂ = fS·k.

    The controller needs neither f nor S: k̂ are its gains. ε̇_s comes from a band-limited
    differentiator of the frames' ε_s (time constant `sigma_s`), w (the vertical velocity) from
    the estimator; the integral runs only while u_z is inside its limit and ε_s is within
    `i_zone_rel` of ε_s^d (the altimeter loop's integration zone, relative: 0.2 m at 6 m).
    """

    def __init__(self, khat_p: float, khat_d: float, khat_i: float, limit: float,
                 sigma_s: float = 0.1, i_zone_rel: float = 0.033) -> None:
        self.khat = (khat_p, khat_d, khat_i)
        self.limit = limit
        self.sigma = sigma_s
        self.i_zone_rel = i_zone_rel
        self.eps: float | None = None
        self.eps_dot = 0.0
        self.integral = 0.0

    @classmethod
    def from_altitude_gains(cls, z: PidGains, f_px: float, side_m: float) -> VisionAltitudeHold:
        """k̂ = fS·k of the altimeter loop's gains: the same closed loop near the setpoint."""
        fs = f_px * side_m
        return cls(fs * z.kp, fs * z.kd, fs * z.ki, z.limit)

    def frame(self, eps_s: float, dt: float) -> None:
        """A new measurement of ε_s, `dt` seconds after the previous one."""
        if self.eps is not None and dt > 0:
            a = (2 * self.sigma - dt) / (2 * self.sigma + dt)
            self.eps_dot = a * self.eps_dot + 2.0 / (2 * self.sigma + dt) * (eps_s - self.eps)
        self.eps = eps_s

    def u_z(self, eps_s_des: float, w: float, dt: float) -> float:
        """u_z of (72) for this control period (0 before the first frame)."""
        if self.eps is None:
            return 0.0
        kp, kd, ki = self.khat
        u = vision_altitude_uz(self.eps, self.eps_dot, eps_s_des, w, self.integral, kp, kd, ki)
        e = eps_s_des - self.eps
        if -self.limit < u < self.limit and abs(e) <= self.i_zone_rel * eps_s_des:
            self.integral += e * dt
        return max(-self.limit, min(self.limit, u))


@dataclass(frozen=True)
class SuccessiveLoopGains:
    """Every loop's gains, and the limits they were designed for."""

    roll: PidGains
    pitch: PidGains
    yaw: PidGains
    x: PidGains
    y: PidGains
    z: PidGains
    tilt_max_rad: float


def design_gains(params: QuadrotorParams, tilt_max_rad: float = math.radians(20.0),
                 step_xy_m: float = 2.0, step_z_m: float = 2.0, step_yaw_rad: float = 0.5,
                 accel_z_max_m_s2: float | None = None, zeta: float = ZETA) -> SuccessiveLoopGains:
    """The gains of every loop by the rules of §7.2 for this airframe.

    Actuator limits at hover (δ_h each): roll/pitch torque 2ℓk1·min(δ_h, 1 − δ_h) (one motor to
    its limit, the opposite one the other way, the thrust unchanged); yaw torque
    4k2·min(δ_h, 1 − δ_h); lateral acceleration g·tan(tilt_max) (design step: the roll/pitch
    command tilt_max); vertical acceleration ½g unless given.
    """
    Jx, Jy, Jz = params.inertia_kg_m2
    g = params.gravity_m_s2
    dh = params.hover_delta
    margin = min(dh, 1.0 - dh)
    if margin <= 0:
        raise ValueError("the motors cannot hover this airframe (hover δ ≥ 1)")
    tau_rp = 2.0 * params.arm_length_m * params.k1_n * margin
    tau_y = 4.0 * params.k2_nm * margin
    a_xy = g * math.tan(tilt_max_rad)
    a_z = 0.5 * g if accel_z_max_m_s2 is None else accel_z_max_m_s2
    return SuccessiveLoopGains(
        roll=double_integrator_gains(1.0 / Jx, tau_rp, tilt_max_rad, zeta),
        pitch=double_integrator_gains(1.0 / Jy, tau_rp, tilt_max_rad, zeta),
        yaw=double_integrator_gains(1.0 / Jz, tau_y, step_yaw_rad, zeta),
        x=double_integrator_gains(1.0, a_xy, step_xy_m, zeta),
        y=double_integrator_gains(1.0, a_xy, step_xy_m, zeta),
        z=double_integrator_gains(1.0, a_z, step_z_m, zeta),
        tilt_max_rad=tilt_max_rad)


@dataclass(frozen=True, slots=True)
class ControlEstimate:
    """What the loops need, in the v1 frame: relative position and velocity, attitude, rates."""

    p_rel: tuple[float, float, float]  # p = vehicle − target
    v_rel: tuple[float, float, float]  # ṗ − ṁ
    phi: float
    theta: float
    psi_rel: float  # ψ̃ = ψ − ψ_t
    rates: tuple[float, float, float]  # (p, q, r), filtered gyro


def relative_estimate(state: np.ndarray | tuple[float, ...], rates: tuple[float, float, float],
                      speed_m_s: float, accel_m_s2: float, turn_rate_rad_s: float,
                      feedforward: bool) -> tuple[ControlEstimate, tuple[float, float]]:
    """The loops' input from a relative state (x, y, z, ẋ, ẏ, ż, φ, θ, ψ̃) and the robot's report.

    The velocity becomes ṗ − ṁ in v1 and the robot's m̈^{v1} is returned as the feed-forward
    (§7.6) — both zero when `feedforward` is off. The on-board EKF and the library harness
    build their controller input here, so the two cannot drift apart.
    """
    psi_rel = wrap_pi(float(state[8]))
    if feedforward:
        vt_v1, at_v1 = target_feedforward_v1(speed_m_s, accel_m_s2, turn_rate_rad_s, psi_rel)
    else:
        vt_v1, at_v1 = (0.0, 0.0), (0.0, 0.0)
    est = ControlEstimate((float(state[0]), float(state[1]), float(state[2])),
                          (float(state[3]) - vt_v1[0], float(state[4]) - vt_v1[1],
                           float(state[5])),
                          float(state[6]), float(state[7]), psi_rel, rates)
    return est, at_v1


@dataclass(frozen=True, slots=True)
class ControlOutput:
    delta: tuple[float, float, float, float]
    u: tuple[float, float, float]  # (u_x, u_y, u_z)
    phi_c: float
    theta_c: float
    thrust_n: float
    torques: tuple[float, float, float]


class SuccessiveLoopController:
    """Outer position PIDs → (66)–(68) → inner attitude PIDs → mixing."""

    def __init__(self, params: QuadrotorParams, gains: SuccessiveLoopGains) -> None:
        self.params = params
        self.gains = gains
        self.roll, self.pitch, self.yaw = Pid(gains.roll), Pid(gains.pitch), Pid(gains.yaw)
        self.x, self.y, self.z = Pid(gains.x), Pid(gains.y), Pid(gains.z)

    def reset(self) -> None:
        for loop in (self.roll, self.pitch, self.yaw, self.x, self.y, self.z):
            loop.reset()

    def update(self, dt: float, est: ControlEstimate, p_des: tuple[float, float, float],
               target_accel_v1: tuple[float, float] = (0.0, 0.0),
               psi_dot_t: float = 0.0, psi_ddot_t: float = 0.0,
               psi_rel_des: float = 0.0, u_z: float | None = None) -> ControlOutput:
        """One period of every loop; `target_accel_v1` = (m̈_x, m̈_y) and the robot's ψ̇_t, ψ̈_t
        are the feed-forward; `psi_rel_des` the desired relative heading (0: aligned); `u_z`,
        when given, replaces the altitude PID (e.g. `VisionAltitudeHold`, (72))."""
        prm = self.params
        g, m = prm.gravity_m_s2, prm.mass_kg
        (px, py, pz), (vx, vy, vz) = est.p_rel, est.v_rel
        phi, theta = est.phi, est.theta
        # Outer loops (63)–(65), feed-forward of §7.6.
        u_x = self.x.update(px - p_des[0], vx, dt, target_accel_v1[0])
        u_y = self.y.update(py - p_des[1], vy, dt, target_accel_v1[1])
        if u_z is None:
            u_z = self.z.update(pz - p_des[2], vz, dt)
        phi_c, theta_c, F = invert_virtual_inputs(u_x, u_y, u_z, phi, theta, m, g)
        tmax = self.gains.tilt_max_rad
        phi_c = max(-tmax, min(tmax, phi_c))
        theta_c = max(-tmax, min(tmax, theta_c))
        # Inner loops (§7.2–7.3, 7.5): error = measured − commanded, derivative = body rate.
        p, q, r = est.rates
        tau_phi = self.roll.update(phi - phi_c, p, dt)
        tau_theta = self.pitch.update(theta - theta_c, q, dt)
        psi_dot = (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)
        psi_err = math.atan2(math.sin(est.psi_rel - psi_rel_des),
                             math.cos(est.psi_rel - psi_rel_des))
        tau_psi = self.yaw.update(psi_err, psi_dot - psi_dot_t, dt,
                                  prm.inertia_kg_m2[2] * psi_ddot_t)
        delta = mix(F, tau_phi, tau_theta, tau_psi, prm)
        return ControlOutput(delta, (u_x, u_y, u_z), phi_c, theta_c, F,
                             (tau_phi, tau_theta, tau_psi))
