"""The aircraft's rigid-body dynamics, eqs. (20)–(47), integrated at a fixed step.

Newton–Euler (20): ξ̇ = v, m v̇ = R F_B − K_d v − m g e_z (eqs. 23–26, 44–46), Ṙ = R Ω̂,
J Ω̇ = τ − Ω × JΩ − τ_g − τ_f (eqs. 37, 47 in body rates). The body wrench (F_B, τ) comes from
the eight rotor thrusts through the constant matrix W of `rotors.wrench_matrix` (eqs. 22, 27–29,
36 and the τ, Δτ_{x,y} terms). Rotor speeds follow their PWM command through a first-order lag
and f_i = k ω_i². Attitude is integrated as a unit quaternion and read out as Z–Y–X Euler
angles (24); the aircraft cannot sink below z = 0 (ground contact).

The step is written in scalar Python on purpose: for 3-vectors that is several times faster
than numpy, and a 1 kHz plant must cost only a few µs per step for ≥ 50× real time.
Integration: exact first-order motor lag, velocity-Verlet translation (exact for the step's
constant acceleration), midpoint (RK2) body rates, rotation by the step's mean rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sim.vehicle.params import RotorParams, VehicleParams
from firmware_sim.vehicle.rotors import MAIN, N_ROTORS, motor_maps, rotor_geometry, wrench_matrix
from protocol.frames import euler_zyx_to_quat, quat_to_euler_zyx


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

    def __init__(self, vehicle: VehicleParams, rotors: RotorParams, dt_us: int) -> None:
        if dt_us <= 0:
            raise ValueError("physics step must be > 0 µs")
        self.vehicle = vehicle
        self.rotor_params = rotors
        self.dt_us = int(dt_us)
        self.dt = dt_us * 1e-6
        self.mass = vehicle.mass_kg
        self.Jx, self.Jy, self.Jz = vehicle.inertia()
        self.g = vehicle.gravity_m_s2
        self.kd = vehicle.drag_n_per_m_s
        self.kf = vehicle.friction_nm_per_rad_s
        self.maps = motor_maps(rotors)
        self.k = [m.k for m in self.maps]
        W = wrench_matrix(vehicle, rotors)
        self.W = W
        # Sparse rows of W: [(rotor index, coefficient), ...] for each wrench component.
        self._rows = [[(i, float(W[r, i])) for i in range(N_ROTORS) if abs(W[r, i]) > 1e-15]
                      for r in range(6)]
        self.alpha = [
            1.0 - math.exp(-self.dt / (rotors.main_time_constant_s if i in MAIN
                                       else rotors.lateral_time_constant_s))
            for i in range(N_ROTORS)
        ]
        _, _, spin = rotor_geometry(vehicle)
        self._gyro_coef = [-rotors.rotor_inertia_kg_m2 * float(spin[i]) for i in MAIN]
        # State.
        self.t_us = 0
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.rates = [0.0, 0.0, 0.0]
        self.omega = [0.0] * N_ROTORS
        self.omega_cmd = [0.0] * N_ROTORS
        self.pwm = [rotors.pwm_min_us] * N_ROTORS
        self.specific_force = [0.0, 0.0, self.g]  # body frame, what an accelerometer feels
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

    def step(self) -> None:
        """Advance the plant by one fixed step dt."""
        dt = self.dt
        om, cmd, al, k = self.omega, self.omega_cmd, self.alpha, self.k
        f = [0.0] * N_ROTORS
        for i in range(N_ROTORS):
            w = om[i] + (cmd[i] - om[i]) * al[i]
            om[i] = w
            f[i] = k[i] * w * w
        wr = [0.0] * 6
        for r, row in enumerate(self._rows):
            s = 0.0
            for i, c in row:
                s += c * f[i]
            wr[r] = s
        fbx, fby, fbz, tx, ty, tz = wr

        qw, qx, qy, qz = self.q
        # R (eq. 24) from the quaternion, body → inertial.
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)

        vx, vy, vz = self.vel
        kd = self.kd
        dx, dy, dz = -kd[0] * vx, -kd[1] * vy, -kd[2] * vz  # F_d = −K_d v (25)
        m = self.mass
        # Non-gravitational force in the inertial frame: R F_B + F_d (23, 25).
        nx = r00 * fbx + r01 * fby + r02 * fbz + dx
        ny = r10 * fbx + r11 * fby + r12 * fbz + dy
        nz = r20 * fbx + r21 * fby + r22 * fbz + dz
        ax, ay, az = nx / m, ny / m, nz / m - self.g  # (44)–(46)
        # Specific force in the body frame: Rᵀ (non-gravitational force) / m.
        sf = self.specific_force
        sf[0] = (r00 * nx + r10 * ny + r20 * nz) / m
        sf[1] = (r01 * nx + r11 * ny + r21 * nz) / m
        sf[2] = (r02 * nx + r12 * ny + r22 * nz) / m

        pos = self.pos
        pos[0] += (vx + 0.5 * ax * dt) * dt
        pos[1] += (vy + 0.5 * ay * dt) * dt
        pos[2] += (vz + 0.5 * az * dt) * dt
        vx += ax * dt
        vy += ay * dt
        vz += az * dt

        p, q, r = self.rates
        Jx, Jy, Jz = self.Jx, self.Jy, self.Jz
        kf = self.kf
        # Gyroscopic torque τ_g = Ω × H_rotors, H along body z from the main rotors.
        hz = 0.0
        for c, i in zip(self._gyro_coef, MAIN, strict=True):
            hz += c * om[i]
        gx, gy = q * hz, -p * hz
        # J Ω̇ = τ − Ω × JΩ − τ_g − τ_f  (37), (47), integrated by the midpoint rule (RK2):
        # forward Euler would pump energy into a free tumble (+0.3 % in 10 s at 1 kHz).
        pd = (tx - (q * r * (Jz - Jy)) - gx - kf[0] * p) / Jx
        qd = (ty - (r * p * (Jx - Jz)) - gy - kf[1] * q) / Jy
        rd = (tz - (p * q * (Jy - Jx)) - kf[2] * r) / Jz
        h = 0.5 * dt
        pm, qm, rm = p + pd * h, q + qd * h, r + rd * h
        gx, gy = qm * hz, -pm * hz
        pd = (tx - (qm * rm * (Jz - Jy)) - gx - kf[0] * pm) / Jx
        qd = (ty - (rm * pm * (Jx - Jz)) - gy - kf[1] * qm) / Jy
        rd = (tz - (pm * qm * (Jy - Jx)) - kf[2] * rm) / Jz
        p0, q0, r0 = p, q, r
        p += pd * dt
        q += qd * dt
        r += rd * dt

        # Rotation by the step's mean rate: q ← q ⊗ exp(Ω̄ dt / 2), Ω̄ = (Ω₀ + Ω₁) / 2.
        wx, wy, wz = 0.5 * (p0 + p), 0.5 * (q0 + q), 0.5 * (r0 + r)
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 1e-12:
            half = 0.5 * wn * dt
            s = math.sin(half) / wn
            ew, ex, ey, ez = math.cos(half), wx * s, wy * s, wz * s
            qw, qx, qy, qz = (
                qw * ew - qx * ex - qy * ey - qz * ez,
                qw * ex + qx * ew + qy * ez - qz * ey,
                qw * ey - qx * ez + qy * ew + qz * ex,
                qw * ez + qx * ey - qy * ex + qz * ew,
            )
            n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            self.q = [qw * n, qx * n, qy * n, qz * n]

        # Ground contact: the aircraft cannot sink below z = 0; resting on it, it stays put.
        if pos[2] <= 0.0:
            pos[2] = 0.0
            if vz < 0.0:
                vz = 0.0
            if nz <= m * self.g:
                vx = vy = vz = 0.0
                p = q = r = 0.0
                self.on_ground = True
        else:
            self.on_ground = False
        self.vel = [vx, vy, vz]
        self.rates = [p, q, r]
        self.t_us += self.dt_us

    # -- read-out --------------------------------------------------------------------------
    def euler(self) -> tuple[float, float, float]:
        """(ψ, θ, φ) of the current attitude."""
        return quat_to_euler_zyx(tuple(self.q))  # type: ignore[arg-type]

    def rotation(self) -> tuple[tuple[float, ...], ...]:
        """R body → inertial as nested tuples."""
        qw, qx, qy, qz = self.q
        return (
            (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
            (2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
            (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)),
        )

    def truth(self) -> TruthState:
        """A snapshot of the ground truth."""
        return TruthState(self.t_us, tuple(self.pos), tuple(self.vel), self.euler(),
                          tuple(self.rates), tuple(self.q))  # type: ignore[arg-type]
