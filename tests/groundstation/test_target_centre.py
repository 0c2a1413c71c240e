"""The paper's stereo measurement: the target's gravity centre relative to the aircraft.

Checked against what the code under test did not produce: the true centre of the synthetic
board (conftest's plain-numpy projection), a Monte Carlo of Gaussian vertex noise, and the
closed-form first-order σ derived by hand in docs/vision_bound.md (rectified rig: disparity
noise √2 σ → depth Z²/(f b)·√2 σ per vertex; lateral (Z/f)·σ/√2 plus the depth error times
each vertex's offset X_i/Z; the mean over the 8 vertices).
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.vision.pose import CENTRE_PAIRS, target_centre_from_points, target_in_body
from groundstation.vision.stereo_pipeline import locate_from_points, position_std_first_order
from protocol.target import TargetGeometry

TARGET = TargetGeometry()


def true_centre_body(position: np.ndarray, R_wB: np.ndarray) -> np.ndarray:
    return R_wB.T @ (np.asarray(TARGET.centre_m) - position)


def closed_form_std(depth: float, f: float, b: float, sigma: float) -> np.ndarray:
    """Body-frame σ (x lateral, y depth, z vertical) of the centre of the default target at
    the hover, level (docs/vision_bound.md)."""
    V = TARGET.vertices_target()  # X_T right, Y_T up as seen from the front
    s_z = np.sqrt(2.0) * depth**2 / (f * b) * sigma  # one vertex's depth
    lat = (depth / f) ** 2 * sigma**2 / 2.0  # one vertex's image-plane term
    n = len(V)
    var_x = (n * lat + np.sum((V[:, 0] / depth) ** 2) * s_z**2) / n**2
    var_z = (n * lat + np.sum((V[:, 1] / depth) ** 2) * s_z**2) / n**2
    return np.sqrt([var_x, s_z**2 / n, var_z])


def test_noise_free_centre_is_exact(scenario, synth):
    for position, euler in ((synth.HOVER, (0.0, 0.0, 0.0)),
                            (np.array([0.07, 1.3, 0.55]), (0.1, 0.04, -0.05))):
        R_wB = synth.attitude(*euler)
        uv_l, uv_r = scenario.views(TARGET.vertices_world(), position, R_wB)
        fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
        assert fix.centre_pairs == 4
        np.testing.assert_allclose(fix.target_body_m, true_centre_body(position, R_wB),
                                   atol=1e-9)


def test_centre_from_any_complete_pair_and_from_the_fit_without_one(scenario, synth):
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    P = fix.points_m  # scenario frame: the centre of any opposite pair is the board centre
    for i, j in CENTRE_PAIRS:
        mask = np.zeros(8, dtype=bool)
        mask[[i, j]] = True
        c, pairs = target_centre_from_points(P, mask)
        assert pairs == 1
        np.testing.assert_allclose(c, TARGET.centre_m, atol=1e-12)
    assert target_centre_from_points(P, np.array([1, 1, 0, 0, 1, 1, 0, 0], bool)) is None
    # A frame whose inliers hold no complete pair: the centre comes from the 6-DoF fit.
    uv_r_bad = uv_r.copy()
    uv_r_bad[[2, 3, 6, 7], 1] += 30.0  # four vertices pushed off their epipolar lines
    fix = locate_from_points(uv_l, uv_r_bad, scenario.calib, TARGET, min_inliers=4)
    assert fix is not None and fix.centre_pairs == 0 and fix.inliers == 4
    np.testing.assert_allclose(fix.target_body_m, true_centre_body(synth.HOVER, np.eye(3)),
                               atol=1e-9)


def test_target_in_body_applies_the_mount():
    R_BL = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
    T_BL = np.array([0.06, -0.05, 0.0])
    c_L = np.array([0.01, -0.02, 1.35])  # right, up, ahead of the left camera
    np.testing.assert_allclose(target_in_body(c_L, R_BL, T_BL), [0.05, -1.40, 0.02])
    np.testing.assert_allclose(target_in_body(c_L, None, None), c_L)


@pytest.mark.parametrize("sigma", [0.5])
def test_centre_noise_is_the_first_order_bound(scenario, synth, sigma):
    """400 draws of i.i.d. N(0, σ²) on every vertex coordinate: per-axis RMS within 15 % of
    the numeric first-order σ and of the hand-derived closed form (which agree to 5 %)."""
    rng = np.random.default_rng(11)
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    truth = true_centre_body(synth.HOVER, np.eye(3))
    errs = []
    for _ in range(400):
        fix = locate_from_points(uv_l + rng.normal(0, sigma, uv_l.shape),
                                 uv_r + rng.normal(0, sigma, uv_r.shape), scenario.calib,
                                 TARGET, inlier_threshold_px=8.0)
        errs.append(fix.target_body_m - truth)
    rms = np.sqrt(np.mean(np.square(errs), axis=0))
    numeric = position_std_first_order(uv_l, uv_r, scenario.calib, TARGET, sigma,
                                       inlier_threshold_px=8.0, quantity="target_body")
    closed = closed_form_std(1.40 - 0.05, 300.0, 0.12, sigma)
    np.testing.assert_allclose(numeric, closed, rtol=0.05)
    np.testing.assert_allclose(rms, numeric, rtol=0.15)
    # The centre is two orders better laterally than the 6-DoF fit's position.
    six = position_std_first_order(uv_l, uv_r, scenario.calib, TARGET, 0.1,
                                   inlier_threshold_px=8.0) * (sigma / 0.1)
    assert six[0] > 20 * numeric[0] and six[2] > 20 * numeric[2]
