"""The seed-001 rendering hook: four ground landmarks through the downward camera, clean or
with Gaussian pixel noise, and back to the normalised points the image moments use."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_sim.control.image_moments import moment_features, point_moments
from firmware_sim.vehicle.landmarks import (
    DEFAULT_LANDMARKS_W,
    PAPER_FOCAL_PX,
    DownwardCameraSpec,
    landmarks_array,
    noisy_landmark_points,
    normalised_points,
    project_landmarks,
)
from protocol.config import ConfigError, build

CAM = DownwardCameraSpec().camera()


def test_focal_length_reproduces_the_papers_noise_scale():
    """§6: 2 px of image noise ≈ 7.5 mm in the horizontal plane 0.5 m above the target."""
    assert PAPER_FOCAL_PX == pytest.approx(133.33, abs=0.01)
    assert 2.0 * 0.5 / CAM.fx == pytest.approx(7.5e-3, rel=1e-12)


def test_projection_at_point_A_by_hand():
    """Level at A = (0, 0, 0.5), yaw 0: camera x = world x, camera y = −world y, depth 0.5 m,
    so landmark (X, Y, 0) lands at (c_x + f X/0.5, c_y − f Y/0.5)."""
    view = project_landmarks(CAM, DEFAULT_LANDMARKS_W, np.eye(3), np.array([0, 0, 0.5]))
    P = np.asarray(DEFAULT_LANDMARKS_W)
    expected = np.column_stack([159.5 + CAM.fx * P[:, 0] / 0.5, 119.5 - CAM.fy * P[:, 1] / 0.5])
    np.testing.assert_allclose(view.uv, expected, atol=1e-9)
    assert view.all_visible


@pytest.mark.parametrize("pose", [(0.0, (0, 0, 0.5)), (0.2 * math.pi, (0.5, 0.5, 5.5)),
                                  (0.0, (0.0, 0.5, 5.5))])
def test_points_A_B_C_see_every_landmark_and_features_read_back(pose):
    """From the poses of Table 2 all four landmarks are in the 320×240 image, and the pixels
    normalised back give a_n = Z* at the level desired view."""
    yaw, p = pose
    R = Rotation.from_euler("z", yaw).as_matrix()
    view = project_landmarks(CAM, DEFAULT_LANDMARKS_W, R, np.array(p, dtype=float))
    assert view.all_visible
    xy = normalised_points(CAM, view.uv)
    Xc = CAM.points_in_camera(np.asarray(DEFAULT_LANDMARKS_W), R, np.array(p, dtype=float))
    np.testing.assert_allclose(xy, Xc[:, :2] / Xc[:, 2:3], atol=1e-12)
    a_star = point_moments(xy).a
    assert moment_features(xy, a_star, p[2]).a_n == pytest.approx(p[2], rel=1e-12)


def test_landmarks_out_of_view_or_behind_are_not_visible():
    off = project_landmarks(CAM, DEFAULT_LANDMARKS_W, np.eye(3), np.array([2.0, 0.0, 0.5]))
    assert not off.visible.any()
    upside_down = Rotation.from_rotvec([math.pi, 0, 0]).as_matrix()
    behind = project_landmarks(CAM, DEFAULT_LANDMARKS_W, upside_down, np.array([0, 0, 0.5]))
    assert not behind.visible.any() and np.isnan(behind.uv).all()


def test_noisy_points_are_seeded_and_have_the_asked_sigma():
    R, p = np.eye(3), np.array([0.0, 0.0, 0.5])
    clean = project_landmarks(CAM, DEFAULT_LANDMARKS_W, R, p).uv
    a = noisy_landmark_points(CAM, DEFAULT_LANDMARKS_W, R, p, 2.0, np.random.default_rng(6))
    b = noisy_landmark_points(CAM, DEFAULT_LANDMARKS_W, R, p, 2.0, np.random.default_rng(6))
    np.testing.assert_array_equal(a.uv, b.uv)
    rng = np.random.default_rng(7)
    draws = np.stack([noisy_landmark_points(CAM, DEFAULT_LANDMARKS_W, R, p, 2.0, rng).uv - clean
                      for _ in range(2000)])
    assert draws.std() == pytest.approx(2.0, rel=0.03)
    assert abs(draws.mean()) < 0.05
    zero = noisy_landmark_points(CAM, DEFAULT_LANDMARKS_W, R, p, 0.0, rng)
    np.testing.assert_array_equal(zero.uv, clean)
    with pytest.raises(ValueError, match="sigma_px"):
        noisy_landmark_points(CAM, DEFAULT_LANDMARKS_W, R, p, -1.0, rng)


def test_noise_that_pushes_a_point_out_of_the_image_hides_it():
    # A landmark 1 px inside the left edge: a large noise draw moves it out.
    u_edge = 0.5
    x = (u_edge - CAM.cx) / CAM.fx * 0.5
    P = np.array([[x, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, -0.1, 0.0]])
    rng = np.random.default_rng(3)
    hidden = [not noisy_landmark_points(CAM, P, np.eye(3), np.array([0, 0, 0.5]), 5.0,
                                        rng).visible[0] for _ in range(200)]
    assert 0.2 < np.mean(hidden) < 0.8


def test_spec_and_landmarks_validate():
    spec = build(DownwardCameraSpec, {"fx": 200.0, "fy": 200.0, "width": 640, "height": 480},
                 "camera")
    assert spec.camera().cx == 319.5
    with pytest.raises(ConfigError, match="camera.fx"):
        build(DownwardCameraSpec, {"fx": 0.0}, "camera")
    with pytest.raises(ConfigError, match="camera.focal"):
        build(DownwardCameraSpec, {"focal": 133.0}, "camera")
    with pytest.raises(ValueError, match="ground plane"):
        landmarks_array([[0, 0, 0.1], [1, 0, 0], [0, 1, 0]])


def test_normalised_points_undo_a_lens_model_if_one_is_set():
    from firmware_sim.vehicle.camera import PinholeCamera

    base = DownwardCameraSpec().camera()
    cam = PinholeCamera(width=base.width, height=base.height, fx=base.fx, fy=base.fy,
                        cx=base.cx, cy=base.cy, dist=np.array([-0.2, 0.05, 0.001, -0.001, 0.0]),
                        R_BC=base.R_BC, t_BC=base.t_BC)
    R, p = Rotation.from_euler("z", 0.3).as_matrix(), np.array([0.05, -0.02, 0.6])
    view = project_landmarks(cam, DEFAULT_LANDMARKS_W, R, p)
    Xc = cam.points_in_camera(np.asarray(DEFAULT_LANDMARKS_W), R, p)
    np.testing.assert_allclose(normalised_points(cam, view.uv), Xc[:, :2] / Xc[:, 2:3],
                               atol=1e-9)
