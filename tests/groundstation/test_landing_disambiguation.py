"""Seed 003 §6.1: reference image at the desired pose, known pad normal, d = d0/det(A).

A camera hovers above an "H" pad (NED-like inertial frame, z down, pad at z = 0, camera z axis
along the body's vertical, n_F = e3); the reference image is taken at the desired pose
(p0, I). From the current image (and its velocities) the estimator must return the metric pose
and velocity of the camera — the one solution of the two, not the mirror one.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.vision.landing_disambiguation import landing_estimate
from groundstation.vision.planar_homography import (
    decompose_planar_essential,
    estimate_planar_essential,
)
from groundstation.vision.so3 import rotation_angle, vee
from tests.groundstation.planar_scenes import F_PX, h_pad_corners, project, rot

N_F = np.array([0.0, 0.0, 1.0])


def _euler_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = exp(ê3ψ) exp(ê2θ) exp(ê1φ), the seed's §5 parameterisation."""
    return rot([0, 0, psi]) @ rot([0, theta, 0]) @ rot([phi, 0, 0])


def _pose_and_rates(rng):
    """A current pose near the desired one, and its velocities (finite differences later)."""
    dp = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-2.0, 2.0)])
    ang = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.6, 0.6)])
    rates = rng.normal(0, 0.3, 3)
    vel = rng.normal(0, 0.8, 3)
    return dp, ang, rates, vel


def test_metric_pose_and_velocity_exact_without_noise():
    rng = np.random.default_rng(16)
    d0 = 5.0
    p0 = np.array([0.0, 0.0, -d0])
    Q = np.vstack([h_pad_corners(2.0), h_pad_corners(0.6) + [0.5, 0.4, 0.0]])
    x_ref = project(np.eye(3), p0, Q)
    two_solutions = 0
    for _ in range(40):
        dp, ang, rates, vel = _pose_and_rates(rng)

        def pose(t, dp=dp, ang=ang, rates=rates, vel=vel):
            return _euler_zyx(*(ang + rates * t)), p0 + dp + vel * t

        R1, p1 = pose(0.0)
        h = 1e-5
        x = project(R1, p1, Q)
        x_dot = (project(*pose(h), Q) - project(*pose(-h), Q)) / (2 * h)
        est = landing_estimate(x_ref, x, d0, N_F, x_dot)
        d_true = float(-N_F @ p1)
        assert est.d == pytest.approx(d_true, abs=1e-9)  # Prop. 6.1
        assert np.abs(est.R - R1).max() < 1e-9
        assert np.abs(est.p - (p1 - p0)).max() < 1e-9
        assert np.abs(est.n - R1.T @ N_F).max() < 1e-9
        Rp, Rm = pose(h)[0], pose(-h)[0]
        omega = vee(R1.T @ (Rp - Rm) / (2 * h))
        assert np.abs(est.omega - omega).max() < 1e-6
        assert np.abs(est.p_dot - vel).max() < 1e-6
        assert np.abs(est.v - R1.T @ vel).max() < 1e-6
        A = estimate_planar_essential(x_ref, x)
        two_solutions += len(decompose_planar_essential(A, x)) == 2
    assert two_solutions >= 10  # the disambiguation had a real choice to make


def test_disambiguation_picks_the_true_branch_under_one_pixel_noise():
    rng = np.random.default_rng(61)
    d0 = 5.0
    p0 = np.array([0.0, 0.0, -d0])
    Q = np.vstack([h_pad_corners(2.0), h_pad_corners(0.6) + [0.5, 0.4, 0.0]])
    x_ref_clean = project(np.eye(3), p0, Q)
    right = total = 0
    for _ in range(100):
        dp, ang, _, _ = _pose_and_rates(rng)
        R1, p1 = _euler_zyx(*ang), p0 + dp
        x = project(R1, p1, Q) + rng.normal(0, 1.0 / F_PX, (len(Q), 2))
        x_ref = x_ref_clean + rng.normal(0, 1.0 / F_PX, (len(Q), 2))
        sols = decompose_planar_essential(estimate_planar_essential(x_ref, x), x)
        if len(sols) < 2:
            continue
        est = landing_estimate(x_ref, x, d0, N_F)
        nearest = min(sols, key=lambda s: rotation_angle(s.R.T @ R1))
        total += 1
        right += bool(np.allclose(est.R, nearest.R))
    assert total >= 30
    assert right / total >= 0.95


def test_bad_input_gives_a_clear_error():
    Q = h_pad_corners(2.0)
    x_ref = project(np.eye(3), np.array([0, 0, -5.0]), Q)
    x = project(np.eye(3), np.array([0.1, 0, -4.0]), Q)
    with pytest.raises(ValueError, match="d0"):
        landing_estimate(x_ref, x, -5.0, N_F)
    with pytest.raises(ValueError, match="n_F must be a unit vector"):
        landing_estimate(x_ref, x, 5.0, np.array([0, 0, 2.0]))
    with pytest.raises(ValueError, match="n_F must be a finite 3-vector"):
        landing_estimate(x_ref, x, 5.0, np.array([0, 1.0]))
