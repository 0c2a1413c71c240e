"""Seed 003 §3.1: A = R + (1/d) p nᵀ from ≥ 4 points and its two physical decompositions.

Checked against the truth of projected scenes (exact, 1e-9) and against OpenCV's
findHomography / decomposeHomographyMat (Malis–Vargas 2007, a different construction).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from groundstation.vision.planar_homography import (
    PlanarDegeneracyError,
    decompose_planar_essential,
    estimate_planar_essential,
    planar_epipolar_matrix,
)
from tests.groundstation.planar_scenes import F_PX, random_plane_scene, rot


def _matches(sol, R, t, n, tol):
    return (np.abs(sol.R - R).max() < tol and np.abs(sol.p_over_d - t).max() < tol
            and np.abs(sol.n - n).max() < tol)


def test_exact_recovery_for_random_poses_with_both_solutions():
    rng = np.random.default_rng(3)
    n_two = 0
    for _ in range(60):
        x0, x1, R, p, n, d = random_plane_scene(rng, m=int(rng.integers(4, 40)))
        A = estimate_planar_essential(x0, x1)
        assert np.abs(A - (R + np.outer(p, n) / d)).max() < 1e-9
        sols = decompose_planar_essential(A, x1)
        assert 1 <= len(sols) <= 2
        assert sum(_matches(s, R, p / d, n, 1e-9) for s in sols) == 1
        for s in sols:  # every returned solution is an exact, physical decomposition of A
            assert np.abs(s.R.T @ s.R - np.eye(3)).max() < 1e-12
            assert np.linalg.det(s.R) == pytest.approx(1.0, abs=1e-12)
            assert np.linalg.norm(s.n) == pytest.approx(1.0, abs=1e-12)
            assert np.abs(s.R + np.outer(s.p_over_d, s.n) - A).max() < 1e-9
            assert np.all(np.column_stack([x1, np.ones(len(x1))]) @ s.n > 0)
        n_two += len(sols) == 2
    assert n_two >= 20  # the generic case has two physical solutions, as the seed says


def test_the_two_solutions_are_the_ones_opencv_finds():
    rng = np.random.default_rng(5)
    I3 = np.eye(3)
    for _ in range(30):
        x0, x1, R, p, n, d = random_plane_scene(rng, m=25)
        A = estimate_planar_essential(x0, x1)
        ours = decompose_planar_essential(A, x1)
        # OpenCV: x_dst ~ H x_src, (R, t, n) from src camera to dst: src = frame 1, dst = frame 0
        _, Rs, ts, ns = cv2.decomposeHomographyMat(A, I3)
        cv = [(Rs[i], ts[i].ravel(), ns[i].ravel()) for i in range(len(Rs))]
        assert len(cv) == 4
        for s in ours:
            assert any(_matches(s, Rc, tc, nc, 1e-9) for Rc, tc, nc in cv)
        keep = cv2.filterHomographyDecompByVisibleRefpoints(
            Rs, ns, x1.reshape(-1, 1, 2).astype(np.float32),
            x0.reshape(-1, 1, 2).astype(np.float32))
        kept = [cv[int(i)] for i in np.asarray(keep).ravel()] if keep is not None else []
        assert len(kept) == len(ours)
        for Rc, tc, nc in kept:
            assert any(_matches(s, Rc, tc, nc, 1e-9) for s in ours)


@pytest.mark.parametrize("noise_px", [0.0, 1.0])
def test_estimate_agrees_with_opencv_find_homography(noise_px):
    rng = np.random.default_rng(7)
    for _ in range(10):
        x0, x1, R, p, n, d = random_plane_scene(rng, m=50)
        x0 = x0 + rng.normal(0, noise_px / F_PX, x0.shape)
        x1 = x1 + rng.normal(0, noise_px / F_PX, x1.shape)
        A = estimate_planar_essential(x0, x1)
        H, _ = cv2.findHomography(x1, x0, 0)  # least squares over all points
        H = H / np.linalg.svd(H, compute_uv=False)[1]
        H *= np.sign(np.sum(np.column_stack([x0, np.ones(50)]) *
                            (np.column_stack([x1, np.ones(50)]) @ H.T)))
        # Without noise A is exact (1e-9 against the truth) and OpenCV's H agrees to 1e-7 (its
        # own accuracy here: ~3e-8 from the truth). With 1 px both least-squares fits agree to a
        # fraction of the translation signal (the costs differ: algebraic (3.5) vs OpenCV's).
        if noise_px == 0:
            assert np.abs(A - (R + np.outer(p, n) / d)).max() < 1e-9
        assert np.abs(A - H).max() < (1e-7 if noise_px == 0 else 0.02)


def test_pure_rotation_has_no_normal_but_exact_rotation():
    rng = np.random.default_rng(11)
    R = rot([0.1, -0.2, 0.3])
    xy = rng.uniform(-0.5, 0.5, (12, 2))
    Q = np.column_stack([xy, np.ones(12)]) * 5.0
    q1 = Q @ R
    x1 = q1[:, :2] / q1[:, 2:3]
    x0 = xy
    A = estimate_planar_essential(x0, x1)
    sols = decompose_planar_essential(A, x1)
    assert len(sols) == 1
    assert np.abs(sols[0].R - R).max() < 1e-9
    assert np.all(sols[0].p_over_d == 0) and np.all(np.isnan(sols[0].n))


def test_translation_along_the_normal_gives_one_solution():
    R = np.eye(3)
    p = np.array([0.0, 0.0, -1.5])  # frame 1 is 1.5 closer to the plane z = 6 of frame 0
    xy = np.random.default_rng(2).uniform(-0.5, 0.5, (10, 2))
    Q = np.column_stack([xy, np.ones(10)]) * 6.0
    q1 = Q - p
    x1 = q1[:, :2] / q1[:, 2:3]
    A = estimate_planar_essential(xy, x1)
    sols = decompose_planar_essential(A, x1)
    assert len(sols) == 1
    assert _matches(sols[0], R, p / 7.5, np.array([0.0, 0.0, 1.0]), 1e-9)


def test_the_constraint_rows_vanish_on_the_true_A():
    rng = np.random.default_rng(1)
    x0, x1, R, p, n, d = random_plane_scene(rng, m=8)
    F = planar_epipolar_matrix(x0, x1)
    assert F.shape == (16, 9)
    assert np.abs(F @ (R + np.outer(p, n) / d).ravel()).max() < 1e-12


def test_bad_input_gives_a_clear_error():
    rng = np.random.default_rng(0)
    x0, x1, *_ = random_plane_scene(rng, m=10)
    with pytest.raises(PlanarDegeneracyError, match="at least 4"):
        estimate_planar_essential(x0[:3], x1[:3])
    t = np.linspace(-0.4, 0.4, 10)
    line = np.column_stack([t, 0.5 * t + 0.1])
    with pytest.raises(PlanarDegeneracyError, match="general configuration"):
        estimate_planar_essential(line, line * 1.1)
    # four points, three of them collinear: rank F < 8 as well (Prop. 3.3)
    four = np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2], [0.3, -0.1]])
    with pytest.raises(PlanarDegeneracyError, match="general configuration"):
        estimate_planar_essential(four, four + 0.01)
    with pytest.raises(ValueError, match="same number"):
        estimate_planar_essential(x0, x1[:-1])
    bad = x0.copy()
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        estimate_planar_essential(bad, x1)
    with pytest.raises(ValueError, match="shape"):
        estimate_planar_essential(x0.ravel(), x1)
    with pytest.raises(ValueError, match="3×3"):
        decompose_planar_essential(np.eye(2))
    with pytest.raises(ValueError, match="det"):
        decompose_planar_essential(-np.eye(3))
