"""Optimal correction of correspondences (Hartley–Sturm): the paper's section III, eqs. 9–17.

Measured points q ↔ q* never satisfy the epipolar constraint exactly, so the rays C→q and
C*→q* do not meet. Before triangulating, each pair is replaced by the pair (q̂, q̂*) that
satisfies q̂*ᵀ F q̂ = 0 and minimises the geometric error d(q, q̂)² + d(q*, q̂*)² — the maximum
likelihood correction under isotropic Gaussian pixel noise. The minimisation reduces to one
variable t, the parameter of the pencil of epipolar lines, and to the real roots of a
degree-6 polynomial (eq. 17).

Convention: x2ᵀ F x1 = 0, x1 in the left/first image, x2 in the right/second (OpenCV's). The
result agrees with `cv2.correctMatches` (see the tests for the precision of that comparison).

Implementation notes:
* The per-point 3×3 products of eqs. (10)–(12) are written out entry by entry on Python floats
  (for the 8 vertices of a frame this is several times faster than numpy on length-8 arrays),
  and the polynomial roots of all points come from one batched companion-matrix eigenvalue
  call. The per-frame pipeline needs this in a fraction of a millisecond.
* Both images are first scaled by the same factor so that coordinates are O(1): the correction
  is invariant to a common similarity of the two images, and the polynomial's roots are then
  well conditioned. (OpenCV works in raw pixels and its iterative root finder stops ~1e-4 px
  from the optimum; on pre-scaled input the two agree to ~1e-13 px.)
* For a rectified rig (pure baseline translation, the default scenario) both epipoles lie at
  infinity (f = f* = 0) and eq. (17) drops to degree 1; vanishing leading coefficients are
  detected and low-degree polynomials are solved in closed form.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

_TOL_LEADING = 1e-12  # relative size below which a leading coefficient of (17) is taken as 0


def _poly17_scalar(a: float, b: float, c: float, d: float, f: float, fs: float) -> list[float]:
    """Coefficients (highest first) of ε(t), eq. (17), for one point.

    ε(t) = t((at+b)² + f*²(ct+d)²)² − (ad − bc)(1 + f²t²)²(at+b)(ct+d), expanded with
    u(t) = (at+b)² + f*²(ct+d)² = u2 t² + u1 t + u0 and (at+b)(ct+d) = w2 t² + w1 t + w0.
    """
    fs2 = fs * fs
    f2 = f * f
    f4 = f2 * f2
    u2 = a * a + fs2 * c * c
    u1 = 2.0 * (a * b + fs2 * c * d)
    u0 = b * b + fs2 * d * d
    w2 = a * c
    w1 = a * d + b * c
    w0 = b * d
    k = a * d - b * c
    return [
        -k * f4 * w2,
        u2 * u2 - k * f4 * w1,
        2.0 * u2 * u1 - k * (f4 * w0 + 2.0 * f2 * w2),
        u1 * u1 + 2.0 * u2 * u0 - 2.0 * k * f2 * w1,
        2.0 * u1 * u0 - k * (2.0 * f2 * w0 + w2),
        u0 * u0 - k * w1,
        -k * w0,
    ]


def _candidates(coeffs: list[list[float]]) -> list[list[float]]:
    """Candidate values of t for each point: the real parts of the roots of ε(t) (eq. 17).

    Leading coefficients below _TOL_LEADING (relative) are dropped — their roots are at
    t → ∞, which the caller examines separately. Polynomials of degree ≤ 2 (the rectified rig
    gives degree 1) are solved in closed form; the others by the eigenvalues of their companion
    matrices, all in one batched call. A point may get extra candidates (t = 0, or the real
    part of a complex root, as in the paper): harmless, since the cost (16) is evaluated at every
    candidate and only the minimum is kept.
    """
    out: list[list[float]] = [[0.0]] * len(coeffs)
    batch: list[tuple[int, list[float]]] = []
    for i, row in enumerate(coeffs):
        big = max(map(abs, row))
        if big == 0.0:
            continue  # ε ≡ 0: every t is stationary; t = 0 (no correction along the pencil)
        tol = _TOL_LEADING * big
        lead = 0
        while abs(row[lead]) <= tol:
            lead += 1
        poly = row[lead:]
        deg = len(poly) - 1
        if deg == 0:
            continue
        if deg == 1:
            out[i] = [-poly[1] / poly[0]]
        elif deg == 2:
            qa, qb, qc = poly
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                # Numerically stable pair of real roots.
                q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
                out[i] = [q / qa, qc / q] if q != 0.0 else [0.0]
            else:
                out[i] = [-qb / (2.0 * qa)]
        else:
            batch.append((i, [x / poly[0] for x in poly[1:]] + [0.0] * (6 - deg)))
    if batch:
        comp = np.zeros((len(batch), 6, 6))
        comp[:, 0, :] = -np.array([mon for _, mon in batch])
        comp[:, _SUB_ROWS, _SUB_COLS] = 1.0
        roots = np.linalg.eigvals(comp).real.tolist()
        for (i, _), r in zip(batch, roots, strict=True):
            out[i] = r
    return out


_SUB_ROWS = np.arange(1, 6)
_SUB_COLS = np.arange(5)


def _cost_scalar(t: float, a: float, b: float, c: float, d: float, f: float, fs: float) -> float:
    """s(t) of eq. (16): t²/(1 + (t f)²) + (ct + d)²/((at + b)² + f*²(ct + d)²)."""
    ctd = c * t + d
    atb = a * t + b
    den = atb * atb + fs * fs * ctd * ctd
    return t * t / (1.0 + f * f * t * t) + (ctd * ctd / den if den > 0.0 else math.inf)


_EPIPOLE_CACHE: dict[bytes, tuple[tuple[float, float, float], tuple[float, float, float]]] = {}


def _epipoles(F: np.ndarray) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Right and left epipoles (F e = 0, e*ᵀ F = 0) as the last singular vectors of F.

    Cached by the bytes of F: the per-frame pipeline passes the same calibrated F every time.
    """
    key = F.tobytes()
    hit = _EPIPOLE_CACHE.get(key)
    if hit is None:
        U, _, Vt = np.linalg.svd(F / np.linalg.norm(F))
        hit = (tuple(Vt[2].tolist()), tuple(U[:, 2].tolist()))
        if len(_EPIPOLE_CACHE) > 64:
            _EPIPOLE_CACHE.clear()
        _EPIPOLE_CACHE[key] = hit
    return hit


def optimal_correction(
    F: np.ndarray, x1: np.ndarray, x2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Hartley–Sturm optimal correction of N correspondences (eqs. 9–17).

    Args:
        F: 3×3 fundamental matrix with x2ᵀ F x1 = 0 (any scale).
        x1: (N, 2) points in the first (left) image, pixels.
        x2: (N, 2) points in the second (right) image, pixels.

    Returns:
        (x1c, x2c), each (N, 2): the closest pairs (in the sum of squared image distances) that
        satisfy x2cᵀ F x1c = 0 exactly.
    """
    F = np.asarray(F, dtype=float)
    x1 = np.asarray(x1, dtype=float).reshape(-1, 2)
    x2 = np.asarray(x2, dtype=float).reshape(-1, 2)
    n = x1.shape[0]
    if x2.shape[0] != n:
        raise ValueError("x1 and x2 must hold the same number of points")
    if n == 0:
        return x1.copy(), x2.copy()
    frame = CorrectionFrame(F, x1, x2)
    return frame.correct(range(n))


class CorrectionFrame:
    """Steps (9)–(12) of the correction for N correspondences, and their Sampson distances.

    Building the frame costs a few arithmetic operations per point beyond what the correction
    needs anyway, and gives the first-order geometric error of every pair (the Sampson
    distance, in pixels) for free: the per-frame pipeline selects its inliers from
    `sampson_px` and then `correct`s only those. Points must be finite.
    """

    __slots__ = ("sc", "geo", "coeffs", "sampson_px")

    def __init__(self, F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> None:
        # Common scaling of both images (module notes): p = x / sc, F_s = S⁻ᵀ F S⁻¹,
        # S = diag(1/sc, 1/sc, 1).
        p1 = x1.tolist()
        p2 = x2.tolist()
        sc = 1.0
        for row in p1 + p2:
            for v in row:
                if abs(v) > sc:
                    sc = abs(v)
        (g00, g01, g02), (g10, g11, g12), (g20, g21, g22) = F.tolist()
        s2 = sc * sc
        g00, g01, g10, g11 = g00 * s2, g01 * s2, g10 * s2, g11 * s2
        g02, g12, g20, g21 = g02 * sc, g12 * sc, g20 * sc, g21 * sc
        norm = math.sqrt(g00 * g00 + g01 * g01 + g02 * g02 + g10 * g10 + g11 * g11
                         + g12 * g12 + g20 * g20 + g21 * g21 + g22 * g22)
        g00, g01, g02, g10, g11, g12, g20, g21, g22 = (
            g / norm for g in (g00, g01, g02, g10, g11, g12, g20, g21, g22))

        # Epipoles of F: F e = 0 and e*ᵀ F = 0; of F_s: S e and S e*.
        (ex, ey, ez), (esx, esy, esz) = _epipoles(F)
        ex, ey, esx, esy = ex / sc, ey / sc, esx / sc, esy / sc

        # Per point: (γ, ρ, γ*, ρ*, e1x, e1y, e2x, e2y, f, f*, a, b, c, d) and the polynomial
        # (17), or None for a point at an epipole (no pencil to move along; never an inlier).
        geo: list[tuple[float, ...] | None] = []
        coeffs: list[list[float] | None] = []
        sampson = []
        for (u, v), (us, vs) in zip(p1, p2, strict=True):
            u, v, us, vs = u / sc, v / sc, us / sc, vs / sc
            # (9) T_a, T_a* translate (γ, ρ), (γ*, ρ*) to the origin; (10) F_n1 = T_a*⁻ᵀ F T_a⁻¹
            # with T_a⁻¹ = [[1, 0, γ], [0, 1, ρ], [0, 0, 1]]; its upper-left 2×2 block is F's.
            n02 = g00 * u + g01 * v + g02
            n12 = g10 * u + g11 * v + g12
            n20 = us * g00 + vs * g10 + g20
            n21 = us * g01 + vs * g11 + g21
            n22 = us * n02 + vs * n12 + (g20 * u + g21 * v + g22)
            # Sampson distance: |x2ᵀ F x1| over the gradient's norm, × sc back to pixels.
            den = math.sqrt(n02 * n02 + n12 * n12 + n20 * n20 + n21 * n21)
            sampson.append(abs(n22) / den * sc if den > 0.0 else math.inf)
            # Epipoles of F_n1: T_a e and T_a* e*, scaled so that e1² + e2² = 1 (the paper's
            # "scale factor", applied as 1/sqrt(e1² + e2²)).
            e1x, e1y = ex - u * ez, ey - v * ez
            e2x, e2y = esx - us * esz, esy - vs * esz
            r1, r2 = math.hypot(e1x, e1y), math.hypot(e2x, e2y)
            if r1 == 0.0 or r2 == 0.0:
                sampson[-1] = math.inf
                geo.append(None)
                coeffs.append(None)
                continue
            e1x, e1y, f = e1x / r1, e1y / r1, ez / r1
            e2x, e2y, fs = e2x / r2, e2y / r2, esz / r2
            # (12) R_a = [[e1, e2, 0], [−e2, e1, 0], [0, 0, 1]] (and R_a*) move the epipoles to
            # (1, 0, f); (11) F_n2 = R_a* F_n1 R_aᵀ = [[f f* d, −f* c, −f* d], [−f b, a, b],
            # [−f d, c, d]] — only a, b, c, d are needed.
            a = -e2y * (g01 * e1x - g00 * e1y) + e2x * (g11 * e1x - g10 * e1y)
            b = e2x * n12 - e2y * n02
            c = n21 * e1x - n20 * e1y
            d = n22
            geo.append((u, v, us, vs, e1x, e1y, e2x, e2y, f, fs, a, b, c, d))
            coeffs.append(_poly17_scalar(a, b, c, d, f, fs))
        self.sc = sc
        self.geo = geo
        self.coeffs = coeffs
        self.sampson_px = sampson

    def correct(self, which: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
        """Corrected pairs (x1c, x2c), each (k, 2), of the points `which` (indices); NaN for a
        point at an epipole."""
        nan = (math.nan, math.nan)
        idx = [i for i in which]
        usable = [i for i in idx if self.geo[i] is not None]
        # (17) stationary points of s(t): real parts of the roots, all points in one batch.
        coeffs = [self.coeffs[i] for i in usable]
        cand = dict(zip(usable, _candidates(coeffs), strict=True))  # type: ignore[arg-type]
        sc = self.sc
        out1: list[tuple[float, float]] = []
        out2: list[tuple[float, float]] = []
        for i in idx:
            g = self.geo[i]
            if g is None:
                out1.append(nan)
                out2.append(nan)
                continue
            u, v, us, vs, e1x, e1y, e2x, e2y, f, fs, a, b, c, d = g
            cf, cands = self.coeffs[i], cand[i]
            # Pick t_min: the candidate of least s(t) (eq. 16), polished by one Newton step
            # on (17).
            t_min, s_min = 0.0, math.inf
            for t in cands:
                s = _cost_scalar(t, a, b, c, d, f, fs)
                if s < s_min:
                    t_min, s_min = t, s
            e_val, e_der = 0.0, 0.0
            for ck in cf:  # Horner for ε and ε'
                e_der = e_der * t_min + e_val
                e_val = e_val * t_min + ck
            if e_der != 0.0:
                t_new = t_min - e_val / e_der
                s_new = _cost_scalar(t_new, a, b, c, d, f, fs)
                if s_new <= s_min:
                    t_min, s_min = t_new, s_new
            # t → ∞: s(∞) = 1/f² + c²/(a² + f*² c²) (limit of eq. 16).
            s_inf = (1.0 / (f * f) if f != 0.0 else math.inf) + (
                c * c / (a * a + fs * fs * c * c) if (a != 0.0 or fs * c != 0.0) else math.inf
            )
            if s_inf < s_min:
                # Lines at t = ∞: l = (f, 0, −1), l* = (−f* c, a, c).
                la, lb, lc = f, 0.0, -1.0
                ma, mb, mc = -fs * c, a, c
            else:
                # Lines of the optimum: l = (t f, 1, −t), l* = (−f*(ct + d), at + b, ct + d)
                # (14).
                ctd = c * t_min + d
                la, lb, lc = t_min * f, 1.0, -t_min
                ma, mb, mc = -fs * ctd, a * t_min + b, ctd
            # Closest point of a line (a_l, b_l, c_l) to the origin:
            # (−a_l c_l, −b_l c_l, a_l² + b_l²).
            w = la * la + lb * lb
            qx, qy = -la * lc / w, -lb * lc / w
            w = ma * ma + mb * mb
            qsx, qsy = -ma * mc / w, -mb * mc / w
            # Back to the original coordinates: q̃ = T_a⁻¹ R_aᵀ q̂, q̃* = T_a*⁻¹ R_a*ᵀ q̂*
            # (then × sc).
            out1.append(((e1x * qx - e1y * qy + u) * sc, (e1y * qx + e1x * qy + v) * sc))
            out2.append(((e2x * qsx - e2y * qsy + us) * sc, (e2y * qsx + e2x * qsy + vs) * sc))
        return (np.array(out1, dtype=float).reshape(-1, 2),
                np.array(out2, dtype=float).reshape(-1, 2))
