"""Image-moment visual servoing with a virtual spring: the control law (56) of seed 001.

Ozawa & Chaumette drive a quadrotor from a fixed downward camera over coplanar landmarks. The
driving force u = (u_tran, u_rot) of (14)–(15) — collective thrust τ1 along the body z axis ê
and body torque τ2 — is the sum (33) of four terms:

    u0 = (0, −γ·ʳω)                                          damping, gyro (34)
    u1 = −P_svᵀ K_v Δs_v                                     transpose Jacobian on (a_n, α) (36)
    u2 = (−m g_r / (êᵀ ʳy) · ê,  −H_h(ʳy)ᵀ Δs_h)              horizontal, through tilt (42), (51)
    u3 = (0, [ʳy]× K Δʳy),  Δʳy = ʳy − e_q                   virtual spring (55)

with ʳy the unit gravity direction in the body frame from the IMU (43) and e_q its desired
value (level: (0, 0, −1)). The law needs only the image, ʳy and ʳω (plus m, g and the camera's
intrinsics, already applied to the points).

Conventions (one consistent set; see docs/seed001_ibvs.md for each deviation from the print):
body z up, R_WB maps body to world, ʳω is the body-frame angular velocity, so a world-fixed
vector's body coordinates move as ʳẏ = ʳy × ʳω = [ʳy]× ʳω — not "ʳω × ʳy" as (50) prints.
- The spring term keeps the sign of (55)/(56) (it makes V3 of (53) a potential: V̇3 = −ʳωᵀu3),
  not that of (57), which follows from (50)'s slip. Tests: the Lyapunov derivative along
  trajectories, and the closed loop's linearisation.
- H_h is kept as printed in (49): its torque tilts the vehicle so that the horizontal force
  h_g (44) points toward the target. (48) then reads d/dt(K_hΔs_h) = −H_h ʳω: the horizontal
  term is, as §4.3 says, positive feedback of the image error, which the spring must dominate.
- P_sv (with cR_r = diag(1, −1, −1)) takes the sign of (37), not of (30)/(32).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from firmware_sim.control.image_moments import (
    DOWNWARD_CAMERA_R_CB,
    MomentFeatures,
    body_interaction_matrix,
    moment_features,
    moment_interaction_matrix,
    point_moments,
    skew,
    wrap_alpha,
)
from firmware_sim.vehicle.params import G

Array = np.ndarray

E_HAT = np.array([0.0, 0.0, 1.0])  # ʳê: every propeller's axis, body z (15)
LEVEL_GRAVITY = (0.0, 0.0, -1.0)  # ʳy when the body is level


@dataclass(frozen=True)
class SpringIbvsGains:
    """Model and gains of (56): Table 1 (K_v, K), Table 2 (γ), the mass and the camera mount.

    K_v = diag(k_v1, k_v2) on (Δa_n, Δα); K = diag(k1, k2, k3) the spring; gamma the gyro
    damping (kg·m²/(rad·s)); e_q the desired gravity direction in the body frame; R_CB, t_BC the
    camera mount of (17) (cR_r, ʳt_c). Defaults: Table 1 and case 1's γ.
    """

    mass_kg: float = 0.90
    g: float = G
    K_v: tuple[float, float] = (1.0, 1.0)
    K: tuple[float, float, float] = (10.0, 10.0, 10.0)
    gamma: float = 1.5
    e_q: tuple[float, float, float] = LEVEL_GRAVITY
    R_CB: tuple[tuple[float, float, float], ...] = tuple(map(tuple, DOWNWARD_CAMERA_R_CB))
    t_BC: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not self.mass_kg > 0:
            raise ValueError("mass_kg must be > 0")
        if not self.g > 0:
            raise ValueError("g must be > 0")
        if len(self.K_v) != 2 or min(self.K_v) <= 0:
            raise ValueError("K_v must be two positive gains (k_v1, k_v2)")
        if len(self.K) != 3 or min(self.K) <= 0:
            raise ValueError("K must be three positive spring gains")
        if self.gamma < 0:
            raise ValueError("gamma must be ≥ 0")
        if len(self.e_q) != 3 or not math.isclose(float(np.linalg.norm(self.e_q)), 1.0,
                                                   abs_tol=1e-9):
            raise ValueError("e_q must be a unit 3-vector")
        R = np.asarray(self.R_CB, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) \
                or np.linalg.det(R) < 0:
            raise ValueError("R_CB must be a 3×3 proper rotation matrix")
        if len(self.t_BC) != 3:
            raise ValueError("t_BC must be a 3-vector")


@dataclass(frozen=True)
class DesiredView:
    """What the vehicle should see: s* = (x_n*, y_n*, a_n*, α*), from a* and Z* (21)."""

    a_star: float
    z_star: float
    s_star: MomentFeatures


def desired_view(points_star: Array, z_star: float) -> DesiredView:
    """s* from the normalised image points at the desired pose, Z* its depth (a_n* = Z*)."""
    a_star = point_moments(points_star).a
    return DesiredView(a_star=a_star, z_star=z_star,
                       s_star=moment_features(points_star, a_star, z_star))


def gravity_direction(R_WB: Array) -> Array:
    """ʳy = R_WBᵀ·(0, 0, −1): the unit gravity direction in the body frame (43)."""
    return np.asarray(R_WB, dtype=float).reshape(3, 3).T @ np.array(LEVEL_GRAVITY)


def horizontal_gain(y: Array, mass_kg: float, g: float, P_sh1: Array,
                    P_sh1T_pinv: Array | None = None) -> Array:
    """H_h(ʳy) = m g_r (P_sh1ᵀ)⁺ {I3 + ê êᵀ/(êᵀʳy)²} [ʳy]× (49), a 2×3 matrix.

    `P_sh1T_pinv`, (P_sh1ᵀ)⁺ (47), if the caller has it already (it changes only per frame).
    """
    y = np.asarray(y, dtype=float).reshape(3)
    ey = float(y[2])  # êᵀʳy
    # {I3 + ê êᵀ/(êᵀʳy)²} [ʳy]× is [ʳy]× with its third row scaled by 1 + 1/(êᵀʳy)².
    inner_S = skew(y)
    inner_S[2] *= 1.0 + 1.0 / ey**2
    pinv = np.linalg.pinv(np.asarray(P_sh1).T) if P_sh1T_pinv is None else P_sh1T_pinv
    return mass_kg * g * pinv @ inner_S


def horizontal_force(y: Array, mass_kg: float, g: float) -> Array:
    """h_g = m g_r {ʳy − ê/(êᵀʳy)} (44): gravity plus the thrust of (42), in the body frame."""
    y = np.asarray(y, dtype=float).reshape(3)
    return mass_kg * g * (y - E_HAT / float(E_HAT @ y))


def virtual_spring_torque(y: Array, K: Array, e_q: Array = LEVEL_GRAVITY) -> Array:
    """u3's torque [ʳy]× K (ʳy − e_q) (55): restores ʳy to e_q; −∂V3/∂ʳz of (53)."""
    y = np.asarray(y, dtype=float).reshape(3)
    return skew(y) @ (np.asarray(K, dtype=float) * (y - np.asarray(e_q, dtype=float)))


@dataclass(frozen=True)
class SpringIbvsCommand:
    """τ1 (N, along ê) and τ2 (N·m, body frame) of (15), with the terms of (33) and the errors."""

    thrust_n: float
    torque_nm: Array
    features: MomentFeatures
    ds_h: Array  # Δs_h (22)
    ds_v: Array  # Δs_v (27), Δα wrapped to [−π/2, π/2)
    u0: Array = field(repr=False)
    u1: Array = field(repr=False)
    u2: Array = field(repr=False)
    u3: Array = field(repr=False)

    @property
    def u(self) -> Array:
        """The 6-vector u = u0 + u1 + u2 + u3 (33)."""
        return self.u0 + self.u1 + self.u2 + self.u3


@dataclass(frozen=True)
class ImageTerms:
    """What one camera frame gives the law: s (21), (28), the errors Δs_h (22), Δs_v (27) and the
    interaction blocks P_sh1 (41), P_sv (29) of the body twist — held between frames."""

    features: MomentFeatures
    ds_h: Array
    ds_v: Array
    P_sh1: Array  # 2×3
    P_sv: Array  # 2×6
    P_sh1T_pinv: Array = field(repr=False, default=None)  # (P_sh1ᵀ)⁺ of (47), 2×3

    def __post_init__(self) -> None:
        if self.P_sh1T_pinv is None:
            object.__setattr__(self, "P_sh1T_pinv", np.linalg.pinv(np.asarray(self.P_sh1).T))


def image_terms(points: Array, desired: DesiredView, gains: SpringIbvsGains) -> ImageTerms:
    """The image part of (56) from normalised points: features, errors, P_sh1 and P_sv."""
    f = moment_features(points, desired.a_star, desired.z_star)
    R_CB = np.asarray(gains.R_CB, dtype=float)
    P = body_interaction_matrix(moment_interaction_matrix(points, f.a_n), R_CB, gains.t_BC)
    s_star = desired.s_star
    ds_h = f.s_h - s_star.s_h
    ds_v = np.array([f.a_n - s_star.a_n, float(wrap_alpha(f.alpha - s_star.alpha))])
    return ImageTerms(features=f, ds_h=ds_h, ds_v=ds_v, P_sh1=P[0:2, :3], P_sv=P[2:4, :])


def spring_ibvs_command(terms: ImageTerms, y: Array, omega: Array, gains: SpringIbvsGains, *,
                        ds_h: Array | None = None, K: Array | None = None
                        ) -> SpringIbvsCommand:
    """The law (56) from one frame's `terms`, the IMU's ʳy and the gyro's ʳω (every control
    period: the image terms are held between frames, ʳy and ʳω are fresh).

    `ds_h` replaces the frame's Δs_h in u2 and `K` the spring of Table 1 in u3 (the variants of
    firmware_sim.control.ibvs_controller); by default the law is (56) exactly.
    Raises ValueError when the body is not upright (êᵀʳy ≥ 0): the thrust term of (42) has no
    finite value there and the law does not apply (the paper's domain is |θ| < π/2).
    """
    y = np.asarray(y, dtype=float).reshape(3)
    omega = np.asarray(omega, dtype=float).reshape(3)
    ey = float(E_HAT @ y)
    if not ey < -1e-6:
        raise ValueError(f"the body is not upright (êᵀy = {ey:.3g}); law (56) does not apply")
    K_v = np.diag(np.asarray(gains.K_v, dtype=float))
    m, g = gains.mass_kg, gains.g
    e_h = terms.ds_h if ds_h is None else np.asarray(ds_h, dtype=float).reshape(2)
    spring = gains.K if K is None else K

    u0 = np.concatenate([np.zeros(3), -gains.gamma * omega])  # (34)
    u1 = -terms.P_sv.T @ K_v @ terms.ds_v  # (36)
    H_h = horizontal_gain(y, m, g, terms.P_sh1, terms.P_sh1T_pinv)
    u2 = np.concatenate([-m * g / ey * E_HAT, -H_h.T @ e_h])  # (52)
    u3 = np.concatenate([np.zeros(3), virtual_spring_torque(y, spring, gains.e_q)])  # (55)
    u = u0 + u1 + u2 + u3  # (33) = (56)
    return SpringIbvsCommand(thrust_n=float(E_HAT @ u[:3]), torque_nm=u[3:],
                             features=terms.features, ds_h=terms.ds_h, ds_v=terms.ds_v,
                             u0=u0, u1=u1, u2=u2, u3=u3)


def spring_ibvs_control(points: Array, desired: DesiredView, y: Array, omega: Array,
                        gains: SpringIbvsGains) -> SpringIbvsCommand:
    """The control law (56) from normalised image points, ʳy (IMU) and ʳω (gyro).

    Raises ValueError when the body is not upright (êᵀʳy ≥ 0): the thrust term of (42) has no
    finite value there and the law does not apply (the paper's domain is |θ| < π/2).
    """
    return spring_ibvs_command(image_terms(points, desired, gains), y, omega, gains)
