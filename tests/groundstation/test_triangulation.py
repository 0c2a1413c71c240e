"""Section III: optimal correction (eqs. 9–17) and linear triangulation (eqs. 18–19) vs OpenCV."""

from __future__ import annotations

import cv2
import numpy as np

from groundstation.vision.optimal_triangulation import optimal_correction
from groundstation.vision.triangulation import project, triangulate_linear


def _noisy_views(rig, synth, seed: int, n: int, sigma: float):
    rng = np.random.default_rng(seed)
    X = synth.cloud(rng, n)
    x1, x2 = rig.views(X)
    return X, x1 + rng.normal(0, sigma, x1.shape), x2 + rng.normal(0, sigma, x2.shape)


def _cost(x1, x2, c1, c2):
    return np.sum((c1 - x1) ** 2, axis=1) + np.sum((c2 - x2) ** 2, axis=1)


def _stationarity_residual(F, x1, x2, c1, c2):
    """Part of the correction (δ1, δ2) orthogonal to ∇(x2ᵀ F x1) at the corrected pair (px).

    At a constrained optimum the displacement is parallel to the constraint's gradient.
    """
    h1 = np.column_stack([c1, np.ones(len(c1))])
    h2 = np.column_stack([c2, np.ones(len(c2))])
    grad = np.column_stack([(h2 @ F)[:, :2], (h1 @ F.T)[:, :2]])
    grad /= np.linalg.norm(grad, axis=1, keepdims=True)
    delta = np.column_stack([x1 - c1, x2 - c2])
    return np.abs(delta - np.sum(delta * grad, axis=1, keepdims=True) * grad).max()


def test_optimal_correction_matches_opencv_on_prescaled_input(general_rig, synth):
    """Same corrected points as cv2.correctMatches to 1e-6 px on a well-conditioned input.

    The correction is invariant to scaling both images by the same factor; on coordinates
    divided by the focal length, OpenCV's root finder converges fully.
    """
    F = general_rig.F
    _, x1, x2 = _noisy_views(general_rig, synth, seed=21, n=25, sigma=1.0)
    c1, c2 = optimal_correction(F, x1, x2)
    s = 300.0
    S = np.diag([s, s, 1.0])
    o1, o2 = cv2.correctMatches(S.T @ F @ S, (x1 / s).reshape(1, -1, 2), (x2 / s).reshape(1, -1, 2))
    np.testing.assert_allclose(c1, o1.reshape(-1, 2) * s, atol=1e-6)
    np.testing.assert_allclose(c2, o2.reshape(-1, 2) * s, atol=1e-6)


def test_optimal_correction_at_least_as_good_as_opencv_raw(general_rig, synth):
    """On raw pixels OpenCV stops ~1e-4 px short of the optimum; ours is the exact optimum."""
    F = general_rig.F
    _, x1, x2 = _noisy_views(general_rig, synth, seed=22, n=25, sigma=1.0)
    c1, c2 = optimal_correction(F, x1, x2)
    o1, o2 = cv2.correctMatches(F, x1.reshape(1, -1, 2), x2.reshape(1, -1, 2))
    o1, o2 = o1.reshape(-1, 2), o2.reshape(-1, 2)
    np.testing.assert_allclose(c1, o1, atol=5e-3)
    np.testing.assert_allclose(c2, o2, atol=5e-3)
    assert np.all(_cost(x1, x2, c1, c2) <= _cost(x1, x2, o1, o2) + 1e-12)
    assert _stationarity_residual(F, x1, x2, c1, c2) < 1e-9
    # The corrected pairs satisfy eq. (1) exactly.
    h1 = np.column_stack([c1, np.ones(len(c1))])
    h2 = np.column_stack([c2, np.ones(len(c2))])
    assert np.abs(np.einsum("ij,jk,ik->i", h2, F, h1)).max() < 1e-12


def test_optimal_correction_rectified_rig_averages_rows(synth):
    """Rectified rig (the scenario): epipoles at infinity, ε(t) of degree 1; v → (v1 + v2)/2."""
    F = synth.make_calibration().fundamental()
    rng = np.random.default_rng(23)
    x1 = rng.uniform([20, 20], [300, 220], (12, 2))
    x2 = x1 + np.column_stack([rng.uniform(-40, -15, 12), rng.normal(0, 1.5, 12)])
    c1, c2 = optimal_correction(F, x1, x2)
    v_mid = 0.5 * (x1[:, 1] + x2[:, 1])
    np.testing.assert_allclose(c1[:, 0], x1[:, 0], atol=1e-9)
    np.testing.assert_allclose(c2[:, 0], x2[:, 0], atol=1e-9)
    np.testing.assert_allclose(c1[:, 1], v_mid, atol=1e-9)
    np.testing.assert_allclose(c2[:, 1], v_mid, atol=1e-9)
    o1, o2 = cv2.correctMatches(F, x1.reshape(1, -1, 2), x2.reshape(1, -1, 2))
    np.testing.assert_allclose(c1, o1.reshape(-1, 2), atol=1e-6)
    np.testing.assert_allclose(c2, o2.reshape(-1, 2), atol=1e-6)


def test_optimal_correction_keeps_exact_correspondences(general_rig, synth):
    X = synth.cloud(np.random.default_rng(24), 10)
    x1, x2 = general_rig.views(X)
    c1, c2 = optimal_correction(general_rig.F, x1, x2)
    np.testing.assert_allclose(c1, x1, atol=1e-8)
    np.testing.assert_allclose(c2, x2, atol=1e-8)


def test_triangulate_linear_noise_free_recovers_points(general_rig, synth):
    X = synth.cloud(np.random.default_rng(25), 15)
    x1, x2 = general_rig.views(X)
    P1 = synth.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = synth.K @ np.hstack([general_rig.R, general_rig.T.reshape(3, 1)])
    Xh = triangulate_linear(P1, P2, x1, x2)
    np.testing.assert_allclose(Xh, X, atol=1e-9)
    np.testing.assert_allclose(project(P1, Xh), x1, atol=1e-8)


def test_triangulate_linear_matches_opencv_on_noisy_points(general_rig, synth):
    _, x1, x2 = _noisy_views(general_rig, synth, seed=26, n=15, sigma=1.0)
    P1 = synth.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = synth.K @ np.hstack([general_rig.R, general_rig.T.reshape(3, 1)])
    Xh = triangulate_linear(P1, P2, x1, x2)
    X4 = cv2.triangulatePoints(P1, P2, x1.T.copy(), x2.T.copy())
    np.testing.assert_allclose(Xh, (X4[:3] / X4[3]).T, rtol=1e-9, atol=1e-12)


def test_correction_then_triangulation_minimises_reprojection_error(general_rig, synth):
    """Section III's purpose: corrected pairs give rays that meet, and the triangulated point
    has the least two-view reprojection error of any 3-D point (the ML estimate)."""
    X, x1, x2 = _noisy_views(general_rig, synth, seed=27, n=200, sigma=1.0)
    P1 = synth.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = synth.K @ np.hstack([general_rig.R, general_rig.T.reshape(3, 1)])
    c1, c2 = optimal_correction(general_rig.F, x1, x2)
    opt = triangulate_linear(P1, P2, c1, c2)
    np.testing.assert_allclose(project(P1, opt), c1, atol=1e-7)
    np.testing.assert_allclose(project(P2, opt), c2, atol=1e-7)
    raw = triangulate_linear(P1, P2, x1, x2)  # uncorrected: rays skew, algebraic LS point
    err_opt = _cost(x1, x2, project(P1, opt), project(P2, opt))
    err_raw = _cost(x1, x2, project(P1, raw), project(P2, raw))
    assert np.all(err_opt <= err_raw + 1e-9)
    assert np.mean(err_opt) < np.mean(err_raw)
    # And the reconstruction is close to the truth (1 px noise at 1–1.8 m, 0.12 m baseline).
    assert np.median(np.linalg.norm(opt - X, axis=1)) < 0.05


def test_triangulate_consistent_is_triangulate_linear(general_rig, synth):
    """On corrected pairs (rays that meet) the eigen-solve of AᵀA gives the SVD's point."""
    from groundstation.vision.triangulation import triangulate_consistent

    X, x1, x2 = _noisy_views(general_rig, synth, seed=28, n=40, sigma=1.0)
    P1 = synth.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = synth.K @ np.hstack([general_rig.R, general_rig.T.reshape(3, 1)])
    c1, c2 = optimal_correction(general_rig.F, x1, x2)
    np.testing.assert_allclose(triangulate_consistent(P1, P2, c1, c2),
                               triangulate_linear(P1, P2, c1, c2), rtol=1e-9, atol=1e-12)
    # A rectified rig (the project's): the right image's v row repeats the left one's.
    P2r = synth.K @ np.hstack([np.eye(3), np.array([[-0.12], [0.0], [0.0]])])
    x1r = project(P1, X)
    x2r = project(P2r, X)
    np.testing.assert_allclose(triangulate_consistent(P1, P2r, x1r, x2r), X, atol=1e-9)
