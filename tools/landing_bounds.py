"""First-order (Cramér–Rao) error of the planar estimators — the bench's independent yardstick.

For the chapter-4 setting, the smallest covariance any unbiased estimator of the 8 motion and
structure parameters can reach from m noisy points, by linearising the *projection* (not the
estimators' constraints):

* discrete: x⁰ᵢ = π((R + t nᵀ) x¹ᵢ) with θ = (δω, t = p/d, two tilts of n), R = exp(δω̂) R_true;
  both images noisy (σ each), so each residual has covariance σ²(I + MᵢMᵢᵀ), Mᵢ = ∂x⁰ᵢ/∂x¹ᵢ;
* differential: ẋᵢ = −(I − xᵢe3ᵀ)(ω̂ + w nᵀ)xᵢ with θ = (ω, w = v/d, two tilts of n); noise σ on
  xᵢ and on ẋᵢ, residual covariance σ²(I + NᵢNᵢᵀ), Nᵢ = ∂ẋᵢ/∂xᵢ.

Fisher information F = Σ Jᵢᵀ Wᵢ Jᵢ (Jᵢ the 2×8 Jacobian, by central differences), C = F⁻¹;
the expected *mean* errors the bench reports (angle of R, angle of t or w, ‖Δω‖/‖ω‖) follow by
sampling N(θ, C). Averaged over draws of the random points, like the bench. Where F is
singular (translation along the plane normal, where the two solutions meet) there is no
first-order bound: NaN.
"""

from __future__ import annotations

import math

import numpy as np

from groundstation.vision.so3 import exp_so3, hat
from tools.landing_bench import BenchConfig, _fov_points


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _jac(f, theta: np.ndarray, h: float = 1e-7) -> np.ndarray:
    cols = []
    for k in range(len(theta)):
        e = np.zeros(len(theta))
        e[k] = h
        cols.append((f(theta + e) - f(theta - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _inverse(F: np.ndarray) -> np.ndarray:
    """F⁻¹, or NaN when F is numerically singular (translation along the plane normal: the two
    solutions meet and the error grows like √σ, not σ)."""
    ev = np.linalg.eigvalsh(0.5 * (F + F.T))
    if ev[0] <= 1e-10 * ev[-1]:
        return np.full_like(F, np.nan)
    return np.linalg.inv(F)


def _mean_errors(C: np.ndarray, rot: np.ndarray, t: np.ndarray, rng: np.random.Generator,
                 relative_rot: bool, samples: int = 4000) -> tuple[float, float]:
    """Mean rotation error (deg, or % of ‖rot‖) and mean translation-direction error (deg)."""
    C = 0.5 * (C + C.T)
    if not np.all(np.isfinite(C)) or np.linalg.eigvalsh(C)[0] <= 0.0:
        return math.nan, math.nan  # singular Fisher information: no first-order bound
    L = np.linalg.cholesky(C)
    d = rng.standard_normal((samples, len(C))) @ L.T
    if relative_rot:
        r = 100 * np.linalg.norm(d[:, :3], axis=1) / np.linalg.norm(rot)
    else:
        r = np.degrees(np.linalg.norm(d[:, :3], axis=1))
    tt = t + d[:, 3:6]
    c = tt @ t / (np.linalg.norm(tt, axis=1) * np.linalg.norm(t))
    return float(r.mean()), float(np.degrees(np.arccos(np.clip(c, -1, 1))).mean())


def planar_bounds(cfg: BenchConfig, t_dir: np.ndarray, w_dir: np.ndarray, sigma_px: float,
                  draws: int = 20, seed: int = 0) -> dict:
    """Expected mean errors at the Cramér–Rao bound, keys as in `tools.landing_bench.METRICS`
    (planar_R_deg, planar_T_deg, dplanar_w_pct, dplanar_V_deg), fronto-parallel plane at
    (z_min + z_max)/2."""
    rng = np.random.default_rng(seed)
    sigma = sigma_px / cfg.f_px
    D = 0.5 * (cfg.z_min + cfg.z_max)
    R0 = exp_so3(math.radians(cfg.rotation_deg) * w_dir)
    t0 = cfg.translation * t_dir / D
    omega = math.radians(cfg.rotation_deg) * w_dir
    n0 = np.array([0.0, 0.0, 1.0])
    e1, e2 = _tangent_basis(n0)
    out = {"planar_R_deg": [], "planar_T_deg": [], "dplanar_w_pct": [], "dplanar_V_deg": []}
    for _ in range(draws):
        X = _fov_points(rng, cfg)

        def normal(th):
            n = n0 + th[6] * e1 + th[7] * e2
            return n / np.linalg.norm(n)

        def x0_of(th, X1=X):
            A = exp_so3(th[:3]) @ R0 + np.outer(th[3:6], normal(th))
            q = X1 @ A.T
            return q[:, :2] / q[:, 2:3]

        th0 = np.concatenate([np.zeros(3), t0, np.zeros(2)])
        J = _jac(x0_of, th0)  # (m, 2, 8)
        Fi = np.zeros((8, 8))
        for i in range(len(X)):
            def xi(x1, th=th0):
                return x0_of(th, np.array([[x1[0], x1[1], 1.0]]))[0]
            Mi = _jac(xi, X[i, :2])
            W = np.linalg.inv(sigma**2 * (np.eye(2) + Mi @ Mi.T))
            Fi += J[i].T @ W @ J[i]
        r, t = _mean_errors(_inverse(Fi), np.zeros(3), t0, rng, relative_rot=False)
        out["planar_R_deg"].append(r)
        out["planar_T_deg"].append(t)

        def flow(th, Xp=X):
            B = hat(th[:3]) + np.outer(th[3:6], normal(th))
            bx = Xp @ B.T
            return -(bx[:, :2] - Xp[:, :2] * bx[:, 2:3])

        w0 = cfg.translation * t_dir / D
        th0 = np.concatenate([omega, w0, np.zeros(2)])
        J = _jac(flow, th0)
        Fd = np.zeros((8, 8))
        for i in range(len(X)):
            def fi(x, th=th0):
                return flow(th, np.array([[x[0], x[1], 1.0]]))[0]
            Ni = _jac(fi, X[i, :2])
            W = np.linalg.inv(sigma**2 * (np.eye(2) + Ni @ Ni.T))
            Fd += J[i].T @ W @ J[i]
        w, v = _mean_errors(_inverse(Fd), omega, w0, rng, relative_rot=True)
        out["dplanar_w_pct"].append(w)
        out["dplanar_V_deg"].append(v)
    return {k: float(np.mean(v)) for k, v in out.items()}
