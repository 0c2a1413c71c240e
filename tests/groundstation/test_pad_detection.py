"""The landing pad's corners found in rendered images, ordered, matched, and turned into motion.

Ground truth comes from `pad_views.pinhole`, written out here from the documented camera and
pad (not from firmware_sim's camera or protocol's geometry). The end-to-end checks run the
rendered images through detection, correspondence to the reference image and seed 003's
estimators (planar_homography, differential_planar, landing_disambiguation) and compare the
result with the true relative pose and velocity.

Figures behind the bounds (docs/seed003_landing.md, "Landing pad"; benchmarks/
bench_pad_vision.py): at the default sensor noise (σ = 2 grey levels on a 200-level H/pad
contrast) the corners' RMS error is 0.013–0.035 px from 1 to 6 m (max ≈ 0.11 px); without
sensor noise ≈ 0.003 px (uint8 rounding).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from firmware_sim.vehicle.pad_scene import PadScene, down_camera, render_pad_view
from groundstation.vision.landing_disambiguation import landing_estimate
from groundstation.vision.pad_detection import (
    correspond,
    detect_pad,
    image_velocities,
    to_calibrated,
    track_corners,
)
from groundstation.vision.so3 import exp_so3, rotation_angle
from tests.groundstation.pad_views import R_BODY_CAM, K, documented_pad_points, in_view, pinhole
from tests.groundstation.pad_views import pose_over_pad as pose

CAM = down_camera()
SCENE = PadScene()
PTS = documented_pad_points()
N_F = np.array([0.0, 0.0, 1.0])  # level ground, z down: away from the camera
D0 = 1.0  # the reference (desired) pose: level, 1 m above the pad's centre, heading 0
R_REF, P_REF = np.eye(3), np.array([0.0, 0.0, -D0])


def _render(R, p, seed=0, noise_grey=2.0, corner_noise=None):
    return render_pad_view(CAM, SCENE, R, p, corner_noise_px=corner_noise,
                           noise_grey=noise_grey, rng=np.random.default_rng(seed))


@pytest.fixture(scope="module")
def reference():
    det = detect_pad(_render(R_REF, P_REF, seed=99).image)
    assert det.found, det.reason
    return det


def _errors(det, R, p):
    return np.hypot(*(det.corners_px - pinhole(R, p, PTS)).T)


@pytest.mark.parametrize("height", [1.0, 2.0, 3.5, 5.0])
def test_corners_are_subpixel_against_an_independent_pinhole(height):
    errs = []
    yaws = [0.1, 1.6, 3.0, -1.5] if height < 1.5 else [0.3, 1.2, 2.5, -2.0]  # 1 m: near-axis
    for k, yaw in enumerate(yaws):
        R, p = pose(height, yaw, tilt=math.radians(3 * k), tilt_dir=k)
        det = detect_pad(_render(R, p, seed=k).image)
        assert det.found, det.reason
        e = _errors(det, R, p)
        assert np.all(np.isfinite(e[:16]))  # border and H always; the marker up to ~4–5 m
        errs.append(e[np.isfinite(e)])
    e = np.concatenate(errs)
    assert np.sqrt(np.mean(e ** 2)) < 0.05  # measured 0.013 (1 m) … 0.03 (5 m)
    assert e.max() < 0.2


def test_corners_are_exact_without_sensor_noise():
    R, p = pose(2.5, 0.7, tilt=math.radians(10), tilt_dir=2.0)
    det = detect_pad(_render(R, p, noise_grey=0.0).image)
    assert _errors(det, R, p).max() < 0.01  # what uint8 rounding leaves


def test_order_is_right_at_every_yaw_and_tilts_up_to_20_degrees():
    """Yaw 0–360° in 15° steps, level and tilted 20° in two directions: each corner k is the
    image of the documented feature k (a wrong order would be off by tens of pixels)."""
    worst = 0.0
    for i, yaw in enumerate(np.radians(np.arange(0, 360, 15))):
        for tilt, tilt_dir in ((0.0, 0.0), (math.radians(20), 0.4), (math.radians(20), 2.2)):
            R, p = pose(3.0, yaw, tilt, tilt_dir + yaw)
            assert in_view(pinhole(R, p, PTS))
            det = detect_pad(_render(R, p, seed=i).image)
            assert det.found, (math.degrees(yaw), tilt, det.reason)
            e = _errors(det, R, p)
            worst = max(worst, float(np.nanmax(e)))
    assert worst < 0.3


def test_corners_match_the_reference_view(reference):
    assert _errors(reference, R_REF, P_REF).max() < 0.1
    R, p = pose(2.2, 2.8, tilt=math.radians(15), tilt_dir=0.5, offset=(0.1, -0.05))
    cur = detect_pad(_render(R, p, seed=3).image)
    m = correspond(reference, cur)
    assert m.found and list(m.ids) == list(range(20))
    # each matched pair is the image of the same pad point in the two views
    np.testing.assert_allclose(m.x_ref_px, pinhole(R_REF, P_REF, PTS), atol=0.1)
    np.testing.assert_allclose(m.x_cur_px, pinhole(R, p, PTS), atol=0.2)
    assert m.rms_homography_px < 0.1
    # and OpenCV's homography of the matches maps the reference onto the current view
    H, _ = cv2.findHomography(m.x_ref_px, m.x_cur_px, 0)
    q = cv2.perspectiveTransform(m.x_ref_px.reshape(-1, 1, 2), H).reshape(-1, 2)
    assert np.abs(q - m.x_cur_px).max() < 0.3


def _true_relative(R, p):
    """(R, p) of the current camera in the reference camera's frame (seed eq. 3.2)."""
    R0, R1 = R_REF @ R_BODY_CAM, R @ R_BODY_CAM
    return R0.T @ R1, R0.T @ (p - P_REF)


def _end_to_end(reference, rng, tilt_range_deg, n):
    """Worst rotation (°), position (m) and height (relative) errors over n random poses."""
    worst = np.zeros(3)
    for k in range(n):
        h = rng.uniform(1.5, 3.0)
        R, p = pose(h, rng.uniform(-math.pi, math.pi), math.radians(rng.uniform(*tilt_range_deg)),
                    rng.uniform(0, 2 * math.pi), tuple(rng.uniform(-0.1, 0.1, 2)))
        cur = detect_pad(_render(R, p, seed=k).image)
        m = correspond(reference, cur)
        assert m.found, m.reason
        est = landing_estimate(to_calibrated(m.x_ref_px, K), to_calibrated(m.x_cur_px, K), D0,
                               N_F)
        R_true, p_true = _true_relative(R, p)
        err = (math.degrees(rotation_angle(est.R.T @ R_true)), np.linalg.norm(est.p - p_true),
               abs(est.d / -p[2] - 1.0))  # d = d0/det(A), Prop. 6.1
        worst = np.maximum(worst, err)
    return worst


def test_end_to_end_pose_from_rendered_images(reference):
    """Rendered reference + current → detection → correspondence → §3.1 + §6.1 → (R, p).

    Current poses 1.5–3 m above the pad, any heading, tilted 8–20° toward it (so 0.2–1.1 m
    to the side of the reference): measured worst 0.09°, 3 mm over these 10 poses (60
    poses: 95 % within 0.15° and 6 mm).
    """
    worst_R, worst_p, worst_d = _end_to_end(reference, np.random.default_rng(16), (8, 20), 10)
    assert worst_R < 0.25
    assert worst_p < 0.01
    assert worst_d < 0.002


def test_end_to_end_pose_straight_below_the_reference_is_the_weak_case(reference):
    """Translation along the plane normal (a vertical descent) is where the homography's two
    solutions meet — the seed's weak case (§4.3, the bench's Tz; first-order errors grow like
    √σ there). Level poses within 10 cm of the vertical: rotation errors reach ~0.6° and
    position ~3 cm from the same 0.03-px corners, while d = d0/det(A) stays within 0.1 %.
    """
    worst_R, worst_p, worst_d = _end_to_end(reference, np.random.default_rng(16), (0, 3), 10)
    assert worst_R < 1.0
    assert worst_p < 0.05
    assert worst_d < 0.002


def _frame_pair(R, p, omega_body, p_dot, dt, noise_grey, seed):
    """Detections at t = ∓dt/2 of a constant-velocity motion through (R, p) at t = 0."""
    dets = []
    for j, t in enumerate((-dt / 2, dt / 2)):
        img = _render(R @ exp_so3(omega_body * t), p + p_dot * t, seed=seed + j,
                      noise_grey=noise_grey).image
        dets.append((detect_pad(img), img))
    return dets


@pytest.mark.parametrize("noise_grey, tol_w, tol_v", [(0.0, 0.01, 0.02), (2.0, 0.12, 0.3)])
def test_differential_algorithm_on_two_rendered_frames(reference, noise_grey, tol_w, tol_v):
    """Image velocities from corner displacements over 1/30 s → §3.2 + §6.1 → (ω, v) vs truth.

    Noise-free the pipeline is exact to what the corners' 0.003 px allow; at the default
    sensor noise the velocity noise is ≈ 0.03·√2·30 ≈ 1.3 px/s on a pad that spans only
    10–20° of the view, which the planar differential problem amplifies (60 poses: ω error
    median 0.02, 95 % 0.06 rad/s; v 0.05 and 0.17 m/s).
    """
    rng = np.random.default_rng(30)
    dt = 1.0 / 30.0
    for k in range(4):
        h = rng.uniform(1.5, 2.5)
        R, p = pose(h, rng.uniform(-math.pi, math.pi), math.radians(rng.uniform(0, 10)),
                    rng.uniform(0, 2 * math.pi))
        w_b, p_dot = rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)
        (d0, _), (d1, _) = _frame_pair(R, p, w_b, p_dot, dt, noise_grey, seed=10 * k)
        ok = np.flatnonzero(np.all(np.isfinite(d0.corners_px), axis=1)
                            & np.all(np.isfinite(d1.corners_px), axis=1))
        x, x_dot = image_velocities(d0.corners_px[ok], d1.corners_px[ok], dt, K)
        est = landing_estimate(to_calibrated(reference.corners_px[ok], K), x, D0, N_F, x_dot)
        R_wc = R @ R_BODY_CAM
        omega_true = R_BODY_CAM.T @ w_b  # body rates in the camera frame
        v_true = R_wc.T @ p_dot
        assert np.linalg.norm(est.omega - omega_true) < tol_w
        assert np.linalg.norm(est.v - v_true) < tol_v
        # ṗ = R v in the reference camera's axes (§6.1)
        assert np.linalg.norm(est.p_dot - (R_REF @ R_BODY_CAM).T @ p_dot) < tol_v


def test_lucas_kanade_tracks_agree_with_detected_displacements():
    """OpenCV's pyramidal LK (the optical-flow route) as a cross-check of the displacements."""
    R, p = pose(2.0, 0.9, tilt=math.radians(5), tilt_dir=1.0)
    (d0, i0), (d1, i1) = _frame_pair(R, p, np.array([0.1, -0.2, 0.4]),
                                     np.array([0.4, -0.3, 0.2]), 1.0 / 30.0, 2.0, seed=5)
    tracked, ok = track_corners(i0, i1, d0.corners_px)
    assert ok.all()
    disp_det = d1.corners_px - d0.corners_px
    disp_lk = tracked - d0.corners_px
    assert np.abs(disp_det).max() > 3.0  # a real motion
    assert np.abs(disp_lk - disp_det).max() < 0.3


def test_drawn_corner_noise_is_measured_where_it_was_drawn():
    R, p = pose(2.0, 0.4, tilt=math.radians(8), tilt_dir=2.0)
    noise = np.random.default_rng(8).normal(0, 1.0, (20, 2))
    v = _render(R, p, corner_noise=noise)
    det = detect_pad(v.image)
    assert det.found, det.reason
    assert np.abs(det.corners_px - v.corners_drawn_px).max() < 0.2  # the detector's own error
    assert np.sqrt(np.mean(np.sum((det.corners_px - v.corners_true_px) ** 2, 1))) == \
        pytest.approx(np.sqrt(np.mean(np.sum(noise ** 2, 1))), abs=0.05)


# -- bad input: a clean "not found" with the reason, never an exception -----------------------

def _painted(view, corners_idx, level, grow=1.0):
    """The view with a polygon through some of its corners (grown about its centre) painted."""
    img = view.image.copy()
    c = view.corners_true_px[corners_idx]
    c = c.mean(axis=0) + grow * (c - c.mean(axis=0))
    cv2.fillConvexPoly(img, np.rint(c).astype(np.int32), int(level))
    return img


def _bad_inputs():
    R, p = pose(2.0, 0.5)
    v = _render(R, p)
    cut = _render(*pose(2.0, 0.5, offset=(0.0, 1.0)))  # the pad half out of the image
    assert not in_view(cut.corners_true_px, 0.0)
    far = _render(*pose(25.0, 0.5))
    away = _render(np.eye(3), np.array([10.0, 10.0, -2.0]))  # only ground in view
    return [
        (None, "not an image"),
        ("pad.png", "not an image"),
        (np.zeros((3, 3), np.uint8), "too small"),
        (np.zeros((10, 10, 2), np.uint8), "shape"),
        (np.full((480, 640), 128, np.uint8), "no contrast"),
        (np.full((480, 640), np.nan, np.float32), "no contrast"),
        (np.array([["a"] * 20] * 20), "dtype"),
        (np.random.default_rng(0).integers(0, 256, (480, 640)).astype(np.uint8), "not found"),
        (away.image, "no contrast"),
        (cut.image, "partly out of view"),
        (far.image, "too far"),
        (_painted(v, [16, 17, 18, 19], 30, grow=1.3), "white feature"),  # no marker
        (_painted(v, [4, 5, 14, 15], 30), "H"),  # a bar end painted over: not an H
        (_painted(v, [0, 1, 7, 6], 128), "square pad"),  # a grey blob over half of the pad
    ]


def test_bad_input_gives_not_found_with_a_reason():
    for image, word in _bad_inputs():
        det = detect_pad(image)
        assert not det.found
        assert det.reason.startswith("not found:"), det.reason
        assert word in det.reason, det.reason
        m = correspond(det, det)
        assert not m.found and "no pad" in m.reason


def test_a_bgr_or_float_image_is_detected_like_the_grey_one():
    R, p = pose(2.0, 1.1)
    v = _render(R, p)
    grey = detect_pad(v.image)
    bgr = detect_pad(cv2.cvtColor(v.image, cv2.COLOR_GRAY2BGR))
    flt = detect_pad(v.image.astype(np.float32))
    np.testing.assert_allclose(bgr.corners_px, grey.corners_px, atol=1e-12)
    np.testing.assert_allclose(flt.corners_px, grey.corners_px, atol=1e-12)


def test_image_velocities_reject_a_bad_frame_time():
    with pytest.raises(ValueError, match="dt_s"):
        image_velocities(np.zeros((4, 2)), np.zeros((4, 2)), 0.0, K)
