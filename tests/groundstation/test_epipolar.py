"""Section II: 7-point, 8-point, Sampson distance, RANSAC, E, planar degeneracy — vs OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from groundstation.vision.epipolar import (
    algebraic_residual,
    design_matrix,
    eight_point,
    essential_from_fundamental,
    hartley_normalisation,
    is_degenerate_for_fundamental,
    planar_residual_px,
    ransac_fundamental,
    sampson_distance,
    seven_point,
)
from groundstation.vision.optimal_triangulation import optimal_correction
from protocol.target import TargetGeometry


def f32(x: np.ndarray) -> np.ndarray:
    """OpenCV's findFundamentalMat works on float32 points: give both sides the same input."""
    return np.asarray(x, dtype=np.float32).astype(float)


def cv_candidates(x1: np.ndarray, x2: np.ndarray) -> list[np.ndarray]:
    F, _ = cv2.findFundamentalMat(x1, x2, cv2.FM_7POINT)
    return [F[3 * i : 3 * i + 3] for i in range(F.shape[0] // 3)]


@pytest.mark.parametrize("noise_px", [0.0, 0.5])
def test_seven_point_same_candidate_set_as_opencv(general_rig, synth, noise_px):
    rng = np.random.default_rng(11)
    for _ in range(5):
        x1, x2 = general_rig.views(synth.cloud(rng, 7))
        x1 = f32(x1 + rng.normal(0, noise_px, x1.shape))
        x2 = f32(x2 + rng.normal(0, noise_px, x2.shape))
        mine = seven_point(x1, x2)
        theirs = cv_candidates(x1, x2)
        assert 1 <= len(mine) <= 3
        assert len(mine) == len(theirs)
        for Fc in theirs:
            assert min(synth.same_up_to_scale(Fc, Fm) for Fm in mine) < 1e-9
        for Fm in mine:
            assert abs(np.linalg.det(Fm)) < 1e-12  # rank 2 (eq. 7), unit norm
            assert np.linalg.norm(Fm) == pytest.approx(1.0)
            assert np.max(np.abs(algebraic_residual(Fm, x1, x2))) < 1e-9
        if noise_px == 0.0:
            assert min(synth.same_up_to_scale(general_rig.F, Fm) for Fm in mine) < 1e-5


@pytest.mark.parametrize("noise_px", [0.0, 0.5])
def test_eight_point_matches_opencv(general_rig, synth, noise_px):
    rng = np.random.default_rng(12)
    x1, x2 = general_rig.views(synth.cloud(rng, 20))
    x1 = f32(x1 + rng.normal(0, noise_px, x1.shape))
    x2 = f32(x2 + rng.normal(0, noise_px, x2.shape))
    F = eight_point(x1, x2)
    F_cv, _ = cv2.findFundamentalMat(x1, x2, cv2.FM_8POINT)
    assert synth.same_up_to_scale(F, F_cv) < 1e-9
    s = np.linalg.svd(F, compute_uv=False)
    assert s[2] < 1e-12 * s[0]  # rank 2 enforced
    if noise_px == 0.0:
        assert synth.same_up_to_scale(F, general_rig.F) < 1e-5


def test_sampson_distance_rectified_is_half_vertical_disparity(synth):
    F = synth.make_calibration().fundamental()
    rng = np.random.default_rng(13)
    x1 = rng.uniform([0, 0], [320, 240], (10, 2))
    x2 = x1 + np.column_stack([rng.uniform(-40, -10, 10), rng.normal(0, 2.0, 10)])
    d = sampson_distance(F, x1, x2)
    # Rows are epipolar lines: the total correction is |Δv|/√2 (half the gap in each image).
    np.testing.assert_allclose(d, np.abs(x2[:, 1] - x1[:, 1]) / np.sqrt(2.0), rtol=1e-12)


def test_sampson_distance_first_order_of_optimal_correction(general_rig, synth):
    rng = np.random.default_rng(14)
    x1, x2 = general_rig.views(synth.cloud(rng, 30))
    assert np.max(sampson_distance(general_rig.F, x1, x2)) < 1e-9  # exact correspondences
    x1n = x1 + rng.normal(0, 0.5, x1.shape)
    x2n = x2 + rng.normal(0, 0.5, x2.shape)
    c1, c2 = optimal_correction(general_rig.F, x1n, x2n)
    moved = np.sqrt(np.sum((c1 - x1n) ** 2, axis=1) + np.sum((c2 - x2n) ** 2, axis=1))
    np.testing.assert_allclose(sampson_distance(general_rig.F, x1n, x2n), moved, rtol=1e-3)


def _outlier_data(general_rig, synth, seed: int, n: int, n_out: int, shift_px=(6.0, 20.0)):
    rng = np.random.default_rng(seed)
    x1, x2 = general_rig.views(synth.cloud(rng, n))
    clean1, clean2 = x1.copy(), x2.copy()
    x1 = x1 + rng.normal(0, 0.3, x1.shape)
    x2 = x2 + rng.normal(0, 0.3, x2.shape)
    out = rng.choice(n, size=n_out, replace=False)
    # Push outliers across their epipolar line (a shift along it would be undetectable).
    l2 = np.column_stack([x1, np.ones(n)]) @ general_rig.F.T
    normal = l2[:, :2] / np.linalg.norm(l2[:, :2], axis=1, keepdims=True)
    shift = rng.uniform(*shift_px, n_out) * rng.choice([-1.0, 1.0], n_out)
    x2[out] += normal[out] * shift[:, None]
    is_out = np.zeros(n, dtype=bool)
    is_out[out] = True
    return x1, x2, clean1, clean2, is_out


def test_ransac_recovers_F_and_flags_outliers(general_rig, synth):
    x1, x2, c1, c2, is_out = _outlier_data(general_rig, synth, seed=15, n=40, n_out=6)
    F, mask = ransac_fundamental(x1, x2, 1.5, np.random.default_rng(0), 500)
    np.testing.assert_array_equal(mask, ~is_out)
    # The estimate explains the true geometry: noise-free correspondences lie on its lines.
    assert np.sqrt(np.mean(sampson_distance(F, c1, c2) ** 2)) < 0.3
    # Same seed, same answer.
    F2, mask2 = ransac_fundamental(x1, x2, 1.5, np.random.default_rng(0), 500)
    np.testing.assert_array_equal(F, F2)
    np.testing.assert_array_equal(mask, mask2)
    # Plain 8-point on the contaminated set is visibly worse.
    F_bad = eight_point(x1, x2)
    assert np.sqrt(np.mean(sampson_distance(F_bad, c1, c2) ** 2)) > 1.0


def test_ransac_enumerates_small_sets_deterministically(general_rig, synth):
    x1, x2, _, _, is_out = _outlier_data(
        general_rig, synth, seed=16, n=12, n_out=1, shift_px=(15.0, 25.0)
    )
    # C(12, 7) = 792 ≤ max_iterations: every subset is tried, the generator is not used.
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(2)
    Fa, ma = ransac_fundamental(x1, x2, 1.5, rng_a, 1000)
    Fb, mb = ransac_fundamental(x1, x2, 1.5, rng_b, 1000)
    np.testing.assert_array_equal(Fa, Fb)
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(ma, ~is_out)
    assert rng_a.random() == np.random.default_rng(1).random()


def test_ransac_rejects_too_few_points(general_rig, synth):
    x1, x2 = general_rig.views(synth.cloud(np.random.default_rng(17), 6))
    with pytest.raises(ValueError):
        ransac_fundamental(x1, x2, 1.0, np.random.default_rng(0), 100)


def test_essential_from_fundamental(general_rig, synth):
    E = essential_from_fundamental(general_rig.F, synth.K, synth.K)  # eq. (8)
    s = np.linalg.svd(E, compute_uv=False)
    assert s[0] == pytest.approx(s[1], rel=1e-9)
    assert s[2] < 1e-12 * s[0]
    assert synth.same_up_to_scale(E, synth.skew(general_rig.T) @ general_rig.R) < 1e-12


def test_planar_target_is_degenerate_nonplanar_cloud_is_not(scenario, synth, general_rig):
    target = TargetGeometry()
    X = target.vertices_world()
    position = synth.HOVER + np.array([0.05, -0.08, 0.03])
    R_wB = synth.attitude(0.1, 0.03, -0.02)
    uv_l, uv_r = scenario.views(X, position, R_wB)
    assert is_degenerate_for_fundamental(uv_l, uv_r)
    assert planar_residual_px(uv_l, uv_r) < 1e-9
    rng = np.random.default_rng(18)
    noisy_l = uv_l + rng.normal(0, 0.3, uv_l.shape)
    noisy_r = uv_r + rng.normal(0, 0.3, uv_r.shape)
    assert is_degenerate_for_fundamental(noisy_l, noisy_r, tol_px=1.0)

    # The 8x9 design matrix of coplanar points has a 3-D null space (rank 6): F is not unique.
    def apply(T, x):
        return x @ T[:2, :2].T + T[:2, 2]

    A = design_matrix(
        apply(hartley_normalisation(uv_l), uv_l), apply(hartley_normalisation(uv_r), uv_r)
    )
    s = np.linalg.svd(A, compute_uv=False)
    assert s[6] < 1e-9 * s[0]  # rank <= 6 (here even 5: the 8 vertices lie on 2 diagonals)

    # A non-planar cloud of 8 points seen by the same rig is fine.
    x1, x2 = general_rig.views(synth.cloud(rng, 8))
    assert not is_degenerate_for_fundamental(x1, x2)
    assert planar_residual_px(x1, x2) > 2.0
