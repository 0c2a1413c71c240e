"""The per-frame pipeline: matched vertices → StereoFix, its failure mode and its noise bound."""

from __future__ import annotations

import time
from dataclasses import replace

import cv2
import numpy as np
import pytest

from groundstation.vision.epipolar import sampson_distance
from groundstation.vision.stereo_pipeline import (
    DEFAULT_VERTEX_NOISE_PX,
    StereoFix,
    inlier_threshold_for_noise,
    locate_from_points,
    position_std_first_order,
    resolve_inlier_threshold,
)
from protocol.target import TargetGeometry

TARGET = TargetGeometry()
POSES = [
    (np.array([0.0, 1.40, 0.60]), (0.0, 0.0, 0.0)),
    (np.array([0.06, 1.25, 0.55]), (0.10, 0.05, -0.04)),
    (np.array([-0.08, 1.60, 0.68]), (-0.12, -0.06, 0.08)),
]


def test_hover_noise_free(scenario, synth):
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    assert isinstance(fix, StereoFix)
    np.testing.assert_allclose(fix.position_m, [0.0, 1.40, 0.60], atol=1e-9)
    assert fix.yaw_rad == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(fix.R_world_body, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(fix.points_m, TARGET.vertices_world(), atol=1e-9)
    assert fix.inliers == 8 and fix.inlier_mask.all()
    assert fix.reprojection_error_px < 1e-8
    assert fix.fundamental_residual_px < 1e-8
    assert fix.rigid_fit_rms_m < 1e-9


@pytest.mark.parametrize("position, euler", POSES)
def test_recovers_pose_noise_free(scenario, synth, position, euler):
    R_wB = synth.attitude(*euler)
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), position, R_wB)
    fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    np.testing.assert_allclose(fix.position_m, position, atol=1e-9)
    np.testing.assert_allclose(fix.R_world_body, R_wB, atol=1e-9)
    assert fix.yaw_rad == pytest.approx(euler[0], abs=1e-9)


def test_non_rectified_calibration(scenario, synth):
    """A real calibration has R ≠ I: finite epipoles, the full degree-6 polynomial (17)."""
    R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
    T = np.array([-0.12, 0.002, -0.001])
    calib = replace(scenario.calib, R=R, T=T)
    position = np.array([0.03, 1.35, 0.62])
    R_wB = synth.attitude(0.05, -0.02, 0.03)
    X_L = scenario.left_camera_points(TARGET.vertices_world(), position, R_wB)
    uv_l = synth.project(synth.K, np.eye(3), np.zeros(3), X_L)
    uv_r = synth.project(synth.K, R, T, X_L)
    fix = locate_from_points(uv_l, uv_r, calib, TARGET)
    np.testing.assert_allclose(fix.position_m, position, atol=1e-9)
    rng = np.random.default_rng(41)
    noisy_l = uv_l + rng.normal(0, 0.3, uv_l.shape)
    noisy_r = uv_r + rng.normal(0, 0.3, uv_r.shape)
    noisy = locate_from_points(noisy_l, noisy_r, calib, TARGET, attitude_prior=R_wB)
    assert noisy.inliers == 8
    assert np.linalg.norm(noisy.position_m - position) < 0.02


def test_distortion_is_undone(synth):
    D = np.array([-0.12, 0.03, 0.001, -0.0015, 0.0])
    calib = synth.make_calibration(D=D)
    scen = synth.Scenario(calib=calib)
    position = np.array([0.04, 1.30, 0.57])
    R_wB = synth.attitude(0.08, 0.03, -0.02)
    uv_l, uv_r = scen.views(TARGET.vertices_world(), position, R_wB, D=D)
    fix = locate_from_points(uv_l, uv_r, calib, TARGET)
    np.testing.assert_allclose(fix.position_m, position, atol=1e-7)
    # Ignoring the distortion gives a visibly wrong answer.
    naive = locate_from_points(uv_l, uv_r, synth.make_calibration(), TARGET)
    assert naive is None or np.linalg.norm(naive.position_m - position) > 1e-3


def test_one_outlier_is_rejected(scenario, synth):
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    uv_r = uv_r.copy()
    uv_r[5, 1] += 10.0  # off its epipolar line (the row)
    fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    assert fix.inliers == 7
    assert not fix.inlier_mask[5] and fix.inlier_mask.sum() == 7
    assert np.all(np.isnan(fix.points_m[5]))
    np.testing.assert_allclose(fix.position_m, synth.HOVER, atol=1e-9)


def test_fewer_than_six_inliers_is_not_found(scenario, synth):
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    bad = uv_r.copy()
    bad[[0, 3, 6], 1] += [8.0, -9.0, 12.0]
    assert locate_from_points(uv_l, bad, scenario.calib, TARGET) is None
    # Missing detections (NaN rows) count as non-inliers: 2 missing still gives a fix ...
    missing = uv_l.copy()
    missing[[1, 4]] = np.nan
    fix = locate_from_points(missing, uv_r, scenario.calib, TARGET)
    assert fix is not None and fix.inliers == 6
    np.testing.assert_allclose(fix.position_m, synth.HOVER, atol=1e-9)
    # ... 3 missing does not.
    missing[2] = np.nan
    assert locate_from_points(missing, uv_r, scenario.calib, TARGET) is None
    # Swapped images: every point is far from its epipolar line → not found, no exception.
    assert locate_from_points(uv_r + [0, 20], uv_l, scenario.calib, TARGET) is None


def test_without_mount_returns_left_camera(synth):
    calib = synth.make_calibration(mount=False)
    scen = synth.Scenario(calib=calib)
    uv_l, uv_r = scen.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    fix = locate_from_points(uv_l, uv_r, calib, TARGET)
    np.testing.assert_allclose(fix.position_m, synth.HOVER + synth.T_BL, atol=1e-9)
    np.testing.assert_allclose(fix.R_world_body, synth.R_BL, atol=1e-9)


def test_bad_shapes_raise(scenario):
    with pytest.raises(ValueError):
        locate_from_points(np.zeros((7, 2)), np.zeros((7, 2)), scenario.calib, TARGET)


def test_noisy_fix_quality_fields(scenario, synth):
    """The residuals measure the pixel noise: for the rectified rig, after the correction each
    image keeps half the row disparity, so E[reprojection²] = σ²/2 and E[Sampson²] = σ²."""
    rng = np.random.default_rng(42)
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    sigma = 0.5
    reproj2, fres2 = [], []
    for _ in range(100):
        fix = locate_from_points(
            uv_l + rng.normal(0, sigma, uv_l.shape),
            uv_r + rng.normal(0, sigma, uv_r.shape),
            scenario.calib,
            TARGET,
            inlier_threshold_px=5.0,
        )
        assert fix.inliers == 8
        reproj2.append(fix.reprojection_error_px**2)
        fres2.append(fix.fundamental_residual_px**2)
    assert np.mean(reproj2) == pytest.approx(sigma**2 / 2, rel=0.15)
    assert np.mean(fres2) == pytest.approx(sigma**2, rel=0.15)


def _monte_carlo_rms(scenario, uv_l, uv_r, position, sigma, prior, seed, draws=300,
                     prior_std_rad=0.0):
    rng = np.random.default_rng(seed)
    errs = []
    for _ in range(draws):
        fix = locate_from_points(
            uv_l + rng.normal(0, sigma, uv_l.shape),
            uv_r + rng.normal(0, sigma, uv_r.shape),
            scenario.calib,
            TARGET,
            inlier_threshold_px=8.0,
            attitude_prior=prior,
            attitude_prior_std_rad=prior_std_rad,
        )
        assert fix is not None and fix.inliers == 8
        errs.append(fix.position_m - position)
    return np.sqrt(np.mean(np.square(errs), axis=0))


@pytest.mark.parametrize("use_prior, sigma", [(True, 0.5), (False, 0.1)])
def test_first_order_std_matches_monte_carlo(scenario, synth, use_prior, sigma):
    """First-order bound vs 300 noisy draws, per axis within 20 %.

    Without an attitude prior the 6-DoF fit is so ill-conditioned laterally (tilt ↔ sideways
    slide) that the first-order model holds only for small σ; with the prior it holds at 0.5 px.
    """
    position = np.array([0.03, 1.38, 0.61])
    R_wB = synth.attitude(0.05, 0.0, 0.0)
    prior = R_wB if use_prior else None
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), position, R_wB)
    bound = position_std_first_order(
        uv_l, uv_r, scenario.calib, TARGET, sigma, inlier_threshold_px=8.0, attitude_prior=prior
    )
    assert bound.shape == (3,) and np.all(bound > 0)
    rms = _monte_carlo_rms(scenario, uv_l, uv_r, position, sigma, prior, seed=43)
    np.testing.assert_allclose(rms, bound, rtol=0.2)


def test_attitude_prior_conditions_the_lateral_position(scenario, synth):
    """The 6-DoF fit turns depth noise into lateral error ~ 1.4 m × tilt error; fixing the
    rotation from a prior leaves only the triangulation error (depth is then the weak axis)."""
    position = np.array([0.0, 1.40, 0.60])
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), position, np.eye(3))
    free = position_std_first_order(uv_l, uv_r, scenario.calib, TARGET, 0.5)
    known = position_std_first_order(
        uv_l, uv_r, scenario.calib, TARGET, 0.5, attitude_prior=np.eye(3)
    )
    assert free[0] > 20 * known[0] and free[2] > 20 * known[2]
    assert known[1] > 3 * max(known[0], known[2])
    # Depth: σ_Z ≈ Z²/(f b) · σ_disparity with σ_disparity = σ√2 / √8 vertices.
    z = 1.40 - 0.05
    assert known[1] == pytest.approx(z**2 / (300 * 0.12) * 0.5 * np.sqrt(2) / np.sqrt(8), rel=0.1)
    # Noise-free input: the prior gives the same answer as the 6-DoF fit.
    a = locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    b = locate_from_points(uv_l, uv_r, scenario.calib, TARGET, attitude_prior=np.eye(3))
    np.testing.assert_allclose(a.position_m, b.position_m, atol=1e-9)
    np.testing.assert_allclose(b.points_m, TARGET.vertices_world(), atol=1e-9)


def test_a_wrong_attitude_prior_is_outweighed_by_the_vertices(scenario, synth):
    """MCU1's attitude, the prior in a session, is off by degrees while the aircraft
    accelerates (accelerometer tilt, and ×1.6 of it in the magnetometer's yaw). Taken as exact,
    1.5° of yaw and roll error are ~30 mm of x and z error at 1.3 m — in closed loop the
    aircraft was lost. As a prior of σ = 2° the rotation is fitted too, weighted by the
    declared vertex noise: with little pixel noise the vertices win; at 0.5 px the prior still
    conditions the lateral position."""
    position = np.array([0.12, 1.27, 0.57])
    R_wB = synth.attitude(0.06, -0.03, 0.025)  # yawed and tilted
    wrong = synth.attitude(0.06 + np.radians(1.5), -0.03 - np.radians(1.0),
                           0.025 - np.radians(1.5))
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), position, R_wB)
    rng = np.random.default_rng(45)
    hard, soft = [], []
    for _ in range(20):
        nl = uv_l + rng.normal(0, 0.05, uv_l.shape)
        nr = uv_r + rng.normal(0, 0.05, uv_r.shape)
        hard.append(locate_from_points(nl, nr, scenario.calib, TARGET, vertex_noise_px=0.1,
                                       attitude_prior=wrong).position_m - position)
        soft.append(locate_from_points(nl, nr, scenario.calib, TARGET, vertex_noise_px=0.1,
                                       attitude_prior=wrong,
                                       attitude_prior_std_rad=np.radians(2.0)).position_m
                    - position)
    hard_rms = np.sqrt(np.mean(np.square(hard), axis=0))
    soft_rms = np.sqrt(np.mean(np.square(soft), axis=0))
    assert hard_rms[0] > 0.025 and hard_rms[2] > 0.025
    assert soft_rms[0] < 0.006 and soft_rms[2] < 0.006

    # A right prior at 0.5 px: far better than the 6-DoF fit, close to the exact prior.
    free = position_std_first_order(uv_l, uv_r, scenario.calib, TARGET, 0.5)
    rms = _monte_carlo_rms(scenario, uv_l, uv_r, position, 0.5, R_wB, seed=46, draws=100,
                           prior_std_rad=np.radians(2.0))
    assert rms[0] < free[0] / 4 and rms[2] < free[2] / 4
    # Noise-free and right: exactly the truth.
    fix = locate_from_points(uv_l, uv_r, scenario.calib, TARGET, attitude_prior=R_wB,
                             attitude_prior_std_rad=np.radians(2.0))
    np.testing.assert_allclose(fix.position_m, position, atol=1e-9)
    np.testing.assert_allclose(fix.points_m, TARGET.vertices_world(), atol=1e-9)


def test_locate_is_fast(scenario, synth):
    """Well under a millisecond per call for 8 points (guarded loosely against slow hosts)."""
    rng = np.random.default_rng(44)
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    uv_l = uv_l + rng.normal(0, 0.3, uv_l.shape)
    uv_r = uv_r + rng.normal(0, 0.3, uv_r.shape)
    locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        locate_from_points(uv_l, uv_r, scenario.calib, TARGET)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 3e-3


# ------------------------------------------------------------------------------------------
# The inlier rule: a chi-square threshold for the vertex noise, robust to gross mismatches
# ------------------------------------------------------------------------------------------


def test_inlier_threshold_is_the_chi_square_quantile():
    """τ = σ·sqrt(χ²₁(0.999)) = 3.2905 σ; the default σ = 0.6 px is the former fixed 2 px."""
    assert inlier_threshold_for_noise(1.0) == pytest.approx(np.sqrt(10.827566), rel=1e-5)
    assert inlier_threshold_for_noise(2.0) == pytest.approx(2 * inlier_threshold_for_noise(1.0))
    assert inlier_threshold_for_noise(1.0, 0.99) == pytest.approx(2.5758, rel=1e-4)
    assert DEFAULT_VERTEX_NOISE_PX * 3.2905 == pytest.approx(1.974, abs=1e-3)
    assert resolve_inlier_threshold(None) == pytest.approx(1.974, abs=1e-3)
    assert resolve_inlier_threshold(5.0) == 5.0  # an explicit threshold is used as given
    assert resolve_inlier_threshold(None, 2.0) == pytest.approx(6.581, abs=1e-3)
    for bad in (lambda: resolve_inlier_threshold(2.0, 1.0), lambda: resolve_inlier_threshold(0.0),
                lambda: inlier_threshold_for_noise(0.0), lambda: inlier_threshold_for_noise(-1),
                lambda: inlier_threshold_for_noise(1.0, 1.0)):
        with pytest.raises(ValueError):
            bad()


def _noisy_pairs(scenario, synth, sigma, n, seed):
    rng = np.random.default_rng(seed)
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    for _ in range(n):
        yield uv_l + rng.normal(0, sigma, uv_l.shape), uv_r + rng.normal(0, sigma, uv_r.shape)


def test_sampson_distance_over_sigma_is_half_normal(scenario, synth):
    """What the rule assumes: for correct pairs with N(0, σ²) coordinates, d/σ ~ |N(0, 1)|."""
    sigma = 2.0
    d = np.concatenate([sampson_distance(scenario.calib.fundamental(), a, b)
                        for a, b in _noisy_pairs(scenario, synth, sigma, 500, 51)]) / sigma
    assert np.mean(d * d) == pytest.approx(1.0, rel=0.05)  # χ²₁ has mean 1
    assert np.mean(d > 3.2905) == pytest.approx(0.001, abs=0.0012)  # the 0.999 quantile


def test_configured_noise_keeps_correct_pairs_and_frames(scenario, synth):
    """At σ = 2 px the fixed 2 px threshold (τ = 1σ) rejects a third of the correct pairs and
    loses most frames; τ = 3.29σ rejects 0.1 % and locates (essentially) every frame."""
    frames = list(_noisy_pairs(scenario, synth, 2.0, 1000, 52))
    fixed = [locate_from_points(a, b, scenario.calib, TARGET, inlier_threshold_px=2.0)
             for a, b in frames]
    rule = [locate_from_points(a, b, scenario.calib, TARGET, vertex_noise_px=2.0)
            for a, b in frames]
    assert sum(f is not None for f in fixed) < 0.6 * len(frames)
    assert sum(f is not None for f in rule) >= 0.995 * len(frames)
    rejected = sum(8 - f.inliers for f in rule if f is not None)
    assert rejected / (8 * len(frames)) < 0.004  # expected 0.001


@pytest.mark.parametrize("sigma", [0.0, 2.0])
def test_wrong_correspondences_are_rejected_at_the_configured_noise(scenario, synth, sigma):
    """Gross mismatches — a vertex matched to another vertex of the target — lie far beyond
    τ = 6.6 px (σ = 2 px): they are rejected and the fix comes from the rest."""
    f_calib = scenario.calib.fundamental()
    for k, (a, b) in enumerate(_noisy_pairs(scenario, synth, sigma, 50, 53 + int(sigma))):
        wrong = b.copy()
        wrong[[1, 2]] = b[[2, 1]]  # outer TR ↔ BR in the right image: 67 px apart in rows
        fix = locate_from_points(a, wrong, scenario.calib, TARGET, vertex_noise_px=2.0)
        assert fix is not None and not fix.inlier_mask[[1, 2]].any(), k
        assert sampson_distance(f_calib, a[[1, 2]], wrong[[1, 2]]).min() > 40
        wrong = b.copy()
        wrong[5] = b[6]  # inner TR matched to inner BR: 33 px apart in rows
        fix = locate_from_points(a, wrong, scenario.calib, TARGET, vertex_noise_px=2.0)
        assert fix is not None and not fix.inlier_mask[5] and fix.inliers >= 6, k
    # Three wrong correspondences leave five: not found, at any configured noise.
    bad = b.copy()
    bad[[0, 3, 6], 1] += [25.0, -30.0, 28.0]
    assert locate_from_points(a, bad, scenario.calib, TARGET, vertex_noise_px=2.0) is None


def test_one_outlier_is_rejected_with_the_default_rule(scenario, synth):
    """The default (σ = 0.6 px, τ = 1.97 px) rejects an 8 px row error (d = 5.7 px), which a
    σ = 2 px configuration (τ = 6.58 px) keeps: at that noise it is a plausible measurement."""
    uv_l, uv_r = scenario.views(TARGET.vertices_world(), synth.HOVER, np.eye(3))
    uv_r = uv_r.copy()
    uv_r[5, 1] += 8.0  # d = 5.66 px
    assert not locate_from_points(uv_l, uv_r, scenario.calib, TARGET).inlier_mask[5]
    assert locate_from_points(uv_l, uv_r, scenario.calib, TARGET,
                              vertex_noise_px=2.0).inlier_mask[5]


def test_correction_frame_sampson_equals_epipolar_sampson(general_rig, synth):
    """The pipeline takes its Sampson distances from the correction's set-up."""
    from groundstation.vision.optimal_triangulation import CorrectionFrame, optimal_correction

    rng = np.random.default_rng(54)
    X = synth.cloud(rng, 30)
    x1, x2 = general_rig.views(X)
    x1 = x1 + rng.normal(0, 1.5, x1.shape)
    x2 = x2 + rng.normal(0, 1.5, x2.shape)
    frame = CorrectionFrame(general_rig.F, x1, x2)
    np.testing.assert_allclose(frame.sampson_px, sampson_distance(general_rig.F, x1, x2),
                               rtol=1e-9)
    c1, c2 = optimal_correction(general_rig.F, x1, x2)
    s1, s2 = frame.correct([3, 7, 11])
    np.testing.assert_allclose(s1, c1[[3, 7, 11]], atol=1e-9)
    np.testing.assert_allclose(s2, c2[[3, 7, 11]], atol=1e-9)
