"""Seed 003 §6.1: the vision sensor of a landing — one pose and velocity out of the ambiguous ones.

Setting: an image of the pad taken from the *desired* camera configuration (p0, I) is stored
(frame 0, the reference); its distance to the pad plane d0 = −n_Fᵀp0 > 0 and the plane's unit
normal n_F (reference/inertial axes, pointing away from the camera: n_F = e3 for level ground
seen from above with z down) are known. The current frame 1 sees the same pad points.

* The discrete algorithm gives A = R + (1/d) p nᵀ and up to two (R, p/d, n); the true one is
  the one minimising ‖n_est − R_estᵀ n_F‖ (the normal must be the known one, seen through the
  estimated rotation).
* Prop. 6.1: d = d0 / det(A) — the current distance to the plane, which removes the scale of
  p/d and of v/d.
* The differential algorithm gives up to two (ω, v/d, n); the one minimising
  ‖n_est − R_estᵀ n_F‖ with R_est from the discrete estimate is kept.

Outputs are those the controller needs (§6.1): R, p = p1 − p0 (metres, reference axes), the
body velocities ω and v = d·(v/d), and ṗ = R v.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.vision.differential_planar import (
    PlanarVelocity,
    decompose_planar_differential,
    estimate_planar_differential,
)
from groundstation.vision.planar_homography import (
    DEFAULT_RCOND,
    PlanarMotion,
    decompose_planar_essential,
    estimate_planar_essential,
)


@dataclass(frozen=True)
class LandingEstimate:
    """The disambiguated, metric vision estimate of §6.1 (reference frame = desired pose).

    R: orientation of the current camera relative to the reference (= the inertial axes);
    p: current camera position minus the desired one (m, reference axes); d: current distance
    to the pad plane (m); n: pad normal in the current camera frame; omega, v: body angular and
    linear velocity (rad/s, m/s; None without image velocities); p_dot = R v. The residuals
    ‖n_est − R_estᵀ n_F‖ of the chosen solutions say how consistent the estimate is.
    """

    R: np.ndarray
    p: np.ndarray
    d: float
    n: np.ndarray
    A: np.ndarray
    normal_residual: float
    omega: np.ndarray | None = None
    v: np.ndarray | None = None
    p_dot: np.ndarray | None = None
    velocity_normal_residual: float | None = None


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector, got {np.asarray(v).shape}")
    nrm = float(np.linalg.norm(a))
    if abs(nrm - 1.0) > 1e-6:
        raise ValueError(f"{name} must be a unit vector, its norm is {nrm:.6g}")
    return a / nrm


def _normal_residual(n_est: np.ndarray, R_est: np.ndarray, n_F: np.ndarray) -> float:
    """‖n_est − R_estᵀ n_F‖ (§6.1); 0 when n is unobservable (NaN: no translation)."""
    if not np.all(np.isfinite(n_est)):
        return 0.0
    return float(np.linalg.norm(n_est - R_est.T @ n_F))


def pick_by_known_normal(
    solutions: list[PlanarMotion], n_F: np.ndarray
) -> tuple[PlanarMotion, float]:
    """The discrete solution minimising ‖n − Rᵀ n_F‖ (§6.1) and that residual."""
    n_F = _unit(n_F, "n_F")
    scored = [(_normal_residual(s.n, s.R, n_F), i) for i, s in enumerate(solutions)]
    res, i = min(scored)
    return solutions[i], res


def pick_velocity_by_known_normal(
    solutions: list[PlanarVelocity], R_est: np.ndarray, n_F: np.ndarray
) -> tuple[PlanarVelocity, float]:
    """The differential solution minimising ‖n − R_estᵀ n_F‖ (§6.1) and that residual."""
    n_F = _unit(n_F, "n_F")
    scored = [(_normal_residual(s.n, R_est, n_F), i) for i, s in enumerate(solutions)]
    res, i = min(scored)
    return solutions[i], res


def landing_estimate(
    x_ref: np.ndarray,
    x_cur: np.ndarray,
    d0: float,
    n_F: np.ndarray,
    x_dot: np.ndarray | None = None,
    rcond: float = DEFAULT_RCOND,
) -> LandingEstimate:
    """Pose (and velocity) of the camera relative to its desired pose above the pad (§6.1).

    x_ref: the pad points in the reference image (taken at the desired pose (p0, I));
    x_cur: the same points now; x_dot: their image velocities now (optional); all calibrated
    image coordinates (m, 2). d0 > 0: the reference camera's distance to the pad plane (m).
    """
    if not np.isfinite(d0) or d0 <= 0.0:
        raise ValueError(f"d0 (distance of the reference camera to the pad) must be > 0, got {d0}")
    n_F = _unit(n_F, "n_F")
    A = estimate_planar_essential(x_ref, x_cur, rcond=rcond)  # q⁰ = A q¹, eq. (3.1)
    sol, res = pick_by_known_normal(decompose_planar_essential(A, x_cur), n_F)
    d = float(d0 / np.linalg.det(A))  # Prop. 6.1
    R = sol.R
    n = sol.n if np.all(np.isfinite(sol.n)) else R.T @ n_F
    est = dict(R=R, p=d * sol.p_over_d, d=d, n=n, A=A, normal_residual=res)
    if x_dot is not None:
        B = estimate_planar_differential(x_cur, x_dot, rcond=rcond)
        vel, vres = pick_velocity_by_known_normal(decompose_planar_differential(B, x_cur), R, n_F)
        v = d * vel.v_over_d
        est.update(omega=vel.omega, v=v, p_dot=R @ v, velocity_normal_residual=vres)
    return LandingEstimate(**est)
