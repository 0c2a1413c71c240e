"""The eight rotors: where they sit, which way they push, and the wrench their thrusts make.

M1..M4 are the front, right, rear and left *main* rotors (thrust along body +z); M5..M8 the
front, right, rear and left *lateral* rotors (section V). Each lateral rotor blows its wake over
the neighbouring main rotor, which gains the extra lift f9..f12 = b·(lateral thrust) (eq. 36).

Lateral thrust directions follow eqs. (27)–(28) with the documented u_y choice:
u_x = f5 − f7 (M5 pushes +x, M7 pushes −x), u_y = f8 − f6 (M8 pushes +y, M6 pushes −y).

Everything is linear in the eight thrusts, so the body wrench is one constant 6×8 matrix
W (force; torque per newton of each rotor's thrust): thrust moments r×n (the l_c(f·−f·)
terms of τ), reaction torques τ_Mi = k_r ω_i² = (k_r/k)·f_i (yaw signs + − + − as in τ_ψ;
the lateral pairs spin opposite), the lateral moments Δτ_{x,y} from the thrust line's height,
and the extra lift with its moment about the centre.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.vehicle.params import RotorParams, VehicleParams

N_ROTORS = 8
MAIN = (0, 1, 2, 3)
LATERAL = (4, 5, 6, 7)
# Main rotor that receives each lateral rotor's wake: M5→M1 (f9), M6→M2 (f10), M7→M3 (f11),
# M8→M4 (f12).
WAKE_TARGET = {4: 0, 5: 1, 6: 2, 7: 3}


def rotor_geometry(v: VehicleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions r_i (8×3, body), thrust axes n_i (8×3) and reaction-torque signs s_i (8)."""
    lc, la, h = v.arm_length_m, v.lateral_arm_m, v.lateral_height_m
    pos = np.array([
        [lc, 0, 0], [0, -lc, 0], [-lc, 0, 0], [0, lc, 0],  # M1 front, M2 right, M3 rear, M4 left
        [la, 0, h], [0, -la, h], [-la, 0, h], [0, la, h],  # M5..M8, same order
    ], dtype=float)
    axis = np.array([
        [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1],
        [1, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 1, 0],
    ], dtype=float)
    # τ_ψ = τ_M1 − τ_M2 + τ_M3 − τ_M4; lateral rotors on one axis spin opposite to each other.
    spin = np.array([1, -1, 1, -1, 1, 1, -1, -1], dtype=float)
    return pos, axis, spin


def wrench_matrix(v: VehicleParams, r: RotorParams,
                  com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  torque_ratio_scale: tuple[float, ...] | None = None) -> np.ndarray:
    """W (6×8): body [F_x, F_y, F_z, τ_x, τ_y, τ_z] per newton of each rotor's thrust.

    Moments are taken about the centre of mass, `com_offset_m` from the body origin (the
    true airframe's, `airframe.TrueAirframe`; the MCUs' nominal model has it at the origin);
    `torque_ratio_scale` multiplies each rotor's reaction-torque ratio k_r/k.
    """
    pos, axis, spin = rotor_geometry(v)
    pos = pos - np.asarray(com_offset_m, dtype=float)
    W = np.zeros((6, N_ROTORS))
    for i in range(N_ROTORS):
        ratio = r.main_torque_ratio_m if i in MAIN else r.lateral_torque_ratio_m
        if torque_ratio_scale is not None:
            ratio *= torque_ratio_scale[i]
        W[:3, i] = axis[i]
        W[3:, i] = np.cross(pos[i], axis[i]) + spin[i] * ratio * axis[i]
        if i in WAKE_TARGET:
            j = WAKE_TARGET[i]  # extra lift b·f_i on main rotor j (eq. 36), and its moment
            b = v.extra_lift_slope
            W[:3, i] += b * axis[j]
            W[3:, i] += b * np.cross(pos[j], axis[j])
    return W


class MotorMap:
    """Static PWM ↔ speed ↔ thrust maps of one motor type (ω linear in PWM; f = k ω²)."""

    def __init__(self, max_thrust_n: float, max_speed_rad_s: float, pwm_min_us: int,
                 pwm_max_us: int) -> None:
        self.max_thrust_n = max_thrust_n
        self.max_speed = max_speed_rad_s
        self.k = max_thrust_n / max_speed_rad_s**2
        self.pwm_min = pwm_min_us
        self.pwm_span = pwm_max_us - pwm_min_us

    def speed_from_pwm(self, pwm_us: float) -> float:
        """Steady-state speed commanded by a PWM pulse, saturated to the PWM range."""
        x = (pwm_us - self.pwm_min) / self.pwm_span
        x = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
        return x * self.max_speed

    def pwm_for_thrust(self, thrust_n: float) -> int:
        """PWM pulse (µs, integer as a timer register) whose steady state gives `thrust_n`."""
        f = 0.0 if thrust_n < 0.0 else min(thrust_n, self.max_thrust_n)
        return self.pwm_min + int(round(self.pwm_span * math.sqrt(f / self.max_thrust_n)))

    def thrust_from_speed(self, omega: float) -> float:
        return self.k * omega * omega


def motor_maps(r: RotorParams) -> list[MotorMap]:
    """The eight motors' maps (M1..M4 main type, M5..M8 lateral type)."""
    main = MotorMap(r.main_max_thrust_n, r.main_max_speed_rad_s, r.pwm_min_us, r.pwm_max_us)
    lat = MotorMap(r.lateral_max_thrust_n, r.lateral_max_speed_rad_s, r.pwm_min_us,
                   r.pwm_max_us)
    return [main] * 4 + [lat] * 4
