"""A first-principles figure for seed 001's case 6: the pose vibration that 2 px of image noise
leaves, from the law's linearisation at the goal (docs/seed001_ibvs.md §4, §7).

At hover over the landmarks' centroid (depth Z*, level, yaw 0), one horizontal axis (pitch–x;
roll–y with n02*) obeys, to first order, with w the feature noise on Δx_n:

    Î θ̈ + γ θ̇ + k θ = m g (−p + Z*(1 + n20*) θ + w)      (u2, u3, u0 of (56))
    p̈ + (c1/m) ṗ = g θ                                    (the tilted thrust, b1's linear part)

so p/w = m g² / [(Î s² + γ s + k − m g Z*(1 + n*)) (s² + (c1/m) s) + m g²]. The noise: each
image point carries N(0, σ²) px, the centroid of N points σ/√N, and x_n = a_n x_g ≈ Z* x_g, so
σ_w = Z* σ / (f √N) per frame (3.75 mm for σ = 2 px, f = 133.3 px, N = 4, Z* = 0.5 m), held
for the frame period T: two-sided PSD σ_w² T sinc²(ωT/2). The position's variance is
(1/π) ∫₀^∞ |H(jω)|² S(ω) dω. Vertically, m z̈ + c1 ż + k_v1 z = −k_v1 w_a.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, signal

from firmware_sim.control.image_moments import point_moments
from firmware_sim.ozawa_config import IbvsCase


def feature_noise_m(case: IbvsCase) -> float:
    """σ of x_n (and y_n) per frame at the goal: Z* σ_px / (f √N)."""
    v = case.vision
    return case.goal.position_m[2] * v.noise_px / (v.camera.fx * math.sqrt(len(v.landmarks_m)))


def horizontal_transfer(case: IbvsCase, axis: int) -> tuple[list[float], np.ndarray]:
    """(numerator, denominator) of p/w for axis 0 (x, pitch, n20*) or 1 (y, roll, n02*)."""
    Z = case.goal.position_m[2]
    L = np.asarray(case.vision.landmarks_m, dtype=float)
    # the goal's level image (yaw 0): the normalised moments need no sign convention
    m_ = point_moments((L[:, :2] - np.asarray(case.goal.position_m[:2])) / Z)
    n = m_.nu(2, 0) if axis == 0 else m_.nu(0, 2)
    g, mass = case.gains.g, case.gains.mass_kg
    inertia = 1.20e-3  # Î_xx = Î_yy of §6
    k = case.gains.K[axis]
    den = np.polyadd(np.polymul([inertia, case.gains.gamma, k - mass * g * Z * (1 + n)],
                                [1.0, case.plant.c1 / mass, 0.0]), [mass * g * g])
    return [mass * g * g], den


def _held_noise_sd(num, den, sigma: float, period_s: float) -> float:
    w = np.linspace(0.0, 40.0 * math.pi / period_s, 400_001)
    _, H = signal.freqs(num, den, w)
    S = sigma**2 * period_s * np.sinc(w * period_s / (2 * math.pi)) ** 2
    return math.sqrt(float(integrate.trapezoid(np.abs(H) ** 2 * S, w)) / math.pi)


def predicted_vibration_m(case: IbvsCase) -> tuple[float, float]:
    """σ of the x and y position errors that the image noise alone leaves (linear theory)."""
    L = np.asarray(case.vision.landmarks_m, dtype=float)
    if case.goal.yaw_rad != 0.0 or not np.allclose(L[:, :2].mean(0), case.goal.position_m[:2]):
        raise ValueError("the prediction is for a goal above the landmarks' centroid, yaw 0")
    sigma = feature_noise_m(case)
    T = case.vision.period_us * 1e-6
    return tuple(_held_noise_sd(*horizontal_transfer(case, a), sigma, T)  # type: ignore[return-value]
                 for a in (0, 1))
