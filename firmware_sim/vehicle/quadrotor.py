"""The quadrotor plant: the 12-state model (16)–(19) of seed 002, in NED, at a fixed step.

State (Beard §2.1): NED position (p_n, p_e, p_d = −h), body velocity (u, v, w), Euler angles
(φ, θ, ψ) and body rates (p, q, r); body FRD. Forces: gravity and the four motors of the +
layout through the corrected mixing (`quadrotor_mixing`); optional quadratic damping (seed 001,
(66)): b1 = d1 Q(v) v on the NED velocity, b2 = d2 Q(ω) ω on the body rates. The motor commands
δ_i ∈ [0, 1] reach the rotors through a first-order lag (time constant τ_m; 0 = none). The
ground is the plane p_d = 0: the vehicle cannot sink through it; when the upward part of its
thrust is below its weight it comes to rest there, level and still, until the thrust exceeds
the weight (a resting step only advances the motor lag).

Integration: the explicit midpoint rule (RK2) over the step, with the lagged δ(t) evaluated
exactly at both stages (δ(s) = δ_c + (δ_0 − δ_c) e^{−s/τ_m}); at 1 kHz its error is far below
what any test or peer comparison resolves (tests/firmware_sim/test_quadrotor.py checks it against
scipy's adaptive integrator). The step is scalar Python, as the octorotor's (`dynamics.py`),
since for 3-vectors that is several times faster than numpy: one derivative costs ~2 µs.
The Euler-angle kinematics (18) are singular at θ = ±90°; the model, as the paper's, holds for
|θ| < 90°, and the step raises `ValueError` rather than produce NaNs within 0.1° of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sim.vehicle.quadrotor_mixing import wrench
from firmware_sim.vehicle.quadrotor_params import QuadrotorParams
from protocol.frames import euler_zyx_to_R

_sin, _cos, _exp = math.sin, math.cos, math.exp
_COS_LIMIT = math.cos(math.radians(89.9))


@dataclass(frozen=True, slots=True)
class QuadrotorTruth:
    """Ground truth of the quadrotor at one instant (session µs; NED / body FRD)."""

    t_us: int
    position_ned_m: tuple[float, float, float]
    velocity_body_m_s: tuple[float, float, float]  # (u, v, w)
    velocity_ned_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]  # (φ, θ, ψ)
    body_rates_rad_s: tuple[float, float, float]  # (p, q, r)
    delta: tuple[float, float, float, float]  # motor commands reached (f, r, b, l)


class Quadrotor:
    """State, motor commands and one fixed integration step of (16)–(19)."""

    def __init__(self, params: QuadrotorParams, dt_us: int = 1000) -> None:
        if dt_us <= 0:
            raise ValueError("physics step must be > 0 µs")
        self.params = params
        self.dt_us = int(dt_us)
        self.dt = dt_us * 1e-6
        tau = params.motor_time_constant_s
        # Fraction of the way from δ_0 to δ_c that the lag leaves at s = dt/2 and s = dt.
        self._lag_half = _exp(-0.5 * self.dt / tau) if tau > 0 else 0.0
        self._lag_full = _exp(-self.dt / tau) if tau > 0 else 0.0
        Jx, Jy, Jz = params.inertia_kg_m2
        p = params
        self._consts = (self.dt, p.mass_kg, p.gravity_m_s2, Jx, Jy, Jz, (Jy - Jz) / Jx,
                        (Jz - Jx) / Jy, (Jx - Jy) / Jz, p.k1_n, p.k2_nm, p.arm_length_m,
                        p.drag_d1, p.drag_d2)
        self.t_us = 0
        # (p_n, p_e, p_d, u, v, w, φ, θ, ψ, p, q, r)
        self.x: list[float] = [0.0] * 12
        self.delta = [0.0] * 4
        self.delta_cmd = [0.0] * 4
        self.on_ground = True

    # -- set-up ----------------------------------------------------------------------------
    def reset(self, t_us: int, position_ned: tuple[float, float, float],
              euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
              velocity_body: tuple[float, float, float] = (0.0, 0.0, 0.0),
              rates: tuple[float, float, float] = (0.0, 0.0, 0.0),
              hover_motors: bool = True) -> None:
        """Place the vehicle (NED); optionally with the motors at hover (airborne start)."""
        self.t_us = int(t_us)
        self.x = [*map(float, position_ned), *map(float, velocity_body), *map(float, euler),
                  *map(float, rates)]
        d = self.params.hover_delta if hover_motors else 0.0
        self.delta = [d] * 4
        self.delta_cmd = [d] * 4
        self.on_ground = False
        if self.x[2] >= 0.0:
            self._ground_contact(self.x)

    def set_motor_commands(self, delta: tuple[float, float, float, float]) -> None:
        """The four commands (δ_f, δ_r, δ_b, δ_l), saturated to [0, 1]."""
        self.delta_cmd = [0.0 if d < 0.0 else 1.0 if d > 1.0 else float(d) for d in delta]

    # -- the step --------------------------------------------------------------------------
    def _deriv(self, x: list[float] | tuple[float, ...], d0: float, d1: float, d2: float,
               d3: float) -> tuple[float, ...]:
        """ẋ of (16)–(19) at state x with motor commands δ (plus the optional damping)."""
        (_, m, g, Jx, Jy, Jz, ax, ay, az, k1, k2, ell, c1, c2) = self._consts
        _, _, _, u, v, w, phi, theta, psi, p, q, r = x
        F = k1 * (d0 + d1 + d2 + d3)
        tphi = ell * k1 * (d3 - d1)
        ttheta = ell * k1 * (d0 - d2)
        tpsi = k2 * (d1 + d3 - d0 - d2)
        cf, sf = _cos(phi), _sin(phi)
        ct, st = _cos(theta), _sin(theta)
        cp, sp = _cos(psi), _sin(psi)
        # R_b^v (16), row by row.
        r00, r01, r02 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
        r10, r11, r12 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
        r20, r21, r22 = -st, sf * ct, cf * ct
        vn = r00 * u + r01 * v + r02 * w
        ve = r10 * u + r11 * v + r12 * w
        vd = r20 * u + r21 * v + r22 * w
        # (17): Coriolis, gravity in body, thrust along −z_b; damping b1 = d1 Q(v) v in NED,
        # turned into the body by R_v^b = (R_b^v)ᵀ.
        fx = -g * st
        fy = g * ct * sf
        fz = g * ct * cf - F / m
        if c1:
            bn, be, bd = c1 * abs(vn) * vn / m, c1 * abs(ve) * ve / m, c1 * abs(vd) * vd / m
            fx -= r00 * bn + r10 * be + r20 * bd
            fy -= r01 * bn + r11 * be + r21 * bd
            fz -= r02 * bn + r12 * be + r22 * bd
        du = r * v - q * w + fx
        dv = p * w - r * u + fy
        dw = q * u - p * v + fz
        # (18)
        if ct < _COS_LIMIT:
            raise ValueError(f"pitch θ = {math.degrees(theta):.2f}° reached ±90°: the "
                             "Euler-angle kinematics (18) are singular there")
        qr = q * sf + r * cf
        dphi = p + qr * st / ct
        dtheta = q * cf - r * sf
        dpsi = qr / ct
        # (19), with b2 = d2 Q(ω) ω.
        if c2:
            tphi -= c2 * abs(p) * p
            ttheta -= c2 * abs(q) * q
            tpsi -= c2 * abs(r) * r
        dp = ax * q * r + tphi / Jx
        dq = ay * p * r + ttheta / Jy
        dr = az * p * q + tpsi / Jz
        return (vn, ve, vd, du, dv, dw, dphi, dtheta, dpsi, dp, dq, dr)

    def step(self, t_us: int | None = None) -> None:
        """Advance by one fixed step dt (midpoint rule). `t_us` is accepted and ignored."""
        if self.on_ground and self._stays_on_ground():
            self.t_us += self.dt_us
            return
        dt = self.dt
        h = 0.5 * dt
        x0 = self.x
        c0, c1, c2, c3 = self.delta_cmd
        a0, a1, a2, a3 = self.delta
        lh, lf = self._lag_half, self._lag_full
        # The lagged commands at s = dt/2 and dt (exact solution of the first-order lag).
        m0, m1, m2, m3 = (c0 + (a0 - c0) * lh, c1 + (a1 - c1) * lh, c2 + (a2 - c2) * lh,
                          c3 + (a3 - c3) * lh)
        e0, e1, e2, e3 = (c0 + (a0 - c0) * lf, c1 + (a1 - c1) * lf, c2 + (a2 - c2) * lf,
                          c3 + (a3 - c3) * lf)
        x00, x01, x02, x03, x04, x05, x06, x07, x08, x09, x10, x11 = x0
        d00, d01, d02, d03, d04, d05, d06, d07, d08, d09, d10, d11 = self._deriv(
            x0, a0, a1, a2, a3)
        d00, d01, d02, d03, d04, d05, d06, d07, d08, d09, d10, d11 = self._deriv(
            (x00 + h * d00, x01 + h * d01, x02 + h * d02, x03 + h * d03, x04 + h * d04,
             x05 + h * d05, x06 + h * d06, x07 + h * d07, x08 + h * d08, x09 + h * d09,
             x10 + h * d10, x11 + h * d11), m0, m1, m2, m3)
        x = [x00 + dt * d00, x01 + dt * d01, x02 + dt * d02, x03 + dt * d03, x04 + dt * d04,
             x05 + dt * d05, x06 + dt * d06, x07 + dt * d07, x08 + dt * d08, x09 + dt * d09,
             x10 + dt * d10, x11 + dt * d11]
        self.delta = [e0, e1, e2, e3]
        if x[2] >= 0.0:
            self._ground_contact(x)
        else:
            self.on_ground = False
        self.x = x
        self.t_us += self.dt_us

    def _stays_on_ground(self) -> bool:
        """Resting (level, still): the lag advances; the vehicle stays while thrust ≤ weight."""
        lf = self._lag_full
        d = [c + (a - c) * lf for a, c in zip(self.delta, self.delta_cmd, strict=True)]
        p = self.params
        if p.k1_n * sum(d) > p.mass_kg * p.gravity_m_s2:
            return False  # lifting off: the full step integrates this period
        self.delta = d
        return True

    def _ground_contact(self, x: list[float]) -> None:
        """At p_d ≥ 0: no sinking; with the thrust's upward part below weight the vehicle rests,
        level and still."""
        p = self.params
        x[2] = 0.0
        cf, sf = _cos(x[6]), _sin(x[6])
        ct, st = _cos(x[7]), _sin(x[7])
        if p.k1_n * sum(self.delta) * cf * ct <= p.mass_kg * p.gravity_m_s2:
            x[3] = x[4] = x[5] = x[6] = x[7] = x[9] = x[10] = x[11] = 0.0
            self.on_ground = True
            return
        # Lifting off: only a downward NED velocity is removed. (−sθ, sφcθ, cφcθ) is the NED
        # down axis in body coordinates (row 3 of R_b^v).
        dx, dy, dz = -st, sf * ct, cf * ct
        vd = dx * x[3] + dy * x[4] + dz * x[5]
        if vd > 0.0:
            x[3] -= vd * dx
            x[4] -= vd * dy
            x[5] -= vd * dz
        self.on_ground = False

    # -- read-out --------------------------------------------------------------------------
    @property
    def specific_force(self) -> tuple[float, float, float]:
        """What an accelerometer feels, body FRD (m/s²): (non-gravitational force) / m.

        Without damping it is (0, 0, −F/m) (seed 002, §5.2); at rest on the ground, −g's body
        components (the ground's reaction).
        """
        p = self.params
        x = self.x
        g = p.gravity_m_s2
        phi, theta = x[6], x[7]
        if self.on_ground:
            return (g * math.sin(theta), -g * math.cos(theta) * math.sin(phi),
                    -g * math.cos(theta) * math.cos(phi))
        F = p.k1_n * sum(self.delta)
        ax, ay, az = 0.0, 0.0, -F / p.mass_kg
        if p.drag_d1:
            R = euler_zyx_to_R(x[8], theta, phi)
            vn = R @ x[3:6]
            b = R.T @ (p.drag_d1 * abs(vn) * vn / p.mass_kg)
            ax, ay, az = ax - b[0], ay - b[1], az - b[2]
        return (ax, ay, az)

    def velocity_ned(self) -> tuple[float, float, float]:
        """(ṗ_n, ṗ_e, ṗ_d) = R_b^v (u, v, w), eq. (16)."""
        x = self.x
        v = euler_zyx_to_R(x[8], x[7], x[6]) @ x[3:6]
        return (float(v[0]), float(v[1]), float(v[2]))

    def wrench(self) -> tuple[float, float, float, float]:
        """(F, τ_φ, τ_θ, τ_ψ) of the motor commands reached."""
        return wrench(tuple(self.delta), self.params)  # type: ignore[arg-type]

    def truth(self) -> QuadrotorTruth:
        """A snapshot of the ground truth."""
        x = self.x
        return QuadrotorTruth(self.t_us, (x[0], x[1], x[2]), (x[3], x[4], x[5]),
                              self.velocity_ned(), (x[6], x[7], x[8]), (x[9], x[10], x[11]),
                              tuple(self.delta))  # type: ignore[arg-type]
