"""Seed 002's altimeter and downward camera, checked against OpenCV and the seed's formulas."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from firmware_sim.estimation.quadrotor_ekf import c_pixels, c_pixels_small_angle
from firmware_sim.vehicle.quadrotor_sensors import (
    AltimeterParams,
    DownCamera,
    DownCameraParams,
    TargetPatch,
    UltrasonicAltimeter,
    project_to_down_camera,
)
from protocol.frames import euler_zyx_to_R, ned_to_v1

NOISELESS = DownCameraParams(pixel_noise_px=0.0, size_noise_px=0.0, heading_noise_rad=0.0)
F = NOISELESS.f_px


def test_focal_length_from_the_field_of_view() -> None:
    assert F == pytest.approx(320.0 / math.tan(math.radians(30.0)))


def test_projection_matches_opencv() -> None:
    """cv2.projectPoints with R = R_b^c R_v^b and the camera at the vehicle's position."""
    rng = np.random.default_rng(1)
    M_bc = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # seed's R_g^c R_b^g
    K = np.array([[F, 0.0, 0.0], [0.0, F, 0.0], [0.0, 0.0, 1.0]])
    for _ in range(20):
        cam = (rng.normal(), rng.normal(), -rng.uniform(3.0, 10.0))
        eul = tuple(rng.uniform(-0.3, 0.3, 2)) + (rng.uniform(-math.pi, math.pi),)
        pt = (cam[0] + rng.normal(), cam[1] + rng.normal(), 0.0)
        R_cn = M_bc @ euler_zyx_to_R(eul[2], eul[1], eul[0]).T
        rvec, _ = cv2.Rodrigues(R_cn)
        tvec = -R_cn @ np.array(cam)
        img, _ = cv2.projectPoints(np.array([pt]), rvec, tvec, K, None)
        ex, ey, depth = project_to_down_camera(pt, cam, eul, F)
        assert (ex, ey) == pytest.approx(tuple(img[0, 0]), abs=1e-9)
        assert depth > 0


def test_the_ekf_pixel_model_is_the_same_projection() -> None:
    """c_pixels (v1 frame, p = vehicle − target) against the sensor's NED projection."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        cam = (rng.normal(), rng.normal(), -rng.uniform(3.0, 10.0))
        phi, theta, psi = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)
        target = (rng.normal(), rng.normal())
        ex, ey, _ = project_to_down_camera((*target, 0.0), cam, (phi, theta, psi), F)
        px, py = ned_to_v1(cam[0] - target[0], cam[1] - target[1], psi)
        x = np.array([px, py, cam[2], 0, 0, 0, phi, theta, 0.0])
        assert c_pixels(x, F) == pytest.approx([ex, ey], abs=1e-9)


def test_exact_model_reduces_to_the_seeds_small_angle_formula() -> None:
    """The printed ε_x, ε_y (§6.6) are the first-order form: the gap shrinks as angle²."""
    x = np.array([0.8, -0.5, -6.0, 0, 0, 0, 0.0, 0.0, 0.0])
    gaps = []
    for a in (0.01, 0.005, 0.0025):
        x[6], x[7] = a, -0.7 * a
        gaps.append(np.abs(c_pixels(x, F) - c_pixels_small_angle(x, F)).max())
    assert gaps[0] / gaps[1] == pytest.approx(4.0, rel=0.05)
    assert gaps[1] / gaps[2] == pytest.approx(4.0, rel=0.05)
    x[6] = x[7] = 0.0
    assert c_pixels(x, F) == pytest.approx(c_pixels_small_angle(x, F), abs=1e-12)


def test_level_camera_centroid_size_and_heading() -> None:
    cam = DownCamera(NOISELESS, TargetPatch(0.5), np.random.default_rng(0))
    h, psi, psi_t = 6.0, 0.4, -0.1
    # Vehicle 1 m north, 0.5 m east of the target: the target is behind-left in the image.
    m = cam.sample(7, (1.0, 0.5, -h), (0.0, 0.0, psi), (0.0, 0.0), psi_t)
    assert m is not None and m.t_us == 7
    bx, by = ned_to_v1(-1.0, -0.5, psi)  # target relative to vehicle, body axes (level)
    assert (m.eps_x_px, m.eps_y_px) == pytest.approx((F * by / h, -F * bx / h), abs=1e-9)
    assert m.eps_s_px == pytest.approx(F * 0.5 / h, rel=1e-12)  # −p_z/S = f/ε_s (72)
    assert m.heading_rad == pytest.approx(math.pi / 2 + (psi - psi_t), abs=1e-12)  # (57)


def test_camera_sees_nothing_outside_its_field_of_view() -> None:
    cam = DownCamera(NOISELESS, TargetPatch(0.5), np.random.default_rng(0))
    half_width_m = 6.0 * math.tan(math.radians(30.0))
    assert cam.sample(0, (0.0, half_width_m - 0.3, -6.0), (0, 0, 0), (0.0, 0.0), 0.0) is not None
    assert cam.sample(0, (0.0, half_width_m + 0.1, -6.0), (0, 0, 0), (0.0, 0.0), 0.0) is None
    assert cam.sample(0, (0.0, 0.0, 1.0), (0, 0, 0), (0.0, 0.0), 0.0) is None  # below ground


def test_noise_statistics_and_determinism() -> None:
    p = DownCameraParams(pixel_noise_px=1.5, size_noise_px=0.5, heading_noise_rad=0.03)
    a = DownCamera(p, TargetPatch(), np.random.default_rng(5))
    b = DownCamera(p, TargetPatch(), np.random.default_rng(5))
    ms = [a.sample(0, (0.2, 0.1, -6.0), (0.01, 0.02, 0.3), (0.0, 0.0), 0.3) for _ in range(4000)]
    assert ms[:50] == [b.sample(0, (0.2, 0.1, -6.0), (0.01, 0.02, 0.3), (0.0, 0.0), 0.3)
                       for _ in range(50)]
    arr = np.array([(m.eps_x_px, m.eps_y_px, m.eps_s_px, m.heading_rad) for m in ms])
    assert arr.std(axis=0) == pytest.approx([1.5, 1.5, 0.5, 0.03], rel=0.06)


def test_altimeter_noise_and_range() -> None:
    alt = UltrasonicAltimeter(AltimeterParams(noise_m=0.02, max_range_m=10.0),
                              np.random.default_rng(3))
    y = np.array([alt.sample(0, 6.0).height_m for _ in range(4000)])
    assert y.mean() == pytest.approx(6.0, abs=0.002)
    assert y.std() == pytest.approx(0.02, rel=0.06)
    assert alt.sample(0, 10.5) is None and alt.sample(0, 0.1) is None
    with pytest.raises(ValueError, match="rate_hz"):
        AltimeterParams(rate_hz=0.0)
