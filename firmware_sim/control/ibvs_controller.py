"""The on-board side of seed 001: law (56) at the control rate, images held between frames.

`SpringIbvsController` is what the vehicle's computer runs: every camera frame it computes the
image terms (features, errors, interaction blocks) once; every control period (1 ms) it forms
(56) from those held terms and the fresh IMU gravity direction ʳy and gyro rate ʳω.

The printed law cannot fly most of the paper's seven cases (docs/seed001_ibvs.md §4, §7). The
candidate remedies on the *law's* side are options here, each off by default (the printed law):

- (b) `derotate`: the features computed from the points turned to a virtual level camera with
  the roll and pitch that ʳy gives (Bourquardez et al. 2009, the paper's reference [15]). A
  tilt then no longer moves x_n, y_n, which removes the Z*(1 + n)·θ positive feedback that
  the spring K = 10 I3 cannot hold above ≈ 1.1 m. "horizontal" derotates x_n, y_n only (the
  interaction blocks and (a_n, α) stay the real camera's); "all" computes every feature and
  block from the virtual camera.
- (c) `spring_margin`: the spring scheduled on the measured a_n, k = max(K_i, margin·m g a_n
  (1 + n_max)), n_max the larger of n20, n02 — the static tilt stability condition of §4 with
  a margin.
- (d) `image_rate_tau_s`: u2 acts on Δs_h + τ_d·Δṡ_h, the image rate from successive frames
  through a first-order low-pass (`image_rate_filter_hz`): translational damping from the image.

Remedy (a), a linear part in the friction, belongs to the plant (`QuadrotorParams.drag_c1`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from firmware_sim.control.ibvs_spring import (
    DesiredView,
    ImageTerms,
    SpringIbvsCommand,
    SpringIbvsGains,
    image_terms,
    spring_ibvs_command,
)
from firmware_sim.control.image_moments import point_moments

Array = np.ndarray

Derotation = Literal["none", "horizontal", "all"]


@dataclass(frozen=True)
class IbvsLawOptions:
    """The law's variants (docs/seed001_ibvs.md §7); the defaults are the printed law (56)."""

    derotate: Derotation = "none"  # (b)
    spring_margin: float = 0.0  # (c): 0 = the fixed K of Table 1
    image_rate_tau_s: float = 0.0  # (d): 0 = none
    image_rate_filter_hz: float = 5.0

    def __post_init__(self) -> None:
        if self.derotate not in ("none", "horizontal", "all"):
            raise ValueError("derotate must be 'none', 'horizontal' or 'all'")
        if self.spring_margin < 0:
            raise ValueError("spring_margin must be ≥ 0")
        if self.image_rate_tau_s < 0:
            raise ValueError("image_rate_tau_s must be ≥ 0")
        if not self.image_rate_filter_hz > 0:
            raise ValueError("image_rate_filter_hz must be > 0")


def level_rotation(y: Array) -> Array:
    """R_tilt = R_y(θ) R_x(φ): turns the body to the level frame with the same heading.

    From ʳy = R_tiltᵀ (0, 0, −1) = (sθ, −sφ cθ, −cφ cθ): θ = asin(ʳy_x), φ = atan2(−ʳy_y, −ʳy_z)
    (the Z–Y–X angles of the paper's body frame; the heading is not needed).
    """
    y = np.asarray(y, dtype=float).reshape(3)
    y = y / np.linalg.norm(y)
    theta = math.asin(max(-1.0, min(1.0, float(y[0]))))
    phi = math.atan2(-float(y[1]), -float(y[2]))
    ct, st, cf, sf = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    R_y = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    R_x = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    return R_y @ R_x


def derotated_points(points: Array, y: Array, R_CB: Array) -> Array:
    """Normalised points as a level camera at the same optical centre would see them (b).

    Each bearing (x, y, 1) goes camera → body (R_CBᵀ) → level (R_tilt) → virtual camera (R_CB).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    R_CB = np.asarray(R_CB, dtype=float)
    M = R_CB @ level_rotation(y) @ R_CB.T
    b = np.column_stack([p, np.ones(len(p))]) @ M.T
    if np.any(b[:, 2] <= 1e-9):
        raise ValueError("a landmark is behind the virtual level camera")
    return b[:, :2] / b[:, 2:3]


class SpringIbvsController:
    """Law (56) with the options of `IbvsLawOptions`: `frame` per image, `command` per period."""

    def __init__(self, desired: DesiredView, gains: SpringIbvsGains,
                 options: IbvsLawOptions | None = None) -> None:
        self.desired = desired
        self.gains = gains
        self.options = options or IbvsLawOptions()
        self.terms: ImageTerms | None = None
        self.n_max = 0.0
        self._last_ds_h: Array | None = None
        self._last_frame_us: int | None = None
        self.ds_h_rate = np.zeros(2)

    def frame(self, t_us: int, points: Array, y: Array) -> ImageTerms:
        """A new image (normalised points) taken at `t_us` with the gravity direction `y` then."""
        opt = self.options
        R_CB = np.asarray(self.gains.R_CB, dtype=float)
        if opt.derotate == "none":
            terms = image_terms(points, self.desired, self.gains)
            level = points
        else:
            level = derotated_points(points, y, R_CB)
            virtual = image_terms(level, self.desired, self.gains)
            if opt.derotate == "all":
                terms = virtual
            else:
                real = image_terms(points, self.desired, self.gains)
                terms = ImageTerms(features=real.features, ds_h=virtual.ds_h,
                                   ds_v=real.ds_v, P_sh1=real.P_sh1, P_sv=real.P_sv)
        m = point_moments(level)
        self.n_max = max(m.nu(2, 0), m.nu(0, 2))
        if opt.image_rate_tau_s > 0:
            if self._last_ds_h is not None and self._last_frame_us is not None \
                    and t_us > self._last_frame_us:
                dt = (t_us - self._last_frame_us) * 1e-6
                rate = (terms.ds_h - self._last_ds_h) / dt
                a = 1.0 - math.exp(-2.0 * math.pi * opt.image_rate_filter_hz * dt)
                self.ds_h_rate = self.ds_h_rate + a * (rate - self.ds_h_rate)
            self._last_ds_h = terms.ds_h.copy()
            self._last_frame_us = t_us
        self.terms = terms
        return terms

    def spring(self) -> tuple[float, float, float]:
        """K of u3: Table 1's, or scheduled on the measured a_n (c)."""
        K = self.gains.K
        margin = self.options.spring_margin
        if margin <= 0 or self.terms is None:
            return K
        need = margin * self.gains.mass_kg * self.gains.g * self.terms.features.a_n \
            * (1.0 + self.n_max)
        return tuple(max(k, need) for k in K)  # type: ignore[return-value]

    def command(self, y: Array, omega: Array) -> SpringIbvsCommand:
        """(τ1, τ2) of (56) from the held image terms and the fresh ʳy, ʳω."""
        if self.terms is None:
            raise RuntimeError("no camera frame yet: the law needs an image")
        ds_h = None
        if self.options.image_rate_tau_s > 0:
            ds_h = self.terms.ds_h + self.options.image_rate_tau_s * self.ds_h_rate
        return spring_ibvs_command(self.terms, y, omega, self.gains, ds_h=ds_h, K=self.spring())
