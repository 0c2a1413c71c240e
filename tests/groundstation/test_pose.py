"""Rigid fit and the aircraft pose from the reconstructed target vertices."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from groundstation.vision.optimal_triangulation import optimal_correction
from groundstation.vision.pose import aircraft_pose_from_points, fit_rigid
from groundstation.vision.triangulation import triangulate_linear
from protocol.frames import R_to_euler_zyx
from protocol.target import TargetGeometry


def test_fit_rigid_recovers_known_transform():
    rng = np.random.default_rng(31)
    a = rng.normal(size=(20, 3))
    R = cv2.Rodrigues(np.array([0.4, -1.1, 0.7]))[0]
    t = np.array([0.3, -2.0, 5.0])
    R_est, t_est, rms = fit_rigid(a, a @ R.T + t)
    np.testing.assert_allclose(R_est, R, atol=1e-12)
    np.testing.assert_allclose(t_est, t, atol=1e-12)
    assert rms < 1e-12


def test_fit_rigid_noise_and_proper_rotation():
    rng = np.random.default_rng(32)
    a = TargetGeometry().vertices_target()  # planar: a reflection would fit equally well
    R = cv2.Rodrigues(np.array([2.5, 0.3, -0.2]))[0]
    t = np.array([0.1, 0.2, 1.4])
    b = a @ R.T + t + rng.normal(0, 1e-3, a.shape)
    R_est, t_est, rms = fit_rigid(a, b)
    assert np.linalg.det(R_est) == pytest.approx(1.0)
    assert np.linalg.norm(cv2.Rodrigues(R_est @ R.T)[0]) < 0.02
    np.testing.assert_allclose(t_est, t, atol=3e-3)
    assert 2e-4 < rms < 3e-3  # ~ the 1 mm noise, less the 6 fitted degrees of freedom

    # Mirrored data: the best proper rotation, never a reflection.
    R_m, _, _ = fit_rigid(a, b * np.array([1.0, 1.0, -1.0]))
    assert np.linalg.det(R_m) == pytest.approx(1.0)


def test_fit_rigid_rejects_bad_shapes():
    with pytest.raises(ValueError):
        fit_rigid(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError):
        fit_rigid(np.zeros((4, 3)), np.zeros((5, 3)))


POSES = [
    (np.array([0.0, 1.40, 0.60]), (0.0, 0.0, 0.0)),
    (np.array([0.06, 1.25, 0.55]), (0.10, 0.05, -0.04)),
    (np.array([-0.08, 1.60, 0.68]), (-0.12, -0.06, 0.08)),
]


@pytest.mark.parametrize("position, euler", POSES)
def test_aircraft_pose_from_true_camera_points(scenario, synth, position, euler):
    target = TargetGeometry()
    R_wB = synth.attitude(*euler)
    pts_L = scenario.left_camera_points(target.vertices_world(), position, R_wB)
    pos, R_est, yaw = aircraft_pose_from_points(pts_L, target, synth.R_BL, synth.T_BL)
    np.testing.assert_allclose(pos, position, atol=1e-12)
    np.testing.assert_allclose(R_est, R_wB, atol=1e-12)
    assert yaw == pytest.approx(euler[0], abs=1e-12)


@pytest.mark.parametrize("position, euler", POSES)
def test_aircraft_pose_from_noise_free_projections(scenario, synth, position, euler):
    """Projections → optimal correction → triangulation → pose: the full geometric chain."""
    target = TargetGeometry()
    R_wB = synth.attitude(*euler)
    uv_l, uv_r = scenario.views(target.vertices_world(), position, R_wB)
    assert np.all((uv_l > 0) & (uv_l < [320, 240])) and np.all((uv_r > 0) & (uv_r < [320, 240]))
    calib = scenario.calib
    c1, c2 = optimal_correction(calib.fundamental(), uv_l, uv_r)
    pts_L = triangulate_linear(*calib.projection_matrices(), c1, c2)
    pos, R_est, yaw = aircraft_pose_from_points(pts_L, target, calib.R_BL, calib.T_BL)
    np.testing.assert_allclose(pos, position, atol=1e-9)
    np.testing.assert_allclose(R_est, R_wB, atol=1e-9)
    psi, theta, phi = R_to_euler_zyx(R_est)
    np.testing.assert_allclose([psi, theta, phi], euler, atol=1e-9)
    assert yaw == pytest.approx(euler[0], abs=1e-9)


def test_pose_without_mount_is_left_camera_pose(scenario, synth):
    target = TargetGeometry()
    position = np.array([0.05, 1.3, 0.62])
    R_wB = synth.attitude(0.1, 0.0, 0.02)
    pts_L = scenario.left_camera_points(target.vertices_world(), position, R_wB)
    C_L, R_wL, _ = aircraft_pose_from_points(pts_L, target, None, None)
    np.testing.assert_allclose(C_L, position + R_wB @ synth.T_BL, atol=1e-12)
    np.testing.assert_allclose(R_wL, R_wB @ synth.R_BL, atol=1e-12)


def test_pose_from_subset_of_vertices(scenario, synth):
    """With a mask, only the selected vertices are fitted (others may be garbage)."""
    target = TargetGeometry()
    position = np.array([0.02, 1.45, 0.58])
    R_wB = synth.attitude(-0.15, 0.02, 0.0)
    pts_L = scenario.left_camera_points(target.vertices_world(), position, R_wB)
    pts_L[[1, 6]] = [[9.0, 9.0, 9.0], [np.nan, np.nan, np.nan]]
    mask = np.ones(8, dtype=bool)
    mask[[1, 6]] = False
    pos, R_est, yaw = aircraft_pose_from_points(pts_L, target, synth.R_BL, synth.T_BL, mask)
    np.testing.assert_allclose(pos, position, atol=1e-12)
    assert yaw == pytest.approx(-0.15, abs=1e-12)
