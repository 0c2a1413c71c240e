"""The aircraft's rigid-body dynamics, eqs. (20)–(47), integrated at a fixed step.

Newton–Euler (20): ξ̇ = v, m v̇ = R F_B − K_d v − m g e_z (eqs. 23–26, 44–46), Ṙ = R Ω̂,
J Ω̇ = τ − Ω × JΩ − τ_g − τ_f (eqs. 37, 47 in body rates). The body wrench (F_B, τ) comes from
the eight rotor thrusts through the constant matrix W of `rotors.wrench_matrix` (eqs. 22, 27–29,
36 and the τ, Δτ_{x,y} terms). Rotor speeds follow their PWM command through a first-order lag
and f_i = k ω_i². Attitude is integrated as a unit quaternion and read out as Z–Y–X Euler
angles (24); the aircraft cannot sink below z = 0 (ground contact).

The step is written in scalar Python on purpose: for 3-vectors that is several times faster
than numpy, and a 1 kHz plant must cost only a few µs per step for ≥ 50× real time. It is
unrolled (the sparse wrench W f over the entries W can have, rotor by rotor) and computes each
quantity once; the accelerometer's specific force is evaluated only when read.
Integration: exact first-order motor lag, velocity-Verlet translation (exact for the step's
constant acceleration), midpoint (RK2) body rates, rotation by the step's mean rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from firmware_sim.vehicle.airframe import TrueAirframe
from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import MAIN, N_ROTORS, motor_maps, rotor_geometry, wrench_matrix
from protocol.frames import euler_zyx_to_quat, quat_to_euler_zyx

if TYPE_CHECKING:
    import numpy as np

# Where W (rows F_x, F_y, F_z, τ_x, τ_y, τ_z) can be non-zero for this rotor geometry
# (`rotors.rotor_geometry`): M1..M4 push along body z, M5/M7 along ±x, M6/M8 along ∓y, and each
# lateral rotor's extra lift lands on its main neighbour; every rotor may have a moment about
# every axis (a centre of mass off the body origin moves each thrust's lever arm).
# `Aircraft.step` is unrolled over exactly these entries, in this order.
_ALL = (0, 1, 2, 3, 4, 5, 6, 7)
_WRENCH_PATTERN = ((0, (4, 6)), (1, (5, 7)), (2, _ALL), (3, _ALL), (4, _ALL), (5, _ALL))


def _sparse_wrench(W: np.ndarray) -> tuple[float, ...]:
    """The coefficients of W the step multiplies, flat in `_WRENCH_PATTERN` order.

    An entry |W| ≤ 1e-15 counts as zero (as a rounding residue of the geometry); a non-zero
    entry outside the pattern means the geometry changed and the step must be re-unrolled.
    """
    coef = []
    for r, cols in _WRENCH_PATTERN:
        for i in range(N_ROTORS):
            w = float(W[r, i])
            if i in cols:
                coef.append(w if abs(w) > 1e-15 else 0.0)
            elif abs(w) > 1e-15:
                raise ValueError(f"wrench matrix entry W[{r}, {i}] = {w} is outside the "
                                 "unrolled pattern of Aircraft.step")
    return tuple(coef)


_sin, _cos, _sqrt = math.sin, math.cos, math.sqrt


def _rotation(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """R (eq. 24) of a unit quaternion, body → inertial, row by row (9 floats)."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return (1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy))


@dataclass(frozen=True, slots=True)
class TruthState:
    """Ground truth of the plant at one instant (session µs; paper frame)."""

    t_us: int
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]  # (psi, theta, phi)
    body_rates_rad_s: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]


class Aircraft:
    """The eight-rotor plant: state, rotor commands and one fixed integration step."""

    def __init__(self, vehicle: VehicleParams, rotors: RotorParams, dt_us: int,
                 airframe: TrueAirframe | None = None) -> None:
        """`airframe`: the true airframe (`airframe.draw_airframe`); default: exactly the
        nominal `vehicle` and `rotors`."""
        if dt_us <= 0:
            raise ValueError("physics step must be > 0 µs")
        af = airframe or TrueAirframe.nominal(vehicle, rotors)
        self.airframe = af
        vehicle = af.vehicle
        self.vehicle = vehicle
        self.rotor_params = rotors
        self.dt_us = int(dt_us)
        self.dt = dt_us * 1e-6
        self.mass = af.mass_kg
        self.Jx, self.Jy, self.Jz = af.inertia
        self.g = vehicle.gravity_m_s2
        self.kd = vehicle.drag_n_per_m_s
        self.kf = vehicle.friction_nm_per_rad_s
        self.maps = motor_maps(rotors)  # PWM → speed: the ESC and motor type (as nominal)
        # Thrust per ω² of each rotor: the true one (a motor of the batch gives more or less
        # thrust at the same PWM).
        self.k = [m.k * s for m, s in zip(self.maps, af.thrust_scale, strict=True)]
        W = wrench_matrix(vehicle, rotors, af.com_offset_m, af.torque_ratio_scale)
        self.W = W
        self._wrench_coef = _sparse_wrench(W)
        self.alpha = [1.0 - math.exp(-self.dt / tau) for tau in af.time_constants()]
        _, _, spin = rotor_geometry(vehicle)
        self._gyro_coef = [-rotors.rotor_inertia_kg_m2 * float(spin[i]) for i in MAIN]
        # Constants of the step, unpacked at once (the step is ~60 float operations, so every
        # attribute look-up counts); each is the very value the equations below used to read.
        Jx, Jy, Jz = self.Jx, self.Jy, self.Jz
        kdx, kdy, kdz = self.kd
        self._consts = (self.dt, 0.5 * self.dt, self.mass, self.g, self.mass * self.g,
                        -kdx, -kdy, -kdz, *self.kf, Jx, Jy, Jz, Jz - Jy, Jx - Jz, Jy - Jx)
        # State.
        self.t_us = 0
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.rates = [0.0, 0.0, 0.0]
        self.omega = [0.0] * N_ROTORS
        self.omega_cmd = [0.0] * N_ROTORS
        self.pwm = [rotors.pwm_min_us] * N_ROTORS
        # Specific force in the body frame (what an accelerometer feels): a list, or the step's
        # (attitude, non-gravitational force) it is computed from when first read.
        self._sf: list[float] | tuple[float, ...] = [0.0, 0.0, self.g]
        self.on_ground = False

    # -- set-up ----------------------------------------------------------------------------
    def reset(self, t_us: int, position: tuple[float, float, float],
              euler: tuple[float, float, float] = (0.0, 0.0, 0.0),
              velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
              hover_rotors: bool = True) -> None:
        """Place the aircraft; optionally spin the main rotors at hover thrust (airborne start)."""
        self.t_us = int(t_us)
        self.pos = [float(x) for x in position]
        self.vel = [float(x) for x in velocity]
        self.q = list(euler_zyx_to_quat(*euler))
        self.rates = [0.0, 0.0, 0.0]
        self.omega = [0.0] * N_ROTORS
        if hover_rotors:
            fz_per_newton = [self.W[2, i] for i in MAIN]
            f = self.mass * self.g / sum(fz_per_newton)
            for i in MAIN:
                self.omega[i] = math.sqrt(f / self.k[i])
        self.omega_cmd = list(self.omega)
        self.pwm = [self.maps[i].pwm_for_thrust(self.k[i] * self.omega[i] ** 2)
                    for i in range(N_ROTORS)]
        self.on_ground = self.pos[2] <= 0.0

    def set_pwm(self, index: int, pwm_us: int) -> None:
        """A PWM output of an MCU drives motor `index` (0-based: 0 = M1); saturated 1000–2000."""
        m = self.maps[index]
        lo, hi = m.pwm_min, m.pwm_min + m.pwm_span
        p = lo if pwm_us < lo else hi if pwm_us > hi else int(pwm_us)
        self.pwm[index] = p
        self.omega_cmd[index] = m.speed_from_pwm(p)

    # -- the step --------------------------------------------------------------------------
    def thrusts(self) -> list[float]:
        """Current rotor thrusts f_i = k_i ω_i² (N)."""
        return [self.k[i] * self.omega[i] * self.omega[i] for i in range(N_ROTORS)]

    def step(self, t_us: int | None = None) -> None:
        """Advance the plant by one fixed step dt.

        `t_us` (the scheduler's release time) is accepted and ignored, so that the step can
        be a periodic task's callable itself; the plant keeps its own time `self.t_us`.
        """
        dt, h, m, g, mg, nkdx, nkdy, nkdz = self._consts[:8]
        fbx, fby, fbz, tx, ty, tz, hz = self._rotors_and_wrench()
        qw, qx, qy, qz = self.q
        # R (eq. 24) from the quaternion, body → inertial (as `_rotation`, inlined).
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        r00, r01, r02 = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
        r10, r11, r12 = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
        r20, r21, r22 = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)

        vx, vy, vz = self.vel
        # Non-gravitational force in the inertial frame: R F_B + F_d, F_d = −K_d v (23, 25).
        nx = r00 * fbx + r01 * fby + r02 * fbz + nkdx * vx
        ny = r10 * fbx + r11 * fby + r12 * fbz + nkdy * vy
        nz = r20 * fbx + r21 * fby + r22 * fbz + nkdz * vz
        ax, ay, az = nx / m, ny / m, nz / m - g  # (44)–(46)
        # The accelerometer's specific force Rᵀ n / m is evaluated when it is read.
        self._sf = (qw, qx, qy, qz, nx, ny, nz)

        # Velocity Verlet, exact for the step's constant acceleration (h = dt/2).
        pos = self.pos
        pos[0] += (vx + ax * h) * dt
        pos[1] += (vy + ay * h) * dt
        pos[2] += (vz + az * h) * dt
        vx += ax * dt
        vy += ay * dt
        vz += az * dt

        p, q, r = self._rotate(tx, ty, tz, hz, qw, qx, qy, qz)

        # Ground contact: the aircraft cannot sink below z = 0; resting on it, it stays put.
        if pos[2] <= 0.0:
            pos[2] = 0.0
            if vz < 0.0:
                vz = 0.0
            if nz <= mg:
                vx = vy = vz = 0.0
                p = q = r = 0.0
                self.on_ground = True
        else:
            self.on_ground = False
        self.vel = [vx, vy, vz]
        self.rates = [p, q, r]
        self.t_us += self.dt_us

    def _rotors_and_wrench(self) -> tuple[float, float, float, float, float, float, float]:
        """Rotor speeds one step on (exact first-order lag towards the PWM command), and the
        body wrench of their thrusts f_i = k_i ω_i²: (F_B, τ, h_z), h_z the main rotors'
        angular momentum along body z."""
        o0, o1, o2, o3, o4, o5, o6, o7 = self.omega
        c0, c1, c2, c3, c4, c5, c6, c7 = self.omega_cmd
        a0, a1, a2, a3, a4, a5, a6, a7 = self.alpha
        k0, k1, k2, k3, k4, k5, k6, k7 = self.k
        o0 += (c0 - o0) * a0
        o1 += (c1 - o1) * a1
        o2 += (c2 - o2) * a2
        o3 += (c3 - o3) * a3
        o4 += (c4 - o4) * a4
        o5 += (c5 - o5) * a5
        o6 += (c6 - o6) * a6
        o7 += (c7 - o7) * a7
        self.omega = [o0, o1, o2, o3, o4, o5, o6, o7]
        f0, f1, f2, f3 = k0 * o0 * o0, k1 * o1 * o1, k2 * o2 * o2, k3 * o3 * o3
        f4, f5, f6, f7 = k4 * o4 * o4, k5 * o5 * o5, k6 * o6 * o6, k7 * o7 * o7
        # Body wrench W f, unrolled over the non-zero entries of W (`_sparse_wrench`), summed
        # in rotor order.
        (x4, x6, y5, y7, z0, z1, z2, z3, z4, z5, z6, z7, p0, p1, p2, p3, p4, p5, p6, p7,
         q0, q1, q2, q3, q4, q5, q6, q7, r0, r1, r2, r3, r4, r5, r6, r7) = self._wrench_coef
        fbx = x4 * f4 + x6 * f6
        fby = y5 * f5 + y7 * f7
        fbz = z0 * f0 + z1 * f1 + z2 * f2 + z3 * f3 + z4 * f4 + z5 * f5 + z6 * f6 + z7 * f7
        tx = p0 * f0 + p1 * f1 + p2 * f2 + p3 * f3 + p4 * f4 + p5 * f5 + p6 * f6 + p7 * f7
        ty = q0 * f0 + q1 * f1 + q2 * f2 + q3 * f3 + q4 * f4 + q5 * f5 + q6 * f6 + q7 * f7
        tz = r0 * f0 + r1 * f1 + r2 * f2 + r3 * f3 + r4 * f4 + r5 * f5 + r6 * f6 + r7 * f7
        # Gyroscopic torque τ_g = Ω × H_rotors = (q h_z, −p h_z, 0), H along body z from the
        # main rotors.
        g0, g1, g2, g3 = self._gyro_coef
        hz = g0 * o0 + g1 * o1 + g2 * o2 + g3 * o3
        return fbx, fby, fbz, tx, ty, tz, hz

    def _rotate(self, tx: float, ty: float, tz: float, hz: float, qw: float, qx: float,
                qy: float, qz: float) -> tuple[float, float, float]:
        """One step of the rotational motion: the new body rates, and the attitude
        quaternion (from q_w..q_z at the step's start) turned by their mean."""
        dt, h = self._consts[0], self._consts[1]
        kfx, kfy, kfz, Jx, Jy, Jz, Jzy, Jxz, Jyx = self._consts[8:]
        p, q, r = self.rates
        # J Ω̇ = τ − Ω × JΩ − τ_g − τ_f  (37), (47), integrated by the midpoint rule (RK2):
        # forward Euler would pump energy into a free tumble (+0.3 % in 10 s at 1 kHz).
        pd = (tx - (q * r * Jzy) - q * hz - kfx * p) / Jx
        qd = (ty - (r * p * Jxz) + p * hz - kfy * q) / Jy
        rd = (tz - (p * q * Jyx) - kfz * r) / Jz
        pm, qm, rm = p + pd * h, q + qd * h, r + rd * h
        pd = (tx - (qm * rm * Jzy) - qm * hz - kfx * pm) / Jx
        qd = (ty - (rm * pm * Jxz) + pm * hz - kfy * qm) / Jy
        rd = (tz - (pm * qm * Jyx) - kfz * rm) / Jz
        pn, qn, rn = p + pd * dt, q + qd * dt, r + rd * dt

        # Rotation by the step's mean rate: q ← q ⊗ exp(Ω̄ dt / 2), Ω̄ = (Ω₀ + Ω₁) / 2.
        wx, wy, wz = 0.5 * (p + pn), 0.5 * (q + qn), 0.5 * (r + rn)
        wn = _sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 1e-12:
            half = wn * h
            s = _sin(half) / wn
            ew, ex, ey, ez = _cos(half), wx * s, wy * s, wz * s
            qw, qx, qy, qz = (
                qw * ew - qx * ex - qy * ey - qz * ez,
                qw * ex + qx * ew + qy * ez - qz * ey,
                qw * ey - qx * ez + qy * ew + qz * ex,
                qw * ez + qx * ey - qy * ex + qz * ew,
            )
            n = 1.0 / _sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            self.q = [qw * n, qx * n, qy * n, qz * n]
        return pn, qn, rn

    @property
    def specific_force(self) -> list[float]:
        """Body-frame specific force of the last step, Rᵀ (R F_B + F_d) / m (m/s²)."""
        sf = self._sf
        if type(sf) is not list:
            qw, qx, qy, qz, nx, ny, nz = sf
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)
            m = self.mass
            sf = self._sf = [(r00 * nx + r10 * ny + r20 * nz) / m,
                             (r01 * nx + r11 * ny + r21 * nz) / m,
                             (r02 * nx + r12 * ny + r22 * nz) / m]
        return sf

    @specific_force.setter
    def specific_force(self, value: list[float]) -> None:
        self._sf = [float(v) for v in value]

    # -- read-out --------------------------------------------------------------------------
    def euler(self) -> tuple[float, float, float]:
        """(ψ, θ, φ) of the current attitude."""
        return quat_to_euler_zyx(self.q)  # type: ignore[arg-type]

    def rotation(self) -> tuple[tuple[float, ...], ...]:
        """R body → inertial as nested tuples."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(*self.q)
        return (r00, r01, r02), (r10, r11, r12), (r20, r21, r22)

    def truth(self) -> TruthState:
        """A snapshot of the ground truth."""
        return TruthState(self.t_us, tuple(self.pos), tuple(self.vel), self.euler(),
                          tuple(self.rates), tuple(self.q))  # type: ignore[arg-type]
