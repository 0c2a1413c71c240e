"""Epipolar geometry of the stereo pair: the paper's section II (eqs. 1–8).

Convention (the same as OpenCV's): for a correspondence x1 ↔ x2, x1 in the left/first image and
x2 in the right/second image, both in pixels, the fundamental matrix satisfies
x2ᵀ F x1 = 0 (the paper's q*ᵀ F q = 0, eq. 1, with q = x1 and q* = x2).

What is here:

* `seven_point` — the minimal solver of the paper: SVD of the 7×9 design matrix A (eqs. 3–5),
  its two-dimensional right null space G1, G2, the cubic W(μ) = det(μG1 + (1 − μ)G2) = 0
  (eqs. 6–7), one candidate F per real root.
* `eight_point` — the normalised linear method the paper uses on the inliers (N ≥ 8), with the
  rank-2 constraint enforced afterwards.
* `sampson_distance` — the first-order geometric error used to score candidates and to select
  inliers.
* `ransac_fundamental` — RANSAC over 7-point samples scored by Sampson distance, final F by the
  8-point method on the inliers (section II).
* `essential_from_fundamental` — E = K2ᵀ F K1 (eq. 8).
* `is_degenerate_for_fundamental` / `planar_residual_px` — a guard against the degeneracy that
  matters for this project's target (below).

**Planar degeneracy.** The experiment's target (protocol/target.py) is two rectangles printed on
one board: its 8 vertices are *coplanar*. Coplanar points are a critical configuration for the
7- and 8-point algorithms: the correspondences are explained by a homography x2 ≃ H x1, and then
every F = H⁻ᵀ[v]× (a 3-parameter family) satisfies x2ᵀ F x1 = 0 — the design matrix A has rank 6,
F is not unique, and whatever an estimator returns from such data is arbitrary in the unobserved
directions. (The paper's target also gives only 8 points, one short of any redundancy for RANSAC.)
So the per-frame pipeline (`stereo_pipeline.py`) does **not** estimate F from the target: it uses
the calibrated rig's F (`StereoCalibration.fundamental()`, eq. 8 read backwards) for the Sampson
inlier test and the optimal correction (section III). The paper's estimator — 7-point RANSAC
followed by the 8-point method — is implemented here for the data where it is well posed: point
sets that are not planar, e.g. the corners of a chessboard seen in many poses during calibration,
or a textured non-planar scene. `is_degenerate_for_fundamental` tells the two cases apart.
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np


def _as_points(x: np.ndarray, name: str) -> np.ndarray:
    """(N, 2) float64 copy of an image point array, validated."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 3 and a.shape[1] == 1:  # OpenCV's (N, 1, 2)
        a = a[:, 0, :]
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {a.shape}")
    return a


def hartley_normalisation(x: np.ndarray) -> np.ndarray:
    """Similarity T moving the centroid of x (N, 2) to the origin, mean distance √2.

    Hartley's normalisation conditions the design matrix A (eq. 4), whose columns otherwise
    range from 1 to ~10⁵ px² for a 320×240 image.
    """
    c = x.mean(axis=0)
    mean_dist = float(np.mean(np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])))
    s = math.sqrt(2.0) / mean_dist if mean_dist > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _apply(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Affine 3×3 T (last row 0 0 1) applied to (N, 2) points."""
    return x @ T[:2, :2].T + T[:2, 2]


def design_matrix(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """A of eq. (3): one row per correspondence, A f = 0 with f = F row-major (eq. 5).

    Row i is kron((x2_i, 1), (x1_i, 1)) so that x2ᵀ F x1 = A_i · f. (The paper's eq. 4 lists the
    products in the order of the transposed F; the content is the same.)
    """
    u1, v1 = x1[:, 0], x1[:, 1]
    u2, v2 = x2[:, 0], x2[:, 1]
    one = np.ones_like(u1)
    return np.column_stack([u2 * u1, u2 * v1, u2, v2 * u1, v2 * v1, v2, u1, v1, one])


def _normalise_F(F: np.ndarray) -> np.ndarray:
    """Unit Frobenius norm and a fixed sign (largest-magnitude entry positive)."""
    F = F / np.linalg.norm(F)
    k = int(np.argmax(np.abs(F)))
    return F if F.flat[k] >= 0 else -F


def _real_roots(c: list[float]) -> list[float]:
    """Real roots of a polynomial of degree ≤ 3 (coefficients highest first).

    Eigenvalues of the companion matrix (what np.roots does, without its overhead); a root is
    real when its imaginary part is negligible.
    """
    while c and c[0] == 0.0:
        c = c[1:]
    deg = len(c) - 1
    if deg <= 0:
        return []
    if deg == 1:
        return [-c[1] / c[0]]
    comp = np.zeros((deg, deg))
    comp[0, :] = [-x / c[0] for x in c[1:]]
    comp[np.arange(1, deg), np.arange(deg - 1)] = 1.0
    return [
        float(r.real)
        for r in np.linalg.eigvals(comp)
        if abs(r.imag) <= 1e-8 * max(1.0, abs(r.real))
    ]


_MU_SAMPLES = np.array([-1.0, 0.0, 1.0, 2.0])
_VANDER_INV = np.linalg.inv(np.vander(_MU_SAMPLES, 4))


def seven_point(x1: np.ndarray, x2: np.ndarray) -> list[np.ndarray]:
    """The 7-point algorithm (section II, eqs. 3–7): up to three candidate F for 7 matches.

    The 7×9 matrix A (eq. 4, in Hartley-normalised coordinates) has a two-dimensional right
    null space spanned by the last two right singular vectors, G1 and G2 (as 3×3 matrices).
    F = μG1 + (1 − μ)G2 (eq. 6) must be singular (eq. 7): W(μ) = det(μG1 + (1 − μ)G2) is a cubic
    in μ; its coefficients are found exactly by evaluating det at μ = −1, 0, 1, 2 and
    interpolating. Each real root gives one candidate, de-normalised and scaled to unit norm.
    (The paper keeps "the real part" of all three roots; a complex root's real part gives a
    rank-3 matrix, not a fundamental matrix, so only real roots are returned here.)

    Returns a list of 1–3 matrices (x2ᵀ F x1 = 0), or [] if the sample is degenerate (rank of
    A below 7).
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    if x1.shape[0] != 7 or x2.shape[0] != 7:
        raise ValueError("seven_point needs exactly 7 correspondences")
    T1 = hartley_normalisation(x1)
    T2 = hartley_normalisation(x2)
    A = design_matrix(_apply(T1, x1), _apply(T2, x2))
    _, s, vt = np.linalg.svd(A, full_matrices=True)
    if s[6] < 1e-10 * s[0]:
        return []  # null space larger than 2-D: degenerate sample
    G1 = vt[7].reshape(3, 3)
    G2 = vt[8].reshape(3, 3)

    # W(μ) (eq. 7): a cubic; exact coefficients from 4 samples (Vandermonde interpolation).
    stack = _MU_SAMPLES[:, None, None] * G1 + (1.0 - _MU_SAMPLES)[:, None, None] * G2
    coeffs = _VANDER_INV @ np.linalg.det(stack)  # highest power first

    candidates: list[np.ndarray] = []
    scale = float(np.max(np.abs(coeffs)))
    if abs(coeffs[0]) <= 1e-12 * scale:
        # Leading coefficient vanishes: the root at μ → ∞ is the singular matrix G1 − G2.
        candidates.append(G1 - G2)
        coeffs = coeffs[1:]
    for mu in _real_roots(coeffs.tolist()):
        candidates.append(mu * G1 + (1.0 - mu) * G2)  # eq. (6)
    return [_normalise_F(T2.T @ G @ T1) for G in candidates]


def eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalised 8-point algorithm (the paper's final step of section II), N ≥ 8.

    Least-squares solution of A f = 0 (eq. 3) in Hartley-normalised coordinates — the right
    singular vector of the smallest singular value — then the rank-2 property of F is enforced
    by zeroing its smallest singular value, and the normalisation is undone. Unit norm.
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    n = x1.shape[0]
    if n < 8 or x2.shape[0] != n:
        raise ValueError("eight_point needs N >= 8 correspondences in both images")
    T1 = hartley_normalisation(x1)
    T2 = hartley_normalisation(x2)
    A = design_matrix(_apply(T1, x1), _apply(T2, x2))
    _, _, vt = np.linalg.svd(A, full_matrices=False if n >= 9 else True)
    Fn = vt[-1].reshape(3, 3)
    u, s, wt = np.linalg.svd(Fn)
    Fn = u @ np.diag([s[0], s[1], 0.0]) @ wt  # rank 2
    return _normalise_F(T2.T @ Fn @ T1)


def algebraic_residual(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """x2_iᵀ F x1_i for each correspondence (eq. 1), dimensionless."""
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    h1 = np.column_stack([x1, np.ones(len(x1))])
    h2 = np.column_stack([x2, np.ones(len(x2))])
    return np.einsum("ij,jk,ik->i", h2, F, h1)


def sampson_distance(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Sampson distance of each correspondence, in **pixels** (not px²).

    d_i = |x2ᵀ F x1| / sqrt((F x1)₁² + (F x1)₂² + (Fᵀ x2)₁² + (Fᵀ x2)₂²)

    It is the first-order approximation of the total distance
    sqrt(‖x1 − x̂1‖² + ‖x2 − x̂2‖²) by which the optimal correction (section III) moves the pair
    onto a pair of corresponding epipolar lines — so it can be compared with a pixel threshold.
    The paper scores RANSAC candidates by this criterion (section II). Square it for the usual
    px² "Sampson error".
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    F = np.asarray(F, dtype=float)
    # l2 = F x1 (epipolar lines in image 2), l1 = Fᵀ x2 (lines in image 1).
    l2 = x1 @ F[:, :2].T + F[:, 2]
    l1 = x2 @ F[:2, :] + F[2, :]
    num = np.abs((x2 * l2[:, :2]).sum(axis=1) + l2[:, 2])
    den2 = (l2[:, :2] * l2[:, :2]).sum(axis=1) + (l1[:, :2] * l1[:, :2]).sum(axis=1)
    den = np.sqrt(den2)
    if (den > 0).all():
        return num / den
    # A vanishing gradient (a point at an epipole) gives an infinite distance, never an inlier.
    d = np.full(num.shape, np.inf)
    ok = den > 0
    d[ok] = num[ok] / den[ok]
    return d


def ransac_fundamental(
    x1: np.ndarray,
    x2: np.ndarray,
    threshold_px: float = 1.0,
    rng: np.random.Generator | None = None,
    max_iterations: int = 2000,
    confidence: float = 0.999,
) -> tuple[np.ndarray, np.ndarray]:
    """Robust F by RANSAC with the 7-point algorithm (section II), refined by the 8-point method.

    Each subset Q_i of 7 correspondences gives up to 3 candidates (eqs. 6–7). Every candidate is
    scored on all N points with the truncated Sampson cost Σ min(d², τ²) (MSAC) — the paper's
    "lower total error" criterion, made robust by the truncation — and the best one, F_r, splits
    the correspondences into inliers (d < τ) and spurious ones. The final F is the 8-point
    solution on F_r's inliers (the best 7-point candidate itself if only 7 remain); the returned
    mask is the inlier set of that final F.

    Sampling: if C(N, 7) ≤ max_iterations every subset is enumerated in lexicographic order (no
    randomness, fully deterministic); otherwise subsets are drawn from `rng` (deterministic for
    a seeded Generator), stopping early once `confidence` is reached for the current inlier
    ratio. `threshold_px` is compared with `sampson_distance`, in pixels.

    Raises ValueError for N < 7 and RuntimeError when no subset gives a candidate.
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    n = x1.shape[0]
    if n < 7 or x2.shape[0] != n:
        raise ValueError("ransac_fundamental needs N >= 7 correspondences in both images")
    if threshold_px <= 0:
        raise ValueError("threshold_px must be positive")
    tau2 = float(threshold_px) ** 2

    exhaustive = math.comb(n, 7) <= max_iterations
    all_subsets = combinations(range(n), 7) if exhaustive else None
    gen = rng if rng is not None else np.random.default_rng(0)
    needed = max_iterations  # adaptive bound on the number of random draws

    best_cost = np.inf
    best_F: np.ndarray | None = None
    best_inliers = np.zeros(n, dtype=bool)
    k = 0
    while True:
        if exhaustive:
            nxt = next(all_subsets, None)
            if nxt is None:
                break
            idx = np.array(nxt)
        else:
            if k >= min(max_iterations, needed):
                break
            idx = gen.choice(n, size=7, replace=False)
        k += 1
        for F in seven_point(x1[idx], x2[idx]):
            d = sampson_distance(F, x1, x2)
            cost = float(np.minimum(d * d, tau2).sum())
            if cost < best_cost:
                best_cost, best_F = cost, F
                best_inliers = d < threshold_px
                w = float(best_inliers.mean())
                if w >= 1.0:
                    needed = 0
                elif w**7 > 1e-15:
                    # Draws needed so that an all-inlier sample has been seen with `confidence`.
                    needed = math.ceil(math.log(1.0 - confidence) / math.log1p(-(w**7)))
    if best_F is None:
        raise RuntimeError("RANSAC found no valid 7-point candidate (degenerate data?)")

    if best_inliers.sum() >= 8:
        F = eight_point(x1[best_inliers], x2[best_inliers])
        mask = sampson_distance(F, x1, x2) < threshold_px
        if mask.sum() < best_inliers.sum():
            # The refit lost support (possible with near-degenerate data): keep F_r's set.
            F, mask = best_F, best_inliers
    else:
        F, mask = best_F, best_inliers
    return F, mask


def essential_from_fundamental(F: np.ndarray, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """E = K2ᵀ F K1 — eq. (8), E = K*ᵀ F K with K (K*) the left (right) intrinsics.

    For x2ᵀ F x1 = 0 in pixels, E relates normalised camera coordinates: x̂2ᵀ E x̂1 = 0. A valid
    E has two equal singular values and a zero one (section II).
    """
    return np.asarray(K2, dtype=float).T @ np.asarray(F, dtype=float) @ np.asarray(K1, float)


def fit_homography_dlt(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Homography x2 ≃ H x1 by the normalised DLT (N ≥ 4), H[2, 2] scaled to 1 when possible."""
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    n = x1.shape[0]
    if n < 4 or x2.shape[0] != n:
        raise ValueError("a homography needs N >= 4 correspondences")
    T1 = hartley_normalisation(x1)
    T2 = hartley_normalisation(x2)
    p, q = _apply(T1, x1), _apply(T2, x2)
    z, o = np.zeros(n), np.ones(n)
    rows_u = np.column_stack(
        [p[:, 0], p[:, 1], o, z, z, z, -q[:, 0] * p[:, 0], -q[:, 0] * p[:, 1], -q[:, 0]]
    )
    rows_v = np.column_stack(
        [z, z, z, p[:, 0], p[:, 1], o, -q[:, 1] * p[:, 0], -q[:, 1] * p[:, 1], -q[:, 1]]
    )
    _, _, vt = np.linalg.svd(np.vstack([rows_u, rows_v]))
    H = np.linalg.inv(T2) @ vt[-1].reshape(3, 3) @ T1
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H / np.linalg.norm(H)


def planar_residual_px(x1: np.ndarray, x2: np.ndarray) -> float:
    """RMS symmetric transfer error (px) of the best DLT homography between the two images.

    Near zero (at the level of the point noise) when a single homography explains all
    correspondences — coplanar scene points, or a camera pair related by a pure rotation.
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    H = fit_homography_dlt(x1, x2)

    def transfer(M: np.ndarray, p: np.ndarray) -> np.ndarray:
        h = p @ M[:, :2].T + M[:, 2]
        return h[:, :2] / h[:, 2:3]

    with np.errstate(divide="ignore", invalid="ignore"):
        e2 = np.sum((transfer(H, x1) - x2) ** 2, axis=1)
        e1 = np.sum((transfer(np.linalg.inv(H), x2) - x1) ** 2, axis=1)
    r = float(np.sqrt(np.mean(0.5 * (e1 + e2))))
    return r if np.isfinite(r) else np.inf


def is_degenerate_for_fundamental(x1: np.ndarray, x2: np.ndarray, tol_px: float = 1.0) -> bool:
    """True when F cannot be trusted from these correspondences (see the module docstring).

    Degenerate if there are fewer than 7 correspondences, if the Hartley-normalised design matrix
    A (eq. 4) has a null space of dimension > 2 (N = 7) or > 1 (N ≥ 8) numerically, or if one
    homography explains all correspondences to within `tol_px` (RMS symmetric transfer error) —
    the case of the planar target's 8 vertices. Choose `tol_px` a few times the corner noise.
    """
    x1 = _as_points(x1, "x1")
    x2 = _as_points(x2, "x2")
    n = x1.shape[0]
    if n < 7 or x2.shape[0] != n:
        return True
    A = design_matrix(_apply(hartley_normalisation(x1), x1), _apply(hartley_normalisation(x2), x2))
    s = np.linalg.svd(A, compute_uv=False)
    rank_needed = 7 if n == 7 else 8
    if s[rank_needed - 1] < 1e-9 * s[0]:
        return True
    return planar_residual_px(x1, x2) <= tol_px
