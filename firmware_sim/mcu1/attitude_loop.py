"""The attitude law of MCU1: sPD (57)–(59) and the linearising torque (48).

With τ = J·W_η·τ̃ + Ω × JΩ + k_f Ω (48, with the Coriolis/gyroscopic term written in body
rates) the rotational dynamics (47) become η̈ = τ̃ (50); the sPD inputs (57)–(59) then give the
closed loops (61)–(63). The −b·u_x, −b·u_y of (58)–(59) cancel the lateral rotors' Δτ_{x,y},
which the mixer removes from the main rotors' share (see `mixer`).
"""

from __future__ import annotations

from firmware_sim.control.spd import saturate
from protocol.frames import euler_rates_to_body_rates, wrap_pi


def attitude_spd(euler: tuple[float, float, float], euler_rates: tuple[float, float, float],
                 psi_d: float, a: tuple[float, float, float, float, float, float],
                 sigma_a: float, trim: tuple[float, float, float] = (0.0, 0.0, 0.0)
                 ) -> tuple[float, float, float]:
    """(τ̃_ψ, τ̃_θ, τ̃_φ) of (57)–(59): wanted Euler accelerations, rad/s²; `trim` (rad/s²,
    `control.trim`) is added inside the saturation."""
    psi, theta, phi = euler
    psi_dot, theta_dot, phi_dot = euler_rates
    a1, a2, a3, a4, a5, a6 = a
    return (saturate(-a1 * psi_dot - a2 * wrap_pi(psi - psi_d) + trim[0], sigma_a),  # (57)
            saturate(-a3 * theta_dot - a4 * theta + trim[1], sigma_a),  # (58)
            saturate(-a5 * phi_dot - a6 * phi + trim[2], sigma_a))  # (59)


def linearising_torque(tau_tilde: tuple[float, float, float],
                       euler: tuple[float, float, float], rates: tuple[float, float, float],
                       J: tuple[float, float, float],
                       friction: tuple[float, float, float]) -> tuple[float, float, float]:
    """Body torque (τ_x, τ_y, τ_z) of (48) that makes η̈ = τ̃ (the Ẇ_η η̇ term neglected)."""
    _, theta, phi = euler
    wp, wq, wr = euler_rates_to_body_rates(tau_tilde[0], tau_tilde[1], tau_tilde[2], theta, phi)
    p, q, r = rates
    Jx, Jy, Jz = J
    return (Jx * wp + q * r * (Jz - Jy) + friction[0] * p,
            Jy * wq + r * p * (Jx - Jz) + friction[1] * q,
            Jz * wr + p * q * (Jy - Jx) + friction[2] * r)
