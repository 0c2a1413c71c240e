"""Seed 003 §3.2: B = ω̂ + (1/d) v nᵀ from image velocities, its four solutions, positive depth.

The image velocities come from central finite differences of a simulated rigid motion (points
projected at t ± h), not from eq. (3.11), so the estimator is checked against data it did not
generate. The continuous eight-point baseline is checked the same way on a non-planar scene.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.vision.differential_epipolar import continuous_eight_point
from groundstation.vision.differential_planar import (
    PlanarDegeneracyError,
    decompose_planar_differential,
    differential_solutions,
    estimate_planar_differential,
    planar_differential_matrix,
)
from groundstation.vision.so3 import hat, vee
from tests.groundstation.planar_scenes import rot


class Motion:
    """A smooth camera motion: R(t) = rot(a t + b t²) R_0, p(t) = p_0 + c t + e t² + f t³."""

    def __init__(self, rng: np.random.Generator, height: float):
        self.R0 = rot(rng.normal(0, 0.15, 3))
        self.a, self.b = rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3)
        self.p0 = np.array([rng.normal(0, 0.5), rng.normal(0, 0.5), -height])
        self.c, self.e, self.f = rng.normal(0, 1.0, 3), rng.normal(0, 0.3, 3), rng.normal(0, 0.1, 3)

    def R(self, t: float) -> np.ndarray:
        return rot(self.a * t + self.b * t * t) @ self.R0

    def p(self, t: float) -> np.ndarray:
        return self.p0 + self.c * t + self.e * t**2 + self.f * t**3

    def p_dot(self, t: float) -> np.ndarray:
        return self.c + 2 * self.e * t + 3 * self.f * t**2


def images(R: np.ndarray, p: np.ndarray, Q: np.ndarray) -> np.ndarray:
    q = (Q - p) @ R  # q = Rᵀ(q̃ − p), eq. (2.2)
    assert np.all(q[:, 2] > 0)
    return q[:, :2] / q[:, 2:3]


def ground_points(rng: np.random.Generator, m: int) -> np.ndarray:
    """Points of the ground plane z = 0 (inertial, z down; normal n_F = e3 away from the camera)."""
    return np.column_stack([rng.uniform(-1.5, 1.5, (m, 2)), np.zeros(m)])


@pytest.mark.parametrize("seed", range(6))
def test_differential_algorithm_against_finite_differences_of_a_motion(seed):
    rng = np.random.default_rng(100 + seed)
    mo = Motion(rng, height=rng.uniform(3.0, 6.0))
    Q = ground_points(rng, 30)
    n_F = np.array([0.0, 0.0, 1.0])
    t, h = 0.3, 1e-5
    x = images(mo.R(t), mo.p(t), Q)
    x_dot = (images(mo.R(t + h), mo.p(t + h), Q) - images(mo.R(t - h), mo.p(t - h), Q)) / (2 * h)
    R = mo.R(t)
    omega = vee(R.T @ (mo.R(t + h) - mo.R(t - h)) / (2 * h))  # ω̂ = RᵀṘ, eq. (2.3)
    v = R.T @ mo.p_dot(t)  # v = Rᵀṗ, eq. (2.3)
    n = R.T @ n_F
    d = float(-n_F @ mo.p(t))
    B = estimate_planar_differential(x, x_dot)
    assert np.abs(B - (hat(omega) + np.outer(v, n) / d)).max() < 1e-6
    sols = decompose_planar_differential(B, x)
    best = min(sols, key=lambda s: np.linalg.norm(s.n - n))
    assert np.abs(best.omega - omega).max() < 1e-6
    assert np.abs(best.v_over_d - v / d).max() < 1e-6
    assert np.abs(best.n - n).max() < 1e-6


def test_exact_recovery_and_the_seeds_table_of_four_solutions():
    rng = np.random.default_rng(9)
    n_two = 0
    for _ in range(50):
        omega, v = rng.normal(0, 0.5, 3), rng.normal(0, 1.0, 3)
        n = np.array([rng.normal(0, 0.3), rng.normal(0, 0.3), 1.0])
        n /= np.linalg.norm(n)
        d = rng.uniform(1.0, 10.0)
        B_true = hat(omega) + np.outer(v, n) / d
        X = np.column_stack([rng.uniform(-0.5, 0.5, (20, 2)), np.ones(20)])
        q = X * (d / (X @ n))[:, None]
        q_dot = -q @ B_true.T  # q̇ = −Bq, eq. (3.7)
        x_dot = (q_dot[:, :2] - X[:, :2] * q_dot[:, 2:3]) / q[:, 2:3]
        B = estimate_planar_differential(X[:, :2], x_dot)
        assert np.abs(B - B_true).max() < 1e-9
        # the seed's table (Theorem 3.9): solutions 1..4 in terms of the truth
        w = v / d
        a = np.linalg.norm(w)
        table = [
            (omega, w, n),
            (vee(hat(omega) + np.outer(w, n) - np.outer(n, w)), a * n, w / a),
            (omega, -w, -n),
            (vee(hat(omega) + np.outer(w, n) - np.outer(n, w)), -a * n, -w / a),
        ]
        four = differential_solutions(B)
        assert len(four) == 4
        for om, vv, nn in table:
            assert any(np.abs(s.omega - om).max() < 1e-9 and np.abs(s.v_over_d - vv).max() < 1e-9
                       and np.abs(s.n - nn).max() < 1e-9 for s in four)
        phys = decompose_planar_differential(B, X)
        assert any(np.abs(s.omega - omega).max() < 1e-9 and np.abs(s.v_over_d - w).max() < 1e-9
                   and np.abs(s.n - n).max() < 1e-9 for s in phys)
        assert all(np.all(X @ s.n > 0) for s in phys)  # positive depth
        n_two += len(phys) == 2
    assert n_two >= 10


def test_no_translation_gives_the_rotation_alone():
    rng = np.random.default_rng(4)
    omega = np.array([0.2, -0.1, 0.5])
    X = np.column_stack([rng.uniform(-0.5, 0.5, (10, 2)), np.ones(10)])
    q = 3.0 * X
    q_dot = -q @ hat(omega).T
    x_dot = (q_dot[:, :2] - X[:, :2] * q_dot[:, 2:3]) / q[:, 2:3]
    sols = decompose_planar_differential(estimate_planar_differential(X, x_dot), X)
    assert len(sols) == 1
    assert np.abs(sols[0].omega - omega).max() < 1e-9
    assert np.all(sols[0].v_over_d == 0) and np.all(np.isnan(sols[0].n))


def test_kernel_of_G_is_the_identity():
    x = np.random.default_rng(0).uniform(-0.5, 0.5, (7, 2))
    G = planar_differential_matrix(x)
    assert np.abs(G @ np.eye(3).ravel()).max() < 1e-15  # B_K = I (eq. 3.13)
    assert np.linalg.matrix_rank(G) == 8


def test_continuous_eight_point_baseline_on_a_general_scene():
    rng = np.random.default_rng(21)
    for _ in range(10):
        mo = Motion(rng, height=0.0)
        t, h = 0.2, 1e-5
        R, p = mo.R(t), mo.p(t)
        # a non-planar cloud 2–6 m in front of the camera
        X = np.column_stack([rng.uniform(-0.5, 0.5, (40, 2)), np.ones(40)])
        Q = (X * rng.uniform(2.0, 6.0, 40)[:, None]) @ R.T + p
        x = images(R, p, Q)
        x_dot = (images(mo.R(t + h), mo.p(t + h), Q)
                 - images(mo.R(t - h), mo.p(t - h), Q)) / (2 * h)
        omega = vee(R.T @ (mo.R(t + h) - mo.R(t - h)) / (2 * h))
        v = R.T @ mo.p_dot(t)
        est = continuous_eight_point(x, x_dot)
        assert np.abs(est.omega - omega).max() < 1e-5
        assert np.abs(est.v_dir - v / np.linalg.norm(v)).max() < 1e-5


def test_bad_input_gives_a_clear_error():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.5, 0.5, (10, 2))
    xd = rng.normal(0, 0.1, (10, 2))
    with pytest.raises(PlanarDegeneracyError, match="at least 4"):
        estimate_planar_differential(x[:3], xd[:3])
    t = np.linspace(-0.4, 0.4, 10)
    with pytest.raises(PlanarDegeneracyError, match="general configuration"):
        estimate_planar_differential(np.column_stack([t, 0.3 * t]), xd)
    with pytest.raises(ValueError, match="x_dot must have shape"):
        estimate_planar_differential(x, xd[:-1])
    bad = xd.copy()
    bad[0, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        estimate_planar_differential(x, bad)
    with pytest.raises(ValueError, match="3×3"):
        differential_solutions(np.zeros(4))
    with pytest.raises(ValueError, match="at least 8"):
        continuous_eight_point(x[:7], xd[:7])
