"""The differential planar algorithm of seed 003 (Shakernia 1999, §3.2): B = ω̂ + (1/d) v nᵀ.

A camera moving with body angular and linear velocity ω, v (ω̂ = RᵀṘ, v = Rᵀṗ, eq. 2.3) sees
the points of a plane move as q̇ = −B q with the *planar differential essential matrix*
B = ω̂ + (1/d) v nᵀ (eqs. 3.7, 3.10), n the unit normal of the plane and d its distance, both in
the current camera frame. On the unit focal plane, ẋ = −(I − x e3ᵀ) B x (eq. 3.11).

* `planar_differential_matrix` — G with Ẋ = G b (eq. 3.12), two rows per point.
* `estimate_planar_differential` — the minimum-norm least-squares B_L (G has the one-dimensional
  kernel B_K = I, eq. 3.13), then B = B_L − ½γ2 I with γ2 the middle eigenvalue of B_L + B_Lᵀ
  (Theorem 3.8). Needs ≥ 4 points in general configuration (rank G = 8, Prop. 3.6).
* `differential_solutions` / `decompose_planar_differential` — Theorem 3.9: with
  {λᵢ, uᵢ} the eigenpairs of B + Bᵀ (λ1 ≥ 0 = λ2 ≥ λ3), α = ‖v/d‖ = ½(λ1 − λ3),
  ṽ = ½(√(2λ1) u1 + √(−2λ3) u3), ñ = ½(√(2λ1) u1 − √(−2λ3) u3), ω̂ = skew part of B − ṽñᵀ
  (eq. 3.15), and v/d = √α ṽ, n = ñ/√α. The signs of u1, u3 give the four solutions of the
  seed's table; positive depth (nᵀx > 0 for the points seen, the seed's nᵀe3 > 0) leaves at
  most two. `landing_disambiguation` picks one with the known pad normal (§6.1).

Notation: the seed writes ṽ = v/√α, ñ = √α n with "v" standing for v/d; here v_over_d is
explicit everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.vision.planar_homography import (
    DEFAULT_RCOND,
    PlanarDegeneracyError,
    as_image_points,
)
from groundstation.vision.so3 import skew_part, vee


@dataclass(frozen=True)
class PlanarVelocity:
    """One decomposition of B = ω̂ + (1/d) v nᵀ (eq. 3.10): ω, v/d and n (camera frame).

    When v = 0 the plane normal is unobservable: n is NaN.
    """

    omega: np.ndarray
    v_over_d: np.ndarray
    n: np.ndarray


def planar_differential_matrix(x: np.ndarray) -> np.ndarray:
    """G ∈ ℝ^{2m×9} with Ẋ = G b (eq. 3.12), b the row-major entries of B.

    From eq. (3.11): ẋ₁ = −(b₁ − x₁ b₃)ᵀ x and ẋ₂ = −(b₂ − x₂ b₃)ᵀ x with bᵢᵀ the rows of B;
    the third row is identically zero and is dropped.
    """
    X = as_image_points(x, "x")
    m = len(X)
    G = np.zeros((2 * m, 9))
    G[0::2, 0:3] = -X
    G[0::2, 6:9] = X[:, 0:1] * X
    G[1::2, 3:6] = -X
    G[1::2, 6:9] = X[:, 1:2] * X
    return G


def estimate_planar_differential(
    x: np.ndarray, x_dot: np.ndarray, rcond: float = DEFAULT_RCOND
) -> np.ndarray:
    """B from m ≥ 4 image points x and their velocities ẋ (§3.2.1, Theorem 3.8).

    x_dot is (m, 2) (or (m, 3) with a zero third column), in calibrated image units per second.
    Raises `PlanarDegeneracyError` unless rank G = 8 (Prop. 3.6).
    """
    G = planar_differential_matrix(x)
    m = G.shape[0] // 2
    xd = np.asarray(x_dot, dtype=float)
    if xd.ndim != 2 or xd.shape[0] != m or xd.shape[1] not in (2, 3):
        raise ValueError(f"x_dot must have shape ({m}, 2) to match x, got {xd.shape}")
    if not np.all(np.isfinite(xd)):
        raise ValueError("x_dot contains NaN or infinite values")
    if m < 4:
        raise PlanarDegeneracyError(
            f"the planar differential essential matrix needs at least 4 points, got {m}"
        )
    U, s, Vt = np.linalg.svd(G, full_matrices=False)
    if s[7] <= rcond * s[0]:
        raise PlanarDegeneracyError(
            "rank(G) < 8: the points are not in general configuration in the plane "
            "(no four of them with no three collinear, Prop. 3.6); "
            f"σ8/σ1 = {s[7] / s[0]:.2e} ≤ rcond = {rcond:.0e}"
        )
    # Minimum-norm least squares on the rank-8 part: the kernel direction vec(I) is dropped.
    b_L = Vt[:8].T @ ((U[:, :8].T @ xd[:, :2].reshape(-1)) / s[:8])
    B_L = b_L.reshape(3, 3)
    gamma = np.linalg.eigvalsh(B_L + B_L.T)  # ascending
    return B_L - 0.5 * gamma[1] * np.eye(3)  # eq. (3.13) with ξ = −½γ2


def differential_solutions(B: np.ndarray, tol: float = 1e-14,
                           snap: float = 1e-12) -> list[PlanarVelocity]:
    """All four algebraic solutions of Theorem 3.9 (eq. 3.15), before positive depth.

    Order: (+u1, +u3), (+u1, −u3), (−u1, +u3), (−u1, −u3). For the true (ω, v/d, n) they are
    the seed's solutions 1, 2, 4, 3 up to the arbitrary signs of the computed eigenvectors.
    When B + Bᵀ = 0 (v = 0) there is one: ω̂ = B, v/d = 0, n = NaN.
    """
    B = np.asarray(B, dtype=float)
    if B.shape != (3, 3) or not np.all(np.isfinite(B)):
        raise ValueError(f"B must be a finite 3×3 matrix, got shape {B.shape}")
    lam, Uev = np.linalg.eigh(B + B.T)  # ascending: λ3, λ2, λ1
    l3, l1 = lam[0], lam[2]
    scale = max(1.0, float(np.abs(B).max()))
    if max(l1, -l3) <= tol * scale:
        return [PlanarVelocity(omega=vee(skew_part(B)), v_over_d=np.zeros(3),
                               n=np.full(3, np.nan))]
    u1, u3 = Uev[:, 2], Uev[:, 0]
    # v ∥ n makes λ1 or λ3 vanish in theory (Lemma 3.7), only to rounding here, which the
    # square root would amplify to ~1e-8: snap it.
    r1 = np.sqrt(2.0 * l1) if l1 > snap * scale else 0.0
    r3 = np.sqrt(-2.0 * l3) if -l3 > snap * scale else 0.0
    alpha = 0.5 * (l1 - l3)
    out: list[PlanarVelocity] = []
    sa = np.sqrt(alpha)
    for s1, s3 in ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)):
        vt = 0.5 * (r1 * s1 * u1 + r3 * s3 * u3)
        nt = 0.5 * (r1 * s1 * u1 - r3 * s3 * u3)
        M = B - vt[:, None] * nt[None, :]  # ω̂ = skew part of B − ṽñᵀ, eq. (3.15)
        omega = 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
        out.append(PlanarVelocity(omega=omega, v_over_d=sa * vt, n=nt / sa))
    return out


def decompose_planar_differential(
    B: np.ndarray, x: np.ndarray | None = None, tol: float = 1e-14
) -> list[PlanarVelocity]:
    """The physically possible (ω, v/d, n) of B (Theorem 3.9 with positive depth).

    A solution is kept when nᵀxᵢ > 0 for every point x seen (x defaults to the optical axis e3,
    the seed's nᵀe3 > 0). If noise leaves no solution passing that test, the two with
    Σᵢ nᵀxᵢ > 0 are returned instead. Duplicates (v ∥ n) are merged.
    """
    sols = differential_solutions(B, tol)
    if len(sols) == 1:
        return sols
    X = np.array([[0.0, 0.0, 1.0]]) if x is None else as_image_points(x, "x")
    keep = [s for s in sols if (X @ s.n > 0.0).all()]
    if not keep:
        keep = [s for s in sols if np.sum(X @ s.n) > 0.0]
    out: list[PlanarVelocity] = []
    for s in keep:
        if not any(np.abs(s.n - o.n).max() < 1e-12 and np.abs(s.v_over_d - o.v_over_d).max()
                   < 1e-12 for o in out):
            out.append(s)
    return out
