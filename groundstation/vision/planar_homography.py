"""The discrete planar algorithm of seed 003 (Shakernia 1999, §3.1): A = R + (1/d) p nᵀ.

Two camera frames 0 and 1 see the same plane; a point's coordinates satisfy q⁰ = A q¹ with the
*planar essential matrix* A = R + (1/d) p nᵀ (eqs. 3.1, 3.4), where (p, R) is the rigid motion
of frame 1 relative to frame 0 (q⁰ = R q¹ + p, eq. 3.2), n the unit normal of the plane in
frame 1 and d > 0 the distance of frame 1's optical centre to the plane ((1/d) nᵀq¹ = 1, 3.3).
Images are calibrated, on the unit focal plane: x = q / q_z (eqs. 2.5–2.6).

* `planar_epipolar_matrix` — the stacked constraint F a = 0 (eqs. 3.5–3.6): two rows per
  correspondence, a the row-major entries of A.
* `estimate_planar_essential` — least squares A_L (right singular vector of F), scaled by its
  middle singular value σ2 (σ2(A) ≡ 1) and signed so that x⁰ᵀ A x¹ > 0 (positive depths λ⁰,
  λ¹ in λ⁰x⁰ = λ¹A x¹), §3.1 after Prop. 3.3. Needs ≥ 4 points, four of them with no three
  collinear (rank F = 8, Prop. 3.3); anything else raises `PlanarDegeneracyError`.
* `decompose_planar_essential` — (R, p/d, n) from A: the SVD construction of Weng, Huang and
  Ahuja (the seed's ref. [26]) in the form of Ma, Soatto, Košecká and Sastry, *An Invitation to
  3-D Vision* (2004), §5.3.3. Four algebraic solutions come in pairs (R, p/d, n) and
  (R, −p/d, −n); the positive-depth constraint nᵀx¹ > 0 keeps one of each pair, leaving the two
  physically possible solutions the seed speaks of (one when they coincide). Which one is true
  needs outside knowledge: `landing_disambiguation` uses the known pad normal (§6.1).

The seed uses the raw calibrated coordinates (|x| ≤ tan 30° for its 60° field of view), not
Hartley-normalised ones; so does this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: σ8(F)/σ1(F) below this means rank F < 8: no four points with no three collinear.
DEFAULT_RCOND = 1e-10


class PlanarDegeneracyError(ValueError):
    """The points are not in general configuration in the plane (Props. 3.3 and 3.6)."""


@dataclass(frozen=True)
class PlanarMotion:
    """One decomposition of A = R + (1/d) p nᵀ (eq. 3.4): R, p/d and n (n in frame 1).

    When A is a pure rotation (p = 0) the plane normal is unobservable: n is NaN.
    """

    R: np.ndarray
    p_over_d: np.ndarray
    n: np.ndarray


def as_image_points(x: np.ndarray, name: str) -> np.ndarray:
    """(m, 3) homogeneous calibrated image points from (m, 2) or (m, 3) input, validated."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 3 and a.shape[1] == 1:  # OpenCV's (m, 1, 2)
        a = a[:, 0, :]
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (m, 2) or (m, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or infinite coordinates")
    if a.shape[1] == 2:
        out = np.ones((len(a), 3))
        out[:, :2] = a
        return out
    if len(a) and np.abs(a[:, 2] - 1.0).max() > 1e-9:
        raise ValueError(f"{name} is (m, 3) but its third coordinate is not 1 (x = q/q_z, eq. 2.5)")
    return a


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~10× more on these sizes)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _points_pair(x0: np.ndarray, x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X0 = as_image_points(x0, "x0")
    X1 = as_image_points(x1, "x1")
    if len(X0) != len(X1):
        raise ValueError(f"x0 and x1 must have the same number of points ({len(X0)} ≠ {len(X1)})")
    return X0, X1


def _epipolar_rows(X0: np.ndarray, X1: np.ndarray) -> np.ndarray:
    m = len(X0)
    F = np.zeros((2 * m, 9))
    F[0::2, 0:3] = X1
    F[0::2, 6:9] = -X0[:, 0:1] * X1
    F[1::2, 3:6] = X1
    F[1::2, 6:9] = -X0[:, 1:2] * X1
    return F


def planar_epipolar_matrix(x0: np.ndarray, x1: np.ndarray) -> np.ndarray:
    """F ∈ ℝ^{2m×9} with F a = 0 (eq. 3.6), from (I − x⁰e3ᵀ) A x¹ = 0 (eq. 3.5).

    Row 1 of (3.5) is (a₁ − x⁰ a₃)ᵀ x¹ = 0 and row 2 (a₂ − y⁰ a₃)ᵀ x¹ = 0, with aᵢᵀ the rows of
    A; the third row is identically zero and is dropped, as in the seed.
    """
    return _epipolar_rows(*_points_pair(x0, x1))


def estimate_planar_essential(
    x0: np.ndarray, x1: np.ndarray, rcond: float = DEFAULT_RCOND
) -> np.ndarray:
    """A from m ≥ 4 correspondences x⁰ᵢ ↔ x¹ᵢ of points on one plane (§3.1, eqs. 3.5–3.6).

    Least squares: a = the right singular vector of F for its smallest singular value (A_L up to
    scale); A = A_L / σ2(A_L) since σ2(A) = 1; the sign makes Σᵢ x⁰ᵢᵀ A x¹ᵢ > 0 (every term is
    (λ⁰/λ¹)‖x⁰ᵢ‖² > 0 without noise). Raises `PlanarDegeneracyError` unless rank F = 8
    (Prop. 3.3).
    """
    X0, X1 = _points_pair(x0, x1)
    m = len(X0)
    if m < 4:
        raise PlanarDegeneracyError(
            f"the planar essential matrix needs at least 4 point correspondences, got {m}"
        )
    _, s, Vt = np.linalg.svd(_epipolar_rows(X0, X1), full_matrices=False)
    if s[7] <= rcond * s[0]:
        raise PlanarDegeneracyError(
            "rank(F) < 8: the points are not in general configuration in the plane "
            "(no four of them with no three collinear, Prop. 3.3); "
            f"σ8/σ1 = {s[7] / s[0]:.2e} ≤ rcond = {rcond:.0e}"
        )
    A_L = Vt[8].reshape(3, 3)
    A = A_L / np.linalg.svd(A_L, compute_uv=False)[1]
    if np.sum(X0 * (X1 @ A.T)) < 0.0:
        A = -A
    return A


def decompose_planar_essential(
    A: np.ndarray, x1: np.ndarray | None = None, tol: float = 1e-12, snap: float = 1e-12
) -> list[PlanarMotion]:
    """The physically possible (R, p/d, n) with A = R + (1/d) p nᵀ (eq. 3.4).

    A is first rescaled so that σ2(A) = 1. With AᵀA = V diag(σ1², 1, σ3²) Vᵀ, the unit vectors
    u± = (√(1 − σ3²) v1 ± √(σ1² − 1) v3)/√(σ1² − σ3²) keep their length under A, and
    U± = [v2, u±, v2×u±], W± = [Av2, Au±, Av2×Au±] give R± = W± U±ᵀ, n± = v2×u±,
    p/d = (A − R±) n± (Weng, Huang and Ahuja, the seed's ref. [26], in the form of Ma et al.
    2004, §5.3.3).

    Positive depth: of each pair ±(p/d, n) the member with Σᵢ nᵀx¹ᵢ > 0 is kept (x¹ the points
    seen in frame 1; the optical axis e3 when none are given, as in §3.2.2), and a solution is
    dropped if some point has nᵀx¹ᵢ ≤ 0 (unless noise would leave none). Returns two solutions
    in general, one when they coincide (translation along the normal), when the second one puts
    a point behind the camera, or when A is a pure rotation (σ1 = σ3 = 1, then p/d = 0 and
    n = NaN).
    """
    A = np.asarray(A, dtype=float)
    if A.shape != (3, 3) or not np.all(np.isfinite(A)):
        raise ValueError(f"A must be a finite 3×3 matrix, got shape {A.shape}")
    X1 = np.array([[0.0, 0.0, 1.0]]) if x1 is None else as_image_points(x1, "x1")
    Us, sv, Vt = np.linalg.svd(A)  # AᵀA = V diag(σ²) Vᵀ
    if sv[1] <= 0.0:
        raise ValueError("A has a zero middle singular value: not a planar essential matrix")
    A = A / sv[1]
    if _det3(A) < 0.0:
        raise ValueError("det(A) < 0: A is not R + (1/d) p nᵀ with positive depths (eq. 3.4)")
    s = (sv / sv[1]) ** 2
    s1, s3 = s[0], s[2]
    v1, v2, v3 = Vt[0], Vt[1], Vt[2]
    if s1 - s3 <= tol:
        # Pure rotation: A = R (up to rounding); project on SO(3).
        return [PlanarMotion(R=Us @ Vt, p_over_d=np.zeros(3), n=np.full(3, np.nan))]
    # A repeated singular value (translation along the normal) is exact in theory but off by
    # rounding here, which the square root would amplify to ~1e-8: snap it.
    a = np.sqrt(1.0 - s3) if 1.0 - s3 > snap else 0.0
    b = np.sqrt(s1 - 1.0) if s1 - 1.0 > snap else 0.0
    den = np.sqrt(s1 - s3)
    solutions: list[PlanarMotion] = []
    for sign in (1.0, -1.0):
        u = (a * v1 + sign * b * v3) / den
        n = cross(v2, u)
        U = np.array([v2, u, n]).T
        Av2, Au = A @ v2, A @ u
        W = np.array([Av2, Au, cross(Av2, Au)]).T
        R = W @ U.T
        t = (A - R) @ n
        if np.sum(X1 @ n) < 0.0:  # positive depth: keep n with nᵀx¹ > 0
            n, t = -n, -t
        if solutions and (a == 0.0 or b == 0.0):  # the branches coincide (p ∥ normal)
            continue
        solutions.append(PlanarMotion(R=R, p_over_d=t, n=n))
    visible = [sol for sol in solutions if (X1 @ sol.n > 0.0).all()]
    return visible if visible else solutions


def _det3(M: np.ndarray) -> float:
    return float(M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
                 - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                 + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
