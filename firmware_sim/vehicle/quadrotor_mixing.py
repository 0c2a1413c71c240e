"""The + quadrotor's motor map: δ = (δ_f, δ_r, δ_b, δ_l) ↔ (F, τ_φ, τ_θ, τ_ψ) (seed 002, §3).

F = ΣF_i, τ_φ = ℓ(F_l − F_r), τ_θ = ℓ(F_f − F_b), τ_ψ = τ_r + τ_l − τ_f − τ_b with F_i = k1 δ_i,
τ_i = k2 δ_i. In body FRD a left rotor's lift rolls the right side down (+τ_φ), a front rotor's
lift pitches the nose up (+τ_θ), and the front/back rotors spin clockwise seen from above, so
their reaction torque yaws the body counter-clockwise (−τ_ψ).

[erratum] The seed prints row 3 of the mixing matrix as (ℓk1, 0, ℓk1, 0), which would make the
front *and* back rotors pitch the nose up and the matrix singular (row 1 = 2·row 3/ℓ + row 4·k1/k2);
from τ_θ = ℓ(F_f − F_b) it must be (ℓk1, 0, −ℓk1, 0). `mix` is the closed-form inverse of the
corrected matrix (seed-002 notes).
"""

from __future__ import annotations

import numpy as np

from firmware_sim.vehicle.quadrotor_params import QuadrotorParams

MOTORS = ("front", "right", "back", "left")


def mixing_matrix(params: QuadrotorParams) -> np.ndarray:
    """𝓜 of §3 with the corrected row 3: (F, τ_φ, τ_θ, τ_ψ) = 𝓜 (δ_f, δ_r, δ_b, δ_l)."""
    k1, k2, ell = params.k1_n, params.k2_nm, params.arm_length_m
    return np.array([[k1, k1, k1, k1],
                     [0.0, -ell * k1, 0.0, ell * k1],
                     [ell * k1, 0.0, -ell * k1, 0.0],
                     [-k2, k2, -k2, k2]])


def mix(F: float, tau_phi: float, tau_theta: float, tau_psi: float,
        params: QuadrotorParams) -> tuple[float, float, float, float]:
    """δ = 𝓜⁻¹ (F, τ_φ, τ_θ, τ_ψ), unsaturated (the caller or the plant clips to [0, 1])."""
    k1, k2, ell = params.k1_n, params.k2_nm, params.arm_length_m
    f = F / (4 * k1)
    r = tau_phi / (2 * ell * k1)
    p = tau_theta / (2 * ell * k1)
    y = tau_psi / (4 * k2)
    return (f + p - y, f - r + y, f - p - y, f + r + y)


def wrench(delta: tuple[float, float, float, float],
           params: QuadrotorParams) -> tuple[float, float, float, float]:
    """(F, τ_φ, τ_θ, τ_ψ) of the commands δ (the matrix product 𝓜 δ, unrolled)."""
    df, dr, db, dl = delta
    k1, k2, ell = params.k1_n, params.k2_nm, params.arm_length_m
    return (k1 * (df + dr + db + dl), ell * k1 * (dl - dr), ell * k1 * (df - db),
            k2 * (dr + dl - df - db))
