"""Linear triangulation of corrected correspondences: the paper's section III, eqs. 18–19.

For a camera with projection matrix P (rows P₁, P₂, P₃, the paper's T₁, T₂, T₃) and an image
point q = (γ, ρ, 1), q × P p = 0 gives two independent linear equations in the homogeneous
3-D point p: (γP₃ − P₁) p = 0 and (ρP₃ − P₂) p = 0. Two cameras give the 4×4 system of eq. (18),
solved in the least-squares sense by the right singular vector of its smallest singular value;
eq. (19) dehomogenises. Same method as `cv2.triangulatePoints`.

After the optimal correction (optimal_triangulation.py) the two rays intersect exactly, so this
linear solution is then also the maximum-likelihood point.
"""

from __future__ import annotations

import numpy as np


def triangulate_linear(
    P1: np.ndarray, P2: np.ndarray, x1: np.ndarray, x2: np.ndarray
) -> np.ndarray:
    """3-D points (N, 3) from N correspondences x1 (N, 2) ↔ x2 (N, 2) and 3×4 matrices P1, P2.

    The points are expressed in the frame in which P1 and P2 are written (the left camera frame
    for `StereoCalibration.projection_matrices()`). Points at infinity (sc = 0 in eq. 19) come
    back as inf/nan.
    """
    P1 = np.asarray(P1, dtype=float)
    P2 = np.asarray(P2, dtype=float)
    x1 = np.asarray(x1, dtype=float).reshape(-1, 2)
    x2 = np.asarray(x2, dtype=float).reshape(-1, 2)
    if x1.shape != x2.shape:
        raise ValueError("x1 and x2 must have the same shape (N, 2)")
    # Eq. (18): rows γT₃ − T₁, ρT₃ − T₂, γ*T₃* − T₁*, ρ*T₃* − T₂*, batched over the N points.
    A = np.empty((x1.shape[0], 4, 4))
    A[:, 0] = x1[:, 0:1] * P1[2] - P1[0]
    A[:, 1] = x1[:, 1:2] * P1[2] - P1[1]
    A[:, 2] = x2[:, 0:1] * P2[2] - P2[0]
    A[:, 3] = x2[:, 1:2] * P2[2] - P2[1]
    _, _, vt = np.linalg.svd(A)
    p = vt[:, 3, :]  # (x̃, ỹ, z̃, sc)
    # Eq. (19): p = p̃ / sc.
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :3] / p[:, 3:4]


def project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pixel projections (N, 2) of 3-D points X (N, 3) by a 3×4 matrix P."""
    h = np.asarray(X, dtype=float) @ P[:, :3].T + P[:, 3]
    return h[:, :2] / h[:, 2:3]


def triangulate_consistent(
    P1: np.ndarray, P2: np.ndarray, x1: np.ndarray, x2: np.ndarray
) -> np.ndarray:
    """`triangulate_linear` for correspondences that satisfy the epipolar constraint — the
    corrected pairs of the optimal correction: the same homogeneous system (18) and eq. (19),
    its solution found through the symmetric 4×4 matrix AᵀA (its eigenvector of least
    eigenvalue is A's right singular vector of least singular value), with unit rows.

    For such pairs the rays meet and A is singular, so both routes give the exact intersection
    (for the project's rig to ~1e-13 relative, see the tests); one batched symmetric
    eigen-solve costs less than the SVDs. For noisy, uncorrected pairs use
    `triangulate_linear` (the least-squares point of the unscaled rows, as
    cv2.triangulatePoints).
    """
    x1 = np.asarray(x1, dtype=float).reshape(-1, 2)
    x2 = np.asarray(x2, dtype=float).reshape(-1, 2)
    A = np.empty((x1.shape[0], 4, 4))
    A[:, 0] = x1[:, 0:1] * P1[2] - P1[0]
    A[:, 1] = x1[:, 1:2] * P1[2] - P1[1]
    A[:, 2] = x2[:, 0:1] * P2[2] - P2[0]
    A[:, 3] = x2[:, 1:2] * P2[2] - P2[1]
    # Unit rows: the null vector of a singular A is unchanged, the conditioning evened out.
    A /= np.sqrt(np.einsum("nij,nij->ni", A, A))[:, :, None]
    _, vecs = np.linalg.eigh(np.matmul(A.transpose(0, 2, 1), A))
    p = vecs[:, :, 0]  # eigenvalues ascending: the least one first
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :3] / p[:, 3:4]
