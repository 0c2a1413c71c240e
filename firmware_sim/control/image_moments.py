"""Perspective image moments of points and their interaction matrices (seed 001, §3).

Features of Ozawa & Chaumette (after Tahri & Chaumette 2005, "Point-based and region-based
image moments for visual servoing of planar objects"), computed from n image points given in
*normalised* coordinates (x = X/Z, y = Y/Z of the camera frame, OpenCV's axes: x right, y
down, z along the optical axis):

    m_ij = Σ x_k^i y_k^j (18),  μ_ij = Σ (x_k − x_g)^i (y_k − y_g)^j (19),
    a = μ20 + μ02 (20),  a_n = Z*·√(a*/a),  x_n = a_n·x_g,  y_n = a_n·y_g (21),
    α = ½·atan2(2μ11, μ20 − μ02) (28).

An interaction matrix L maps the camera's own velocity twist (v, ω), expressed in the camera
frame, to the features' rate: ṡ = L·(v, ω) (16). Three forms live here:

- `point_interaction_matrix`: the classical 2×6 matrix of one image point at depth Z
  (Chaumette & Hutchinson 2006, eq. 11) — the building block, checked against
  machinevision-toolbox-python's `CentralCamera.visjac_p` in the tests.
- `moment_interaction_matrix`: the closed forms (25), (31) of the paper for points on a plane
  *parallel to the image plane* — what the on-board control law uses (it needs no depth: a_n
  stands in for it). The α row is re-derived (see docs/seed001_ibvs.md): the paper's printed
  α_wx / α_wy (and Tahri & Chaumette's β = 4, γ = 2) are twice the true value for points.
- `exact_moment_interaction_matrix`: the chain rule Σ_k ∂s/∂p_k · L_p(p_k, Z_k) with each
  point's own depth — exact for any configuration, used to measure how far the parallel-plane
  forms drift when the vehicle tilts.

`body_twist_transform` is (17) and `body_interaction_matrix` is (16): the matrices P that act
on the *body* twist (ʳv, ʳω). With the downward camera cR_r = diag(1, −1, −1) the translational
blocks come out as (37) and (41), not as (24)/(26)/(30)/(32), whose leading minus sign is a slip.

These are pure functions on numpy arrays: the vehicle's on-board computer (firmware_sim) runs
the control law that needs them, so they live in firmware_sim/control (the ground station never
sees them; protocol holds only what both sides exchange).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Array = np.ndarray

#: cR_r of (17): the downward camera's axes in the body frame (x along body x, y and z opposite
#: to body y and z: the optical axis points down when the body z axis points up).
DOWNWARD_CAMERA_R_CB = np.diag([1.0, -1.0, -1.0])

FEATURE_NAMES = ("x_n", "y_n", "a_n", "alpha")


def _points(points: Array) -> Array:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"points must have shape (n, 2) with n ≥ 3, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite")
    return p


@dataclass(frozen=True)
class PointMoments:
    """Moments of n image points up to order 3: m00 = n, centroid (x_g, y_g), μ_ij (19)."""

    n: int
    xg: float
    yg: float
    mu: dict[tuple[int, int], float]

    @property
    def a(self) -> float:
        """a = μ20 + μ02 (20)."""
        return self.mu[2, 0] + self.mu[0, 2]

    def nu(self, i: int, j: int) -> float:
        """n_ij = μ_ij / m00, below (25)."""
        return self.mu[i, j] / self.n


def point_moments(points: Array) -> PointMoments:
    """Centroid and centred moments (18)–(19) of normalised image points (n, 2)."""
    p = _points(points)
    xg, yg = float(p[:, 0].mean()), float(p[:, 1].mean())
    dx, dy = p[:, 0] - xg, p[:, 1] - yg
    mu = {(i, j): float(np.sum(dx**i * dy**j))
          for i in range(4) for j in range(4) if i + j <= 3}
    return PointMoments(n=p.shape[0], xg=xg, yg=yg, mu=mu)


@dataclass(frozen=True)
class MomentFeatures:
    """s = (x_n, y_n, a_n, α) of (21) and (28); `a` is the image area measure (20)."""

    x_n: float
    y_n: float
    a_n: float
    alpha: float
    a: float

    @property
    def s_h(self) -> Array:
        """(x_n, y_n): the horizontal features of (22)."""
        return np.array([self.x_n, self.y_n])

    @property
    def s_v(self) -> Array:
        """(a_n, α): the vertical/yaw features of (27)."""
        return np.array([self.a_n, self.alpha])

    @property
    def vector(self) -> Array:
        """(x_n, y_n, a_n, α)."""
        return np.array([self.x_n, self.y_n, self.a_n, self.alpha])


def orientation(m: PointMoments) -> float:
    """α = ½·atan2(2μ11, μ20 − μ02) (28); atan2 instead of atan gives α ∈ (−π/2, π/2]."""
    d = (m.mu[2, 0] - m.mu[0, 2]) ** 2 + 4.0 * m.mu[1, 1] ** 2
    if d <= 1e-24 * max(m.a, 1e-300) ** 2:
        raise ValueError("α is undefined for an isotropic point set (μ20 = μ02, μ11 = 0): "
                         "choose landmarks whose image is not rotation-symmetric")
    return 0.5 * math.atan2(2.0 * m.mu[1, 1], m.mu[2, 0] - m.mu[0, 2])


def moment_features(points: Array, a_star: float, z_star: float) -> MomentFeatures:
    """The features (21), (28) of normalised points, given a* and Z* of the desired view."""
    if not (a_star > 0 and z_star > 0):
        raise ValueError("a_star and z_star must be > 0")
    m = point_moments(points)
    a = m.a
    if not a > 0:
        raise ValueError("the points are coincident (a = μ20 + μ02 = 0)")
    a_n = z_star * math.sqrt(a_star / a)
    return MomentFeatures(x_n=a_n * m.xg, y_n=a_n * m.yg, a_n=a_n, alpha=orientation(m), a=a)


def wrap_alpha(d_alpha: float | Array) -> float | Array:
    """An α difference wrapped to [−π/2, π/2): α is defined modulo π (an ellipse's axis)."""
    return (np.asarray(d_alpha) + 0.5 * np.pi) % np.pi - 0.5 * np.pi


def point_interaction_matrix(points: Array, depths: float | Array) -> Array:
    """L_x of normalised points (n, 2) at depths Z (scalar or (n,)): a (2n, 6) stack.

    ẋ = −v_x/Z + x·v_z/Z + xy·ω_x − (1 + x²)·ω_y + y·ω_z,
    ẏ = −v_y/Z + y·v_z/Z + (1 + y²)·ω_x − xy·ω_y − x·ω_z  (Chaumette & Hutchinson 2006, 11).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    Z = np.broadcast_to(np.asarray(depths, dtype=float), (p.shape[0],))
    if np.any(Z <= 0):
        raise ValueError("depths must be > 0 (points in front of the camera)")
    x, y = p[:, 0], p[:, 1]
    L = np.zeros((2 * p.shape[0], 6))
    L[0::2] = np.column_stack([-1 / Z, 0 * x, x / Z, x * y, -(1 + x * x), y])
    L[1::2] = np.column_stack([0 * x, -1 / Z, y / Z, 1 + y * y, -x * y, -x])
    return L


def epsilons(m: PointMoments) -> dict[str, float]:
    """ε11, ε12, ε21, ε22 (below 25) and ε31, ε32 (below 31)."""
    mu, xg, yg, a = m.mu, m.xg, m.yg, m.a
    e31 = yg + (yg * mu[0, 2] + xg * mu[1, 1] + mu[2, 1] + mu[0, 3]) / a
    e32 = xg + (xg * mu[2, 0] + yg * mu[1, 1] + mu[1, 2] + mu[3, 0]) / a
    return {
        "e11": m.nu(1, 1) + xg * (yg - e31),
        "e12": m.nu(2, 0) + xg * (xg - e32),
        "e21": m.nu(0, 2) + yg * (yg - e31),
        "e22": m.nu(1, 1) + yg * (xg - e32),
        "e31": e31,
        "e32": e32,
    }


def alpha_rotational_terms(m: PointMoments) -> tuple[float, float]:
    """(α_wx, α_wy): α's rates per ω_x and ω_y, re-derived for discrete points.

    α_wx = (2[μ12(μ20 − μ02) + μ11(μ03 − μ21)] + x_g[μ02(μ20 − μ02) − 2μ11²]
            + y_g·μ11(μ20 + μ02)) / d,
    α_wy = (2[μ21(μ02 − μ20) + μ11(μ30 − μ12)] + x_g·μ11(μ20 + μ02)
            + y_g[μ20(μ02 − μ20) − 2μ11²]) / d,   d = (μ20 − μ02)² + 4μ11².

    The paper (below 31) prints β = 4, γ = 2 — Tahri & Chaumette's values, which are twice
    these for point sets (the finite-difference test shows it) — and two slips: "μ20 − μ02" for
    "μ20 + μ02" in α_wx and a missing y_g in α_wy.
    """
    mu, xg, yg = m.mu, m.xg, m.yg
    d = (mu[2, 0] - mu[0, 2]) ** 2 + 4.0 * mu[1, 1] ** 2
    awx = (2.0 * (mu[1, 2] * (mu[2, 0] - mu[0, 2]) + mu[1, 1] * (mu[0, 3] - mu[2, 1]))
           + xg * (mu[0, 2] * (mu[2, 0] - mu[0, 2]) - 2.0 * mu[1, 1] ** 2)
           + yg * mu[1, 1] * (mu[2, 0] + mu[0, 2])) / d
    awy = (2.0 * (mu[2, 1] * (mu[0, 2] - mu[2, 0]) + mu[1, 1] * (mu[3, 0] - mu[1, 2]))
           + xg * mu[1, 1] * (mu[2, 0] + mu[0, 2])
           + yg * (mu[2, 0] * (mu[0, 2] - mu[2, 0]) - 2.0 * mu[1, 1] ** 2)) / d
    return awx, awy


def moment_interaction_matrix(points: Array, a_n: float) -> Array:
    """L of s = (x_n, y_n, a_n, α) (4×6, camera twist) for a plane parallel to the image.

    Rows: L_xn, L_yn = (L_sh1 | L_sh2) of (25); L_an, L_α = (L_sv1 | L_sv2) of (31), with the
    re-derived α_wx, α_wy. Under the parallel-plane hypothesis a_n equals the depth, so no
    depth is needed: pass the measured a_n.
    """
    m = point_moments(points)
    e = epsilons(m)
    awx, awy = alpha_rotational_terms(m)
    x_n, y_n = a_n * m.xg, a_n * m.yg
    return np.array([
        [-1.0, 0.0, 0.0, a_n * e["e11"], -a_n * (1.0 + e["e12"]), y_n],
        [0.0, -1.0, 0.0, a_n * (1.0 + e["e21"]), -a_n * e["e22"], -x_n],
        [0.0, 0.0, -1.0, -a_n * e["e31"], a_n * e["e32"], 0.0],
        [0.0, 0.0, 0.0, awx, awy, -1.0],
    ])


def feature_gradients(points: Array, a_star: float, z_star: float) -> Array:
    """∂s/∂p: (4, 2n) derivatives of (x_n, y_n, a_n, α) w.r.t. (x_1, y_1, …, x_n, y_n)."""
    p = _points(points)
    n = p.shape[0]
    m = point_moments(p)
    f = moment_features(p, a_star, z_star)
    dx, dy = p[:, 0] - m.xg, p[:, 1] - m.yg
    # Σ dx = Σ dy = 0, so the centroid's own motion drops out of every μ_ij derivative.
    G = np.zeros((4, 2 * n))
    da = np.zeros(2 * n)
    da[0::2], da[1::2] = 2 * dx, 2 * dy
    dan = -0.5 * f.a_n / f.a * da
    dxg = np.zeros(2 * n)
    dxg[0::2] = 1.0 / n
    dyg = np.zeros(2 * n)
    dyg[1::2] = 1.0 / n
    G[0] = f.a_n * dxg + m.xg * dan
    G[1] = f.a_n * dyg + m.yg * dan
    G[2] = dan
    D = m.mu[2, 0] - m.mu[0, 2]
    d = D * D + 4 * m.mu[1, 1] ** 2
    dmu11 = np.zeros(2 * n)
    dmu11[0::2], dmu11[1::2] = dy, dx
    dD = np.zeros(2 * n)
    dD[0::2], dD[1::2] = 2 * dx, -2 * dy
    G[3] = (D * dmu11 - m.mu[1, 1] * dD) / d
    return G


def exact_moment_interaction_matrix(points: Array, depths: float | Array, a_star: float,
                                    z_star: float) -> Array:
    """L of (x_n, y_n, a_n, α) from each point's own depth: exact for any plane (4×6)."""
    return feature_gradients(points, a_star, z_star) @ point_interaction_matrix(points, depths)


def skew(a: Array) -> Array:
    """[a]×, with [a]×·b = a × b."""
    a1, a2, a3 = np.asarray(a, dtype=float).reshape(3)
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]])


def body_twist_transform(R_CB: Array = DOWNWARD_CAMERA_R_CB,
                         t_BC: Array = (0.0, 0.0, 0.0)) -> Array:
    """cS_r of (17): camera twist = cS_r · body twist, both in their own frames.

    R_CB (the paper's cR_r) maps body vectors to camera vectors; t_BC (ʳt_c) is the optical
    centre in the body frame. cv = cR_r(ʳv + ʳω × ʳt_c), cω = cR_r ʳω.
    """
    R = np.asarray(R_CB, dtype=float).reshape(3, 3)
    S = np.zeros((6, 6))
    S[:3, :3] = R
    S[:3, 3:] = -R @ skew(t_BC)
    S[3:, 3:] = R
    return S


def body_interaction_matrix(L: Array, R_CB: Array = DOWNWARD_CAMERA_R_CB,
                            t_BC: Array = (0.0, 0.0, 0.0)) -> Array:
    """P = L · cS_r (16): the features' rate per body twist (ʳv, ʳω)."""
    return np.asarray(L, dtype=float) @ body_twist_transform(R_CB, t_BC)
