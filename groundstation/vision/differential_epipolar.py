"""The continuous eight-point algorithm: seed 003's baseline for the differential case.

Seed 003 (§4) compares its planar differential algorithm with "the traditional 8-point
algorithm as described in [14]": Ma, Košecká and Sastry, *Linear differential algorithm for
motion recovery: a geometric approach* (IJCV 2000). OpenCV has no differential version, so it
is implemented here, in the seed's motion convention q̇ = −ω̂q − v (eq. 2.4).

Constraint (the differential epipolar constraint): with q = Z x, multiplying
Żx + Zẋ = −Zω̂x − v on the left by xᵀv̂ gives  xᵀ v̂ ẋ + xᵀ s x = 0,  s = ½(v̂ω̂ + ω̂v̂).
It is linear in e = (v, s11, s12, s13, s22, s23, s33) ∈ ℝ⁹ with the row
(ẋ × x, x1², 2x1x2, 2x1x3, x2², 2x2x3, x3²); e is the smallest right singular vector, v = e[:3]
normalised (the scale of v is unobservable).

Decomposition of s (Ma et al.; also *An Invitation to 3-D Vision*, 2004, Alg. 5.3): project s
on the symmetric epipolar space, σ = ((2λ1 + λ2 − λ3)/3, (λ1 + 2λ2 + λ3)/3,
(2λ3 + λ2 − λ1)/3); λ = σ1 − σ3, θ = arccos(−σ2/λ); V = V1 R_Y(θ/2 − π/2)ᵀ, U = −V R_Y(θ);
the four (ω̂, v̂) are (U R_Z(±π/2) Σ_λ Uᵀ, V R_Z(±π/2) Σ1 Vᵀ) and
(V R_Z(±π/2) Σ_λ Vᵀ, U R_Z(±π/2) Σ1 Uᵀ), Σ_λ = diag(λ, λ, 0), Σ1 = diag(1, 1, 0). The one
whose v is closest to the linear estimate is kept, and the sign of v is fixed by positive depth.
The points must *not* be coplanar (the planar scene is this algorithm's critical surface).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.vision.planar_homography import as_image_points
from groundstation.vision.so3 import hat, vee


@dataclass(frozen=True)
class DifferentialEgomotion:
    """ω (rad per unit time) and the unit direction of v from the continuous 8-point algorithm."""

    omega: np.ndarray
    v_dir: np.ndarray


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


_RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def continuous_eight_point(x: np.ndarray, x_dot: np.ndarray) -> DifferentialEgomotion:
    """(ω, v/‖v‖) from m ≥ 8 image points and velocities of a general (non-planar) scene."""
    X = as_image_points(x, "x")
    m = len(X)
    xd = np.asarray(x_dot, dtype=float)
    if xd.ndim != 2 or xd.shape[0] != m or xd.shape[1] not in (2, 3):
        raise ValueError(f"x_dot must have shape ({m}, 2) to match x, got {xd.shape}")
    if m < 8:
        raise ValueError(f"the continuous eight-point algorithm needs at least 8 points, got {m}")
    U3 = np.column_stack([xd[:, :2], np.zeros(m)])
    x1, x2, x3 = X[:, 0], X[:, 1], X[:, 2]
    chi = np.column_stack([np.cross(U3, X), x1 * x1, 2 * x1 * x2, 2 * x1 * x3, x2 * x2,
                           2 * x2 * x3, x3 * x3])
    e = np.linalg.svd(chi, full_matrices=False)[2][-1]
    nv = np.linalg.norm(e[:3])
    if nv == 0.0:
        raise ValueError("no translation component: v is unobservable from these velocities")
    e = e / nv
    v0 = e[:3]
    s = np.array([[e[3], e[4], e[5]], [e[4], e[6], e[7]], [e[5], e[7], e[8]]])
    lam, V1 = np.linalg.eigh(s)
    lam, V1 = lam[::-1], V1[:, ::-1]  # λ1 ≥ λ2 ≥ λ3
    if np.linalg.det(V1) < 0:
        V1 = -V1
    sig = np.array([(2 * lam[0] + lam[1] - lam[2]) / 3, (lam[0] + 2 * lam[1] + lam[2]) / 3,
                    (2 * lam[2] + lam[1] - lam[0]) / 3])
    lam_ = sig[0] - sig[2]
    theta = float(np.arccos(np.clip(-sig[1] / lam_, -1.0, 1.0))) if lam_ > 0 else np.pi / 2
    V = V1 @ _rot_y(theta / 2 - np.pi / 2).T
    U = -V @ _rot_y(theta)
    S_l = np.diag([lam_, lam_, 0.0])
    S_1 = np.diag([1.0, 1.0, 0.0])
    cands = []
    for P, Q in ((U, V), (V, U)):
        for sgn in (1.0, -1.0):
            Rz = sgn * _RZ90
            Rz[2, 2] = 1.0
            w = vee(P @ Rz @ S_l @ P.T)
            v = vee(Q @ Rz @ S_1 @ Q.T)
            cands.append((float(v @ v0), w, v))
    _, omega, v = max(cands, key=lambda c: c[0])
    # Positive depth: 1/Z from ẋ + (I − x e3ᵀ) ω̂ x = −(1/Z)(I − x e3ᵀ) v must be > 0.
    P_ = np.eye(3)[None] - X[:, :, None] * np.array([0.0, 0.0, 1.0])[None, None, :]
    r = U3 + np.einsum("nij,jk,nk->ni", P_, hat(omega), X)
    w_ = -np.einsum("nij,j->ni", P_, v)
    if np.sum(np.sign(np.einsum("ni,ni->n", w_, r))) < 0:
        v = -v
    return DifferentialEgomotion(omega=omega, v_dir=v / np.linalg.norm(v))
