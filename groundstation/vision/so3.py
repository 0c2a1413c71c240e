"""The hat map of seed 003 (eq. 2.1) and the few SO(3)/so(3) helpers its estimators need.

ω̂ is the skew matrix with ω̂ q = ω × q (eq. 2.1); `vee` is its inverse. `skew_part` is the
orthogonal projection onto so(3) that eq. (3.15) applies to B − ṽñᵀ, and `rotation_angle` the
geodesic distance on SO(3) the benchmark reports as the rotation error.
"""

from __future__ import annotations

import math

import numpy as np


def hat(w: np.ndarray) -> np.ndarray:
    """ω̂ ∈ so(3) with ω̂ q = ω × q, eq. (2.1)."""
    w1, w2, w3 = (float(c) for c in np.asarray(w, dtype=float).reshape(3))
    return np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])


def vee(W: np.ndarray) -> np.ndarray:
    """ω from ω̂ (the inverse of eq. 2.1); W is assumed skew (use `skew_part` first if not)."""
    W = np.asarray(W, dtype=float)
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def skew_part(M: np.ndarray) -> np.ndarray:
    """½(M − Mᵀ): the projection onto so(3) used in eq. (3.15)."""
    M = np.asarray(M, dtype=float)
    return 0.5 * (M - M.T)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of the rotation R ∈ SO(3), robust near 0 and π."""
    R = np.asarray(R, dtype=float)
    s = 0.5 * np.linalg.norm(vee(R - R.T))
    c = 0.5 * (np.trace(R) - 1.0)
    return math.atan2(s, c)


def exp_so3(w: np.ndarray) -> np.ndarray:
    """exp(ω̂) by Rodrigues' formula: the rotation by ‖ω‖ about ω."""
    w = np.asarray(w, dtype=float).reshape(3)
    th = float(np.linalg.norm(w))
    W = hat(w)
    if th < 1e-12:
        return np.eye(3) + W
    return np.eye(3) + math.sin(th) / th * W + (1.0 - math.cos(th)) / th**2 * (W @ W)
